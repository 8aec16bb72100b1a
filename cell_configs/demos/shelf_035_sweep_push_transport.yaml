format: stowing-demonstration/1
cell: shelf_035.yaml
cell_id: shelf_035
seed: 0
shelf_width_m: 0.35
lean_sign: 1.0
command: executive demo record cell_configs/shelf_035.yaml --seed 0 --sweep "y_m=0.1357,h_m=0.05,d_m=0.16,theta_deg=10"
  --push "x_m=0,y_m=-0.141,d_m=0.0908" --transport "y_m=0.074,h_m=0.015,d_m=0,theta_deg=0" --out cell_configs/demos/shelf_035_sweep_push_transport.yaml
skills: [sweep, push, transport]
parameters:
  sweep: {y_m: 0.1357, h_m: 0.05, d_m: 0.16, theta_deg: 10.0}
  push: {x_m: 0.0, y_m: -0.141, d_m: 0.0908}
  transport: {y_m: 0.074, h_m: 0.015, d_m: 0.0, theta_deg: 0.0}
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
- after_skill: sweep
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.13212, -0.143428, 0.121013]
    quaternion_wxyz_in_shelf: [0.999999, -0.0, -0.0, -0.001108]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.113658, -0.101534, 0.137983]
    quaternion_wxyz_in_shelf: [0.999999, -0.0, 0.0, -0.0011]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.115509, -0.052172, 0.14426]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, 0.0, -0.001317]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [-0.279994, 0.078178, 0.012113]
    quaternion_wxyz_in_shelf: [0.999987, 0.000131, 0.000141, -0.005108]
- after_skill: push
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.13212, -0.143428, 0.121013]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, -0.0, -0.001108]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.113658, -0.101534, 0.137983]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, 0.0, -0.0011]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.115509, -0.052172, 0.14426]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, 0.0, -0.001317]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [-0.271077, 0.155072, 0.012168]
    quaternion_wxyz_in_shelf: [0.999982, -0.000289, -0.0, -0.005987]
- after_skill: transport
  objects:
  - name: shelf_0
    role: shelf
    size_m: [0.170957, 0.035396, 0.242458]
    upright_axis: 2
    position_in_shelf_m: [0.13212, -0.143428, 0.121013]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, 0.0, -0.001108]
  - name: shelf_1
    role: shelf
    size_m: [0.185062, 0.048255, 0.276398]
    upright_axis: 2
    position_in_shelf_m: [0.113658, -0.101534, 0.137983]
    quaternion_wxyz_in_shelf: [0.999999, -0.0, 0.0, -0.0011]
  - name: shelf_2
    role: shelf
    size_m: [0.16349, 0.048701, 0.288951]
    upright_axis: 2
    position_in_shelf_m: [0.115509, -0.052172, 0.14426]
    quaternion_wxyz_in_shelf: [0.999999, 0.0, 0.0, -0.001317]
  - name: item
    role: item
    size_m: [0.188592, 0.242015, 0.044593]
    upright_axis: 1
    position_in_shelf_m: [0.120166, 0.078955, 0.120792]
    quaternion_wxyz_in_shelf: [0.707096, 0.707096, 0.003834, 0.003834]
