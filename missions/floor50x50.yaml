# Corner to corner across a 50x50 grid (1 m edges) with the turn-aware `fastest` planner:
# two straight runs of 49 m through 48 nodes each, one turn (issue #24.4: long runs keep
# count by the crossings, not by a drifting odometry direction).
name: Floor 50x50, corner to corner
grid: grids/floor50x50.yaml
start: {node: r0c0, heading: N}
goal: {node: r49c49}
planner: fastest
robot: sim
