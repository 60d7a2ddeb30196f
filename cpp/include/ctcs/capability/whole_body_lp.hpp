// The whole-body LP of one candidate and one stance phase (SPEC §5, docs/formulation.md).
//
// Quasi-static dynamics at the candidate configuration q, with the joint rows used to
// eliminate the torques u and the stance / base / end-effector velocity constraints used to
// eliminate the leg joint rates. Contact forces are world-aligned; the free-flyer velocity is
// Pinocchio's (base-frame linear and angular). Three LP shapes share one assembler:
//
//   kStatic   T1 feasibility and the 12 wrench LPs (joint rates fixed to those implied by the
//             stance and the required base velocity; no arm or base-rotation motion);
//   kMobility the 2 mobility LPs (base velocity v_b^d + t·(±d), the stance legs' rates follow);
//   kReach    the 6 reach LPs (base angular velocity and arm joint rates are variables).
//
// Columns, in order (each group present only where it applies):
//   per stance foot  [px, mx, py, my, fz]            λ = (px − mx, py − my, fz) [N]
//   support sticking [β1, β2, β3, β4]                λ_c = Σ β_k (n ± μ_s' t_{1,2}), β ≥ 0
//   support sliding  [fn]                            λ_c = fn (n − μ_k t̂)
//   trot phases      [a⁺ (6), a⁻ (6)]                a_b = a⁺ − a⁻ (base frame, m/s², rad/s²)
//   kReach           [s⁺ (k), s⁻ (k), q̇a⁺ (7), q̇a⁻ (7)]  base angular rate ω = W s in the
//                    k-dim set the support admits (k = 1 sticking, 2 sliding, 3 none), arm rates
//   t                (last column)
// The ± splits carry a tiny cost ε, which makes the optimum generically unique (ε·‖·‖₁).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include "ctcs/common/unset.hpp"
#include "ctcs/lp/dense_lp.hpp"

namespace ctcs::capability {

/// LP limits and secondary costs. Their values live in the configuration (configs/ctcs.yaml,
/// section lp; μ_g from the scene), set by python/ctcs/capability/evaluator.py; a
/// default-constructed struct is unset (NaN) and WholeBodyLp rejects it, naming the field.
struct LpLimits {
  double ground_mu = kUnset;              ///< μ_g, foot–ground
  double foot_force_min_N = kUnset;
  double foot_force_max_N = kUnset;
  double support_force_max_N = kUnset;
  double base_lin_accel_max_mps2 = kUnset;
  double base_ang_accel_max_radps2 = kUnset;
  double epsilon_per_N = kUnset;         ///< ε on contact forces [1/N]
  double epsilon_velocity = kUnset;      ///< ε on base/arm rates [1/(rad/s)]
  double epsilon_accel = kUnset;         ///< ε on base accelerations [1/(m/s²)]
  double rhs_perturbation_N = kUnset;    ///< base-row rhs perturbation [N, N·m] (anti-degeneracy)
  double t_max_wrench_N = kUnset;
  double t_max_reach_m = kUnset;
  double t_max_mobility_mps = kUnset;
};

/// The task as the LP needs it (SPEC §3).
struct TaskData {
  bool walking = false;
  Eigen::Matrix<double, 6, 1> ee_wrench = Eigen::Matrix<double, 6, 1>::Zero();  ///< w_e^d [N, N·m]
  Eigen::Vector3d base_velocity = Eigen::Vector3d::Zero();  ///< v_b^d, world [m/s]
  Eigen::Matrix3d R_T = Eigen::Matrix3d::Identity();         ///< task frame, rows = axes
  double ell_w_m = 0.1;
  double tau_s = 0.5;
};

/// The support contact of a candidate (or none: ground-only).
struct SupportData {
  bool present = true;
  int robot_point = 0;                    ///< 0 plate_face, 1 plate_edge
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< n_Π, toward the robot
  double mu_static = 0.5;
  double mu_kinetic = 0.3;
};

enum class LpShape : std::int8_t { kStatic = 0, kMobility = 1, kReach = 2 };
enum class LpKind : std::int8_t { kFeasibility = 0, kWrench = 1, kReach = 2, kMobility = 3 };

/// One LP of the set: kind, axis j (wrench 0..5, reach 0..2, mobility 0), sign ±1.
struct LpSpec {
  LpKind kind = LpKind::kFeasibility;
  int axis = 0;
  int sign = 1;
  LpShape shape() const {
    return kind == LpKind::kReach ? LpShape::kReach
           : kind == LpKind::kMobility ? LpShape::kMobility
                                       : LpShape::kStatic;
  }
};

/// The LPs evaluated per phase: T1, 12 wrench, 6 reach, (walking) 2 mobility.
std::vector<LpSpec> lp_set(bool walking);

/// Kinematic and dynamic quantities of one configuration (filled by WholeBodyLp::prepare).
struct Kinematics {
  Eigen::VectorXd q;                         ///< (nq,)
  Eigen::VectorXd g;                         ///< g(q) (nv,)
  Eigen::MatrixXd M_base;                    ///< M(q)[:, 0:6] (nv, 6)
  std::array<Eigen::Matrix<double, 3, Eigen::Dynamic>, 4> J_foot;  ///< (3, nv), LWA
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_support;              ///< (3, nv), LWA
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_ee;                   ///< (6, nv), LWA
  Eigen::Matrix3d R_base;                    ///< base orientation (world ← base)
  Eigen::Vector3d r_support;                 ///< p_c − p_base, world [m]
};

/// Row-selection state frozen at an anchor so finite differences assemble the same rows.
struct RowMask {
  std::vector<std::int8_t> position_rows;  ///< per joint: bit0 lower row, bit1 upper row
  bool frozen = false;
};

/// Where each row of an assembled LP takes its coefficients from (build fills it on request):
/// row r is g_coef[r]·G.row(g_row[r]) + (the joint-rate part, not recorded) + (reach rows) the
/// end-effector row of axis reach_axis[r]. G (nv, n) is the generalized force per unit of each
/// column. LPs of one shape and stance differ only in their t column, so this is what
/// t_column needs to give another wrench or reach LP's t column without a new build.
struct RowSource {
  std::vector<int> g_row;       ///< row of G read by row r, or −1
  std::vector<double> g_coef;   ///< its coefficient
  std::vector<int> reach_axis;  ///< end-effector velocity axis of row r (reach LPs), or −1
  /// Which constraint row r is, the same across shapes: base row b, end-effector row a,
  /// friction facet (foot, tangent), support force cap, torque bound (joint, sign of u) or
  /// position horizon (joint). A torque bound of a joint that moves in this LP has two rows
  /// (the sign of its rate), which share the key: at zero rates they are the same bound on
  /// the forces, up to their generic slack.
  std::vector<int> key;
};

/// A starting basis for an LP of another shape (reach or mobility, or a wrench LP), built from
/// the same kinematics, task, support and stance as the static LP whose basis is `from`: the
/// static LP's vertex, with every column the other LP adds at its lower bound (zero arm and
/// base rates) and t at 0. That vertex is feasible for every directional LP of the phase
/// (t = 0 with zero added rates is T1's point), so their simplex needs no phase 1. The static
/// columns are the first `from` has (t excluded); each active static row activates the row of
/// `to` with its key that is tightest in the active direction. Sizes of out follow `to`.
void map_static_basis(const RowSource& from_rows, const lp::Basis& from, const RowSource& to_rows,
                      const lp::LpProblem& to, lp::Basis& out);

/// Status of an assembled LP: kOk, or infeasible already at assembly (a joint whose required
/// rate alone breaks its speed–torque envelope or its position horizon).
enum class AssemblyStatus : std::int8_t { kOk = 0, kInfeasibleAtAssembly = 1 };

class WholeBodyLp {
 public:
  /// model: the composite robot; joint limits come from it (position, effort, velocity).
  WholeBodyLp(const pinocchio::Model& model, const LpLimits& limits);

  /// Kinematics at q for the given support frame (robot_point 0/1).
  void prepare(const Eigen::VectorXd& q, int robot_point, bool need_mass_matrix,
               Kinematics& kin);

  /// The linear rows (3, nv) of the support point's Jacobian at q (robot_point 0/1), in
  /// LOCAL_WORLD_ALIGNED axes [m per unit of v]: Kinematics::J_support of prepare, from the
  /// kinematics of that frame's ancestors alone.
  Eigen::Matrix<double, 3, Eigen::Dynamic> support_jacobian(const Eigen::VectorXd& q,
                                                            int robot_point) const;

  /// Assemble one LP. stance: bit i set = foot i (FL, FR, RL, RR) in stance.
  /// trot: base acceleration variables present. mask: position rows (built when not frozen).
  /// rows (optional): where each row's coefficients come from (for t_column).
  AssemblyStatus build(const Kinematics& kin, const TaskData& task, const SupportData& support,
                       unsigned stance, bool trot, const LpSpec& spec, RowMask& mask,
                       lp::LpProblem& out, RowSource* rows = nullptr) const;

  /// The t column (m,) that build would assemble for a wrench or reach LP `spec`, given the
  /// row sources of any LP of the same shape and stance built from the same kinematics (only
  /// the t column differs between them). Throws for T1 and mobility LPs (their t column is
  /// not of this form: mobility moves the stance legs' rates).
  void t_column(const Kinematics& kin, const TaskData& task, const LpSpec& spec,
                const RowSource& rows, Eigen::VectorXd& a_t) const;

  /// Turn `problem`, assembled by build (with `rows`) for an LP of the same shape and stance
  /// from the same kinematics, task and support, into the LP `spec` (T1, wrench or reach):
  /// its t column, t's cost and t's cap are all that differ, so the result equals what build
  /// would assemble for `spec`. Returns false (problem unchanged) if the new column is not
  /// finite. Throws for mobility LPs (their t column moves the stance legs' rates).
  bool retarget(const Kinematics& kin, const TaskData& task, const LpSpec& spec,
                const RowSource& rows, lp::LpProblem& problem, Eigen::VectorXd& a_t) const;

  /// Cap of t for this LP [N scaled, m, m/s].
  double t_max(const TaskData& task, const LpSpec& spec) const;

  int nv() const { return nv_; }
  const LpLimits& limits() const { return limits_; }
  const pinocchio::Model& model() const { return model_; }

 private:
  const pinocchio::Model& model_;
  mutable pinocchio::Data data_;
  LpLimits limits_;
  int nv_ = 0;
  std::array<pinocchio::FrameIndex, 4> foot_frames_{};
  std::array<pinocchio::FrameIndex, 2> support_frames_{};
  pinocchio::FrameIndex ee_frame_ = 0;
  std::array<std::array<int, 3>, 4> leg_v_{};  ///< v indices of each leg's 3 joints
  std::array<int, 7> arm_v_{};                 ///< v indices of the arm joints
  Eigen::VectorXd q_lo_, q_hi_, u_max_, qd_max_;  ///< per actuated joint (nv − 6)
};

}  // namespace ctcs::capability
