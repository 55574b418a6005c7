# A 50x50 floor grid, 1 m spacing, every neighbour edge both ways (cost = length in m):
# 49 m of straight tape along each side. Nodes are r{row}c{col}: row 0 = south, col 0 = west.
name: floor50x50
layout: {rows: 50, cols: 50, spacing_mm: 1000}
