# Defaults of the method (SPEC §3–§6). Every default lives here once, with its unit in the
# key; python/ctcs/config.py loads this file into frozen dataclasses.
schema: ctcs.config/1

task:
  # Objective J = α_wrench ξ_wrench + α_reach ξ_reach + α_mobility ξ_mobility − α_acq C_acq
  weights: {wrench: 0.1, reach: 5.0, mobility: 5.0, acquisition: 0.2}  # per N, per m, per m/s, per unit C_acq
  ell_w_m: 0.1               # ℓ_w: moment scale, T_ℓ = diag(R_T, ℓ_w⁻¹ R_T)
  tau_s: 0.5                 # τ: reach horizon (δp = τ ṗ_e) and joint-limit horizon
  ee_position_m: [0.45, 0.0, 0.40]   # default p_e^d in the support frame
  walking_speed_mps: 0.1     # |v_b^d| of the walking presets, along +x
  walk_duration_s: 10.0      # C2 (sliding): the contact must stay in A_Π over this walk

lp:

  friction_facets: 4         # inner pyramid: |λ_t1|, |λ_t2| ≤ (μ/√2) λ_n
  foot_force_min_N: 5.0
  foot_force_max_N: 300.0
  support_force_max_N: 300.0
  base_lin_accel_max_mps2: 0.5   # |a_lin| per axis in trot phases
  base_ang_accel_max_radps2: 3.0 # |α| per axis in trot phases
  epsilon_per_N: 1.0e-5      # secondary cost ε(1+ζ_k)·‖·‖₁ on forces, rates, accelerations (uniqueness)
  rhs_perturbation_N: 1.0e-6 # generic perturbation of the base-row rhs (anti-degeneracy) [N, N·m]
  t_max_wrench_N: 1000.0     # cap of a wrench reserve (scaled N)
  t_max_reach_m: 1.0         # cap of a reach reserve
  t_max_mobility_mps: 1.0    # cap of a mobility increase (the decrease is capped at |v_b^d|)

acquisition:
  # C_acq = travel/travel_scale_m + |(roll, pitch)|/attitude_scale_rad + |Δq_joints|/joint_scale_rad
  # travel: ground path from q0's base to the candidate's base through the lanes (|Δx| + |Δy|)
  travel_scale_m: 2.0
  attitude_scale_rad: 0.5
  joint_scale_rad: 4.0

candidates:
  per_surface: 5000           # N per surface (paper: 5000)
  # Sampling bounds of θ around the nominal stance facing each surface.
  arm_seed_halfwidth_rad: 0.6       # arm posture seed: nominal ± this, inside the limits
  arm_limit_margin_rad: 0.05        # realised arm joints must keep this margin to the limits
  base_along_m: [-0.06, 0.06]       # base offset along the surface (x)
  base_height_offset_m: [-0.03, 0.03]  # vertical surfaces: base height offset (second tangent)
  base_lateral_m: [-0.02, 0.06]     # tables: base offset along +y (second tangent)
  roll_rad: [-0.20, 0.08]           # negative: leaning toward the surface (left side down)
  pitch_rad: [-0.12, 0.12]
  foot_dx_m: [-0.05, 0.05]          # foothold offsets from the nominal footholds
  foot_dy_m: [-0.08, 0.02]          # negative: away from the surface (COM leans onto it)
  nominal_base_height_m: 0.30       # vertical surfaces without a height constraint (wall)
  leg_extension_max: 0.97           # |hip→foot| ≤ this × (thigh + calf): away from full extension
  clearance_m: 0.01                 # least gap [m] between a link box (legs, feet, arm) and a scene solid
  max_tries_factor: 40              # give up after per_surface × this samples on a surface

ctcs:
  W_theta: {arm_rad: 1.0, base_m: 20.0, attitude_rad: 5.0, foot_m: 40.0}  # W_θ diagonal weights (per unit²; docs/selection.md)
  w_J: 2.0                    # weight of ‖ΔJ_c‖_F² (J_c in m per unit of v; docs/selection.md)
  delta_grp: 2.1              # Δ_grp, maximum group diameter (units of d)
  tau_nd: 1.0e-9              # R1 nondegeneracy margin (reduced costs are of order ε·Δζ ≥ ~1e-7)
  r_min: {wrench: 1.0, reach: 0.005, mobility: 0.005}   # R2 floors [N scaled, m, m/s]
  eps_pr: {wrench: 30.0, reach: 0.30, mobility: 0.10}   # probe tolerances [N scaled, m, m/s] (docs/selection.md)
  eps_x: {wrench: 30.0, reach: 0.30, mobility: 0.10}    # cross-anchor tolerances [N scaled, m, m/s]
  n_short: 500                # shortlist evaluated exactly
  consensus_margin: 0.25      # Ĵ: median reserves over the anchors within d_own + this (metric units; null: own anchor only; docs/selection.md)
  fixed_contact_surface: wall # Fixed-Contact baseline: the candidate nearest the nominal θ here
  trot_balance: false         # walking: select the best exact candidate whose two trot phases balance over a gait cycle (a0 + a1 = 0; ctcs.capability.trot); false: SPEC §6 as written
