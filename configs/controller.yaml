# Controller settings (SPEC §7): the 10 Hz MPC, the 500 Hz tracking layer and the trot.
# Loaded by python/ctcs/control/config.py into frozen dataclasses and handed to C++ as
# settings structs. Units are in the key names; cost weights w_* multiply ½‖r‖² with r in
# the unit after "per_" (e.g. w_ee_position_per_m2: r in m). Formulation: docs/controller.md.
#
# Values that exist elsewhere are NOT repeated here: foot frames, end-effector frame and the
# foot radius come from configs/robot/assembly.yaml; the ground friction μ from the scene
# (ground.mu); foot/support force bounds from configs/ctcs.yaml (lp.foot_force_min_N,
# lp.foot_force_max_N, lp.support_force_max_N).
schema: ctcs.controller/1

loop:
  replan_period_s: 0.1          # MPC rate 10 Hz
  control_period_s: 0.002       # tracking layer 500 Hz
  solve_deadline_s: 0.08        # real-time mode: wall-clock budget of one solve
  safe_stop_after_failures: 1   # trotting: after this many MPC failures in a row, stand at the next touchdown (0: never)
  safe_stop_after_missed_deadlines: 3  # trotting: after this many solves in a row ended at their deadline without a plan (real time), the same (0: never)
  lockstep_deadline: none       # lockstep mode: no wall-clock deadline (deterministic)

gait:
  trot_period_s: 0.5            # full trot cycle: FL+RR stance 0.25 s, then FR+RL 0.25 s
  swing_height_m: 0.06          # apex of a swing above the lift-off point
  step_length_max_m: 0.12       # clamp of the horizontal lift-off → touchdown step

mpc:
  horizon_knots: 10             # N intervals, N + 1 knots
  dt_s: 0.05                    # knot spacing: horizon 0.5 s = one trot cycle
  weights:
    w_base_position_per_m2: 2000.0
    w_base_orientation_per_rad2: 500.0
    w_leg_joint_per_rad2: 5.0
    w_arm_joint_per_rad2: 5.0
    terminal_weight_factor: 5.0           # multiplies the configuration weights at knot N
    w_com_velocity_per_mps2: 200.0        # COM velocity − v_b^d
    w_base_angular_velocity_per_radps2: 5.0
    w_joint_velocity_per_radps2: 0.1
    w_ee_position_per_m2: 5000.0
    w_ee_force_per_N2: 10.0               # EE wrench variables − w_e^d (force part)
    w_ee_moment_per_Nm2: 100.0            # (moment part)
    w_foot_force_per_N2: 0.001            # force regularisation
    w_support_force_per_N2: 0.001
  ee_wrench_max: 1000.0                   # box on each EE wrench component [N, N·m]
  torque_limit_fraction: 1.0              # |u| ≤ fraction · URDF effort limit
  support_gap_time_constant_s: 0.1        # plate–plane distance d_{k+1} = exp(−dt/τ) d_k (closes a lost contact)
  support_force_min_N: 5.0                # least support normal force of a plan, and of the tracker's force-controlled normal
  support_friction_margin: 0.7            # sticking support planned inside 0.7 μ_s (the plate's force is not controlled exactly: docs/controller.md)
  ipopt:
    tol: 1.0e-4
    constr_viol_tol_N: 1.0e-4             # rows in N, m, rad and torque/limit (docs/controller.md)
    acceptable_tol: 1.0e-2
    acceptable_constr_viol_tol_N: 1.0e-3  # an "acceptable" plan still meets every row to 1e-3
    acceptable_iter: 1                    # stop at the first acceptable iterate (real-time budget)
    max_iter: 60
    mu_init_cold: 0.1
    mu_init_warm: 1.0e-4
    warm_start_push: 1.0e-5               # warm_start_{bound,slack_bound,mult_bound}_{push,frac}
    warm_start_duals: true
    cold_retry: true                      # a warm-started solve that fails is run once more cold, if its deadline leaves time (docs/controller.md)
    mumps_pivot_order: 0                  # 0 = AMD (cheapest analysis; Ipopt's default 7 = auto)
    mumps_scaling: false                  # MUMPS scaling and permuting scaling off (docs/performance.md)
    print_level: 0

tracker:
  # PD gains sent to the motors with tau_ff (τ = tau_ff + kp (q_des − q) + kd (qd_des − q̇)).
  leg_kp_Nm_per_rad: 30.0
  leg_kd_Nms_per_rad: 1.0
  swing_kp_Nm_per_rad: 30.0
  swing_kd_Nms_per_rad: 1.0
  arm_kp_Nm_per_rad: 30.0
  arm_kd_Nms_per_rad: 1.0
  # Feedback inside the QP (desired accelerations).
  base_kp_per_s2: 100.0
  base_kd_per_s: 20.0
  joint_kp_per_s2: 100.0
  joint_kd_per_s: 20.0
  swing_kp_per_s2: 400.0
  swing_kd_per_s: 40.0
  ee_world_feedback: true       # the arm (its accelerations and joint targets) holds the EE on p_e^d(t) in world (false: the plan's joints only)
  ee_kp_per_s2: 400.0           # EE task: J_e a + J̇_e v = kp (p_e^d(t) − p_e) + kd (v_b^d − v_e), world
  ee_kd_per_s: 40.0
  ee_base_accel_observer_time_constant_s: 0.0  # trot: > 0 makes the arm compensate the base's measured acceleration, low-passed with this [s], not only the desired one; 0.01 halves walking/5/20's hung-load force error but clips heavy walks' QPs (docs/controller.md): off
  contact_kd_per_s: 20.0        # stance contacts: J a + J̇ v = −kd J v
  support_gap_kp_per_s2: 100.0  # kinematic plate normal: n·a_c = −kd n·v_c − kp d, d = distance to the plane [m]
  # Plate normal force-controlled: n·λ = max(planned n·λ, mpc.support_force_min_N), the normal
  # acceleration left to the dynamics (the robot leans on the surface); false: kinematic row above.
  support_normal_force_control: true
  smooth_feedforward: true      # plan accelerations/forces: linear between interval midpoints (false: hold per 50 ms interval)
  swing_target_from_plan: true  # swing touchdown at the plan's foothold when the plan reaches it (false: the Raibert point; docs/controller.md)
  # QP weights (½ w ‖r‖²).
  w_base_acceleration: 10.0
  w_joint_acceleration: 0.01    # leg joints, low: free to realise the base task (the motor PD tracks the plan's joints)
  w_arm_acceleration: 0.1       # arm joints: held to a_des (with ee_world_feedback, the EE's world task); 0.01 let the trot swing the arm, >= 0.4 stalls proxsuite (docs/controller.md)
  w_swing_acceleration: 100.0
  w_force_per_N2: 0.01          # contact forces − planned forces
  w_torque_per_Nm2: 0.0001
  torque_limit_fraction: 1.0
  qp_eps_abs: 1.0e-6
  qp_max_iter: 200
