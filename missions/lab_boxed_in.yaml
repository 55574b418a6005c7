# Lab A→I with boxes on both edges out of A: every route is cut, the mission fails with
# "no route" after trying both, listing the blocked edges; the robot never touches a box.
name: Lab, A to I, boxed in at A
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: sim
guards: {obstacle_wait_s: 2}
obstacles:
  - {shape: box, center_mm: [0, 600], size_mm: [250, 250]}
  - {shape: box, center_mm: [600, 0], size_mm: [250, 250]}
