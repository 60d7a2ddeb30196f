# Default scene (SPEC §2): 9 planar support surfaces, each 5 m long, parallel to the world
# x axis (the walking direction), in parallel lanes ahead of the start (nominal stand at the
# world origin, facing +x). Each lane has a support frame: origin at the lane's nominal
# stance point on the ground, x along the lane, z up, the surface on the robot's left (+y).
# Reaching a lane means walking across the hall in front of the lanes (|Δy|) and then into
# the lane (|Δx|): farther lanes cost more (C_acq).
schema: ctcs.scene/1
name: default

ground:
  mu: 0.6                      # foot–ground friction coefficient (μ_g, SPEC §5)

layout:
  x_start_m: 0.5               # every surface spans x in [x_start_m, x_start_m + length_m]
  length_m: 5.0
  stance_x_m: 1.5              # x of every lane's nominal stance point (support frame origin)

# The bodies behind the faces (ctcs.scene, "Solids"): the twin collides with them and the
# candidates keep the robot's links clear of them (configs/ctcs.yaml, candidates.clearance_m).
solids:
  wall_thickness_m: 0.10         # wall slab behind its face
  table_top_thickness_m: 0.03    # table top slab under its top face
  table_pedestal_setback_m: 0.25 # a table's pedestal starts this far behind its near edge
                                 # (the left feet, ~1 cm past the near edge, fit under the top)

# offset_m: distance along +y from the lane's stance point to the surface (the wall face,
# the rail face, or the table's near edge) [m]. The plate's outer face is 0.20 m from the
# trunk centre line and the left feet reach y ≈ 0.19 m, so vertical faces sit at 0.20 m and
# table edges at 0.175 m (the plate's lower edge, at 0.195 m, rests on the top).
surfaces:
  - name: wall
    kind: vertical_plane
    normal: [0.0, -1.0, 0.0]
    lane_y_m: 0.0
    offset_m: 0.20
    bottom_m: 0.05             # usable face from bottom_m to top_m above the ground
    top_m: 1.0
    mu_static: 0.9
    mu_kinetic: 0.5
    robot_point: plate_face
  - name: table_0.20
    kind: horizontal_top
    normal: [0.0, 0.0, 1.0]
    lane_y_m: 1.0
    offset_m: 0.175
    height_m: 0.20
    depth_m: 0.50              # usable top from the near edge, along +y (the next lane's right feet stand 0.1 m beyond the far edge)
    mu_static: 0.6
    mu_kinetic: 0.35
    robot_point: plate_edge
  - name: rail_0.22
    kind: horizontal_bar
    normal: [0.0, -1.0, 0.0]
    lane_y_m: -1.0
    offset_m: 0.20
    height_m: 0.22             # centre line of the bar's vertical face
    face_height_m: 0.04        # usable face height, centred on height_m
    mu_static: 0.5
    mu_kinetic: 0.15
    robot_point: plate_face
  - name: table_0.24
    kind: horizontal_top
    normal: [0.0, 0.0, 1.0]
    lane_y_m: 2.0
    offset_m: 0.175
    height_m: 0.24
    depth_m: 0.50
    mu_static: 0.6
    mu_kinetic: 0.35
    robot_point: plate_edge
  - name: rail_0.265
    kind: horizontal_bar
    normal: [0.0, -1.0, 0.0]
    lane_y_m: -2.0
    offset_m: 0.20
    height_m: 0.265
    face_height_m: 0.04
    mu_static: 0.5
    mu_kinetic: 0.15
    robot_point: plate_face
  - name: table_0.28
    kind: horizontal_top
    normal: [0.0, 0.0, 1.0]
    lane_y_m: 3.0
    offset_m: 0.175
    height_m: 0.28
    depth_m: 0.50
    mu_static: 0.6
    mu_kinetic: 0.35
    robot_point: plate_edge
  - name: rail_0.31
    kind: horizontal_bar
    normal: [0.0, -1.0, 0.0]
    lane_y_m: -3.0
    offset_m: 0.20
    height_m: 0.31
    face_height_m: 0.04
    mu_static: 0.5
    mu_kinetic: 0.15
    robot_point: plate_face
  - name: table_0.32
    kind: horizontal_top
    normal: [0.0, 0.0, 1.0]
    lane_y_m: 4.0
    offset_m: 0.175
    height_m: 0.32
    depth_m: 0.50
    mu_static: 0.6
    mu_kinetic: 0.35
    robot_point: plate_edge
  - name: rail_0.355
    kind: horizontal_bar
    normal: [0.0, -1.0, 0.0]
    lane_y_m: -4.0
    offset_m: 0.20
    height_m: 0.355
    face_height_m: 0.04
    mu_static: 0.5
    mu_kinetic: 0.15
    robot_point: plate_face
