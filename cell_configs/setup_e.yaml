# Setup (e): narrow shelf, Cheez-it and charger boxes.
# Same cell geometry as shelf_035.yaml (see its header for frames and units).
cell_id: setup_e
description: narrow shelf, Cheez-it and charger boxes
seed: 0
backend:
  kind: sim
  control_rate_hz: 20
table:
  size_m: [0.8, 0.8, 0.05]
  center_xy_in_world_m: [0.0, -0.25]
  top_height_m: 0.8
shelf:
  width_m: 0.18
  depth_m: 0.25
  wall_height_m: 0.18
  inner_height_m: 0.40
  pose:
    position_in_world_m: [0.0, -0.05, 0.81]
    yaw_deg: 0
shelf_objects:
  objects:
    - catalog: cheezit_box
    - catalog: charger_box
  tilt_deg: {min: 5, max: 12}
  lean_towards: negative_y
table_item:
  object:
    catalog: keto_box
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
model:
  kind: ours
  second_opinion: ours_p16  # a second model must confirm a planned gain over the heuristic (docs/planner.md)
demonstration: demos/shelf_035_sweep_push_transport.yaml  # keyframes the planner aims at (see skills/goals.py for how they map)
perception:
  source: ground_truth
