# A 10x10 floor grid, 1 m spacing, every neighbour edge both ways (cost = length in m).
# Nodes are r{row}c{col}: row 0 = south, col 0 = west.
name: floor10x10
layout: {rows: 10, cols: 10, spacing_mm: 1000}
