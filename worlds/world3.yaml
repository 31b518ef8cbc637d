# Paper World 3 (five blocks). Start top-left, goal between the middle and right blocks: the plan passes between the top pair and the L-shaped pair.
name: world3
description: "Paper World 3 (five blocks). Start top-left, goal between the middle and right blocks: the plan passes between the top pair and the L-shaped pair."
# ROS map_server keys, unchanged meanings
image: world3.png
resolution: 0.00106314      # m per pixel
origin: [0.0, 0.0, 0.0]      # m, m, rad: the image's bottom-left corner
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# The task
start: {x_cm: 22.0, y_cm: 92.0, theta_deg: -30.0}
goal: {x_cm: 128.0, y_cm: 60.0}
goal_radius_cm: 3.0
# The planner. C-space rule: a cell is occupied when C = exp(-d / cost_decay_cm) exceeds
# occupancy_threshold, i.e. when d < cost_decay_cm * ln(1 / occupancy_threshold)
# = 10 * ln(1 / 0.30) = 12.04 cm. That must be >= robot_radius_cm + cell_cm (11 + 0.67 cm), so
# the 22 cm body clears every obstacle while the hub centre stays in free cells.
planner:
  robot_radius_cm: 11.0
  cost_decay_cm: 10.0
  occupancy_threshold: 0.30
  cell_cm: 0.67
  cost_weight: 1.0
  max_translation_cycles: 10
  border_is_obstacle: true
  search: complete
  objective: cycles
