# Across a 10x10 grid with the turn-aware `fastest` planner and three boxes in the way.
name: Floor 10x10, corner to corner, obstacles
grid: grids/floor10x10.yaml
start: {node: r0c0, heading: N}
goal: {node: r9c9}
planner: fastest
robot: sim
control: {speed_mm_s: 300}
guards: {obstacle_wait_s: 2}
obstacles:
  - {shape: box, center_mm: [0, 4500], size_mm: [250, 250]}
  - {shape: cylinder, center_mm: [4500, 1000], radius_mm: 120}
  - {shape: box, center_mm: [9000, 6500], size_mm: [300, 300]}
