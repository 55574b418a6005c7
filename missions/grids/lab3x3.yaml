# The lab floor: 3x3 nodes of red tape, edges ~1000 mm. Weights are the original
# program's hand-tuned matrix (row = from, column = to, 0 = no edge): turn-heavy
# routes were made dearer, and returning edges cost 8-9 to avoid ping-pong.
#   G --- H --- I
#   |     |     |
#   D --- E --- F
#   |     |     |
#   A --- B --- C
name: lab3x3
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
