# A round of stops on the lab grid: from A to C, then G (face west, wait 3 s, take a
# picture), then back home to A. `order: best` would visit them in the order of least
# total cost instead.
name: Lab, three stops
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
stops:
  - {node: C}
  - {node: G, heading: W, wait_s: 3}
  - {node: A}
order: as_given
planner: dijkstra
