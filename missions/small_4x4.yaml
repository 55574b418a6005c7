# A small floor: 4x4 nodes 300 mm apart (short edges; the tape ends at the border nodes),
# from the south-west corner facing north to the north-east corner.
name: Small 4x4, 300 mm edges
grid:
  name: small4x4
  layout: {rows: 4, cols: 4, spacing_mm: 300}
start: {node: A, heading: N}
goal: {node: P}
planner: dijkstra
robot: sim
