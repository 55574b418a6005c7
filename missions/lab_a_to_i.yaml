# The lab mission: from A facing north to I, on the original program's weights.
name: Lab, A to I
grid: grids/lab3x3.yaml          # path relative to this file, or an inline grid mapping
start: {node: A, heading: N}     # N, E, S, W or degrees (world frame)
goal: {node: I}                  # optional heading: final turn to face it
planner: dijkstra                # greedy | dijkstra | bfs | dfs | astar | fastest
robot: sim                       # sim | robotino
