// The MPC's NLP (docs/controller.md, "MPC") and its sparse Ipopt TNLP adapter.
//
// Knots k = 0 … N: q_k = q_obs ⊕ Δ_k (Δ_0 = 0), v_k = (q_{k−1} ⊖ q_k)/dt (v_0 = v_obs), so
// the semi-implicit integration q_{k+1} = q_k ⊕ dt v_{k+1} holds by construction.
// Decision vector, stage-major (stage k = 0 … N−1, 51 values each):
//   [ β_k (4 feet × 4 pyramid generators) | β^c_k (4, plate) | w_k (6, EE wrench) | Δ_{k+1} (nv) ]
// Rows per stage k (45): centroidal momentum (6), joint torques (19), feet kinematics (12),
// plate kinematics (3), normal forces (4 feet, plate). The friction pyramids are the signs of β
// (β ≥ 0); the normal-force bounds are rows on Σβ, so that the pyramid is whole at every load
// (bounds of f_min/4 on each generator cut its edges by f_min/λ_n; docs/controller.md).
#include "ctcs/mpc/mpc.hpp"
#include "ctcs/nlp/ipopt_lock.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpSolveStatistics.hpp>
#include <coin/IpTNLP.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/centroidal-derivatives.hpp>
#include <pinocchio/algorithm/centroidal.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/urdf.hpp>

namespace ctcs::mpc {

namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
using Matrix34d = Eigen::Matrix<double, 3, 4>;
using Clock = std::chrono::steady_clock;
using Ipopt::Index;
using Ipopt::Number;

constexpr double kInf = 2e19;  // beyond Ipopt's infinity (nlp_{lower,upper}_bound_inf = ±1e19)
constexpr int kPoints = 6;     // 4 feet, plate contact, end effector
constexpr int kPlate = 4;
constexpr int kEe = 5;

// Stage layout: [β_feet (4 × 4) | β_plate (4) | w (6) | Δ_{k+1} (25)].
constexpr int kB = 0, kBp = 16, kW = 20, kD = 26, kStage = 51, kNf = 26;
// Row layout per stage.
constexpr int kRCen = 0, kRTor = 6, kRFeet = 25, kRPlate = 37, kRNormal = 40, kRows = 45;
// Local columns of a stage's Jacobian block: [Δ_{k−1} | Δ_k | β w (stage k) | Δ_{k+1}].
constexpr int kCDkm1 = 0, kCDk = 25, kCF = 50, kCDk1 = 76, kLocalCols = 101;

Matrix3d skew(const Vector3d& a) {
  Matrix3d S;
  S << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
  return S;
}

void require(bool ok, const std::string& msg) {
  if (!ok) throw std::invalid_argument(msg);
}

// ∂/∂q (J_pᵀ (f, m)) for a world-fixed wrench (f, m) applied at the world point p of a body
// supported by `parent`; added to dtau (nv, nv) with sign `sign`. Uses data.J (WORLD) from
// computeJointJacobians. Column S_c (world twist at the origin) moves with every joint j
// above or at c as dS_c/dq_j = S_j ×_m S_c; the point moves as dp/dq_j = v_j + ω_j × p.
void add_wrench_derivative(const pinocchio::Model& model, const pinocchio::Data& d,
                           pinocchio::JointIndex parent, const Vector3d& p, const Vector3d& f,
                           const Vector3d& m, double sign, MatrixXd& dtau) {
  const Vector3d n = p.cross(f) + m;  // moment about the world origin
  const auto& chain = model.supports[parent];
  for (std::size_t ic = 1; ic < chain.size(); ++ic) {
    const int c0 = model.idx_vs[chain[ic]], nc = model.nvs[chain[ic]];
    for (int c = c0; c < c0 + nc; ++c) {
      const Vector3d vc = d.J.col(c).head<3>(), wc = d.J.col(c).tail<3>();
      for (std::size_t ij = 1; ij < chain.size(); ++ij) {
        const int j0 = model.idx_vs[chain[ij]], nj = model.nvs[chain[ij]];
        for (int j = j0; j < j0 + nj; ++j) {
          const Vector3d vj = d.J.col(j).head<3>(), wj = d.J.col(j).tail<3>();
          double val = wc.dot((vj + wj.cross(p)).cross(f));
          if (ij <= ic) val += (wj.cross(vc) + vj.cross(wc)).dot(f) + wj.cross(wc).dot(n);
          dtau(c, j) += sign * val;
        }
      }
    }
  }
}

// Everything the stage functions need about one knot.
struct Knot {
  VectorXd q, v;                   // (nq,), (nv,)
  Eigen::Matrix<double, 6, 6> B;   // base block of dIntegrate(q_obs, Δ_k, ARG1)
  MatrixXd Dv_prev, Dv_cur;        // (nv, nv) ∂v_k/∂Δ_{k−1}, ∂v_k/∂Δ_k
  std::array<Vector3d, kPoints> p;
  std::array<MatrixXd, kPoints> J;  // (6, nv) LOCAL_WORLD_ALIGNED; chained to ∂/∂Δ_k after derivs
  Vector3d com;
  MatrixXd Jcom;                   // (3, nv) ∂c/∂Δ_k
  Vector6d h;                      // centroidal momentum at the COM [N·s, N·m·s]
  MatrixXd dh_cur, dh_prev;        // (6, nv) ∂h_k/∂Δ_k, ∂h_k/∂Δ_{k−1}
  VectorXd u;                      // (19,) quasi-static joint torques with the stage forces
  MatrixXd du;                     // (nv, nv) ∂(g − Σ Jᵀ F)/∂Δ_k (joint rows used)
  std::array<Vector3d, kPoints> F;  // stage forces at the points (world) [N]
  Vector3d Me;                      // EE moment [N·m]
};

const char* solver_return_name(Ipopt::SolverReturn r) {
  switch (r) {
    case Ipopt::SUCCESS: return "success";
    case Ipopt::MAXITER_EXCEEDED: return "maxiter_exceeded";
    case Ipopt::CPUTIME_EXCEEDED: return "cputime_exceeded";
    case Ipopt::STOP_AT_TINY_STEP: return "stop_at_tiny_step";
    case Ipopt::STOP_AT_ACCEPTABLE_POINT: return "stop_at_acceptable_point";
    case Ipopt::LOCAL_INFEASIBILITY: return "local_infeasibility";
    case Ipopt::USER_REQUESTED_STOP: return "user_requested_stop";
    case Ipopt::FEASIBLE_POINT_FOUND: return "feasible_point_found";
    case Ipopt::DIVERGING_ITERATES: return "diverging_iterates";
    case Ipopt::RESTORATION_FAILURE: return "restoration_failure";
    case Ipopt::ERROR_IN_STEP_COMPUTATION: return "error_in_step_computation";
    case Ipopt::INVALID_NUMBER_DETECTED: return "invalid_number_detected";
    case Ipopt::TOO_FEW_DEGREES_OF_FREEDOM: return "too_few_degrees_of_freedom";
    case Ipopt::INVALID_OPTION: return "invalid_option";
    case Ipopt::OUT_OF_MEMORY: return "out_of_memory";
    case Ipopt::INTERNAL_ERROR: return "internal_error";
    default: return "unassigned";
  }
}

}  // namespace

// ================================================================================================
struct Mpc::Impl {
  pinocchio::Model model;
  std::vector<pinocchio::Data> datas;
  MpcSettings s;
  int N = 0, nq = 0, nv = 0, n = 0, m = 0;
  double mass = 0.0;
  std::array<pinocchio::FrameIndex, kPoints> fid{};
  std::array<pinocchio::JointIndex, kPoints> parent{};
  VectorXd u_max, q_lo, q_hi;  // (19,) each
  Matrix34d G_foot;            // foot pyramid generators (columns), flat ground
  Matrix34d G_plate;           // plate generators (sticking: pyramid; sliding: column 0)

  // Inputs.
  bool has_obs = false, has_ref = false;
  double t_obs = 0.0;
  VectorXd q_obs, v_obs;
  Reference ref;
  Matrix3d Rs = Matrix3d::Identity();  // surface frame columns (t1, t2, n)
  double gap_rho = 1.0;                // plate normal row: d_{k+1} = ρ d_k (1: hold the distance)

  // Per solve.
  std::vector<StanceMask> stance;  // N + 1
  std::vector<VectorXd> dref;      // N + 1: Δ_ref,k
  std::vector<Vector3d> pe_ref;    // N + 1
  std::vector<VectorXd> beta_ref;  // N: force-regularisation targets (β_feet, β_plate) (20,)
  // Static min-norm generator weights at q_ref per stance mask (bit i = foot i in stance).
  std::array<VectorXd, 16> beta_static;
  std::array<bool, 16> beta_static_ok{};
  VectorXd xl, xu, gl, gu, x0, lam0, zl0, zu0;
  bool warm = false;

  // Evaluation caches.
  std::vector<Knot> knots;
  std::vector<VectorXd> row_g;   // N × (kRows,)
  std::vector<MatrixXd> row_J;   // N × (kRows, kLocalCols)
  std::vector<std::array<int, 2>> jac_idx;  // (global row, global col)
  std::vector<std::array<int, 3>> jac_src;  // (stage, local row, local col)
  std::vector<std::array<int, 2>> hess_idx;
  std::vector<std::array<int, 4>> hess_src;  // (kind, stage, i, j): 0 diag force, 1 ΔΔ, 2 Δ_{s+1}Δ_s
  std::vector<VectorXd> H_force;   // N × (kNf,)
  std::vector<MatrixXd> H_dd;      // N × (nv, nv): Δ_{s+1} with itself
  std::vector<MatrixXd> H_off;     // N × (nv, nv): Δ_{s+1} (rows) with Δ_s (cols)
  VectorXd grad;
  double obj = 0.0;
  bool vals_ok = false, derivs_ok = false;

  // Results.
  Plan plan;
  VectorXd x_prev, lam_prev, zl_prev, zu_prev;  // warm start: last accepted or deadline-stopped iterate
  MatrixXd q_prev;                              // (N+1, nq) its configurations
  double t_prev = 0.0;
  bool prev_ok = false;
  int n_solves = 0, n_missed = 0, n_failed = 0;
  std::string last_solver_status = "none";
  int n_cold_retries = 0;
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app;

  Impl(const std::string& urdf, const MpcSettings& settings);
  void validate_settings() const;
  void set_support_frame();
  const VectorXd& static_betas(const StanceMask& st);
  void build_structure();
  void prepare();
  void cold_start();
  void warm_start();
  void evaluate(const VectorXd& x, bool derivs);
  void eval_knot(int k, const VectorXd& x, bool derivs);
  void eval_stage(int k, bool derivs);
  void eval_cost(const VectorXd& x, bool derivs);
  void jacobian_values(double* values) const;
  void hessian_values(double sigma, double* values) const;
  double violation(const VectorXd& x);
  Plan make_plan(const VectorXd& x);
  Plan hold_plan() const;
  void store_warm(const VectorXd& x, const VectorXd& lam, const VectorXd& zl, const VectorXd& zu) {
    x_prev = x;
    lam_prev = lam;
    zl_prev = zl;
    zu_prev = zu;
    q_prev.resize(N + 1, nq);
    q_prev.row(0) = q_obs.transpose();
    for (int k = 1; k <= N; ++k)
      q_prev.row(k) = pinocchio::integrate(model, q_obs, VectorXd(x.segment(kStage * (k - 1) + kD, nv))).transpose();
    t_prev = t_obs;
    prev_ok = true;
  }
  int col_D(int knot, int i) const { return kStage * (knot - 1) + kD + i; }  // knot ≥ 1
};

namespace {

// ------------------------------------------------------------------------------------------------
class MpcTnlp : public Ipopt::TNLP {
 public:
  explicit MpcTnlp(Mpc::Impl& p) : p_(p), x_(p.n) {}
  void arm(Clock::time_point deadline, bool has_deadline) {
    deadline_ = deadline;
    has_deadline_ = has_deadline;
    stopped_at_deadline = false;
    status = Ipopt::INTERNAL_ERROR;
    x_.resize(p_.n);
  }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = p_.n;
    m = p_.m;
    nnz_jac = static_cast<Index>(p_.jac_idx.size());
    nnz_h = static_cast<Index>(p_.hess_idx.size());
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* xl, Number* xu, Index m, Number* gl, Number* gu) override {
    for (Index i = 0; i < n; ++i) { xl[i] = p_.xl[i]; xu[i] = p_.xu[i]; }
    for (Index j = 0; j < m; ++j) { gl[j] = p_.gl[j]; gu[j] = p_.gu[j]; }
    return true;
  }
  bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* zl, Number* zu,
                          Index m, bool init_lambda, Number* lambda) override {
    if (init_x) for (Index i = 0; i < n; ++i) x[i] = p_.x0[i];
    if (init_z) for (Index i = 0; i < n; ++i) { zl[i] = p_.zl0[i]; zu[i] = p_.zu0[i]; }
    if (init_lambda) for (Index j = 0; j < m; ++j) lambda[j] = p_.lam0[j];
    return true;
  }
  bool eval_f(Index n, const Number* x, bool new_x, Number& f) override {
    values(n, x, new_x);
    f = p_.obj;
    return true;
  }
  bool eval_grad_f(Index n, const Number* x, bool new_x, Number* gf) override {
    derivs(n, x, new_x);
    for (Index i = 0; i < n; ++i) gf[i] = p_.grad[i];
    return true;
  }
  bool eval_g(Index n, const Number* x, bool new_x, Index, Number* g) override {
    values(n, x, new_x);
    for (int k = 0; k < p_.N; ++k)
      for (int r = 0; r < kRows; ++r) g[kRows * k + r] = p_.row_g[k][r];
    return true;
  }
  bool eval_jac_g(Index n, const Number* x, bool new_x, Index, Index, Index* irow, Index* jcol,
                  Number* values) override {
    if (values == nullptr) {
      for (std::size_t e = 0; e < p_.jac_idx.size(); ++e) {
        irow[e] = p_.jac_idx[e][0];
        jcol[e] = p_.jac_idx[e][1];
      }
      return true;
    }
    derivs(n, x, new_x);
    p_.jacobian_values(values);
    return true;
  }
  bool eval_h(Index n, const Number* x, bool new_x, Number sigma, Index, const Number*, bool,
              Index, Index* irow, Index* jcol, Number* values) override {
    if (values == nullptr) {
      for (std::size_t e = 0; e < p_.hess_idx.size(); ++e) {
        irow[e] = p_.hess_idx[e][0];
        jcol[e] = p_.hess_idx[e][1];
      }
      return true;
    }
    derivs(n, x, new_x);
    p_.hessian_values(sigma, values);
    return true;
  }
  bool intermediate_callback(Ipopt::AlgorithmMode, Index, Number, Number, Number, Number, Number,
                             Number, Number, Number, Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    if (has_deadline_ && Clock::now() > deadline_) {
      stopped_at_deadline = true;
      return false;
    }
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn st, Index n, const Number* x, const Number* zl,
                         const Number* zu, Index m, const Number*, const Number* lambda,
                         Number obj, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    status = st;
    x_out = Eigen::Map<const VectorXd>(x, n);
    zl_out = Eigen::Map<const VectorXd>(zl, n);
    zu_out = Eigen::Map<const VectorXd>(zu, n);
    lam_out = Eigen::Map<const VectorXd>(lambda, m);
    objective = obj;
  }

  Ipopt::SolverReturn status = Ipopt::INTERNAL_ERROR;
  VectorXd x_out, zl_out, zu_out, lam_out;
  double objective = 0.0;
  bool stopped_at_deadline = false;

 private:
  void load(Index n, const Number* x) { for (Index i = 0; i < n; ++i) x_[i] = x[i]; }
  void values(Index n, const Number* x, bool new_x) {
    if (new_x || !(p_.vals_ok || p_.derivs_ok)) {
      load(n, x);
      p_.evaluate(x_, false);
    }
  }
  void derivs(Index n, const Number* x, bool new_x) {
    if (new_x || !p_.derivs_ok) {
      load(n, x);
      p_.evaluate(x_, true);
    }
  }

  Mpc::Impl& p_;
  Clock::time_point deadline_{};
  bool has_deadline_ = false;
  VectorXd x_;
};

}  // namespace

// ================================================================================================
Mpc::Impl::Impl(const std::string& urdf, const MpcSettings& settings) : s(settings) {
  validate_settings();
  pinocchio::urdf::buildModel(urdf, pinocchio::JointModelFreeFlyer(), model);
  nq = model.nq;
  nv = model.nv;
  require(nv == 6 + kNumMotors,
          "Mpc: expected a free-flyer model with 19 actuated joints, got nv = " + std::to_string(nv));
  for (const auto& inertia : model.inertias) mass += inertia.mass();
  for (int i = 0; i < kNumFeet; ++i) {
    require(model.existFrame(s.foot_frames[i]), "Mpc: unknown foot frame '" + s.foot_frames[i] + "'");
    fid[i] = model.getFrameId(s.foot_frames[i]);
  }
  require(model.existFrame(s.ee_frame), "Mpc: unknown end-effector frame '" + s.ee_frame + "'");
  fid[kEe] = model.getFrameId(s.ee_frame);
  fid[kPlate] = 0;  // "universe" (no motion, no force) until a support contact is set
  for (int i = 0; i < kPoints; ++i) parent[i] = model.frames[fid[i]].parentJoint;
  u_max = s.torque_limit_fraction * model.upperEffortLimit.tail(kNumMotors);
  q_lo = model.lowerPositionLimit.tail(kNumMotors);
  q_hi = model.upperPositionLimit.tail(kNumMotors);
  require((u_max.array() > 0).all(), "Mpc: every joint needs a positive effort limit in the URDF");
  const double mu = s.mu_ground / std::sqrt(2.0);
  G_foot << mu, mu, -mu, -mu,  //
      mu, -mu, mu, -mu,        //
      1, 1, 1, 1;
  G_plate.setZero();
  N = s.horizon_knots;
  n = kStage * N;
  m = kRows * N;
  datas.assign(N + 1, pinocchio::Data(model));
  knots.resize(N + 1);
  for (auto& kn : knots) {
    kn.q = pinocchio::neutral(model);
    kn.v = VectorXd::Zero(nv);
    kn.B.setIdentity();
    kn.Dv_prev = MatrixXd::Zero(nv, nv);
    kn.Dv_cur = MatrixXd::Zero(nv, nv);
    for (auto& J : kn.J) J = MatrixXd::Zero(6, nv);
    kn.Jcom = MatrixXd::Zero(3, nv);
    kn.dh_cur = MatrixXd::Zero(6, nv);
    kn.dh_prev = MatrixXd::Zero(6, nv);
    kn.u = VectorXd::Zero(kNumMotors);
    kn.du = MatrixXd::Zero(nv, nv);
    for (auto& f : kn.F) f.setZero();
    kn.Me.setZero();
  }
  row_g.assign(N, VectorXd::Zero(kRows));
  row_J.assign(N, MatrixXd::Zero(kRows, kLocalCols));
  H_force.assign(N, VectorXd::Zero(kNf));
  H_dd.assign(N, MatrixXd::Zero(nv, nv));
  H_off.assign(N, MatrixXd::Zero(nv, nv));
  grad = VectorXd::Zero(n);
  stance.assign(N + 1, StanceMask{true, true, true, true});
  dref.assign(N + 1, VectorXd::Zero(nv));
  pe_ref.assign(N + 1, Vector3d::Zero());
  beta_ref.assign(N, VectorXd::Zero(20));
  build_structure();

  app = IpoptApplicationFactory();
  auto opt = app->Options();
  opt->SetStringValue("sb", "yes");
  opt->SetIntegerValue("print_level", s.ipopt_print_level);
  opt->SetNumericValue("tol", s.ipopt_tol);
  opt->SetNumericValue("constr_viol_tol", s.ipopt_constr_viol_tol_N);
  opt->SetNumericValue("acceptable_tol", s.ipopt_acceptable_tol);
  opt->SetNumericValue("acceptable_constr_viol_tol", s.ipopt_acceptable_constr_viol_tol_N);
  opt->SetIntegerValue("acceptable_iter", s.ipopt_acceptable_iter);
  opt->SetIntegerValue("max_iter", s.ipopt_max_iter);
  opt->SetNumericValue("max_cpu_time", 1e6);
  opt->SetStringValue("linear_solver", "mumps");
  opt->SetIntegerValue("mumps_pivot_order", s.ipopt_mumps_pivot_order);
  opt->SetIntegerValue("mumps_scaling", s.ipopt_mumps_scaling ? 77 : 0);
  opt->SetIntegerValue("mumps_permuting_scaling", s.ipopt_mumps_scaling ? 7 : 0);
  opt->SetStringValue("mu_strategy", "monotone");
  if (app->Initialize() != Ipopt::Solve_Succeeded) throw std::runtime_error("Mpc: Ipopt init failed");
}

void Mpc::Impl::validate_settings() const {
  require_configured(s);
  require(s.horizon_knots >= 2 && s.horizon_knots <= 50, "MpcSettings.horizon_knots must be in [2, 50]");
  require(std::isfinite(s.dt_s) && s.dt_s > 0.0 && s.dt_s <= 0.5, "MpcSettings.dt_s must be in (0, 0.5] s");
  const double w[] = {s.w_base_position_per_m2, s.w_base_orientation_per_rad2, s.w_leg_joint_per_rad2,
                      s.w_arm_joint_per_rad2, s.terminal_weight_factor, s.w_com_velocity_per_mps2,
                      s.w_base_angular_velocity_per_radps2, s.w_joint_velocity_per_radps2,
                      s.w_ee_position_per_m2, s.w_ee_force_per_N2, s.w_ee_moment_per_Nm2,
                      s.w_foot_force_per_N2, s.w_support_force_per_N2};
  for (double x : w) require(std::isfinite(x) && x >= 0.0, "MpcSettings: weights must be finite and >= 0");
  require(s.w_leg_joint_per_rad2 > 0 && s.w_arm_joint_per_rad2 > 0 && s.w_base_position_per_m2 > 0 &&
              s.w_base_orientation_per_rad2 > 0 && s.w_foot_force_per_N2 > 0 &&
              s.w_support_force_per_N2 > 0 && s.w_ee_force_per_N2 > 0 && s.w_ee_moment_per_Nm2 > 0,
          "MpcSettings: configuration, force and wrench weights must be > 0");
  require(s.mu_ground > 0 && std::isfinite(s.mu_ground), "MpcSettings.mu_ground must be > 0");
  require(s.foot_force_min_N >= 0 && s.foot_force_min_N < s.foot_force_max_N,
          "MpcSettings: need 0 <= foot_force_min_N < foot_force_max_N");
  require(s.support_force_max_N > 0, "MpcSettings.support_force_max_N must be > 0");
  require(std::isfinite(s.support_force_min_N) && s.support_force_min_N >= 0 &&
              s.support_force_min_N < s.support_force_max_N,
          "MpcSettings.support_force_min_N must be in [0, support_force_max_N)");
  require(std::isfinite(s.support_gap_time_constant_s) && s.support_gap_time_constant_s > 0,
          "MpcSettings.support_gap_time_constant_s must be > 0");
  require(s.ee_wrench_max > 0, "MpcSettings.ee_wrench_max must be > 0");
  require(s.torque_limit_fraction > 0 && s.torque_limit_fraction <= 1.0,
          "MpcSettings.torque_limit_fraction must be in (0, 1]");
  require(s.ipopt_tol > 0 && s.ipopt_constr_viol_tol_N > 0 && s.ipopt_acceptable_tol > 0 &&
              s.ipopt_acceptable_constr_viol_tol_N > 0,
          "MpcSettings: Ipopt tolerances must be > 0");
  require(s.ipopt_max_iter >= 1, "MpcSettings.ipopt_max_iter must be >= 1");
  require(s.ipopt_mu_init_cold > 0 && s.ipopt_mu_init_warm > 0 && s.ipopt_warm_start_push > 0,
          "MpcSettings: mu_init and warm-start push must be > 0");
  require(s.ipopt_mumps_pivot_order >= 0 && s.ipopt_mumps_pivot_order <= 7,
          "MpcSettings.ipopt_mumps_pivot_order must be in [0, 7]");
}

// ------------------------------------------------------------------------------------------------
// Sparsity from the kinematic tree: the same for every stage (stages 0 and 1 lack Δ_{k−1}, Δ_k).
void Mpc::Impl::build_structure() {
  auto in_chain = [&](pinocchio::JointIndex j, int col) {  // does velocity column col move joint j?
    for (std::size_t a = 1; a < model.supports[j].size(); ++a) {
      const auto jj = model.supports[j][a];
      if (col >= model.idx_vs[jj] && col < model.idx_vs[jj] + model.nvs[jj]) return true;
    }
    return false;
  };
  auto joint_of_col = [&](int col) {
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j)
      if (col >= model.idx_vs[j] && col < model.idx_vs[j] + model.nvs[j]) return j;
    return pinocchio::JointIndex(0);
  };
  Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> mask =
      Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic>::Constant(kRows, kLocalCols, false);
  mask.block(kRCen, 0, 6, kLocalCols).setConstant(true);  // centroidal: dense
  // Torques: joint c depends on Δ_j for base j, ancestors and descendants of c, and on the
  // generators of the points that c supports.
  for (int c = 0; c < kNumMotors; ++c) {
    const int vc = 6 + c;
    const auto jc = joint_of_col(vc);
    for (int j = 0; j < nv; ++j)
      if (j < 6 || in_chain(jc, j) || in_chain(joint_of_col(j), vc)) mask(kRTor + c, kCDk + j) = true;
    for (int i = 0; i < kNumFeet; ++i)
      if (in_chain(parent[i], vc)) mask.block(kRTor + c, kCF + kB + 4 * i, 1, 4).setConstant(true);
    if (in_chain(parent[kPlate], vc)) mask.block(kRTor + c, kCF + kBp, 1, 4).setConstant(true);
    if (in_chain(parent[kEe], vc)) mask.block(kRTor + c, kCF + kW, 1, 6).setConstant(true);
  }
  for (int i = 0; i <= kNumFeet; ++i) {  // feet, then the plate
    const int r0 = i < kNumFeet ? kRFeet + 3 * i : kRPlate;
    for (int j = 0; j < nv; ++j)
      if (in_chain(parent[i], j))
        for (int r = 0; r < 3; ++r) { mask(r0 + r, kCDk + j) = true; mask(r0 + r, kCDk1 + j) = true; }
    mask.block(kRNormal + i, kCF + (i < kNumFeet ? kB + 4 * i : kBp), 1, 4).setConstant(true);
  }
  jac_idx.clear();
  jac_src.clear();
  for (int k = 0; k < N; ++k)
    for (int r = 0; r < kRows; ++r)
      for (int c = 0; c < kLocalCols; ++c) {
        if (!mask(r, c)) continue;
        int col;
        if (c < kCDk) {
          if (k < 2) continue;
          col = col_D(k - 1, c - kCDkm1);
        } else if (c < kCF) {
          if (k < 1) continue;
          col = col_D(k, c - kCDk);
        } else if (c < kCDk1) {
          col = kStage * k + (c - kCF);
        } else {
          col = col_D(k + 1, c - kCDk1);
        }
        jac_idx.push_back({kRows * k + r, col});
        jac_src.push_back({k, r, c});
      }
  // Hessian, lower triangle: force diagonal; Δ_{s+1} dense with itself and with Δ_s.
  hess_idx.clear();
  hess_src.clear();
  for (int st = 0; st < N; ++st) {
    for (int i = 0; i < kNf; ++i) {
      hess_idx.push_back({kStage * st + i, kStage * st + i});
      hess_src.push_back({0, st, i, i});
    }
    if (st >= 1)
      for (int i = 0; i < nv; ++i)
        for (int j = 0; j < nv; ++j) {
          hess_idx.push_back({col_D(st + 1, i), col_D(st, j)});
          hess_src.push_back({2, st, i, j});
        }
    for (int i = 0; i < nv; ++i)
      for (int j = 0; j <= i; ++j) {
        hess_idx.push_back({col_D(st + 1, i), col_D(st + 1, j)});
        hess_src.push_back({1, st, i, j});
      }
  }
}

void Mpc::Impl::set_support_frame() {
  const SupportContact& sc = ref.support;
  G_plate.setZero();
  Rs.setIdentity();
  gap_rho = 1.0;
  fid[kPlate] = 0;
  parent[kPlate] = 0;
  if (sc.mode == SupportMode::kNone) return;
  fid[kPlate] = model.getFrameId(sc.frame);
  parent[kPlate] = model.frames[fid[kPlate]].parentJoint;
  gap_rho = sc.point_m.allFinite() ? std::exp(-s.dt_s / s.support_gap_time_constant_s) : 1.0;
  const Vector3d nrm = sc.normal.normalized();
  Vector3d t1 = nrm.unitOrthogonal();
  if (sc.mode == SupportMode::kSliding)
    t1 = (ref.base_velocity_mps - nrm.dot(ref.base_velocity_mps) * nrm).normalized();
  Rs.col(0) = t1;
  Rs.col(1) = nrm.cross(t1);
  Rs.col(2) = nrm;
  if (sc.mode == SupportMode::kSliding) {
    G_plate.col(0) = nrm - sc.mu_kinetic * t1;  // kinetic friction opposes the sliding direction
  } else {
    const double ms = sc.mu_static / std::sqrt(2.0);
    const Vector3d t2 = Rs.col(1);
    G_plate.col(0) = nrm + ms * (t1 + t2);
    G_plate.col(1) = nrm + ms * (t1 - t2);
    G_plate.col(2) = nrm + ms * (-t1 + t2);
    G_plate.col(3) = nrm + ms * (-t1 - t2);
  }
}

// Regularisation target of the generator weights: the minimum-norm β (feet in stance and the
// plate generators) that holds the reference posture q_ref statically against gravity and
// w_e^d. Regularising toward it (not toward zero) removes any incentive to shed load at the
// end of the horizon or to move the body only to even out the foot loads.
const VectorXd& Mpc::Impl::static_betas(const StanceMask& st) {
  const int key = st[0] | (st[1] << 1) | (st[2] << 2) | (st[3] << 3);
  if (beta_static_ok[key]) return beta_static[key];
  pinocchio::Data& d = datas[0];
  pinocchio::forwardKinematics(model, d, ref.q_ref);
  const Vector3d c = pinocchio::centerOfMass(model, d, ref.q_ref, false);
  Eigen::Matrix<double, 6, 20> A = Eigen::Matrix<double, 6, 20>::Zero();
  for (int i = 0; i < kNumFeet + 1; ++i) {
    if (i < kNumFeet && !st[i]) continue;
    const Matrix34d& G = i < kNumFeet ? G_foot : G_plate;
    const Vector3d r = pinocchio::updateFramePlacement(model, d, fid[i < kNumFeet ? i : kPlate]).translation() - c;
    A.block<3, 4>(0, 4 * i) = G;
    A.block<3, 4>(3, 4 * i) = skew(r) * G;
  }
  const Vector3d re = pinocchio::updateFramePlacement(model, d, fid[kEe]).translation() - c;
  Vector6d b;
  b.head<3>() = -mass * model.gravity.linear() - ref.ee_wrench.head<3>();
  b.tail<3>() = -re.cross(ref.ee_wrench.head<3>()) - ref.ee_wrench.tail<3>();
  // Damped minimum-norm solution (a two-foot stance cannot hold every moment statically).
  const Eigen::Matrix<double, 6, 6> AAt = A * A.transpose();
  const double eps = 1e-6 * std::max(AAt.trace(), 1.0);
  beta_static[key] = A.transpose() * (AAt + eps * Eigen::Matrix<double, 6, 6>::Identity()).ldlt().solve(b);
  beta_static_ok[key] = true;
  return beta_static[key];
}

// ------------------------------------------------------------------------------------------------
// Per-solve data: schedule, references, bounds.
void Mpc::Impl::prepare() {
  const double dt = s.dt_s;
  for (int k = 0; k <= N; ++k) {
    stance[k] = ref.gait.stance(t_obs + k * dt);
    const double t = t_obs + k * dt;
    VectorXd qr = ref.q_ref;
    qr.head<3>() = ref.base_position_at(t);
    dref[k] = pinocchio::difference(model, q_obs, qr);
    pe_ref[k] = ref.ee_position_at(t);
  }
  for (int k = 0; k < N; ++k) beta_ref[k] = static_betas(stance[k]);
  xl = VectorXd::Constant(n, -kInf);
  xu = VectorXd::Constant(n, kInf);
  gl = VectorXd::Zero(m);
  gu = VectorXd::Zero(m);
  const SupportMode mode = ref.support.mode;
  for (int k = 0; k < N; ++k) {
    const int b = kStage * k, r0 = kRows * k;
    // Generators: β ≥ 0 (the pyramid); the normal force Σβ of a stance foot in [f_min, f_max]
    // is its row (swing feet: β = 0, the row free).
    for (int i = 0; i < kNumFeet; ++i) {
      const int c = b + kB + 4 * i;
      xl.segment<4>(c).setZero();
      xu.segment<4>(c).setConstant(stance[k][i] ? s.foot_force_max_N : 0.0);
      gl[r0 + kRNormal + i] = stance[k][i] ? s.foot_force_min_N : -kInf;
      gu[r0 + kRNormal + i] = stance[k][i] ? s.foot_force_max_N : kInf;
    }
    xl.segment<4>(b + kBp).setZero();
    xu.segment<4>(b + kBp).setZero();
    gl[r0 + kRNormal + kNumFeet] = -kInf;
    gu[r0 + kRNormal + kNumFeet] = kInf;
    // The support normal force is λ_n = Σ β^c (sticking: every edge has unit normal part) or β^c_0
    // (sliding): in [support_force_min_N, support_force_max_N] (a plan always leans). Sticking:
    // each generator ≥ support_force_min_N / 4, so the least lean is purely normal and friction
    // is planned only on the normal force above it, |λ_t| ≤ μ_s'(λ_n − support_force_min_N)/√2
    // per axis (the plate's force is realised only through the lean); the cap is the row.
    if (mode == SupportMode::kSticking) {
      xl.segment<4>(b + kBp).setConstant(0.25 * s.support_force_min_N);
      xu.segment<4>(b + kBp).setConstant(s.support_force_max_N);
      gu[r0 + kRNormal + kNumFeet] = s.support_force_max_N;
    }
    if (mode == SupportMode::kSliding) {
      xl[b + kBp] = s.support_force_min_N;
      xu[b + kBp] = s.support_force_max_N;
    }
    xl.segment<6>(b + kW).setConstant(-s.ee_wrench_max);
    xu.segment<6>(b + kW).setConstant(s.ee_wrench_max);
    for (int j = 0; j < kNumMotors; ++j) {  // joint limits, widened to contain the observation
      const double qo = q_obs[7 + j];
      xl[b + kD + 6 + j] = std::min(q_lo[j], qo) - qo;
      xu[b + kD + 6 + j] = std::max(q_hi[j], qo) - qo;
    }
    gl.segment(r0 + kRTor, kNumMotors).setConstant(-1.0);
    gu.segment(r0 + kRTor, kNumMotors).setConstant(1.0);
    for (int i = 0; i < kNumFeet; ++i) {
      const int rr = r0 + kRFeet + 3 * i;
      if (stance[k + 1][i] && !stance[k][i]) {  // touchdown: height only
        gl.segment<2>(rr).setConstant(-kInf);
        gu.segment<2>(rr).setConstant(kInf);
      } else if (!stance[k + 1][i]) {           // swing: above the ground
        gl.segment<2>(rr).setConstant(-kInf);
        gu.segment<3>(rr).setConstant(kInf);
      }
    }
    if (mode == SupportMode::kNone) {
      gl.segment<3>(r0 + kRPlate).setConstant(-kInf);
      gu.segment<3>(r0 + kRPlate).setConstant(kInf);
    } else if (mode == SupportMode::kSliding) {  // normal row only
      gl.segment<2>(r0 + kRPlate).setConstant(-kInf);
      gu.segment<2>(r0 + kRPlate).setConstant(kInf);
    }
  }
}

void Mpc::Impl::cold_start() {
  x0 = VectorXd::Zero(n);
  for (int k = 0; k < N; ++k) {
    const int b = kStage * k;
    x0.segment<20>(b + kB) = beta_ref[k];  // static split at q_ref, clamped to the bounds below
    x0.segment<6>(b + kW) = ref.ee_wrench;
  }
  for (int i = 0; i < n; ++i) x0[i] = std::min(std::max(x0[i], xl[i]), xu[i]);
  lam0 = VectorXd::Zero(m);
  zl0 = VectorXd::Zero(n);
  zu0 = VectorXd::Zero(n);
  warm = false;
}

// Shift the previous solution by the elapsed number of knots and re-express its
// configurations relative to the new observation.
void Mpc::Impl::warm_start() {
  const int shift = std::max(0, static_cast<int>(std::lround((t_obs - t_prev) / s.dt_s)));
  x0 = VectorXd::Zero(n);
  lam0 = VectorXd::Zero(m);
  zl0 = VectorXd::Zero(n);
  zu0 = VectorXd::Zero(n);
  for (int k = 0; k < N; ++k) {
    const int ko = std::min(k + shift, N - 1);
    const int b = kStage * k, bo = kStage * ko;
    x0.segment(b, kNf) = x_prev.segment(bo, kNf);
    for (int i = 0; i < kNumFeet; ++i) {
      auto beta = x0.segment<4>(b + kB + 4 * i);
      if (stance[k][i] && beta.sum() < s.foot_force_min_N) beta = beta_ref[k].segment<4>(4 * i);
    }
    const VectorXd qk = q_prev.row(std::min(ko + 1, N)).transpose();
    x0.segment(b + kD, nv) = pinocchio::difference(model, q_obs, qk);
    lam0.segment(kRows * k, kRows) = lam_prev.segment(kRows * ko, kRows);
    zl0.segment(b, kStage) = zl_prev.segment(bo, kStage);
    zu0.segment(b, kStage) = zu_prev.segment(bo, kStage);
  }
  for (int i = 0; i < n; ++i) x0[i] = std::min(std::max(x0[i], xl[i]), xu[i]);
  warm = true;
}

// ------------------------------------------------------------------------------------------------
void Mpc::Impl::eval_knot(int k, const VectorXd& x, bool derivs) {
  Knot& kn = knots[k];
  pinocchio::Data& d = datas[k];
  const double dt = s.dt_s;
  if (k > 0) {
    const VectorXd dk = x.segment(kStage * (k - 1) + kD, nv);
    kn.q = pinocchio::integrate(model, q_obs, dk);
    kn.v = pinocchio::difference(model, knots[k - 1].q, kn.q) / dt;
    if (derivs) {
      // Pinocchio writes only the per-joint diagonal blocks: start from zero.
      MatrixXd Jm = MatrixXd::Zero(nv, nv);
      pinocchio::dIntegrate(model, q_obs, dk, Jm, pinocchio::ARG1);
      kn.B = Jm.topLeftCorner<6, 6>();
      Jm.setZero();
      pinocchio::dDifference(model, knots[k - 1].q, kn.q, Jm, pinocchio::ARG0);
      kn.Dv_prev = Jm / dt;
      kn.Dv_prev.topLeftCorner<6, 6>() *= knots[k - 1].B;  // knot 0: B = I
      Jm.setZero();
      pinocchio::dDifference(model, knots[k - 1].q, kn.q, Jm, pinocchio::ARG1);
      kn.Dv_cur = Jm / dt;
      kn.Dv_cur.topLeftCorner<6, 6>() = (kn.Dv_cur.topLeftCorner<6, 6>() * kn.B).eval();
    }
  } else {
    kn.q = q_obs;
    kn.v = v_obs;
    kn.B.setIdentity();
  }
  auto chain = [&](MatrixXd& M) { M.leftCols<6>() = (M.leftCols<6>() * kn.B).eval(); };

  pinocchio::computeJointJacobians(model, d, kn.q);
  for (int i = 0; i < kPoints; ++i) {
    kn.J[i].setZero();
    pinocchio::getFrameJacobian(model, d, fid[i], pinocchio::LOCAL_WORLD_ALIGNED, kn.J[i]);
    kn.p[i] = d.oMf[fid[i]].translation();
  }
  // Quasi-static torques with the stage forces (knots 0 … N−1).
  const bool has_forces = k < N;
  if (has_forces) {
    const int b = kStage * k;
    for (int i = 0; i < kNumFeet; ++i) kn.F[i] = G_foot * x.segment<4>(b + kB + 4 * i);
    kn.F[kPlate] = G_plate * x.segment<4>(b + kBp);
    kn.F[kEe] = x.segment<3>(b + kW);
    kn.Me = x.segment<3>(b + kW + 3);
    if (derivs && k > 0) {
      kn.du.setZero();
      for (int i = 0; i < kPoints; ++i)
        add_wrench_derivative(model, d, parent[i], kn.p[i], kn.F[i], i == kEe ? kn.Me : Vector3d::Zero(),
                              -1.0, kn.du);
    }
  }
  pinocchio::jacobianCenterOfMass(model, d, false);
  kn.com = d.com[0];
  kn.Jcom = d.Jcom;
  const VectorXd& g = pinocchio::computeGeneralizedGravity(model, d, kn.q);
  if (has_forces) {
    VectorXd tau = g;
    for (int i = 0; i < kPoints; ++i) tau.noalias() -= kn.J[i].topRows<3>().transpose() * kn.F[i];
    tau.noalias() -= kn.J[kEe].bottomRows<3>().transpose() * kn.Me;
    kn.u = tau.tail(kNumMotors);
  }
  if (derivs && k > 0) {
    if (has_forces) {
      MatrixXd dg = MatrixXd::Zero(nv, nv);
      pinocchio::computeGeneralizedGravityDerivatives(model, d, kn.q, dg);
      kn.du += dg;
      chain(kn.du);
    }
    MatrixXd dh(6, nv), dhd_dq(6, nv), dhd_dv(6, nv), Ag(6, nv);
    pinocchio::computeCentroidalDynamicsDerivatives(model, d, kn.q, kn.v, VectorXd::Zero(nv), dh,
                                                     dhd_dq, dhd_dv, Ag);
    kn.h = d.hg.toVector();
    chain(dh);
    kn.dh_cur = dh + Ag * kn.Dv_cur;
    kn.dh_prev = Ag * kn.Dv_prev;
    for (int i = 0; i < kPoints; ++i) chain(kn.J[i]);
    chain(kn.Jcom);
  } else {
    pinocchio::computeCentroidalMomentum(model, d, kn.q, kn.v);
    kn.h = d.hg.toVector();
  }
}

void Mpc::Impl::eval_stage(int k, bool derivs) {
  const Knot& a = knots[k];
  const Knot& b = knots[k + 1];
  const double dt = s.dt_s;
  VectorXd& g = row_g[k];
  MatrixXd& J = row_J[k];
  if (derivs) J.setZero();
  const Matrix34d* G[kPoints] = {&G_foot, &G_foot, &G_foot, &G_foot, &G_plate, nullptr};
  const int bcol[kPoints] = {kB, kB + 4, kB + 8, kB + 12, kBp, kW};

  // Centroidal momentum: (h_{k+1} − h_k)/dt − W_k, W_k = Σ F + m g; Σ (p − c) × F + M_e.
  Vector3d flin = model.gravity.linear() * mass, fang = a.Me;
  for (int i = 0; i < kPoints; ++i) {
    flin += a.F[i];
    fang += (a.p[i] - a.com).cross(a.F[i]);
  }
  g.segment<6>(kRCen) = (b.h - a.h) / dt;
  g.segment<3>(kRCen) -= flin;
  g.segment<3>(kRCen + 3) -= fang;
  if (derivs) {
    J.block(kRCen, kCDk1, 6, nv) = b.dh_cur / dt;
    J.block(kRCen, kCDk, 6, nv) = b.dh_prev / dt;
    if (k > 0) {
      J.block(kRCen, kCDk, 6, nv) -= a.dh_cur / dt;
      for (int i = 0; i < kPoints; ++i)
        J.block(kRCen + 3, kCDk, 3, nv) += skew(a.F[i]) * (a.J[i].topRows<3>() - a.Jcom);
    }
    if (k > 1) J.block(kRCen, kCDkm1, 6, nv) = -a.dh_prev / dt;
    for (int i = 0; i < kPoints; ++i) {
      const Matrix3d Sr = skew(a.p[i] - a.com);
      if (G[i]) {
        J.block<3, 4>(kRCen, kCF + bcol[i]) = -*G[i];
        J.block<3, 4>(kRCen + 3, kCF + bcol[i]) = -Sr * *G[i];
      } else {
        J.block<3, 3>(kRCen, kCF + kW) = -Matrix3d::Identity();
        J.block<3, 3>(kRCen + 3, kCF + kW) = -Sr;
      }
    }
    J.block<3, 3>(kRCen + 3, kCF + kW + 3) = -Matrix3d::Identity();
  }

  // Quasi-static joint torques, scaled by their limits.
  g.segment(kRTor, kNumMotors) = a.u.cwiseQuotient(u_max);
  if (derivs) {
    const auto S = u_max.cwiseInverse().asDiagonal();
    if (k > 0) J.block(kRTor, kCDk, kNumMotors, nv) = S * a.du.bottomRows(kNumMotors);
    for (int i = 0; i < kPoints; ++i) {
      const MatrixXd JtT = a.J[i].topRows<3>().rightCols(kNumMotors).transpose();  // (19, 3)
      if (G[i]) J.block(kRTor, kCF + bcol[i], kNumMotors, 4) = -(S * (JtT * *G[i]));
      else J.block(kRTor, kCF + kW, kNumMotors, 3) = -(S * JtT);
    }
    J.block(kRTor, kCF + kW + 3, kNumMotors, 3) =
        -(S * a.J[kEe].bottomRows<3>().rightCols(kNumMotors).transpose());
  }

  // Feet: p(q_{k+1}) − p(q_k) while in stance, else p(q_{k+1}) − z_g e_z (height rows).
  for (int i = 0; i < kNumFeet; ++i) {
    const bool hold = stance[k][i] && stance[k + 1][i];
    const int r = kRFeet + 3 * i;
    g.segment<3>(r) = hold ? Vector3d(b.p[i] - a.p[i]) : Vector3d(b.p[i] - Vector3d(0, 0, s.foot_ground_height_m));
    if (derivs) {
      J.block(r, kCDk1, 3, nv) = b.J[i].topRows<3>();
      if (hold && k > 0) J.block(r, kCDk, 3, nv) = -a.J[i].topRows<3>();
    }
  }
  // Plate: R_sᵀ (p_c(q_{k+1}) − p_c(q_k)) (rows t1, t2, n). With a known plane point p_Π the
  // normal row is d_{k+1} − ρ d_k, d = n·(p_c − p_Π), ρ = exp(−dt/τ_gap): the distance to the
  // plane decays (a plate that lost contact is brought back; ρ = 1 without a plane point).
  g.segment<3>(kRPlate) = Rs.transpose() * (b.p[kPlate] - a.p[kPlate]);
  if (gap_rho < 1.0) {
    const Vector3d& nrm = Rs.col(2);
    const Vector3d& pp = ref.support.point_m;
    g[kRPlate + 2] = nrm.dot(b.p[kPlate] - pp) - gap_rho * nrm.dot(a.p[kPlate] - pp);
  }
  if (derivs) {
    J.block(kRPlate, kCDk1, 3, nv) = Rs.transpose() * b.J[kPlate].topRows<3>();
    if (k > 0) {
      J.block(kRPlate, kCDk, 3, nv) = -Rs.transpose() * a.J[kPlate].topRows<3>();
      J.block(kRPlate + 2, kCDk, 1, nv) *= gap_rho;
    }
  }
  // Normal forces (linear in β): e_z·F of each foot, n·F of the plate.
  for (int i = 0; i <= kNumFeet; ++i) {
    const Vector3d nrm = i < kNumFeet ? Vector3d::UnitZ() : Vector3d(Rs.col(2));
    g[kRNormal + i] = nrm.dot(a.F[i]);
    if (derivs) J.block<1, 4>(kRNormal + i, kCF + bcol[i]) = nrm.transpose() * *G[i];
  }
}

void Mpc::Impl::eval_cost(const VectorXd& x, bool derivs) {
  obj = 0.0;
  if (derivs) {
    grad.setZero();
    for (int st = 0; st < N; ++st) { H_force[st].setZero(); H_dd[st].setZero(); H_off[st].setZero(); }
  }
  VectorXd wq(nv);
  wq.segment<3>(0).setConstant(s.w_base_position_per_m2);
  wq.segment<3>(3).setConstant(s.w_base_orientation_per_rad2);
  wq.segment<12>(6).setConstant(s.w_leg_joint_per_rad2);
  wq.segment<7>(18).setConstant(s.w_arm_joint_per_rad2);
  const Vector3d& vd = ref.base_velocity_mps;
  const Vector6d& wd = ref.ee_wrench;
  // Velocity-type residual weights: COM velocity (3), base angular velocity (3), joints (19).
  VectorXd wv(25);
  wv.head<3>().setConstant(s.w_com_velocity_per_mps2);
  wv.segment<3>(3).setConstant(s.w_base_angular_velocity_per_radps2);
  wv.tail(kNumMotors).setConstant(s.w_joint_velocity_per_radps2);
  MatrixXd Jr(25, 2 * nv);  // residual Jacobian over [Δ_{k−1}, Δ_k]
  for (int k = 1; k <= N; ++k) {
    const int st = k - 1, b = kStage * st;
    const Knot& kn = knots[k];
    const double fac = (k == N) ? s.terminal_weight_factor : 1.0;
    // Configuration.
    const VectorXd e = x.segment(b + kD, nv) - dref[k];
    obj += 0.5 * fac * e.dot(wq.cwiseProduct(e));
    // Velocities: r = (h_lin/m − v_d, ω_base, q̇).
    VectorXd rv(25);
    rv.head<3>() = kn.h.head<3>() / mass - vd;
    rv.segment<3>(3) = kn.v.segment<3>(3);
    rv.tail(kNumMotors) = kn.v.tail(kNumMotors);
    obj += 0.5 * rv.dot(wv.cwiseProduct(rv));
    // EE position.
    const Vector3d ee = kn.p[kEe] - pe_ref[k];
    obj += 0.5 * s.w_ee_position_per_m2 * ee.squaredNorm();
    // Wrench tracking and force regularisation (stage st).
    const Vector3d ef = x.segment<3>(b + kW) - wd.head<3>();
    const Vector3d em = x.segment<3>(b + kW + 3) - wd.tail<3>();
    obj += 0.5 * s.w_ee_force_per_N2 * ef.squaredNorm() + 0.5 * s.w_ee_moment_per_Nm2 * em.squaredNorm();
    const VectorXd eb = x.segment<20>(b + kB) - beta_ref[st];
    obj += 0.5 * s.w_foot_force_per_N2 * eb.head<16>().squaredNorm();
    obj += 0.5 * s.w_support_force_per_N2 * eb.tail<4>().squaredNorm();
    if (!derivs) continue;
    // Gradients and Gauss–Newton Hessian blocks.
    grad.segment<16>(b + kB) = s.w_foot_force_per_N2 * eb.head<16>();
    grad.segment<4>(b + kBp) = s.w_support_force_per_N2 * eb.tail<4>();
    grad.segment<3>(b + kW) = s.w_ee_force_per_N2 * ef;
    grad.segment<3>(b + kW + 3) = s.w_ee_moment_per_Nm2 * em;
    H_force[st].head<16>().setConstant(s.w_foot_force_per_N2);
    H_force[st].segment<4>(kBp).setConstant(s.w_support_force_per_N2);
    H_force[st].segment<3>(kW).setConstant(s.w_ee_force_per_N2);
    H_force[st].segment<3>(kW + 3).setConstant(s.w_ee_moment_per_Nm2);
    grad.segment(b + kD, nv) += fac * wq.cwiseProduct(e);
    H_dd[st].diagonal() += fac * wq;
    Jr.topLeftCorner(3, nv) = kn.dh_prev.topRows<3>() / mass;
    Jr.topRightCorner(3, nv) = kn.dh_cur.topRows<3>() / mass;
    Jr.bottomLeftCorner(22, nv) = kn.Dv_prev.bottomRows(22);
    Jr.bottomRightCorner(22, nv) = kn.Dv_cur.bottomRows(22);
    const VectorXd wr = wv.cwiseProduct(rv);
    grad.segment(b + kD, nv) += Jr.rightCols(nv).transpose() * wr;
    const MatrixXd WJ = wv.asDiagonal() * Jr;
    H_dd[st].noalias() += Jr.rightCols(nv).transpose() * WJ.rightCols(nv);
    if (k >= 2) {
      grad.segment(b - kStage + kD, nv) += Jr.leftCols(nv).transpose() * wr;
      H_off[st].noalias() += Jr.rightCols(nv).transpose() * WJ.leftCols(nv);
      H_dd[st - 1].noalias() += Jr.leftCols(nv).transpose() * WJ.leftCols(nv);
    }
    const auto Je = kn.J[kEe].topRows<3>();
    grad.segment(b + kD, nv) += s.w_ee_position_per_m2 * Je.transpose() * ee;
    H_dd[st].noalias() += s.w_ee_position_per_m2 * Je.transpose() * Je;
  }
}

void Mpc::Impl::evaluate(const VectorXd& x, bool derivs) {
  for (int k = 0; k <= N; ++k) eval_knot(k, x, derivs);
  for (int k = 0; k < N; ++k) eval_stage(k, derivs);
  eval_cost(x, derivs);
  vals_ok = true;
  derivs_ok = derivs;
}

void Mpc::Impl::jacobian_values(double* values) const {
  for (std::size_t e = 0; e < jac_src.size(); ++e) {
    const auto& t = jac_src[e];
    values[e] = row_J[t[0]](t[1], t[2]);
  }
}

void Mpc::Impl::hessian_values(double sigma, double* values) const {
  for (std::size_t e = 0; e < hess_src.size(); ++e) {
    const auto& t = hess_src[e];
    const double h = t[0] == 0 ? H_force[t[1]][t[2]] : t[0] == 1 ? H_dd[t[1]](t[2], t[3]) : H_off[t[1]](t[2], t[3]);
    values[e] = sigma * h;
  }
}

double Mpc::Impl::violation(const VectorXd& x) {
  evaluate(x, false);
  double v = 0.0;
  for (int k = 0; k < N; ++k)
    for (int r = 0; r < kRows; ++r) {
      const double gi = row_g[k][r];
      const int j = kRows * k + r;
      v = std::max({v, gl[j] - gi, gi - gu[j]});
    }
  for (int i = 0; i < n; ++i) v = std::max({v, xl[i] - x[i], x[i] - xu[i]});
  return v;
}

Plan Mpc::Impl::make_plan(const VectorXd& x) {
  Plan p;
  p.constraint_violation = violation(x);  // also evaluates every knot at x
  p.t0_s = t_obs;
  p.dt_s = s.dt_s;
  p.q.resize(N + 1, nq);
  p.v.resize(N + 1, nv);
  p.u.resize(N, kNumMotors);
  p.foot_forces.resize(N, 12);
  p.support_force.resize(N, 3);
  p.ee_wrench.resize(N, 6);
  p.stance.resize(N + 1, kNumFeet);
  for (int k = 0; k <= N; ++k) {
    p.q.row(k) = knots[k].q.transpose();
    p.v.row(k) = knots[k].v.transpose();
    for (int i = 0; i < kNumFeet; ++i) p.stance(k, i) = stance[k][i] ? 1 : 0;
  }
  for (int k = 0; k < N; ++k) {
    p.u.row(k) = knots[k].u.transpose();
    for (int i = 0; i < kNumFeet; ++i) p.foot_forces.block<1, 3>(k, 3 * i) = knots[k].F[i].transpose();
    p.support_force.row(k) = knots[k].F[kPlate].transpose();
    p.ee_wrench.row(k).head<3>() = knots[k].F[kEe].transpose();
    p.ee_wrench.row(k).tail<3>() = knots[k].Me.transpose();
  }
  const double mu_axis = G_foot(0, 0);  // the pyramid's half-width μ_g/√2 per axis
  for (int i = 0; i < kNumFeet; ++i) {
    if (!stance[0][i]) continue;
    const Vector3d& f = knots[0].F[i];
    p.foot_friction_use = std::max(p.foot_friction_use,
                                   std::max(std::abs(f.x()), std::abs(f.y())) / (mu_axis * std::max(f.z(), 1e-9)));
  }
  return p;
}

Plan Mpc::Impl::hold_plan() const {
  Plan p;
  p.status = PlanStatus::kHold;
  p.t0_s = t_obs;
  p.dt_s = s.dt_s;
  p.q = q_obs.transpose().replicate(N + 1, 1);
  p.v = MatrixXd::Zero(N + 1, nv);
  p.u = MatrixXd::Zero(N, kNumMotors);
  p.foot_forces = MatrixXd::Zero(N, 12);
  p.support_force = MatrixXd::Zero(N, 3);
  p.ee_wrench = MatrixXd::Zero(N, 6);
  p.stance = Eigen::MatrixXi::Ones(N + 1, kNumFeet);
  return p;
}

// ================================================================================================
Mpc::Mpc(const std::string& urdf_path, const MpcSettings& settings)
    : impl_(std::make_unique<Impl>(urdf_path, settings)) {}
Mpc::~Mpc() = default;

void Mpc::set_observation(double t_s, const Eigen::VectorXd& q, const Eigen::VectorXd& v) {
  Impl& p = *impl_;
  require(std::isfinite(t_s), "set_observation: t_s must be finite");
  require(q.size() == p.nq, "set_observation: q has size " + std::to_string(q.size()) +
                                ", expected nq = " + std::to_string(p.nq));
  require(v.size() == p.nv, "set_observation: v has size " + std::to_string(v.size()) +
                                ", expected nv = " + std::to_string(p.nv));
  require(q.allFinite(), "set_observation: q contains NaN or inf");
  require(v.allFinite(), "set_observation: v contains NaN or inf");
  const double qn = q.segment<4>(3).norm();
  require(std::abs(qn - 1.0) < 1e-3,
          "set_observation: base quaternion (x y z w) is not unit (norm " + std::to_string(qn) + ")");
  if (p.has_obs && t_s < p.t_obs) p.prev_ok = false;  // time went backwards: start cold
  p.t_obs = t_s;
  p.q_obs = q;
  p.q_obs.segment<4>(3) /= qn;
  p.v_obs = v;
  p.has_obs = true;
  if (p.plan.q.size() == 0) p.plan = p.hold_plan();
}

void Mpc::set_reference(const Reference& r) {
  Impl& p = *impl_;
  require(r.q_ref.size() == p.nq, "set_reference: q_ref has size " + std::to_string(r.q_ref.size()) +
                                      ", expected nq = " + std::to_string(p.nq));
  require(r.q_ref.allFinite(), "set_reference: q_ref contains NaN or inf");
  require(std::abs(r.q_ref.segment<4>(3).norm() - 1.0) < 1e-3, "set_reference: q_ref quaternion is not unit");
  require(std::isfinite(r.t_ref_s), "set_reference: t_ref_s must be finite");
  require(r.base_velocity_mps.allFinite() && r.ee_position_m.allFinite() && r.ee_wrench.allFinite(),
          "set_reference: base_velocity, ee_position and ee_wrench must be finite");
  require(std::isfinite(r.gait.period_s) && r.gait.period_s > 0 && std::isfinite(r.gait.t0_s),
          "set_reference: gait.period_s must be > 0 and t0_s finite");
  const SupportContact& sc = r.support;
  if (sc.mode != SupportMode::kNone) {
    require(p.model.existFrame(sc.frame), "set_reference: unknown support frame '" + sc.frame + "'");
    require(sc.normal.allFinite() && std::abs(sc.normal.norm() - 1.0) < 1e-6,
            "set_reference: support normal must be a unit vector");
    require(std::isfinite(sc.mu_static) && sc.mu_static >= 0 && std::isfinite(sc.mu_kinetic) &&
                sc.mu_kinetic >= 0,
            "set_reference: support friction coefficients must be finite and >= 0");
    if (sc.mode == SupportMode::kSliding) {
      const Eigen::Vector3d vt = r.base_velocity_mps - sc.normal.dot(r.base_velocity_mps) * sc.normal;
      require(vt.norm() > 1e-6, "set_reference: a sliding support needs a base velocity tangent to the surface");
    }
  }
  const bool structure_change = !p.has_ref || sc.mode != p.ref.support.mode || sc.frame != p.ref.support.frame;
  p.ref = r;
  p.ref.q_ref.segment<4>(3).normalize();
  p.set_support_frame();
  p.beta_static_ok.fill(false);
  if (structure_change) {
    p.build_structure();
    p.prev_ok = false;
  }
  p.has_ref = true;
}

Plan Mpc::solve(double deadline_s) {
  Impl& p = *impl_;
  if (!p.has_obs) throw std::logic_error("Mpc.solve: call set_observation first");
  if (!p.has_ref) throw std::logic_error("Mpc.solve: call set_reference first");
  require(!std::isnan(deadline_s) && deadline_s > 0, "Mpc.solve: deadline_s must be > 0");
  const auto start = Clock::now();
  const bool has_deadline = std::isfinite(deadline_s);
  const auto deadline =
      has_deadline ? start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(deadline_s))
                   : Clock::time_point::max();
  ++p.n_solves;
  p.prepare();
  if (p.prev_ok) p.warm_start();
  else p.cold_start();

  // One Ipopt run from the prepared start point (warm: the previous solution shifted).
  auto attempt = [&]() -> Ipopt::SmartPtr<Ipopt::TNLP> {
    auto opt = p.app->Options();
    if (p.warm) {
      const double push = p.s.ipopt_warm_start_push;
      opt->SetStringValue("warm_start_init_point", "yes");
      opt->SetNumericValue("mu_init", p.s.ipopt_mu_init_warm);
      opt->SetNumericValue("warm_start_bound_push", push);
      opt->SetNumericValue("warm_start_bound_frac", push);
      opt->SetNumericValue("warm_start_slack_bound_push", push);
      opt->SetNumericValue("warm_start_slack_bound_frac", push);
      opt->SetNumericValue("warm_start_mult_bound_push", push);
      if (!p.s.warm_start_duals) { p.lam0.setZero(); p.zl0.setZero(); p.zu0.setZero(); }
    } else {
      opt->SetStringValue("warm_start_init_point", "no");
      opt->SetNumericValue("mu_init", p.s.ipopt_mu_init_cold);
    }
    p.vals_ok = p.derivs_ok = false;
    auto* raw = new MpcTnlp(p);
    raw->arm(deadline, has_deadline);
    Ipopt::SmartPtr<Ipopt::TNLP> tnlp = raw;
    // Another solve in this process (e.g. a new controller being primed while the previous
    // one's worker solves) waits here; the wait counts against this solve's deadline.
    std::lock_guard<std::mutex> lock(nlp::ipopt_mutex());
    p.app->OptimizeTNLP(tnlp);
    return tnlp;
  };
  auto iterations = [&]() {
    Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = p.app->Statistics();
    return Ipopt::IsValid(stats) ? stats->IterationCount() : 0;
  };
  auto failed = [](const MpcTnlp* r) {
    return !r->stopped_at_deadline && r->status != Ipopt::SUCCESS && r->status != Ipopt::STOP_AT_ACCEPTABLE_POINT;
  };
  Ipopt::SmartPtr<Ipopt::TNLP> tnlp = attempt();
  auto* raw = static_cast<MpcTnlp*>(Ipopt::GetRawPtr(tnlp));
  int iters = iterations();
  // A warm start far from the new optimum can stall Ipopt at its small μ (measured in the twin:
  // a 60-iteration failure whose cold solve converges in 32). Retry cold once, if time is left.
  if (p.warm && failed(raw) && p.s.ipopt_cold_retry && Clock::now() < deadline) {
    ++p.n_cold_retries;
    p.cold_start();
    tnlp = attempt();
    raw = static_cast<MpcTnlp*>(Ipopt::GetRawPtr(tnlp));
    iters += iterations();
  }
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();

  p.last_solver_status = solver_return_name(raw->status);
  PlanStatus status;
  if (raw->stopped_at_deadline || (has_deadline && elapsed > deadline_s)) status = PlanStatus::kDeadlineMissed;
  else if (raw->status == Ipopt::SUCCESS) status = PlanStatus::kSolved;
  else if (raw->status == Ipopt::STOP_AT_ACCEPTABLE_POINT) status = PlanStatus::kAcceptable;
  else status = PlanStatus::kFailed;

  Plan out;
  if (status == PlanStatus::kSolved || status == PlanStatus::kAcceptable) {
    out = p.make_plan(raw->x_out);
    out.status = status;
    out.solve_index = p.n_solves - 1;
    out.objective = raw->objective;
    out.solve_time_s = elapsed;
    out.iterations = iters;
    p.plan = out;
    p.store_warm(raw->x_out, raw->lam_out, raw->zl_out, raw->zu_out);
  } else {
    if (status == PlanStatus::kDeadlineMissed) ++p.n_missed;
    else ++p.n_failed;
    out = p.plan;  // the previous plan is kept
    out.status = status;
    out.solve_time_s = elapsed;
    out.iterations = iters;
    if (status == PlanStatus::kFailed) {
      p.prev_ok = false;
    } else if (raw->x_out.size() == p.n && raw->x_out.allFinite() && raw->lam_out.allFinite()) {
      // Stopped at the deadline: the next solve continues from this iterate (not a plan).
      p.store_warm(raw->x_out, raw->lam_out, raw->zl_out, raw->zu_out);
    }
  }
  return out;
}

const Plan& Mpc::plan() const { return impl_->plan; }
const MpcSettings& Mpc::settings() const { return impl_->s; }
int Mpc::nq() const { return impl_->nq; }
int Mpc::nv() const { return impl_->nv; }
double Mpc::total_mass_kg() const { return impl_->mass; }
int Mpc::solves() const { return impl_->n_solves; }
int Mpc::deadline_misses() const { return impl_->n_missed; }
int Mpc::failures() const { return impl_->n_failed; }
std::string Mpc::last_solver_status() const { return impl_->last_solver_status; }
int Mpc::cold_retries() const { return impl_->n_cold_retries; }
void Mpc::reset_warm_start() { impl_->prev_ok = false; }
std::pair<int, int> Mpc::nlp_size() const { return {impl_->n, impl_->m}; }

std::pair<double, double> Mpc::derivative_check(double h, unsigned seed) {
  Impl& p = *impl_;
  if (!p.has_obs || !p.has_ref) throw std::logic_error("derivative_check: set observation and reference first");
  require(h > 0, "derivative_check: h must be > 0");
  p.prepare();
  if (p.prev_ok) p.warm_start();
  else p.cold_start();
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  VectorXd x = p.x0;
  for (int k = 0; k < p.N; ++k) {
    const int b = kStage * k;
    for (int i = 0; i < kNf; ++i) x[b + i] += 10.0 * U(gen);
    for (int i = 0; i < p.nv; ++i) x[b + kD + i] += 0.05 * U(gen);
  }
  p.evaluate(x, true);
  MatrixXd Ja = MatrixXd::Zero(p.m, p.n);
  std::vector<double> vals(p.jac_idx.size());
  p.jacobian_values(vals.data());
  for (std::size_t e = 0; e < vals.size(); ++e) Ja(p.jac_idx[e][0], p.jac_idx[e][1]) += vals[e];
  const VectorXd ga = p.grad;
  auto gvec = [&](const VectorXd& xx, double& f) {
    p.evaluate(xx, false);
    VectorXd g(p.m);
    for (int k = 0; k < p.N; ++k) g.segment(kRows * k, kRows) = p.row_g[k];
    f = p.obj;
    return g;
  };
  double err_j = 0.0, err_g = 0.0;
  for (int j = 0; j < p.n; ++j) {
    VectorXd xp = x, xm = x;
    xp[j] += h;
    xm[j] -= h;
    double fp, fm;
    const VectorXd gp = gvec(xp, fp), gm = gvec(xm, fm);
    err_j = std::max(err_j, ((gp - gm) / (2 * h) - Ja.col(j)).cwiseAbs().maxCoeff());
    err_g = std::max(err_g, std::abs((fp - fm) / (2 * h) - ga[j]) / std::max(1.0, std::abs(ga[j])));
  }
  p.vals_ok = p.derivs_ok = false;
  return {err_j, err_g};
}

}  // namespace ctcs::mpc
