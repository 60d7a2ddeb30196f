# The composite robot: Go2 (from the installed example-robot-data package) + the NERO arm
# (configs/robot/nero.urdf, authored here) + the rigid support plate. One file, read by the
# Python assembler (python/ctcs/model/description.py) which writes the composite URDF that
# Pinocchio (Python and C++) and the MuJoCo twin all load.
schema: ctcs.assembly/1

go2:
  distribution: example-robot-data          # PyPI distribution that ships the URDF
  urdf: robots/go2_description/urdf/go2.urdf  # path under <cmeel.prefix>/share/example-robot-data
  base_link: base

arm:
  urdf: nero.urdf                  # relative to this file
  parent_link: base
  # Arm base on top of the trunk (trunk top at z = +0.057 m), forward of centre. ESTIMATED.
  mount_xyz_m: [0.10, 0.0, 0.057]
  # Yawed by pi so that the arm's positive J2/J4 bend reaches forward over the head.
  mount_rpy_rad: [0.0, 0.0, 3.141592653589793]
  # End-effector frame `ee`: the tool mounting face (flange), no tool.
  ee_parent_link: nero_flange_link
  ee_xyz_m: [0.0, 0.0, 0.0]

plate:
  parent_link: base
  # Rigid plate on the robot's left side (+y of the trunk), held out by brackets whose mass
  # is lumped into the plate. Box size along (x, y, z) of the base frame.
  size_m: [0.30, 0.01, 0.10]
  # Plate centre in the base frame: the outer face (+y) is 0.20 m from the trunk centre line.
  centre_xyz_m: [0.0, 0.195, 0.0]
  mass_kg: 0.60                    # plate + brackets, ESTIMATED
  # Named robot contact points (SPEC §1), as offsets from the plate centre [m]:
  # plate_face: centre of the outer face (+y face), z axis along the outward normal;
  # plate_edge: middle of the lower edge (bottom face centre line), z axis pointing down.
  face_offset_m: [0.0, 0.005, 0.0]
  edge_offset_m: [0.0, 0.0, -0.05]

feet:
  # Go2 foot frames (tree names) and the foot sphere radius used for contact [m].
  frames: [FL_foot, FR_foot, RL_foot, RR_foot]
  radius_m: 0.022

nominal_stand:
  # The nominal standing configuration q0 (at the world origin, facing +x). The base height
  # is derived so that the four foot spheres touch the ground (z = 0).
  leg_hip_thigh_calf_rad: {FL: [0.068, 0.785, -1.44], FR: [-0.068, 0.785, -1.44],
                           RL: [0.068, 0.785, -1.44], RR: [-0.068, 0.785, -1.44]}
  # nero_joint1..7; puts the end effector near [0.45, 0, 0.40] m (the default task point).
  arm_rad: [0.0, 1.04, 0.0, 1.78, 0.0, 0.11, 0.0]
