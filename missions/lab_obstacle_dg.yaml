# Lab A→I with a box on the tape between D and G: the robot stops before it, waits,
# blocks D→G, goes back to D and re-plans around it.
name: Lab, A to I, box on D-G
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: sim
obstacles:
  - {shape: box, center_mm: [0, 1500], size_mm: [250, 250]}
