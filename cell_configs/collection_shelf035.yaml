# A collection cell of `executive collect` shaped like shelf_035: a 0.35 m shelf and 3 random
# boxes leaning 18-30 deg, with their size and density ranges; skill parameters are drawn
# within the skills' bounds below. Data where shelf_035's planner asks: its scenes come from
# random 31-bit cell seeds of the collection's own draws, not from shelf_035's run seeds.
cell_id: collection_shelf035
description: dynamics data collection on shelf_035 scenes - sizes, densities and tilts drawn per episode
seed: 0
backend:
  kind: sim
  control_rate_hz: 20
table:
  size_m: [0.8, 0.8, 0.05]
  center_xy_in_world_m: [0.0, -0.25]
  top_height_m: 0.8
shelf:
  width_m: 0.35
  depth_m: 0.25
  wall_height_m: 0.18
  inner_height_m: 0.40
  pose:
    position_in_world_m: [0.0, -0.05, 0.81]
    yaw_deg: 0
shelf_objects:
  objects:
    - random_box: {size_m: {min: [0.12, 0.03, 0.24], max: [0.20, 0.05, 0.30]}, density_kg_m3: {min: 50, max: 300}}
    - random_box: {size_m: {min: [0.12, 0.03, 0.24], max: [0.20, 0.05, 0.30]}, density_kg_m3: {min: 50, max: 300}}
    - random_box: {size_m: {min: [0.12, 0.03, 0.24], max: [0.20, 0.05, 0.30]}, density_kg_m3: {min: 50, max: 300}}
    - random_box: {size_m: {min: [0.12, 0.03, 0.24], max: [0.20, 0.05, 0.30]}, density_kg_m3: {min: 50, max: 300}}
  tilt_deg: {min: 18, max: 30}
  lean_towards: negative_y
table_item:
  object:
    random_box: {size_m: {min: [0.12, 0.24, 0.03], max: [0.20, 0.30, 0.05]}, density_kg_m3: {min: 100, max: 400}}
  center_x_in_world_m: -0.28
  edge_inset_m: {min: 0.0, max: 0.01}
  yaw_deg: {min: -3, max: 3}
cameras:
  - name: top
    position_in_world_m: [-0.28, 0.05, 1.50]
    look_at_in_world_m: [-0.28, 0.05, 0.80]
    resolution_px: [320, 240]
    fov_y_deg: 45
  # Facing the shelf's open front from low under the arm's home pose (the gripper hangs
  # at x -0.13, z 0.95): every shelf object's front face is in view, none hides another's.
  - name: side
    position_in_world_m: [-0.20, -0.05, 0.86]
    look_at_in_world_m: [0.06, -0.05, 0.935]
    resolution_px: [640, 480]
    fov_y_deg: 62
skills:
  - skill: sweep
    bounds: {y_m: [-0.17, 0.17], h_m: [0.03, 0.10], d_m: [0.0, 0.25], theta_deg: [-30, 30]}
    max_duration_s: 12
    retry: 1
    fallbacks: [heuristic]
  - skill: push
    bounds: {x_m: [-0.05, 0.05], y_m: [-0.20, -0.10], d_m: [0.02, 0.12]}
    max_duration_s: 10
    retry: 1
    fallbacks: [heuristic]
  - skill: transport
    bounds: {y_m: [-0.15, 0.15], h_m: [0.01, 0.06], d_m: [-0.05, 0.05], theta_deg: [-20, 20]}
    max_duration_s: 25
    retry: 1
    fallbacks: [{skill: sweep}, replan, operator]
success:
  max_tilt_deg: 10
  in_shelf_margin_m: 0.01
planner:
  optimizer: random_shooting
  samples: 1000
  iterations: 1
  time_limit_s: 2.0
model:
  kind: ours
perception:
  source: ground_truth
collection:
  shelf_width_m: {min: 0.35, max: 0.35}
  shelf_object_count: {min: 3, max: 3}
