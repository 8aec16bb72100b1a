# The paper's 16 real objects (appendix, "Object Dimensions").
#
# size_m is the appendix's length x width x height, in the pose the object is used in:
#   role: shelf  -> standing in the shelf: x = depth into the shelf, y = thickness along the
#                   shelf's width, z = height (its upright axis).
#   role: table  -> lying flat on the table: x = along the table edge, y = long axis
#                   (perpendicular to the edge), z = thickness.
# Shapes: boxes are boxes; the lint roller and the Clorox bottle are composites of
# cylinders and boxes, each part inside the bounding size. Parts may overlap: density is
# mass over the parts' summed volume, as MuJoCo sums its geoms' masses, so the simulated
# mass equals mass_kg. Masses are estimates from retail listings of similar products (the
# paper gives none). The plush toys are deformable: cells that use them are rejected until
# deformable simulation exists.
version: 1
objects:
  sugar_box:
    display_name: Sugar box
    role: shelf
    size_m: [0.089, 0.040, 0.177]
    mass_kg: 0.51
    rgba: [0.95, 0.85, 0.30, 1.0]
  lint_roller:
    display_name: Lint roller
    role: shelf
    size_m: [0.110, 0.050, 0.230]
    mass_kg: 0.16
    rgba: [0.20, 0.35, 0.80, 1.0]
    # Standing on its roller: a roller cylinder whose axis runs along x (the roller's
    # 0.11 m length, 0.05 m in diameter) below a handle cylinder.
    parts:
      - {shape: cylinder, axis: x, radius_m: 0.025, length_m: 0.110, center_m: [0.0, 0.0, -0.090]}
      - {shape: cylinder, axis: z, radius_m: 0.014, length_m: 0.180, center_m: [0.0, 0.0, 0.025]}
  clorox_bottle:
    display_name: Clorox bottle
    role: table
    size_m: [0.065, 0.255, 0.055]
    mass_kg: 0.45
    rgba: [0.95, 0.95, 0.95, 1.0]
    # A jug lying on its side, axis along y. Its 0.065 x 0.055 m cross-section is a
    # stadium: two cylinders (r = 0.0275 m) 0.01 m apart joined by a box, so it lies still
    # on its flat instead of rolling; a thinner cylinder is the neck and cap.
    parts:
      - {shape: cylinder, axis: y, radius_m: 0.0275, length_m: 0.190, center_m: [-0.005, -0.0325, 0.0]}
      - {shape: cylinder, axis: y, radius_m: 0.0275, length_m: 0.190, center_m: [0.005, -0.0325, 0.0]}
      - {shape: box, size_m: [0.010, 0.190, 0.055], center_m: [0.0, -0.0325, 0.0]}
      - {shape: cylinder, axis: y, radius_m: 0.014, length_m: 0.065, center_m: [0.0, 0.095, 0.0]}
  cheezit_box:
    display_name: Cheez-it box
    role: shelf
    size_m: [0.152, 0.047, 0.190]
    mass_kg: 0.41
    rgba: [0.85, 0.15, 0.10, 1.0]
  charger_box:
    display_name: Charger box
    role: shelf
    size_m: [0.168, 0.051, 0.240]
    mass_kg: 0.35
    rgba: [0.15, 0.15, 0.15, 1.0]
  book:
    display_name: Book
    role: shelf
    size_m: [0.203, 0.028, 0.245]
    mass_kg: 0.55
    rgba: [0.45, 0.25, 0.55, 1.0]
  amazon_box:
    display_name: Amazon box
    role: table
    size_m: [0.210, 0.288, 0.045]
    mass_kg: 0.40
    rgba: [0.70, 0.55, 0.35, 1.0]
  keto_box:
    display_name: Keto box
    role: table
    size_m: [0.193, 0.259, 0.046]
    mass_kg: 0.45
    rgba: [0.25, 0.60, 0.30, 1.0]
  kelloggs_box:
    display_name: Kellogg's box
    role: shelf
    size_m: [0.190, 0.045, 0.284]
    mass_kg: 0.50
    rgba: [0.90, 0.45, 0.10, 1.0]
  chex_box:
    display_name: Chex box
    role: shelf
    size_m: [0.195, 0.050, 0.285]
    mass_kg: 0.40
    rgba: [0.20, 0.45, 0.85, 1.0]
  cheerios_box:
    display_name: Cheerios box
    role: shelf
    size_m: [0.195, 0.052, 0.285]
    mass_kg: 0.42
    rgba: [0.95, 0.75, 0.15, 1.0]
  bran_flakes_box:
    display_name: Bran flakes box
    role: table
    size_m: [0.198, 0.297, 0.057]
    mass_kg: 0.50
    rgba: [0.55, 0.30, 0.20, 1.0]
  power_drill_box:
    display_name: Power drill box
    role: shelf
    size_m: [0.250, 0.073, 0.279]
    mass_kg: 1.20
    rgba: [0.95, 0.80, 0.00, 1.0]
  yellow_plush_toy:
    display_name: Yellow plush toy
    role: table
    size_m: [0.065, 0.255, 0.055]
    mass_kg: 0.10
    deformable: true
    rgba: [1.00, 0.90, 0.20, 1.0]
  blue_plush_toy:
    display_name: Blue plush toy
    role: table
    size_m: [0.190, 0.284, 0.045]
    mass_kg: 0.15
    deformable: true
    rgba: [0.30, 0.50, 0.95, 1.0]
  red_plush_toy:
    display_name: Red plush toy
    role: table
    size_m: [0.168, 0.240, 0.051]
    mass_kg: 0.12
    deformable: true
    rgba: [0.90, 0.20, 0.25, 1.0]
