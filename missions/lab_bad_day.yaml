# The lab mission on a bad day: everything the lab can do wrong, turned up to a hard but
# plausible level. The camera was knocked (2.5° further down, turned and shifted a little)
# since it was calibrated, the Wi-Fi is busy (slower, spikier frames), the white balance
# hunts, the sun comes in through the windows, someone walks past and a table throws a
# shadow, there is red clutter near the tape (a cable, a toolbox, a repaired terracotta
# tile), the tape is worn and was laid a little wavy, and the floor was just mopped.
name: Lab, A to I, a bad day
grid: grids/lab3x3.yaml
start: {node: A, heading: N}
goal: {node: I}
planner: dijkstra
robot: sim
sim:
  node_jitter_mm: 25
  camera:
    pitch_error_deg: 2.5
    yaw_error_deg: 1.0
    roll_error_deg: 0.6
    height_error_mm: 5
    offset_error_mm: [6, -4]
    focal_error: 0.03
    stamp: request
    capture_delay_ms: 80
    latency_ms: 300
    jitter_ms: 40
    spike_prob: 0.06
    spike_ms: 600
    noise_std: 5
    brightness: 0.9
    brightness_jitter: 0.06
    white_balance_jitter: 0.07
    image_gradient: [0.15, -0.2]
    exposure_ms: 40
    rolling_shutter_ms: 33
    jpeg_quality: 70
  floor:
    light_gradient_per_m: [0.12, -0.05]
    tape_fade: 0.25
    tape_wave_mm: 8
    shadows:
      - {center_mm: [-350, 1500], radius_mm: 250, depth: 0.45, softness_mm: 250}   # a table
      - {center_mm: [-1200, 2000], radius_mm: 200, depth: 0.4, softness_mm: 200,
         velocity_mm_s: [300, 0]}                                # someone walking along G-H-I
    red_clutter:
      - {kind: cable, points_mm: [[120, 300], [90, 700], [140, 1100]], width_mm: 8}
      - {kind: box, at_mm: [1500, 2250], size_mm: [350, 250], angle_deg: 10}
      - {kind: tile, at_mm: [500, 1700]}
  body:
    traction_mm_s2: 900          # the floor was just mopped
    tau_s: 0.15
    odo_scale_error: 0.02
    slip_sigma: 0.02
