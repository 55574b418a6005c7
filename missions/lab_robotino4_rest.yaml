# The lab mission on a Robotino 4 through its REST API (port 80): omnidrive, bumper,
# distance sensors, odometry and power over one kept-alive HTTP session, and the robot's own
# camera (/cam0). Replace ROBOT with the robot's address; gridbt refuses the placeholder.
# The calibration must be for the image size /cam0 delivers: calibrate the robot's camera
# (`gridbt calib fit`) and point `calibration:` at the file. The distance sensors' units are
# not documented: `gridbt hw check` prints the raw numbers; set ir_units to match.
# Without a robot: `gridbt hw emulate missions/lab_robotino4_rest.yaml --base rest`.
name: Lab, A to I (Robotino 4 over REST)
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: robotino
calibration: ../calib/axis207w_160x120.yaml
hardware:
  base: {driver: rest, url: "http://ROBOT", cycle_ms: 50, silent_ms: 500, ir_units: volts}
  camera: {driver: rest}
