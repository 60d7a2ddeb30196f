// 500 Hz tracking layer (SPEC §7): between MPC plans, turns the plan (interpolated in time)
// and the measured state into per-motor commands (q_des, qd_des, kp, kd, tau_ff).
//
// Each tick solves a small whole-body QP with proxsuite (dense, box constraints):
//   z = (a (nv), f (4 feet × 3), λ (3, plate), τ (19))
//   min ½‖a − a_des‖²_W + Σ_swing ½ w ‖J_i a + J̇_i v − a_i^sw‖² + ½ w_f ‖f − f_plan‖² + ½ w_f ‖λ − λ_plan‖² + ½ w_τ ‖τ‖²
//   s.t. M a + b(q, v) = Sᵀ τ + Σ J_iᵀ f_i + J_cᵀ λ + J_eᵀ w_e      (whole-body dynamics)
//        J_i a + J̇_i v = −k_d J_i v  for stance feet (and the sticking plate; normal row when sliding)
//        friction pyramids (μ/√2), normal-force bounds, |τ| ≤ τ_max (box)
// The trot's swing feet follow lift-off → touchdown trajectories (swing height and step
// length from the settings); their joint targets come from a per-leg inverse kinematics.
#pragma once

#include <memory>
#include <string>
#include <tuple>

#include <Eigen/Core>

#include "ctcs/mpc/types.hpp"

namespace ctcs::mpc {

/// The last tracking QP, for checks: solution and residuals of its constraints.
struct TrackingQpReport {
  Eigen::VectorXd a;              ///< (nv,) generalized acceleration
  Eigen::VectorXd foot_forces;    ///< (12,) world forces on FL, FR, RL, RR [N]
  Eigen::VectorXd support_force;  ///< (3,) world force on the plate point [N]
  Eigen::VectorXd tau;            ///< (19,) joint torques [N·m] (= tau_ff)
  Eigen::VectorXd ee_wrench;      ///< (6,) EE wrench used (the plan's, applied TO the EE) [N, N·m]
  Eigen::VectorXd a_des;          ///< (nv,) desired acceleration (plan + feedback)
  /// (6,) the observed correction added to the base acceleration the arm compensates
  /// (TrackerSettings::ee_base_accel_observer_time_constant_s; zero when off) [m/s², rad/s²]
  Eigen::VectorXd base_accel_correction = Eigen::VectorXd::Zero(6);
  double dynamics_residual = 0.0;   ///< max |M a + b − Sᵀτ − Σ Jᵀf − J_eᵀ w_e| [N, N·m]
  double contact_residual = 0.0;    ///< max |J a + J̇ v + k_d J v| over stance contacts [m/s²]
  double friction_violation = 0.0;  ///< max pyramid / normal-bound violation [N]
  double torque_violation = 0.0;    ///< max (|τ| − τ_max)⁺ [N·m]
  std::string qp_status = "not_run";
};

class Tracker {
 public:
  Tracker(const std::string& urdf_path, const TrackerSettings& settings);
  ~Tracker();
  Tracker(const Tracker&) = delete;
  Tracker& operator=(const Tracker&) = delete;

  /// Same validation as Mpc::set_reference; also resets the swing-foot state.
  void set_reference(const Reference& reference);
  /// A plan from Mpc::solve (checked for shape); plans that are not fresh are accepted too.
  void set_plan(const Plan& plan);
  /// One tick at t_s [s] with the measured q (nq,), v (nv,).
  MotorCommand update(double t_s, const Eigen::VectorXd& q, const Eigen::VectorXd& v);
  const TrackingQpReport& last_qp() const;
  /// Reference of swing foot `foot` (0..3, FL, FR, RL, RR) at t_s: position, velocity,
  /// acceleration (world) [m, m/s, m/s²]; throws if the foot is not in swing at t_s or has
  /// no recorded lift-off.
  std::tuple<Eigen::Vector3d, Eigen::Vector3d, Eigen::Vector3d> swing_foot_target(int foot, double t_s) const;
  bool has_plan() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ctcs::mpc
