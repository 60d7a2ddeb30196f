// Arm IK that stays nearest a posture seed: the KKT point of
//
//   min_{q_a} ½‖q_a − q_s‖²   s.t.   p_ee(q) = p_d        (q_a: the 7 arm joints, base fixed)
//
// KKT equations: q_a − q_s + J_a(q)^T λ = 0,  p_ee(q) − p_d = 0, with J_a the (3, 7) world
// position Jacobian of the end effector w.r.t. the arm joints.
//
// Iterations: Gauss–Newton steps with the minimum-norm correction while far from the target,
//   δ = (I − J⁺J)(q_s − q_a) + J⁺ (p_d − p_ee),  J⁺ = Jᵀ(JJᵀ)⁻¹,
// then Newton steps on the KKT system with the exact Hessian of the Lagrangian
//   H = I + Σ_k λ_k ∇²p_k,   (∇²p)_ij = ω_min(i,j) × v_max(i,j)
// (ω_i, v_i: angular and linear columns of the LOCAL_WORLD_ALIGNED frame Jacobian; a serial
// chain of revolute joints, ancestor first), which converge quadratically to machine precision
// (needed by finite-difference checks of the sensitivity).
// Accepted: ‖p_ee − p_d‖ ≤ tol, stationarity ≤ tol, σ_min(J_a) ≥ min_singular_value and a
// positive-definite reduced Hessian Zᵀ H Z (a strict local minimiser; the KKT matrix is then
// nonsingular and the implicit function theorem applies).
#pragma once

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include "ctcs/candidates/theta.hpp"

namespace ctcs::candidates {

using Vector7d = Eigen::Matrix<double, 7, 1>;
using Matrix37d = Eigen::Matrix<double, 3, 7>;
using Matrix7d = Eigen::Matrix<double, 7, 7>;

/// Numerical settings of the arm IK (defaults here, in one place).
struct ArmIkSettings {
  double tol_m = 1e-9;                 ///< accept: position residual [m] and stationarity [rad]
  double polish_tol_m = 1e-13;         ///< iterate until the residuals are below this (or max_iter)
  int max_iter = 60;
  double newton_switch_m = 1e-3;       ///< use Newton–KKT steps once ‖p_ee − p_d‖ is below this
  double max_step_rad = 0.4;           ///< ∞-norm cap of a Gauss–Newton step [rad]
  double min_singular_value = 1e-3;    ///< σ_min(J_a) [m/rad] below which the solution is singular
  double min_reduced_curvature = 1e-6; ///< λ_min(Zᵀ H Z) for a strict local minimiser
};

/// The NERO chain inside the composite model.
struct ArmChain {
  pinocchio::FrameIndex ee_frame = 0;
  int idx_q = 0;  ///< q index of nero_joint1; joints 2..7 follow
  int idx_v = 0;  ///< v index of nero_joint1
  Vector7d lower_rad, upper_rad;

  /// Reads the 7 revolute joints supporting `ee_frame` after the root; throws
  /// std::invalid_argument if they are not a serial, consecutive chain.
  static ArmChain from_model(const pinocchio::Model& model, pinocchio::FrameIndex ee_frame);
};

struct ArmIkResult {
  bool converged = false;
  int iterations = 0;
  double residual_m = 0.0;       ///< ‖p_ee − p_d‖ at the returned q [m]
  double stationarity = 0.0;     ///< ‖q_a − q_s + J_aᵀ λ‖ [rad]
  Eigen::Vector3d lambda;        ///< KKT multiplier λ (3,)
};

/// Scratch for one worker (no allocation inside solve()).
struct ArmIkWorkspace {
  Eigen::Matrix<double, 6, Eigen::Dynamic> J;  ///< (6, nv) frame Jacobian, zero outside the chain
  explicit ArmIkWorkspace(int nv) : J(Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, nv)) {}
};

/// Whether the arm's position Jacobian J_a (3 × 7) is singular: σ_min < min_singular_value
/// [m/rad] (the IK's regularity test; Realizer::check applies the same one to a given q).
bool arm_singular(const Matrix37d& Ja, const ArmIkSettings& settings);

/// Hessian of λ·p_ee w.r.t. the arm joints, (7, 7): Σ_k λ_k ∇²p_k, from the LWA Jacobian J.
Matrix7d lagrangian_hessian(const ArmChain& arm, const Eigen::Matrix<double, 6, Eigen::Dynamic>& J,
                            const Eigen::Vector3d& lambda);

/// Solve the arm IK in place: q (nq,) holds the base (and legs) on entry; its arm entries are
/// overwritten (the seed q_s is the start). data: scratch Data of `model`.
ArmIkResult solve_arm_ik(const pinocchio::Model& model, pinocchio::Data& data, const ArmChain& arm,
                         const Vector7d& q_s, const Eigen::Vector3d& p_d,
                         const ArmIkSettings& settings, Eigen::VectorXd& q, ArmIkWorkspace& ws);

}  // namespace ctcs::candidates
