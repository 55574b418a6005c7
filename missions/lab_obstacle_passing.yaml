# Lab A→I while a person (a cylinder) stands on D-G for a few seconds: the robot stops
# before them, waits, and goes on along the same route once they have left.
name: Lab, A to I, someone passing on D-G
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: sim
obstacles:
  - {shape: cylinder, center_mm: [0, 1500], radius_mm: 150, appear_s: 1.5, leave_s: 5.5}
