# shelf_035 (cell_configs/shelf_035.yaml, the main job) with its robot reached over zenoh: the
# same cell, fixtures, objects, skills and thresholds; only the backend differs. Run the
# driver and the executive in two processes (docs/zenoh-robot.md):
#   executive robot-server cell_configs/shelf_035_zenoh.yaml --sim --clock lockstep
#   executive run cell_configs/shelf_035_zenoh.yaml --heuristic
# In lockstep the simulated driver advances only when the executive polls, so a run is the
# in-process run of shelf_035.yaml, seed for seed. Units are in the key names; world frame =
# robosuite's (robot base at x = -0.56 m, y = 0, looking towards +x; table top at z = 0.80 m).
cell_id: shelf_035
description: 0.35 m shelf, 3 leaning random boxes, random flat box on the table; robot over zenoh
seed: 0
backend:
  kind: zenoh
  endpoints: [tcp/127.0.0.1:7447]  # where the driver listens (the executive connects, never listens)
  key_prefix: stow/shelf_035
  # The simulated driver's settings (robot-server --sim); shelf_035.yaml's sim backend.
  simulator:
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
  tilt_deg: {min: 18, max: 30}
  lean_towards: negative_y
table_item:
  object:
    random_box: {size_m: {min: [0.12, 0.24, 0.03], max: [0.20, 0.30, 0.05]}, density_kg_m3: {min: 100, max: 400}}
  center_x_in_world_m: -0.28
  edge_inset_m: {min: 0.0, max: 0.01}
  yaw_deg: {min: -3, max: 3}
cameras:
  # Over the table, at 640x480 (the paper's OAK-D Pro does 1080p): at 320x240 a 6.5 cm
  # wide jug is a 29 px strip with too few keypoints.
  - name: top
    position_in_world_m: [-0.28, 0.05, 1.50]
    look_at_in_world_m: [-0.28, 0.05, 0.80]
    resolution_px: [640, 480]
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
  time_limit_s: 10.0  # a cap: 1,000 candidates take 1.4-1.9 s per skill on 2 cores with 2 workers (benchmarks/bench_planning.py)
  workers: 2  # processes that score candidates, one core each: the same plans, faster (models/planning/rollout_pool.py)
  # Search from the heuristic first (half the samples around it) and keep it unless the
  # model predicts a gain beyond its own test error (docs/planner.md). These are the defaults.
  prior: heuristic
  prior_fraction: 0.5
  prior_spread: 0.15
  trust_margin: test_error
model:
  kind: ours
  second_opinion: ours_p16  # a second model must confirm a planned gain over the heuristic (docs/planner.md)
demonstration: demos/shelf_035_sweep_push_transport.yaml  # keyframes the planner aims at (see skills/goals.py for how they map)
perception:
  source: ground_truth
