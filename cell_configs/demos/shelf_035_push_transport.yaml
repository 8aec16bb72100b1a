format: stowing-demonstration/1
cell: shelf_035.yaml
cell_id: shelf_035
seed: 0
shelf_width_m: 0.35
lean_sign: 1.0
command: executive demo record cell_configs/shelf_035.yaml --seed 0 --push "x_m=0,y_m=-0.141,d_m=0.0908" --transport
  "y_m=0.1354,h_m=0.015,d_m=0,theta_deg=0" --out cell_configs/demos/shelf_035_push_transport.yaml
skills: [push, transport]
parameters:
  push: {x_m: 0.0, y_m: -0.141, d_m: 0.0908}
  transport: {y_m: 0.1354, h_m: 0.015, d_m: 0.0, theta_deg: 0.0}
start:
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.134117, -0.108781, 0.110553]
    quaternion_wxyz_in_shelf: [0.958201, 0.286094, -6.1e-05, 4.6e-05]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.116156, -0.071083, 0.128387]
    quaternion_wxyz_in_shelf: [0.957934, 0.286989, -3.8e-05, 5.7e-05]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.119769, -0.00829, 0.131225]
    quaternion_wxyz_in_shelf: [0.952121, 0.30572, 4.3e-05, 0.000707]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [-0.279994, 0.078178, 0.012112]
    quaternion_wxyz_in_shelf: [0.999987, 0.000131, 0.000141, -0.005108]
keyframes:
- after_skill: push
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.134127, -0.10875, 0.110577]
    quaternion_wxyz_in_shelf: [0.958144, 0.286288, -3.0e-05, 0.000133]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.116168, -0.070932, 0.128313]
    quaternion_wxyz_in_shelf: [0.957835, 0.287319, -1.0e-06, 0.00024]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.119801, -0.008157, 0.131234]
    quaternion_wxyz_in_shelf: [0.952008, 0.306074, 0.000207, 0.000348]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [-0.27039, 0.155525, 0.012167]
    quaternion_wxyz_in_shelf: [0.99998, -0.000292, -0.0, -0.006322]
- after_skill: transport
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.134152, -0.108416, 0.110544]
    quaternion_wxyz_in_shelf: [0.957741, 0.287632, 6.5e-05, 0.000254]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.116203, -0.070424, 0.12812]
    quaternion_wxyz_in_shelf: [0.957371, 0.288862, 0.000131, 0.000522]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.119824, -0.007672, 0.131075]
    quaternion_wxyz_in_shelf: [0.951625, 0.30726, 0.000193, 0.000536]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [0.120932, 0.139937, 0.120792]
    quaternion_wxyz_in_shelf: [0.707096, 0.707096, 0.003842, 0.003842]
