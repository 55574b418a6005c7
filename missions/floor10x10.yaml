# Across a 10x10 grid (1 m edges) with the turn-aware `fastest` planner: long straight runs
# through nodes, one turn.
name: Floor 10x10, corner to corner
grid: grids/floor10x10.yaml
start: {node: r0c0, heading: N}
goal: {node: r9c9}
planner: fastest
robot: sim
