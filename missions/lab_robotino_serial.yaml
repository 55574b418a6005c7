# The lab mission with a PC wired to the Robotino's I/O board (EA09, RS-232 115200 8N1) and
# the AXIS camera over VAPIX. Replace ROBOT with the board's serial port (for example
# /dev/ttyUSB0) and CAMERA with the camera's address; gridbt refuses the placeholders. The
# camera password is read from $GRIDBT_CAMERA_PASSWORD, never from this file. Without a
# robot: `gridbt hw emulate missions/lab_robotino_serial.yaml --base ea09`.
name: Lab, A to I (Robotino I/O board on a serial port)
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: robotino
calibration: ../calib/axis207w_160x120.yaml
hardware:
  base: {driver: ea09, port: ROBOT, cycle_ms: 20, watchdog_ms: 250, silent_ms: 500}
  camera:
    driver: vapix
    url: "http://CAMERA"
    user: root
    password_env: GRIDBT_CAMERA_PASSWORD
    resolution: 160x120
    mode: mjpeg               # the stream at the control rate; jpeg | bmp: snapshots
