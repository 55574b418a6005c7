# AXIS 207W on the lab Robotino, at 160x120 (the original program's values). Calibrated at 480x360 with the
# Caltech toolbox: KK = [[528.5307, 0, 239.5], [0, 520.4079, 179.5], [0, 0, 1]]; scaled by
# 1/3 with the pixel-centre convention: f/3, c' = (c + 0.5)/3 - 0.5 -> (79.5, 59.5).
# Convention: P_cam = R · P_pattern + T (mm), λ·(u, v, 1) = K · P_cam, 0-based pixels.
resolution: [160, 120]
intrinsics:
  K: [[176.1769, 0.0, 79.5], [0.0, 173.4693, 59.5], [0.0, 0.0, 1.0]]
  dist: [0.0, 0.0, 0.0, 0.0, 0.0]
extrinsics:
  R: [[0.026707, 0.999595, 0.009823],
      [0.403553, -0.001791, -0.914954],
      [-0.914566, 0.028400, -0.403438]]
  T: [-75.511772, -26.300847, 395.567571]
pattern_in_robot:
  frame: right_forward        # the original's robot frame: x right, y forward
  origin_mm: [-62.7, 427.9]
  rotation_deg: 90            # P_pattern = Rz(90°) · (P_robot − origin)
