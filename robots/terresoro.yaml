# The default robot: TerreSoRo, four silicone limbs round a 3D-printed hub, four neon-blue
# markers on the hub (Sec. III-A of the paper). Read by localization, the simulator's camera
# renderer and the plots. Lengths in cm, body frame: origin at the hub centre, x forward,
# y to the left, angles counter-clockwise from +x.
name: terresoro

# Marker centres in the body frame. No two of the marker triangles are alike and none is
# isosceles, so the correspondence is unique even when the robot is found again from nothing with
# one marker hidden: the best wrong assignment of any three markers leaves an Arun residual of
# 0.78 cm RMS (the drafted cross layout left 0.27 cm), against a few hundredths for the right one.
markers_cm:
  - [2.5, 1.9]
  - [-2.8, -0.1]
  - [-1.7, -2.6]
  - [0.8, -1.5]
marker_radius_cm: 0.6

# OpenCV HSV ranges (H in 0..179, S and V in 0..255) of the marker colour.
marker_hsv:
  low: [100, 140, 90]
  high: [128, 255, 255]

# Colour the simulator's camera paints the markers (neon blue; HSV about 105, 235, 255).
marker_colour_bgr: [255, 140, 20]

body:
  colour_bgr: [40, 120, 235]      # orange silicone
  hub_radius_cm: 4.5
  limb_length_cm: 11.0            # hub centre to limb tip, uncurled
  limb_width_cm: 4.5
  curled_length_factor: 0.55      # a curled limb's tip comes this much closer to the hub
  # Direction of each limb (limb0 = most significant bit of a state). From the reference
  # gaits: T1..T4 lead with limbs 2, 3, 0, 1 and move to +x, +y, -x, -y of the body frame.
  limb_angles_deg: [180, 270, 0, 90]
