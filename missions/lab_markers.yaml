# The lab mission on a floor with node markers: the start is checked against the marker
# the camera sees (a robot put down at the wrong node is refused before it moves), and a
# marker seen on the way checks the node count.
name: Lab with markers, A to I
grid: grids/lab3x3_markers.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: sim
