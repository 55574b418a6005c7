# The lab floor (grids/lab3x3.yaml: 3x3 nodes, edges ~1000 mm, the original program's
# weights) with a marker beside every node: AprilTag 36h11 codes 0-8, 150 mm, centred
# 105 mm east and 500 mm north of the node, where a robot standing on the node facing
# north sees it. `gridbt calib markers` prints them to tape down.
#   G --- H --- I
#   |     |     |
#   D --- E --- F
#   |     |     |
#   A --- B --- C
layout: {rows: 3, cols: 3, spacing_mm: 1000}
weights:
  #   A  B  C  D  E  F  G  H  I
  - [0, 2, 0, 3, 0, 0, 0, 0, 0]   # A
  - [9, 0, 5, 0, 4, 0, 0, 0, 0]   # B
  - [0, 9, 0, 0, 0, 1, 0, 0, 0]   # C
  - [9, 0, 0, 0, 2, 0, 1, 0, 0]   # D
  - [0, 8, 0, 9, 0, 3, 0, 4, 0]   # E
  - [0, 0, 9, 0, 9, 0, 0, 0, 1]   # F
  - [0, 0, 0, 9, 0, 0, 0, 1, 0]   # G
  - [0, 0, 0, 0, 9, 0, 1, 0, 2]   # H
  - [0, 0, 0, 0, 0, 8, 0, 7, 0]   # I
markers: {A: 0, B: 1, C: 2, D: 3, E: 4, F: 5, G: 6, H: 7, I: 8}
