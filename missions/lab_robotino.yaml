# The lab mission on the real Robotino: EA09 I/O board on the serial port, AXIS 207W over
# VAPIX. The camera password is read from $GRIDBT_CAMERA_PASSWORD, never from this file.
# Try it without a robot: `gridbt hw emulate missions/lab_robotino.yaml` prints the
# --set flags that point this mission at the emulators; `gridbt hw check` tests the link.
name: Lab, A to I (Robotino)
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: robotino
calibration: ../calib/axis207w_160x120.yaml
hardware:
  base: {driver: ea09, port: /dev/ttyS0, cycle_ms: 20, watchdog_ms: 250, silent_ms: 500}
  camera:
    driver: vapix
    url: "http://192.168.1.114"
    user: root
    password_env: GRIDBT_CAMERA_PASSWORD
    resolution: 160x120
    mode: bmp                 # bmp | jpeg | mjpeg
    connect_timeout_s: 2.0
    read_timeout_s: 2.0
    retries: 2
