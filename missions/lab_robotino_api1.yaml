# The lab mission on the lab's Robotino, driven from a laptop over Wi-Fi: OpenRobotinoAPI 1
# over TCP to the robot's PC/104, which forwards the I/O board's frames; the AXIS camera over
# VAPIX. Replace ROBOT and CAMERA with the robot's and the camera's addresses (gridbt refuses
# the placeholders). The camera password is read from $GRIDBT_CAMERA_PASSWORD, never from
# this file. Without a robot: `gridbt hw emulate missions/lab_robotino_api1.yaml --base api1`
# prints the --set flags that point this mission at emulators on 127.0.0.1.
name: Lab, A to I (Robotino over OpenRobotinoAPI 1)
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: robotino
calibration: ../calib/axis207w_160x120.yaml
hardware:
  base: {driver: api1, host: ROBOT, port: 80, cycle_ms: 30, watchdog_ms: 250, silent_ms: 500}
  camera:
    driver: vapix
    url: "http://CAMERA"
    user: root
    password_env: GRIDBT_CAMERA_PASSWORD
    resolution: 160x120
    mode: mjpeg               # the stream at the control rate; jpeg | bmp: snapshots
