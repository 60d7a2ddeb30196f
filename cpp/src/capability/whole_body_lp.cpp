#include "ctcs/capability/whole_body_lp.hpp"

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/LU>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace ctcs::capability {

namespace {

constexpr const char* kFootFrames[4] = {"FL_foot", "FR_foot", "RL_foot", "RR_foot"};
constexpr const char* kLegPrefix[4] = {"FL", "FR", "RL", "RR"};
constexpr const char* kSupportFrames[2] = {"plate_face", "plate_edge"};
constexpr double kInf = lp::kInf;
constexpr int kFootCols = 5;
constexpr double kOmegaBound_radps = 10.0;  // |ω| per axis in reach LPs (never binding in practice)
constexpr double kRateBoundSlack = 1e-4;     // relative slack of the arm rate column bounds (see build)
// RowSource::key ranges, one per kind of row. Joint-indexed kinds have room for kKeyJoints
// joints (the constructor accepts only the composite robot: 19 actuated joints).
constexpr int kKeyJoints = 64;
constexpr int kKeyBase = 0, kKeyEndEffector = 6, kKeyFriction = 9, kKeySupportCap = 17,
              kKeyTorque = 18, kKeyPosition = kKeyTorque + 2 * kKeyJoints,
              kKeyCount = kKeyPosition + kKeyJoints;

/// frac(ψ (k + 1)), k = 0, 1, …: tabulated (build reads one per row and column), same values.
class FracSequence {
 public:
  explicit FracSequence(double psi) : psi_(psi) {
    for (int k = 0; k < kSize; ++k) table_[k] = std::fmod(psi_ * (k + 1), 1.0);
  }
  double operator()(int k) const { return k < kSize ? table_[k] : std::fmod(psi_ * (k + 1), 1.0); }

 private:
  static constexpr int kSize = 256;
  double psi_;
  std::array<double, kSize> table_{};
};
const FracSequence& plastic_fracs() {
  static const FracSequence s(0.7548776662466927);
  return s;
}
const FracSequence& golden_fracs() {
  static const FracSequence s(0.6180339887498949);
  return s;
}

/// Charnes-style generic rhs slack of row k of the perturbed sequence (base rows k = 0…5,
/// then the envelope rows): rhs_perturbation · (1 + frac(k·ψ)), ψ = plastic-number conjugate,
/// so no two rows get the same slack; in [rhs_perturbation, 2·rhs_perturbation) [N, N·m].
double generic_slack(double rhs_perturbation, int k) {
  return rhs_perturbation * (1.0 + plastic_fracs()(k));
}

pinocchio::FrameIndex frame(const pinocchio::Model& m, const std::string& name) {
  if (!m.existFrame(name)) throw std::invalid_argument("model lacks frame '" + name + "'");
  return m.getFrameId(name);
}

int v_index(const pinocchio::Model& m, const std::string& joint) {
  if (!m.existJointName(joint)) throw std::invalid_argument("model lacks joint '" + joint + "'");
  return m.joints[m.getJointId(joint)].idx_v();
}

/// Two unit vectors spanning the plane orthogonal to r (smooth in r away from r ∥ z).
void orthonormal_pair(const Eigen::Vector3d& r, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Eigen::Vector3d rh = r.normalized();
  Eigen::Vector3d a = rh.cross(Eigen::Vector3d::UnitZ());
  if (a.norm() < 0.1) a = rh.cross(Eigen::Vector3d::UnitX());
  e1 = a.normalized();
  e2 = rh.cross(e1);
}

/// Tangent basis (t1, t2) of a surface with normal n: t1 along world x projected.
void tangent_pair(const Eigen::Vector3d& n, Eigen::Vector3d& t1, Eigen::Vector3d& t2) {
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - n.x() * n;
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitY() - n.y() * n;
  t1 = x.normalized();
  t2 = n.cross(t1);
}

/// Direction of the wrench added per unit t in a wrench LP [N, N·m per N scaled]:
/// T_ℓ^{-1}(±e_j) = ±R_Tᵀ e_j (force) or ±ℓ_w R_Tᵀ e_j (moment), world-aligned.
Eigen::Matrix<double, 6, 1> wrench_direction(const TaskData& task, const LpSpec& spec) {
  Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
  if (spec.axis < 3) d.head<3>() = spec.sign * task.R_T.row(spec.axis).transpose();
  else d.tail<3>() = spec.sign * task.ell_w_m * task.R_T.row(spec.axis - 3).transpose();
  return d;
}

/// Direction of the end-effector displacement per unit t in a reach LP (world, per m).
Eigen::Vector3d reach_direction(const TaskData& task, const LpSpec& spec) {
  return spec.sign * task.R_T.row(spec.axis).transpose();
}

}  // namespace

std::vector<LpSpec> lp_set(bool walking) {
  std::vector<LpSpec> out;
  out.push_back({LpKind::kFeasibility, 0, 1});
  for (int j = 0; j < 6; ++j)
    for (int s : {1, -1}) out.push_back({LpKind::kWrench, j, s});
  for (int j = 0; j < 3; ++j)
    for (int s : {1, -1}) out.push_back({LpKind::kReach, j, s});
  if (walking)
    for (int s : {1, -1}) out.push_back({LpKind::kMobility, 0, s});
  return out;
}

WholeBodyLp::WholeBodyLp(const pinocchio::Model& model, const LpLimits& limits)
    : model_(model), data_(model), limits_(limits), nv_(model.nv) {
  if (nv_ != 25) throw std::invalid_argument("WholeBodyLp: expected the composite robot (nv 25)");
  const std::pair<const char*, double> set[] = {
      CTCS_NAMED(limits, ground_mu),
      CTCS_NAMED(limits, foot_force_min_N),
      CTCS_NAMED(limits, foot_force_max_N),
      CTCS_NAMED(limits, support_force_max_N),
      CTCS_NAMED(limits, base_lin_accel_max_mps2),
      CTCS_NAMED(limits, base_ang_accel_max_radps2),
      CTCS_NAMED(limits, epsilon_per_N),
      CTCS_NAMED(limits, epsilon_velocity),
      CTCS_NAMED(limits, epsilon_accel),
      CTCS_NAMED(limits, rhs_perturbation_N),
      CTCS_NAMED(limits, t_max_wrench_N),
      CTCS_NAMED(limits, t_max_reach_m),
      CTCS_NAMED(limits, t_max_mobility_mps)};
  for (const auto& [name, v] : set)
    if (!std::isfinite(v) || v < 0)
      throw std::invalid_argument(std::string("LpLimits.") + name +
                                  " is not set or negative; its value lives in configs/ctcs.yaml (lp)");
  for (int i = 0; i < 4; ++i) {
    foot_frames_[i] = frame(model, kFootFrames[i]);
    const std::string p = kLegPrefix[i];
    leg_v_[i] = {v_index(model, p + "_hip_joint"), v_index(model, p + "_thigh_joint"),
                 v_index(model, p + "_calf_joint")};
  }
  for (int i = 0; i < 2; ++i) support_frames_[i] = frame(model, kSupportFrames[i]);
  ee_frame_ = frame(model, "ee");
  for (int i = 0; i < 7; ++i) arm_v_[i] = v_index(model, "nero_joint" + std::to_string(i + 1));
  const int na = nv_ - 6;
  q_lo_.resize(na);
  q_hi_.resize(na);
  u_max_.resize(na);
  qd_max_.resize(na);
  for (pinocchio::JointIndex j = 2; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j) {
    const int iq = model.joints[j].idx_q(), iv = model.joints[j].idx_v();
    q_lo_[iv - 6] = model.lowerPositionLimit[iq];
    q_hi_[iv - 6] = model.upperPositionLimit[iq];
    u_max_[iv - 6] = model.effortLimit[iv];
    qd_max_[iv - 6] = model.velocityLimit[iv];
  }
}

void WholeBodyLp::prepare(const Eigen::VectorXd& q, int robot_point, bool need_mass_matrix,
                          Kinematics& kin) {
  if (q.size() != model_.nq) throw std::invalid_argument("prepare: q must have size nq");
  if (!q.allFinite()) throw std::invalid_argument("prepare: q has NaN or inf");
  if (robot_point < 0 || robot_point > 1) throw std::invalid_argument("prepare: robot_point 0/1");
  kin.q = q;
  pinocchio::computeJointJacobians(model_, data_, q);
  pinocchio::updateFramePlacements(model_, data_);
  Eigen::Matrix<double, 6, Eigen::Dynamic> J6(6, nv_);
  for (int i = 0; i < 4; ++i) {
    J6.setZero();
    pinocchio::getFrameJacobian(model_, data_, foot_frames_[i], pinocchio::LOCAL_WORLD_ALIGNED, J6);
    kin.J_foot[i] = J6.topRows<3>();
  }
  J6.setZero();
  const auto sf = support_frames_[robot_point];
  pinocchio::getFrameJacobian(model_, data_, sf, pinocchio::LOCAL_WORLD_ALIGNED, J6);
  kin.J_support = J6.topRows<3>();
  kin.J_ee.setZero(6, nv_);
  pinocchio::getFrameJacobian(model_, data_, ee_frame_, pinocchio::LOCAL_WORLD_ALIGNED, kin.J_ee);
  kin.R_base = data_.oMi[1].rotation();
  kin.r_support = data_.oMf[sf].translation() - data_.oMi[1].translation();
  kin.g = pinocchio::computeGeneralizedGravity(model_, data_, q);
  if (need_mass_matrix) {
    pinocchio::crba(model_, data_, q);
    kin.M_base.resize(nv_, 6);
    for (int i = 0; i < nv_; ++i)
      for (int j = 0; j < 6; ++j) kin.M_base(i, j) = i <= j ? data_.M(i, j) : data_.M(j, i);
  } else {
    kin.M_base.setZero(nv_, 6);
  }
}

Eigen::Matrix<double, 3, Eigen::Dynamic> WholeBodyLp::support_jacobian(const Eigen::VectorXd& q,
                                                                       int robot_point) const {
  if (q.size() != model_.nq) throw std::invalid_argument("support_jacobian: q must have size nq");
  if (!q.allFinite()) throw std::invalid_argument("support_jacobian: q has NaN or inf");
  if (robot_point < 0 || robot_point > 1)
    throw std::invalid_argument("support_jacobian: robot_point 0/1");
  Eigen::Matrix<double, 6, Eigen::Dynamic> J6 = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, nv_);
  pinocchio::computeFrameJacobian(model_, data_, q, support_frames_[robot_point],
                                  pinocchio::LOCAL_WORLD_ALIGNED, J6);
  return J6.topRows<3>();
}

double WholeBodyLp::t_max(const TaskData& task, const LpSpec& spec) const {
  switch (spec.kind) {
    case LpKind::kFeasibility: return 0.0;
    case LpKind::kWrench: return limits_.t_max_wrench_N;
    case LpKind::kReach: return limits_.t_max_reach_m;
    case LpKind::kMobility:
      return spec.sign > 0 ? limits_.t_max_mobility_mps
                           : std::min(limits_.t_max_mobility_mps, task.base_velocity.norm());
  }
  return 0.0;
}

AssemblyStatus WholeBodyLp::build(const Kinematics& kin, const TaskData& task,
                                  const SupportData& support, unsigned stance, bool trot,
                                  const LpSpec& spec, RowMask& mask, lp::LpProblem& out,
                                  RowSource* rows) const {
  const int nv = nv_, na = nv_ - 6;
  const LpShape shape = spec.shape();
  const bool reach = shape == LpShape::kReach;
  const bool sliding = task.walking;  // walking tasks slide along the support, sticking hold it

  // ---------------------------------------------------------------- column layout
  int n = 0;
  std::array<int, 4> foot_col{-1, -1, -1, -1};
  for (int i = 0; i < 4; ++i)
    if (stance & (1u << i)) { foot_col[i] = n; n += kFootCols; }
  const int sup_col = support.present ? n : -1;
  if (support.present) n += sliding ? 1 : 4;
  const int acc_col = trot ? n : -1;
  if (trot) n += 12;
  // Reach LPs: the base angular velocity (base frame) is ω = W s, s = s⁺ − s⁻, with W a basis
  // of the rates the support admits: sticking, ω ∥ Rᵀ r (the plate is rigid on the base, so
  // only a rotation about the line through the contact keeps it still); sliding, ω ⊥ J_c,angᵀ n
  // (no normal velocity); no support, all of R³. Writing the admissible set as a basis
  // instead of as equality rows keeps ω = 0 a simple vertex.
  Eigen::Matrix<double, 3, Eigen::Dynamic> W(3, 0);
  if (reach) {
    const Eigen::Matrix3d Jc_w = kin.J_support.middleCols<3>(3);
    if (!support.present) {
      W = Eigen::Matrix3d::Identity();
    } else if (!sliding) {
      W = (kin.R_base.transpose() * kin.r_support).normalized();
    } else {
      const Eigen::Vector3d a = (Jc_w.transpose() * support.normal).normalized();
      Eigen::Vector3d e1, e2;
      orthonormal_pair(a, e1, e2);
      W.resize(3, 2);
      W.col(0) = e1;
      W.col(1) = e2;
    }
  }
  const int n_om = static_cast<int>(W.cols());
  const int om_col = reach ? n : -1;
  if (reach) n += 2 * n_om;
  const int arm_col = reach ? n : -1;
  if (reach) n += 14;
  const int t_col = n++;

  // Generalized force per unit of each column: G (nv, n); joint rates per column: Q (na, n).
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(nv, n);
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(na, n);
  Eigen::VectorXd c = Eigen::VectorXd::Zero(n), lo = Eigen::VectorXd::Zero(n),
                  hi = Eigen::VectorXd::Constant(n, kInf);

  const double mu_g = limits_.ground_mu / std::sqrt(2.0);
  for (int i = 0; i < 4; ++i) {
    if (foot_col[i] < 0) continue;
    const int k = foot_col[i];
    const auto& J = kin.J_foot[i];
    G.col(k + 0) = J.row(0).transpose();
    G.col(k + 1) = -J.row(0).transpose();
    G.col(k + 2) = J.row(1).transpose();
    G.col(k + 3) = -J.row(1).transpose();
    G.col(k + 4) = J.row(2).transpose();
    c.segment(k, 5).setConstant(limits_.epsilon_per_N);
    lo[k + 4] = limits_.foot_force_min_N;
    hi[k + 4] = limits_.foot_force_max_N;
  }
  Eigen::Vector3d t1, t2, slide_dir = Eigen::Vector3d::Zero();
  tangent_pair(support.normal, t1, t2);
  if (support.present) {
    const auto& Jc = kin.J_support;
    if (sliding) {
      slide_dir = task.base_velocity.normalized();
      G.col(sup_col) = Jc.transpose() * (support.normal - support.mu_kinetic * slide_dir);
      c[sup_col] = limits_.epsilon_per_N;
      hi[sup_col] = limits_.support_force_max_N;
    } else {
      // Edge (generator) form of the inner pyramid: λ_c = Σ β_k (n ± μ' t_k), β ≥ 0. The
      // unloaded support is then a simple vertex (four bounds in four columns), not the
      // degenerate apex of a facet form. Cost ε(β1 + β2 + 2β3 + 2β4) = ε(f_n + β3 + β4): ε per
      // N of normal force plus a tie-break that makes the representation of an interior
      // force unique (the four edges of a square pyramid are linearly dependent).
      const double mu_s = support.mu_static / std::sqrt(2.0);
      G.col(sup_col + 0) = Jc.transpose() * (support.normal + mu_s * t1);
      G.col(sup_col + 1) = Jc.transpose() * (support.normal - mu_s * t1);
      G.col(sup_col + 2) = Jc.transpose() * (support.normal + mu_s * t2);
      G.col(sup_col + 3) = Jc.transpose() * (support.normal - mu_s * t2);
      c.segment(sup_col, 2).setConstant(limits_.epsilon_per_N);
      c.segment(sup_col + 2, 2).setConstant(2.0 * limits_.epsilon_per_N);
    }
  }
  if (trot) {
    for (int k = 0; k < 6; ++k) {
      G.col(acc_col + k) = -kin.M_base.col(k);
      G.col(acc_col + 6 + k) = kin.M_base.col(k);
      const double amax = k < 3 ? limits_.base_lin_accel_max_mps2 : limits_.base_ang_accel_max_radps2;
      hi[acc_col + k] = hi[acc_col + 6 + k] = amax;
    }
    c.segment(acc_col, 12).setConstant(limits_.epsilon_accel);
  }

  // Joint rates: stance legs follow the base, swing legs and (non-reach) arm are still.
  const Eigen::Vector3d v_lin = kin.R_base.transpose() * task.base_velocity;  // base frame
  Eigen::Vector3d d_lin = Eigen::Vector3d::Zero();                           // mobility, per t
  if (spec.kind == LpKind::kMobility)
    d_lin = kin.R_base.transpose() * (spec.sign * task.base_velocity.normalized());
  Eigen::VectorXd qd0 = Eigen::VectorXd::Zero(na), qdt = Eigen::VectorXd::Zero(na);
  std::array<Eigen::Matrix3d, 4> leg_inv;
  for (int i = 0; i < 4; ++i) {
    if (!(stance & (1u << i))) continue;
    Eigen::Matrix3d Jl;
    for (int a = 0; a < 3; ++a) Jl.col(a) = kin.J_foot[i].col(leg_v_[i][a]);
    leg_inv[i] = Jl.inverse();
    const Eigen::Vector3d r0 = -leg_inv[i] * (kin.J_foot[i].leftCols<3>() * v_lin);
    const Eigen::Vector3d rt = -leg_inv[i] * (kin.J_foot[i].leftCols<3>() * d_lin);
    for (int a = 0; a < 3; ++a) {
      qd0[leg_v_[i][a] - 6] = r0[a];
      qdt[leg_v_[i][a] - 6] = rt[a];
    }
    if (reach) {
      const Eigen::Matrix<double, 3, Eigen::Dynamic> Rw =
          -leg_inv[i] * kin.J_foot[i].middleCols<3>(3) * W;
      for (int a = 0; a < 3; ++a)
        for (int k = 0; k < n_om; ++k) {
          Q(leg_v_[i][a] - 6, om_col + k) = Rw(a, k);
          Q(leg_v_[i][a] - 6, om_col + n_om + k) = -Rw(a, k);
        }
    }
  }
  if (reach) {
    for (int k = 0; k < 2 * n_om; ++k) hi[om_col + k] = kOmegaBound_radps;
    c.segment(om_col, 2 * n_om).setConstant(limits_.epsilon_velocity);
    for (int a = 0; a < 7; ++a) {
      Q(arm_v_[a] - 6, arm_col + a) = 1.0;
      Q(arm_v_[a] - 6, arm_col + 7 + a) = -1.0;
      // |q̇| ≤ q̇_max is implied by the torque–speed envelope rows (u = 0 at q̇ = q̇_max); a
      // column bound at exactly q̇_max would coincide with them there (a structurally
      // degenerate vertex at every unloaded joint at full speed), so it is relaxed by
      // kRateBoundSlack and only keeps the split columns bounded.
      hi[arm_col + a] = hi[arm_col + 7 + a] = qd_max_[arm_v_[a] - 6] * (1.0 + kRateBoundSlack);
    }
    c.segment(arm_col, 14).setConstant(limits_.epsilon_velocity);
  }

  // The t column.
  Eigen::Matrix<double, 6, 1> d_w = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Vector3d d_reach = Eigen::Vector3d::Zero();
  if (spec.kind == LpKind::kWrench) {
    d_w = wrench_direction(task, spec);
    G.col(t_col) = kin.J_ee.transpose() * d_w;
  } else if (spec.kind == LpKind::kReach) {
    d_reach = reach_direction(task, spec);
  } else if (spec.kind == LpKind::kMobility) {
    Q.col(t_col) = qdt;
  }
  // Generic tie-break of the secondary cost: ε‖·‖₁ alone leaves whole faces of optima
  // (redistributing normal force among four feet, or same-sign tangential forces, keeps the
  // norm), so each column's ε is scaled by a fixed factor 1 + ζ_k, ζ_k = frac(k φ) ∈ [0, 1)
  // (golden-ratio sequence, deterministic). The optimum t is unchanged; the optimal vertex
  // becomes unique, with reduced costs of order ε·Δζ.
  for (int k = 0; k < t_col; ++k) {
    const double zeta = golden_fracs()(k);
    c[k] *= 1.0 + zeta;
  }
  c[t_col] = spec.kind == LpKind::kFeasibility ? 0.0 : -1.0;
  hi[t_col] = t_max(task, spec);

  // ---------------------------------------------------------------- rows
  const Eigen::VectorXd tau_task = kin.J_ee.transpose() * task.ee_wrench;
  const Eigen::VectorXd u0 = (kin.g - tau_task).tail(na);  // u = u0 − G_j x

  // Count rows.
  std::vector<int> env_rows(na);
  for (int k = 0; k < na; ++k) {
    const bool moving = Q.row(k).cwiseAbs().maxCoeff() > 0.0;
    env_rows[k] = moving ? 4 : 2;
  }
  if (!mask.frozen) {
    mask.position_rows.assign(na, 0);
    for (int k = 0; k < na; ++k) {
      const bool moving = Q.row(k).cwiseAbs().maxCoeff() > 0.0;
      if (!moving) continue;
      const double qk = kin.q[k + 7];
      if ((qk - q_lo_[k]) / task.tau_s < qd_max_[k]) mask.position_rows[k] |= 1;
      if ((q_hi_[k] - qk) / task.tau_s < qd_max_[k]) mask.position_rows[k] |= 2;
    }
  }
  int m = 6;
  m += reach ? 3 : 0;
  int n_fric = 0;
  for (int i = 0; i < 4; ++i)
    if (foot_col[i] >= 0) n_fric += 2;
  if (support.present && !sliding) n_fric += 1;
  m += n_fric;
  for (int k = 0; k < na; ++k) m += env_rows[k] + (mask.position_rows[k] ? 1 : 0);

  out.c = c;
  out.col_lo = lo;
  out.col_hi = hi;
  out.A.setZero(m, n);
  out.row_lo.resize(m);
  out.row_hi.resize(m);
  if (rows) {
    rows->g_row.assign(m, -1);
    rows->g_coef.assign(m, 0.0);
    rows->reach_axis.assign(m, -1);
    rows->key.assign(m, -1);
  }
  auto key = [&](int row, int k) {
    if (rows) rows->key[row] = k;
  };
  auto source = [&](int row, int g_row, double g_coef) {
    if (!rows) return;
    rows->g_row[row] = g_row;
    rows->g_coef[row] = g_coef;
  };
  int r = 0;
  // Base rows of the dynamics: G_b x = g_b − (J_eᵀ w_d)_b.
  // A tiny generic perturbation of their right-hand side (Charnes' anti-degeneracy device):
  // axis-aligned tasks need exactly zero net force along some axes, which the optimum meets
  // with every such force component at its bound — a structurally degenerate vertex.
  for (int b = 0; b < 6; ++b, ++r) {
    out.A.row(r) = G.row(b);
    source(r, b, 1.0);
    key(r, kKeyBase + b);
    const double delta = generic_slack(limits_.rhs_perturbation_N, b);
    out.row_lo[r] = out.row_hi[r] = kin.g[b] - tau_task[b] + delta;
  }
  if (reach) {
    // The support velocity is built into ω = W s; its constant part must vanish: sticking
    // needs a still contact (v_b^d = 0), sliding no normal velocity (v_b^d tangent).
    if (support.present) {
      const Eigen::Vector3d vc0 = kin.J_support.leftCols<3>() * v_lin;
      const double residual = sliding ? std::abs(support.normal.dot(vc0)) : vc0.norm();
      if (residual > 1e-9 * (1.0 + task.base_velocity.norm()))
        return AssemblyStatus::kInfeasibleAtAssembly;
    }
    // End effector: J_e,lin (v_lin, ω, q̇_arm) = v_task + (t/τ) d.
    const Eigen::Vector3d v_task = task.walking ? task.base_velocity : Eigen::Vector3d::Zero();
    const Eigen::Vector3d rhs = v_task - kin.J_ee.topLeftCorner<3, 3>() * v_lin;
    for (int a = 0; a < 3; ++a, ++r) {
      const Eigen::RowVectorXd je_w = kin.J_ee.block<1, 3>(a, 3) * W;
      for (int k = 0; k < n_om; ++k) {
        out.A(r, om_col + k) = je_w[k];
        out.A(r, om_col + n_om + k) = -je_w[k];
      }
      for (int j = 0; j < 7; ++j) {
        out.A(r, arm_col + j) = kin.J_ee(a, arm_v_[j]);
        out.A(r, arm_col + 7 + j) = -kin.J_ee(a, arm_v_[j]);
      }
      out.A(r, t_col) = -d_reach[a] / task.tau_s;
      if (rows) rows->reach_axis[r] = a;
      key(r, kKeyEndEffector + a);
      out.row_lo[r] = out.row_hi[r] = rhs[a];
    }
  }
  // Friction pyramids (inner, 4 facets): p + m − μ' f_n ≤ 0 per tangent.
  for (int i = 0; i < 4; ++i) {
    if (foot_col[i] < 0) continue;
    const int k = foot_col[i];
    for (int tdir = 0; tdir < 2; ++tdir, ++r) {
      key(r, kKeyFriction + 2 * i + tdir);
      out.A(r, k + 2 * tdir) = 1.0;
      out.A(r, k + 2 * tdir + 1) = 1.0;
      out.A(r, k + 4) = -mu_g;
      out.row_lo[r] = -kInf;
      out.row_hi[r] = 0.0;
    }
  }
  if (support.present && !sliding) {  // normal force bound: Σβ ≤ f_max
    key(r, kKeySupportCap);
    out.A.block(r, sup_col, 1, 4).setOnes();
    out.row_lo[r] = -kInf;
    out.row_hi[r] = limits_.support_force_max_N;
    ++r;
  }
  // Torque–speed envelope |u_k| + (u_max/q̇_max)|q̇_k| ≤ u_max and position horizon.
  // Each envelope row's bound gets its own tiny generic slack (the base rows' Charnes device):
  // where u_k cannot move (an arm joint in a four-foot stance) the ±u rows are parallel and
  // would otherwise be active together at full speed.
  int env_row = 6;  // continues the base rows' sequence
  auto env_slack = [&]() { return generic_slack(limits_.rhs_perturbation_N, env_row++); };
  for (int k = 0; k < na; ++k) {
    const double cgain = u_max_[k] / qd_max_[k];
    const Eigen::RowVectorXd Gj = G.row(6 + k);
    if (env_rows[k] == 2) {
      const double cap = u_max_[k] - cgain * std::abs(qd0[k]);
      if (cap < 0.0) return AssemblyStatus::kInfeasibleAtAssembly;
      // +u: −G_j x ≤ cap − u0;  −u: G_j x ≤ cap + u0
      out.A.row(r) = -Gj;
      source(r, 6 + k, -1.0);
      key(r, kKeyTorque + 2 * k);
      out.row_lo[r] = -kInf;
      out.row_hi[r] = cap - u0[k] + env_slack();
      ++r;
      out.A.row(r) = Gj;
      source(r, 6 + k, 1.0);
      key(r, kKeyTorque + 2 * k + 1);
      out.row_lo[r] = -kInf;
      out.row_hi[r] = cap + u0[k] + env_slack();
      ++r;
      const double qd_lo = (q_lo_[k] - kin.q[k + 7]) / task.tau_s;
      const double qd_hi = (q_hi_[k] - kin.q[k + 7]) / task.tau_s;
      if (qd0[k] < qd_lo || qd0[k] > qd_hi) return AssemblyStatus::kInfeasibleAtAssembly;
    } else {
      for (int s1 : {1, -1})
        for (int s2 : {1, -1}) {
          out.A.row(r) = -s1 * Gj + s2 * cgain * Q.row(k);
          source(r, 6 + k, -s1);
          key(r, kKeyTorque + 2 * k + (s1 > 0 ? 0 : 1));
          out.row_lo[r] = -kInf;
          out.row_hi[r] = u_max_[k] - s1 * u0[k] - s2 * cgain * qd0[k] + env_slack();
          ++r;
        }
    }
    if (mask.position_rows[k]) {
      key(r, kKeyPosition + k);
      out.A.row(r) = Q.row(k);
      const bool low = mask.position_rows[k] & 1, high = mask.position_rows[k] & 2;
      out.row_lo[r] = low ? (q_lo_[k] - kin.q[k + 7]) / task.tau_s - qd0[k] : -kInf;
      out.row_hi[r] = high ? (q_hi_[k] - kin.q[k + 7]) / task.tau_s - qd0[k] : kInf;
      ++r;
    }
  }
  if (r != m) throw std::logic_error("WholeBodyLp::build: row count mismatch");
  mask.frozen = true;
  return AssemblyStatus::kOk;
}

void WholeBodyLp::t_column(const Kinematics& kin, const TaskData& task, const LpSpec& spec,
                           const RowSource& rows, Eigen::VectorXd& a_t) const {
  const int m = static_cast<int>(rows.g_row.size());
  a_t.setZero(m);
  if (spec.kind == LpKind::kWrench) {
    // G's t column is J_eᵀ d_w; the joint-rate part of the t column is zero (Q's t column is
    // set only in mobility LPs), so every row reads it through its G source alone.
    const Eigen::VectorXd g_t = kin.J_ee.transpose() * wrench_direction(task, spec);
    for (int r = 0; r < m; ++r)
      if (rows.g_row[r] >= 0) a_t[r] = rows.g_coef[r] * g_t[rows.g_row[r]];
  } else if (spec.kind == LpKind::kReach) {
    const Eigen::Vector3d d = reach_direction(task, spec);
    for (int r = 0; r < m; ++r)
      if (rows.reach_axis[r] >= 0) a_t[r] = -d[rows.reach_axis[r]] / task.tau_s;
  } else {
    throw std::invalid_argument("t_column: only wrench and reach LPs share their rows");
  }
}

bool WholeBodyLp::retarget(const Kinematics& kin, const TaskData& task, const LpSpec& spec,
                           const RowSource& rows, lp::LpProblem& problem,
                           Eigen::VectorXd& a_t) const {
  if (spec.kind == LpKind::kMobility)
    throw std::invalid_argument("retarget: mobility LPs need their own build");
  const int m = problem.num_row(), t = problem.num_col() - 1;
  if (static_cast<int>(rows.g_row.size()) != m || t < 0)
    throw std::invalid_argument("retarget: row sources do not match the problem");
  if (spec.kind == LpKind::kFeasibility) a_t.setZero(m);
  else t_column(kin, task, spec, rows, a_t);
  if (!a_t.allFinite()) return false;
  problem.A.col(t) = a_t;
  problem.c[t] = spec.kind == LpKind::kFeasibility ? 0.0 : -1.0;
  problem.col_hi[t] = t_max(task, spec);
  return true;
}

void map_static_basis(const RowSource& from_rows, const lp::Basis& from, const RowSource& to_rows,
                      const lp::LpProblem& to, lp::Basis& out) {
  const int n_static = static_cast<int>(from.col_status.size()) - 1;  // t excluded
  const int n = to.num_col(), m = to.num_row();
  if (n_static < 0 || n_static >= n || from_rows.key.size() != from.row_status.size() ||
      static_cast<int>(to_rows.key.size()) != m)
    throw std::invalid_argument("map_static_basis: bases and row sources do not match");
  out.col_status.resize(n);
  out.row_status.assign(m, lp::BasisStatus::kBasic);
  for (int j = 0; j < n_static; ++j) out.col_status[j] = from.col_status[j];
  for (int j = n_static; j < n; ++j) out.col_status[j] = lp::BasisStatus::kLower;
  // Per key, the rows of `to` tightest at their upper and at their lower bound.
  std::array<int, kKeyCount> upper, lower;
  upper.fill(-1);
  lower.fill(-1);
  for (int r = 0; r < m; ++r) {
    const int k = to_rows.key[r];
    if (k < 0 || k >= kKeyCount) continue;
    if (upper[k] < 0 || to.row_hi[r] < to.row_hi[upper[k]]) upper[k] = r;
    if (lower[k] < 0 || to.row_lo[r] > to.row_lo[lower[k]]) lower[k] = r;
  }
  for (std::size_t r = 0; r < from.row_status.size(); ++r) {
    const lp::BasisStatus s = from.row_status[r];
    const int k = from_rows.key[r];
    if (s == lp::BasisStatus::kBasic || k < 0 || k >= kKeyCount) continue;
    const int target = s == lp::BasisStatus::kUpper ? upper[k] : lower[k];
    if (target >= 0) out.row_status[target] = s;
  }
}

}  // namespace ctcs::capability
