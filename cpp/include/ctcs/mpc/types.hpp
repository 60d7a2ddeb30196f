// Shared value types of the controller (SPEC §7): settings, the MPC reference, the plan,
// the contact schedule and the motor command. Pinocchio-free, so that bindings and light
// translation units can include it.
//
// Conventions (docs/controller.md):
//  * q (nq = 26) = (base position [m] (3), base quaternion x y z w (4), 19 joints [rad]);
//    v (nv = 25) = (base linear velocity [m/s] and angular velocity [rad/s], both in the base
//    frame, 19 joint rates [rad/s]) — Pinocchio's free-flyer convention.
//  * Feet in tree order FL, FR, RL, RR; the 19 motors in tree order (FL, FR, RL, RR legs as
//    hip, thigh, calf, then nero_joint1..7).
//  * Forces and wrenches are world-aligned; every contact force is the force applied TO the
//    robot; the end-effector wrench (force [N], moment [N·m]) is the wrench applied TO the
//    end effector by the environment.
#pragma once

#include <array>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ctcs/common/unset.hpp"

namespace ctcs::mpc {

constexpr int kNumFeet = 4;
constexpr int kNumMotors = 19;
using Vector6d = Eigen::Matrix<double, 6, 1>;
/// Stance flag per foot (FL, FR, RL, RR): true = the foot is on the ground.
using StanceMask = std::array<bool, kNumFeet>;

// ---------------------------------------------------------------------------------------------
// Contact schedule.

enum class GaitKind {
  kStand,  ///< four-foot stance at every time (sticking)
  kTrot,   ///< diagonal trot: FL+RR stance during the first half period, FR+RL the second
};

/// The contact schedule of the reference. Trot: phase φ = frac((t − t0_s) / period_s);
/// φ ∈ [0, 0.5): FL+RR in stance (FR, RL swing); φ ∈ [0.5, 1): FR+RL in stance.
struct GaitSchedule {
  GaitKind kind = GaitKind::kStand;
  double period_s = 0.5;  ///< full trot cycle [s] (two stance phases of period_s / 2)
  double t0_s = 0.0;      ///< start of the first FL+RR stance phase [s]

  StanceMask stance(double t_s) const;
  /// Phase in the current stance/swing half period, in [0, 1) (0 for kStand).
  double half_phase(double t_s) const;
  /// Start time [s] of the half period that contains t_s (t_s for kStand).
  double half_start(double t_s) const;
};

// ---------------------------------------------------------------------------------------------
// Support contact (the plate).

enum class SupportMode { kNone, kSticking, kSliding };

struct SupportContact {
  SupportMode mode = SupportMode::kNone;
  std::string frame = "plate_face";          ///< robot contact point: plate_face or plate_edge
  Eigen::Vector3d normal{0.0, -1.0, 0.0};    ///< unit surface normal, pointing toward the robot
  double mu_static = 0.5;                    ///< sticking: static cone μ_s (inner pyramid μ_s/√2)
  double mu_kinetic = 0.3;                   ///< sliding: kinetic friction μ_k
  /// A point of the surface plane (world) [m]. When finite, the contact point's normal
  /// distance d = n·(p_c − point_m) is driven to the plane (MPC: d_{k+1} = ρ d_k,
  /// ρ = exp(−dt / support_gap_time_constant_s); tracker: n·a_c = −k_d n·v_c − k_p d);
  /// NaN: unknown plane, the contact keeps its observed distance (d_{k+1} = d_k, n·a_c = −k_d n·v_c).
  Eigen::Vector3d point_m{std::numeric_limits<double>::quiet_NaN(),
                          std::numeric_limits<double>::quiet_NaN(),
                          std::numeric_limits<double>::quiet_NaN()};
};

// ---------------------------------------------------------------------------------------------
// Reference.

struct Reference {
  Eigen::VectorXd q_ref;                       ///< target configuration (nq,) (the candidate)
  double t_ref_s = 0.0;                        ///< time at which q_ref and ee_position_m hold [s]
  Eigen::Vector3d base_velocity_mps = Eigen::Vector3d::Zero();  ///< v_b^d, world [m/s]
  Eigen::Vector3d ee_position_m = Eigen::Vector3d::Zero();      ///< p_e^d at t_ref_s, world [m]
  Vector6d ee_wrench = Vector6d::Zero();       ///< w_e^d applied TO the EE, world [N, N·m]
  GaitSchedule gait;                           ///< contact schedule of the feet
  SupportContact support;                      ///< plate contact (or none)

  /// Base position target at t_s [s]: q_ref's, moved at base_velocity_mps from t_ref_s [m].
  Eigen::Vector3d base_position_at(double t_s) const {
    return q_ref.head<3>() + base_velocity_mps * (t_s - t_ref_s);
  }
  /// End-effector target at t_s [s]: ee_position_m moved with the base [m].
  Eigen::Vector3d ee_position_at(double t_s) const {
    return ee_position_m + base_velocity_mps * (t_s - t_ref_s);
  }
};

// ---------------------------------------------------------------------------------------------
// Settings of the MPC and the tracker. Their values live once, in configs/controller.yaml
// (and the files it names: configs/robot/assembly.yaml, configs/ctcs.yaml, the scene), loaded
// by python/ctcs/control/config.py. A default-constructed struct holds no values: numbers are
// kUnset (NaN) or kUnsetInt, names empty, flags false, and the Mpc / Tracker constructors
// reject any number left unset, naming it.

// kUnset, kUnsetInt: ctcs/common/unset.hpp.

struct MpcSettings {
  std::array<std::string, kNumFeet> foot_frames{};  ///< configs/robot/assembly.yaml
  std::string ee_frame;  ///< configs/robot/assembly.yaml
  int horizon_knots = kUnsetInt;                 ///< N intervals (N + 1 knots)
  double dt_s = kUnset;                     ///< knot spacing [s]
  // Costs (½ w ‖r‖², units of the residual r in the key).
  double w_base_position_per_m2 = kUnset;
  double w_base_orientation_per_rad2 = kUnset;
  double w_leg_joint_per_rad2 = kUnset;
  double w_arm_joint_per_rad2 = kUnset;
  double terminal_weight_factor = kUnset;    ///< multiplies the configuration weights at knot N
  double w_com_velocity_per_mps2 = kUnset; ///< COM velocity − v_b^d
  double w_base_angular_velocity_per_radps2 = kUnset;
  double w_joint_velocity_per_radps2 = kUnset;
  double w_ee_position_per_m2 = kUnset;
  double w_ee_force_per_N2 = kUnset;
  double w_ee_moment_per_Nm2 = kUnset;
  double w_foot_force_per_N2 = kUnset;    ///< on the pyramid generator weights β [N]
  double w_support_force_per_N2 = kUnset;
  // Contacts.
  double mu_ground = kUnset;                 ///< foot–ground μ (inner pyramid μ/√2)
  double foot_force_min_N = kUnset;          ///< stance normal force lower bound (β ≥ f_min / 4)
  double foot_force_max_N = kUnset;
  double support_force_max_N = kUnset;
  double support_force_min_N = kUnset;       ///< least support normal force of a plan [N] (the robot leans)
  double support_gap_time_constant_s = kUnset;  ///< decay of the plate's distance to its plane [s]
  double foot_ground_height_m = kUnset;    ///< foot frame height when touching the ground
  double ee_wrench_max = kUnset;           ///< box on the EE wrench variables [N, N·m]
  double torque_limit_fraction = kUnset;     ///< |u| ≤ fraction · effort limit of the URDF
  // Ipopt.
  double ipopt_tol = kUnset;
  double ipopt_constr_viol_tol_N = kUnset;  ///< on rows scaled to N, rad, m (docs)
  double ipopt_acceptable_tol = kUnset;
  double ipopt_acceptable_constr_viol_tol_N = kUnset;  ///< an "acceptable" plan violates rows by less
  int ipopt_acceptable_iter = kUnsetInt;
  int ipopt_max_iter = kUnsetInt;
  double ipopt_mu_init_cold = kUnset;
  double ipopt_mu_init_warm = kUnset;
  double ipopt_warm_start_push = kUnset;    ///< warm_start_{bound,slack_bound,mult_bound}_{push,frac}
  bool warm_start_duals = false;
  /// A warm-started solve that fails (not at its deadline) is run once more from a cold
  /// start while the deadline leaves time.
  bool ipopt_cold_retry = false;
  int ipopt_mumps_pivot_order = kUnsetInt;        ///< MUMPS ordering (0 = AMD; Ipopt default 7 = auto)
  bool ipopt_mumps_scaling = false;       ///< MUMPS scaling / permuting scaling on or off
  int ipopt_print_level = kUnsetInt;
};

// ---------------------------------------------------------------------------------------------
// Plan.

/// Status of the solve that produced (or tried to replace) a plan.
enum class PlanStatus {
  kHold,            ///< no solve yet: hold the observed configuration
  kSolved,          ///< Ipopt converged (tolerance)
  kAcceptable,      ///< Ipopt stopped at an acceptable point
  kDeadlineMissed,  ///< stopped at the deadline: the previous plan is kept
  kFailed,          ///< Ipopt failed (infeasible, iteration limit, …): the previous plan is kept
};
const char* to_string(PlanStatus s);

struct Plan {
  PlanStatus status = PlanStatus::kHold;
  int solve_index = -1;       ///< number of the solve that produced the arrays (−1: hold)
  double t0_s = 0.0;          ///< time of knot 0 [s]
  double dt_s = 0.0;         ///< knot spacing [s]
  Eigen::MatrixXd q;          ///< (N+1, nq) configurations (q[0] = observation)
  Eigen::MatrixXd v;          ///< (N+1, nv) velocities (v[0] = observation)
  Eigen::MatrixXd u;          ///< (N, 19) quasi-static joint torques [N·m] over interval k
  Eigen::MatrixXd foot_forces;    ///< (N, 12) world forces on the feet FL, FR, RL, RR [N]
  Eigen::MatrixXd support_force;  ///< (N, 3) world force on the plate contact point [N]
  Eigen::MatrixXd ee_wrench;      ///< (N, 6) wrench applied TO the EE [N, N·m]
  Eigen::MatrixXi stance;         ///< (N+1, 4) stance flags (1 = stance) FL, FR, RL, RR
  /// Share of its friction pyramid that interval 0 asks of its most-used stance foot,
  /// max(|f_x|, |f_y|) / (μ_g/√2 · f_z) (1: on the pyramid's edge; 0: no stance foot)
  double foot_friction_use = 0.0;
  // Statistics of the solve attempt that returned this object.
  double solve_time_s = 0.0;
  int iterations = 0;
  double objective = 0.0;
  double constraint_violation = 0.0;  ///< max scaled row violation of the returned arrays
  int knots() const { return static_cast<int>(q.rows()); }
  bool fresh() const { return status == PlanStatus::kSolved || status == PlanStatus::kAcceptable; }
};

// ---------------------------------------------------------------------------------------------
// Tracker.

struct TrackerSettings {
  std::array<std::string, kNumFeet> foot_frames{};  ///< configs/robot/assembly.yaml
  std::string ee_frame;  ///< configs/robot/assembly.yaml
  // Low-level PD gains sent with the command (N·m/rad, N·m·s/rad).
  double leg_kp_Nm_per_rad = kUnset;
  double leg_kd_Nms_per_rad = kUnset;
  double swing_kp_Nm_per_rad = kUnset;
  double swing_kd_Nms_per_rad = kUnset;
  double arm_kp_Nm_per_rad = kUnset;
  double arm_kd_Nms_per_rad = kUnset;
  // Task-space feedback inside the QP (accelerations).
  double base_kp_per_s2 = kUnset;
  double base_kd_per_s = kUnset;
  double joint_kp_per_s2 = kUnset;
  double joint_kd_per_s = kUnset;
  double swing_kp_per_s2 = kUnset;
  double swing_kd_per_s = kUnset;
  /// End effector held on its reference in world (p_e^d(t), moving at v_b^d): the arm's
  /// desired accelerations realise J_e a + J̇_e v = kp (p_e^d − p_e) + kd (v_b^d − v_e) given
  /// the base's [1/s², 1/s], and its joint targets put the EE on p_e^d(t) on the measured base;
  /// false: joint-space feedback to the plan only.
  bool ee_world_feedback = false;
  double ee_kp_per_s2 = kUnset;
  double ee_kd_per_s = kUnset;
  /// Trot gaits, with ee_world_feedback: the base acceleration the arm compensates is the
  /// desired one plus an observed correction, the base's measured acceleration (differences of
  /// v) less the one assumed a tick earlier, low-passed with this time constant [s] (0: off).
  /// In a two-foot stance the base's acceleration is not the desired one (it bobs at the gait
  /// frequency); in a four-foot stand it is, and there the correction only adds noise.
  double ee_base_accel_observer_time_constant_s = kUnset;
  double contact_kd_per_s = kUnset;         ///< stance feet: J a + J̇ v = −kd J v
  double support_gap_kp_per_s2 = kUnset;   ///< plate normal row: n·a_c = −kd n·v_c − kp d (d: distance to the plane)
  /// Plate normal direction force-controlled (n·λ = max(n·λ_plan, support_normal_force_min_N),
  /// normal acceleration free) instead of kinematic (n·a_c prescribed, λ_n free).
  bool support_normal_force_control = false;
  double support_normal_force_min_N = kUnset;  ///< force-controlled: least normal force pressed [N]
  /// Plan interpolation of the interval quantities (acceleration, forces, EE wrench): linear
  /// between interval midpoints (true) or zero-order hold over each interval (false).
  bool smooth_feedforward = false;
  /// Swing touchdown target: the MPC plan's foothold at the scheduled touchdown knot, when the
  /// plan reaches it (true), so that the stance that follows starts where the plan put it; else
  /// (false, or a plan that ends before the touchdown) the Raibert point under the reference.
  bool swing_target_from_plan = false;
  // QP weights (½ w ‖r‖²).
  double w_base_acceleration = kUnset;
  double w_joint_acceleration = kUnset;       ///< leg joints
  double w_arm_acceleration = kUnset;         ///< arm joints
  double w_swing_acceleration = kUnset;
  double w_force_per_N2 = kUnset;          ///< contact forces − plan
  double w_torque_per_Nm2 = kUnset;
  // Limits.
  double mu_ground = kUnset;
  double foot_force_min_N = kUnset;
  double foot_force_max_N = kUnset;
  double support_force_max_N = kUnset;
  double torque_limit_fraction = kUnset;
  double foot_ground_height_m = kUnset;
  // Gait (swing-foot trajectories).
  double swing_height_m = kUnset;           ///< apex of the swing above lift-off
  double step_length_max_m = kUnset;        ///< clamp of the horizontal step (lift-off → touchdown)
  // proxsuite.
  double qp_eps_abs = kUnset;
  int qp_max_iter = kUnsetInt;
};

/// Throw std::invalid_argument naming the first field of a settings struct that was left
/// unset (kUnset, kUnsetInt, an empty frame name). The Mpc and Tracker constructors call it.
void require_configured(const MpcSettings& s);
void require_configured(const TrackerSettings& s);

enum class TrackerStatus { kNoPlan, kOptimal, kInfeasibleClipped };
const char* to_string(TrackerStatus s);

/// One 500 Hz command, per motor in tree order (19): the motor law is
/// τ = tau_ff + kp (q_des − q) + kd (qd_des − q̇).
struct MotorCommand {
  Eigen::VectorXd q_des, qd_des, kp, kd, tau_ff;  ///< (19,) each [rad, rad/s, N·m/rad, N·m·s/rad, N·m]
  TrackerStatus status = TrackerStatus::kNoPlan;
  StanceMask stance{true, true, true, true};
  int qp_iterations = 0;
  double qp_time_s = 0.0;
};

}  // namespace ctcs::mpc
