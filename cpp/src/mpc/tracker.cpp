// The 500 Hz tracking layer: plan interpolation, trot swing trajectories, whole-body QP
// (proxsuite dense with box constraints). See tracker.hpp and docs/controller.md.
#include "ctcs/mpc/tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <vector>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <proxsuite/proxqp/dense/dense.hpp>

namespace ctcs::mpc {

namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
using QP = proxsuite::proxqp::dense::QP<double>;
using Clock = std::chrono::steady_clock;

constexpr int kNa = 25;                         // accelerations
constexpr int kZf = kNa, kZl = kNa + 12, kZt = kNa + 15, kNz = kNa + 15 + kNumMotors;
constexpr int kNin = 4 * kNumFeet + 5;
constexpr double kBig = 1e10;

void require(bool ok, const std::string& msg) {
  if (!ok) throw std::invalid_argument(msg);
}

/// Damping of the arm's least-squares steps onto the EE's world task [m²] (J_a J_aᵀ + λ I).
constexpr double kArmDampingM2 = 1e-4;
/// The EE's world task sees its position and velocity errors saturated at these norms [m, m/s]
/// (a fall or a transient must not swing the arm at full gain; tracking errors are ~mm).
constexpr double kEeErrorMaxM = 0.02;
/// A swing lasts at least this long [s] (one that starts at its scheduled touchdown).
constexpr double kSwingMinDurationS = 1e-3;
constexpr double kEeVelocityErrorMaxMps = 0.2;
/// The base-acceleration observer differences v only between ticks at most this far apart [s]
/// (10 ticks at 500 Hz); after a longer gap it starts again from zero.
constexpr double kObserverMaxGapS = 0.02;

/// v indices of the joints from below the root joint down to frame f, in chain order (base → f).
std::vector<int> chain_v_indices(const pinocchio::Model& model, pinocchio::FrameIndex f) {
  const auto& chain = model.supports[model.frames[f].parentJoint];
  std::vector<int> out;
  for (std::size_t a = 2; a < chain.size(); ++a) out.push_back(model.idx_vs[chain[a]]);
  return out;
}

/// e scaled down to norm ≤ max_norm (same direction).
Vector3d saturated(const Vector3d& e, double max_norm) {
  const double n = e.norm();
  return n > max_norm ? Vector3d(e * (max_norm / n)) : e;
}

/// The arm's columns of the EE's linear Jacobian rows (3, nv) and their damped pseudo-inverse
/// J_aᵀ (J_a J_aᵀ + λ I)⁻¹ (7, 3).
Eigen::Matrix<double, 7, 3> arm_damped_pinv(const Eigen::Ref<const MatrixXd>& J_lin,
                                            const std::array<int, 7>& arm_cols,
                                            Eigen::Matrix<double, 3, 7>& Ja) {
  for (int j = 0; j < 7; ++j) Ja.col(j) = J_lin.col(arm_cols[j]);
  return Ja.transpose() * (Ja * Ja.transpose() + kArmDampingM2 * Matrix3d::Identity()).inverse();
}

const char* qp_status_name(proxsuite::proxqp::QPSolverOutput s) {
  using proxsuite::proxqp::QPSolverOutput;
  switch (s) {
    case QPSolverOutput::PROXQP_SOLVED: return "solved";
    case QPSolverOutput::PROXQP_MAX_ITER_REACHED: return "max_iter";
    case QPSolverOutput::PROXQP_PRIMAL_INFEASIBLE: return "primal_infeasible";
    case QPSolverOutput::PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: return "closest_primal_feasible";
    case QPSolverOutput::PROXQP_DUAL_INFEASIBLE: return "dual_infeasible";
    case QPSolverOutput::PROXQP_NOT_RUN: return "not_run";
  }
  return "not_run";
}

double smooth5(double s) { return s * s * s * (10.0 + s * (-15.0 + 6.0 * s)); }
double smooth5_d(double s) { return 30.0 * s * s * (1.0 - s) * (1.0 - s); }
double smooth5_dd(double s) { return 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s); }
// Swing bump b(s) = 64 s³ (1 − s)³: b(½) = 1, zero value, slope and curvature at both ends.
double bump(double s) { const double r = s * (1.0 - s); return 64.0 * r * r * r; }
double bump_d(double s) { const double r = s * (1.0 - s); return 192.0 * r * r * (1.0 - 2.0 * s); }
double bump_dd(double s) {
  const double r = s * (1.0 - s), dr = 1.0 - 2.0 * s;
  return 192.0 * (2.0 * r * dr * dr - 2.0 * r * r);
}

}  // namespace

struct Tracker::Impl {
  pinocchio::Model model;
  pinocchio::Data data;
  TrackerSettings s;
  int nq = 0, nv = 0;
  std::array<pinocchio::FrameIndex, kNumFeet> foot{};
  pinocchio::FrameIndex ee = 0, plate = 0;
  std::array<std::array<int, 3>, kNumFeet> leg_cols{};  // v indices of each leg's joints
  std::array<int, 7> arm_cols{};                        // v indices of the arm's joints (base → EE)
  VectorXd u_max, q_lo, q_hi;

  Reference ref;
  bool has_ref = false;
  Matrix3d Rs = Matrix3d::Identity();
  std::array<Vector3d, kNumFeet> p_nom;  // foot positions at q_ref (world, at t_ref)
  Plan plan;
  bool has_plan = false;
  /// The plan's first touchdown of each foot: time [s] (NaN: none in the plan) and world
  /// foot position [m] at that knot.
  std::array<double, kNumFeet> plan_touchdown_t{};
  std::array<Vector3d, kNumFeet> plan_touchdown_p;

  // Swing state.
  std::array<bool, kNumFeet> prev_stance{true, true, true, true};
  bool first_tick = true;
  std::array<Vector3d, kNumFeet> liftoff_p;
  std::array<double, kNumFeet> liftoff_t{};    // [s]
  std::array<double, kNumFeet> touchdown_t{};  // scheduled end of the current swing [s]
  std::array<bool, kNumFeet> has_liftoff{false, false, false, false};

  std::map<int, std::unique_ptr<QP>> qps;
  TrackingQpReport report;

  // Base-acceleration observer (ee_base_accel_observer_time_constant_s): the last tick's time,
  // base velocity and the base acceleration the arm assumed then (the desired one), and the
  // low-passed correction (measured − assumed).
  bool obs_valid = false;
  double obs_t = 0.0;
  Vector6d obs_v = Vector6d::Zero(), obs_assumed = Vector6d::Zero(), obs_correction = Vector6d::Zero();
  void reset_observer() {
    obs_valid = false;
    obs_correction.setZero();
  }

  Impl(const std::string& urdf, const TrackerSettings& settings);
  void set_support_frame();
  std::tuple<Vector3d, Vector3d, Vector3d> swing(int i, double t) const;
  void interpolate(double t, VectorXd& q, VectorXd& v, VectorXd& a, VectorXd& f, Vector3d& lam,
                   Vector6d& w) const;
};

Tracker::Impl::Impl(const std::string& urdf, const TrackerSettings& settings) : s(settings) {
  require_configured(s);
  require(s.mu_ground > 0, "TrackerSettings.mu_ground must be > 0");
  require(std::isfinite(s.support_normal_force_min_N) && s.support_normal_force_min_N >= 0 &&
              s.support_normal_force_min_N <= s.support_force_max_N,
          "TrackerSettings.support_normal_force_min_N must be in [0, support_force_max_N]");
  require(s.foot_force_min_N >= 0 && s.foot_force_min_N < s.foot_force_max_N,
          "TrackerSettings: need 0 <= foot_force_min_N < foot_force_max_N");
  require(s.torque_limit_fraction > 0 && s.torque_limit_fraction <= 1, "TrackerSettings.torque_limit_fraction must be in (0, 1]");
  require(s.w_base_acceleration > 0 && s.w_joint_acceleration > 0 && s.w_arm_acceleration > 0 &&
              s.w_force_per_N2 > 0 && s.w_torque_per_Nm2 > 0 && s.w_swing_acceleration >= 0,
          "TrackerSettings: QP weights must be > 0");
  require(s.swing_height_m >= 0 && s.step_length_max_m > 0, "TrackerSettings: swing_height_m >= 0, step_length_max_m > 0");
  require(s.qp_eps_abs > 0 && s.qp_max_iter >= 1, "TrackerSettings: qp_eps_abs > 0, qp_max_iter >= 1");
  const double gains[] = {s.leg_kp_Nm_per_rad, s.leg_kd_Nms_per_rad, s.swing_kp_Nm_per_rad, s.swing_kd_Nms_per_rad,
                          s.arm_kp_Nm_per_rad, s.arm_kd_Nms_per_rad, s.base_kp_per_s2, s.base_kd_per_s,
                          s.joint_kp_per_s2, s.joint_kd_per_s, s.swing_kp_per_s2, s.swing_kd_per_s,
                          s.contact_kd_per_s, s.ee_kp_per_s2, s.ee_kd_per_s};
  for (double g : gains) require(std::isfinite(g) && g >= 0, "TrackerSettings: gains must be finite and >= 0");
  require(std::isfinite(s.ee_base_accel_observer_time_constant_s) && s.ee_base_accel_observer_time_constant_s >= 0,
          "TrackerSettings.ee_base_accel_observer_time_constant_s must be finite and >= 0");
  pinocchio::urdf::buildModel(urdf, pinocchio::JointModelFreeFlyer(), model);
  data = pinocchio::Data(model);
  nq = model.nq;
  nv = model.nv;
  require(nv == kNa, "Tracker: expected nv = 25");
  for (int i = 0; i < kNumFeet; ++i) {
    require(model.existFrame(s.foot_frames[i]), "Tracker: unknown foot frame '" + s.foot_frames[i] + "'");
    foot[i] = model.getFrameId(s.foot_frames[i]);
    const std::vector<int> chain = chain_v_indices(model, foot[i]);
    require(chain.size() >= 3, "Tracker: each foot must hang below three 1-DoF leg joints");
    std::copy_n(chain.begin(), 3, leg_cols[i].begin());
  }
  require(model.existFrame(s.ee_frame), "Tracker: unknown end-effector frame '" + s.ee_frame + "'");
  ee = plate = model.getFrameId(s.ee_frame);
  {
    const std::vector<int> chain = chain_v_indices(model, ee);
    require(chain.size() == 7, "Tracker: the end effector must hang below seven 1-DoF arm joints");
    std::copy_n(chain.begin(), 7, arm_cols.begin());
  }
  u_max = s.torque_limit_fraction * model.upperEffortLimit.tail(kNumMotors);
  q_lo = model.lowerPositionLimit.tail(kNumMotors);
  q_hi = model.upperPositionLimit.tail(kNumMotors);
  for (auto& p : liftoff_p) p.setZero();
  for (auto& p : p_nom) p.setZero();
}

void Tracker::Impl::set_support_frame() {
  const SupportContact& sc = ref.support;
  if (sc.mode == SupportMode::kNone) { Rs.setIdentity(); return; }
  plate = model.getFrameId(sc.frame);
  const Vector3d n = sc.normal.normalized();
  Vector3d t1 = n.unitOrthogonal();
  if (sc.mode == SupportMode::kSliding)
    t1 = (ref.base_velocity_mps - n.dot(ref.base_velocity_mps) * n).normalized();
  Rs.col(0) = t1;
  Rs.col(1) = n.cross(t1);
  Rs.col(2) = n;
}

std::tuple<Vector3d, Vector3d, Vector3d> Tracker::Impl::swing(int i, double t) const {
  // The swing runs from its lift-off to the scheduled touchdown: half a period, or less when
  // the foot lifted after its half period began (a trot that starts part-way into a phase).
  const double half = 0.5 * ref.gait.period_s;
  const double t0 = liftoff_t[i];
  const double Tsw = std::max(touchdown_t[i] - t0, kSwingMinDurationS);
  const double sr = (t - t0) / Tsw;
  const double sv = std::min(std::max(sr, 0.0), 1.0);
  const Vector3d& vd = ref.base_velocity_mps;
  const Vector3d& p0 = liftoff_p[i];
  // Touchdown: where the plan puts the foot at this touchdown (swing_target_from_plan, when
  // the plan reaches it); else the foot's place under the moving reference at touchdown, plus
  // half of the next stance's travel (Raibert). On the ground; horizontal step clamped.
  const bool planned = s.swing_target_from_plan && has_plan &&
                       std::abs(plan_touchdown_t[i] - touchdown_t[i]) < 0.5 * plan.dt_s;
  Vector3d p1 = planned ? plan_touchdown_p[i]
                        : Vector3d(p_nom[i] + vd * (touchdown_t[i] - ref.t_ref_s) + vd * (0.5 * half));
  p1.z() = s.foot_ground_height_m;
  Eigen::Vector2d step = (p1 - p0).head<2>();
  if (step.norm() > s.step_length_max_m) step *= s.step_length_max_m / step.norm();
  const Vector3d d(step.x(), step.y(), p1.z() - p0.z());
  const double h = s.swing_height_m;
  Vector3d p = p0 + d * smooth5(sv);
  p.z() += h * bump(sv);
  Vector3d v = Vector3d::Zero(), a = Vector3d::Zero();
  if (sr >= 0.0 && sr <= 1.0) {
    v = d * smooth5_d(sv) / Tsw;
    v.z() += h * bump_d(sv) / Tsw;
    a = d * smooth5_dd(sv) / (Tsw * Tsw);
    a.z() += h * bump_dd(sv) / (Tsw * Tsw);
  }
  return {p, v, a};
}

void Tracker::Impl::interpolate(double t, VectorXd& q, VectorXd& v, VectorXd& a, VectorXd& f,
                                Vector3d& lam, Vector6d& w) const {
  const int N = plan.knots() - 1;
  const double tau = (t - plan.t0_s) / plan.dt_s;
  const int k = std::min(std::max(static_cast<int>(std::floor(tau)), 0), N - 1);
  const double alpha = std::min(std::max(tau - k, 0.0), 1.0);
  const VectorXd q0 = plan.q.row(k).transpose(), q1 = plan.q.row(k + 1).transpose();
  q = pinocchio::interpolate(model, q0, q1, alpha);
  v = (1.0 - alpha) * plan.v.row(k).transpose() + alpha * plan.v.row(k + 1).transpose();
  // Interval quantities (acceleration (v_{k+1} − v_k)/dt, forces, EE wrench) hold over
  // [t_k, t_{k+1}). Zero-order hold steps them every dt; with smooth_feedforward they are taken
  // as values at the interval midpoints and interpolated linearly between neighbouring midpoints
  // (held before the first and after the last), so the feed-forward has no 20 Hz steps.
  auto acc = [&](int j) -> VectorXd { return (plan.v.row(j + 1) - plan.v.row(j)).transpose() / plan.dt_s; };
  int j0 = k, j1 = k;
  double beta = 0.0;
  if (s.smooth_feedforward) {
    const double m = std::min(std::max(tau - 0.5, 0.0), static_cast<double>(N - 1));
    j0 = std::min(static_cast<int>(std::floor(m)), N - 1);
    j1 = std::min(j0 + 1, N - 1);
    beta = m - j0;
  }
  if (tau > N) a = VectorXd::Zero(plan.v.cols());  // past the horizon: hold (a may be unsized)
  else a = (1.0 - beta) * acc(j0) + beta * acc(j1);
  f = ((1.0 - beta) * plan.foot_forces.row(j0) + beta * plan.foot_forces.row(j1)).transpose();
  lam = ((1.0 - beta) * plan.support_force.row(j0) + beta * plan.support_force.row(j1)).transpose();
  w = ((1.0 - beta) * plan.ee_wrench.row(j0) + beta * plan.ee_wrench.row(j1)).transpose();
}

// ================================================================================================
Tracker::Tracker(const std::string& urdf_path, const TrackerSettings& settings)
    : impl_(std::make_unique<Impl>(urdf_path, settings)) {}
Tracker::~Tracker() = default;

void Tracker::set_reference(const Reference& r) {
  Impl& p = *impl_;
  require(r.q_ref.size() == p.nq, "Tracker.set_reference: q_ref has size " + std::to_string(r.q_ref.size()) +
                                      ", expected nq = " + std::to_string(p.nq));
  require(r.q_ref.allFinite() && std::abs(r.q_ref.segment<4>(3).norm() - 1.0) < 1e-3,
          "Tracker.set_reference: q_ref must be finite with a unit quaternion");
  require(r.base_velocity_mps.allFinite() && r.ee_position_m.allFinite() && r.ee_wrench.allFinite() &&
              std::isfinite(r.t_ref_s),
          "Tracker.set_reference: base_velocity, ee_position, ee_wrench and t_ref_s must be finite");
  require(std::isfinite(r.gait.period_s) && r.gait.period_s > 0 && std::isfinite(r.gait.t0_s),
          "Tracker.set_reference: gait.period_s must be > 0 and t0_s finite");
  if (r.support.mode != SupportMode::kNone) {
    require(p.model.existFrame(r.support.frame), "Tracker.set_reference: unknown support frame '" + r.support.frame + "'");
    require(r.support.normal.allFinite() && std::abs(r.support.normal.norm() - 1.0) < 1e-6,
            "Tracker.set_reference: support normal must be a unit vector");
    require(r.support.mu_static >= 0 && r.support.mu_kinetic >= 0, "Tracker.set_reference: μ must be >= 0");
    if (r.support.mode == SupportMode::kSliding) {
      const Vector3d vt = r.base_velocity_mps - r.support.normal.dot(r.base_velocity_mps) * r.support.normal;
      require(vt.norm() > 1e-6, "Tracker.set_reference: a sliding support needs a tangential base velocity");
    }
  }
  p.ref = r;
  p.ref.q_ref.segment<4>(3).normalize();
  p.set_support_frame();
  pinocchio::forwardKinematics(p.model, p.data, p.ref.q_ref);
  for (int i = 0; i < kNumFeet; ++i)
    p.p_nom[i] = pinocchio::updateFramePlacement(p.model, p.data, p.foot[i]).translation();
  p.has_ref = true;
  p.first_tick = true;
  p.reset_observer();
}

void Tracker::set_plan(const Plan& plan) {
  Impl& p = *impl_;
  const int K = plan.knots();
  require(K >= 2 && plan.q.cols() == p.nq && plan.v.rows() == K && plan.v.cols() == p.nv &&
              plan.foot_forces.rows() == K - 1 && plan.foot_forces.cols() == 12 &&
              plan.support_force.rows() == K - 1 && plan.ee_wrench.rows() == K - 1 && plan.dt_s > 0,
          "Tracker.set_plan: malformed plan");
  require(plan.q.allFinite() && plan.v.allFinite() && plan.foot_forces.allFinite(), "Tracker.set_plan: plan has NaN");
  p.plan = plan;
  p.has_plan = true;
  const bool stance_given = plan.stance.rows() == K && plan.stance.cols() == kNumFeet;
  for (int i = 0; i < kNumFeet; ++i) {
    p.plan_touchdown_t[i] = std::numeric_limits<double>::quiet_NaN();
    if (!stance_given || !p.s.swing_target_from_plan) continue;  // only the swing target reads it
    for (int k = 1; k < K; ++k)
      if (plan.stance(k, i) && !plan.stance(k - 1, i)) {
        pinocchio::forwardKinematics(p.model, p.data, plan.q.row(k).transpose());
        p.plan_touchdown_p[i] = pinocchio::updateFramePlacement(p.model, p.data, p.foot[i]).translation();
        p.plan_touchdown_t[i] = plan.t0_s + k * plan.dt_s;
        break;
      }
  }
}

const TrackingQpReport& Tracker::last_qp() const { return impl_->report; }
bool Tracker::has_plan() const { return impl_->has_plan; }

std::tuple<Vector3d, Vector3d, Vector3d> Tracker::swing_foot_target(int foot, double t_s) const {
  const Impl& p = *impl_;
  require(foot >= 0 && foot < kNumFeet, "swing_foot_target: foot must be 0..3");
  require(p.has_ref && p.has_liftoff[foot] && !p.ref.gait.stance(t_s)[foot],
          "swing_foot_target: the foot is not in swing (or has no lift-off yet)");
  return p.swing(foot, t_s);
}

MotorCommand Tracker::update(double t_s, const VectorXd& q, const VectorXd& v) {
  Impl& p = *impl_;
  const auto start = Clock::now();
  require(std::isfinite(t_s), "Tracker.update: t_s must be finite");
  require(q.size() == p.nq, "Tracker.update: q has size " + std::to_string(q.size()) + ", expected nq = " +
                                std::to_string(p.nq));
  require(v.size() == p.nv, "Tracker.update: v has size " + std::to_string(v.size()) + ", expected nv = " +
                                std::to_string(p.nv));
  require(q.allFinite() && v.allFinite(), "Tracker.update: q or v contains NaN or inf");
  require(std::abs(q.segment<4>(3).norm() - 1.0) < 1e-3, "Tracker.update: base quaternion is not unit");
  const TrackerSettings& s = p.s;
  const pinocchio::Model& model = p.model;
  pinocchio::Data& d = p.data;
  const int nv = p.nv;

  MotorCommand cmd;
  cmd.kp = VectorXd::Zero(kNumMotors);
  cmd.kd = VectorXd::Zero(kNumMotors);
  const StanceMask stance = p.has_ref ? p.ref.gait.stance(t_s) : StanceMask{true, true, true, true};
  cmd.stance = stance;
  auto set_gains = [&]() {
    for (int i = 0; i < kNumFeet; ++i)
      for (int c : p.leg_cols[i]) {
        cmd.kp[c - 6] = stance[i] ? s.leg_kp_Nm_per_rad : s.swing_kp_Nm_per_rad;
        cmd.kd[c - 6] = stance[i] ? s.leg_kd_Nms_per_rad : s.swing_kd_Nms_per_rad;
      }
    for (int j = 12; j < kNumMotors; ++j) { cmd.kp[j] = s.arm_kp_Nm_per_rad; cmd.kd[j] = s.arm_kd_Nms_per_rad; }
  };
  set_gains();
  if (!p.has_plan || !p.has_ref) {
    cmd.q_des = q.tail(kNumMotors);
    cmd.qd_des = VectorXd::Zero(kNumMotors);
    cmd.tau_ff = VectorXd::Zero(kNumMotors);
    cmd.status = TrackerStatus::kNoPlan;
    return cmd;
  }

  // Kinematics and dynamics at the measured state.
  pinocchio::computeJointJacobians(model, d, q);
  pinocchio::forwardKinematics(model, d, q, v, VectorXd::Zero(nv));
  pinocchio::crba(model, d, q);
  MatrixXd M = d.M;
  M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
  const VectorXd nle = pinocchio::nonLinearEffects(model, d, q, v);
  std::array<MatrixXd, kNumFeet> Jf;
  std::array<Vector3d, kNumFeet> pf, dJv;
  for (int i = 0; i < kNumFeet; ++i) {
    MatrixXd J = MatrixXd::Zero(6, nv);
    pinocchio::getFrameJacobian(model, d, p.foot[i], pinocchio::LOCAL_WORLD_ALIGNED, J);
    Jf[i] = J.topRows<3>();
    pf[i] = d.oMf[p.foot[i]].translation();
    dJv[i] = pinocchio::getFrameClassicalAcceleration(model, d, p.foot[i], pinocchio::LOCAL_WORLD_ALIGNED).linear();
  }
  MatrixXd Je = MatrixXd::Zero(6, nv), Jc6 = MatrixXd::Zero(6, nv);
  pinocchio::getFrameJacobian(model, d, p.ee, pinocchio::LOCAL_WORLD_ALIGNED, Je);
  pinocchio::getFrameJacobian(model, d, p.plate, pinocchio::LOCAL_WORLD_ALIGNED, Jc6);
  const MatrixXd Jc = Jc6.topRows<3>();
  const Vector3d pc = d.oMf[p.plate].translation();
  const Vector3d dJv_c =
      pinocchio::getFrameClassicalAcceleration(model, d, p.plate, pinocchio::LOCAL_WORLD_ALIGNED).linear();

  // Swing state: record lift-off positions.
  for (int i = 0; i < kNumFeet; ++i) {
    if (!stance[i] && (p.prev_stance[i] || p.first_tick)) {
      p.liftoff_p[i] = pf[i];
      const double scheduled = p.ref.gait.half_start(t_s);
      p.touchdown_t[i] = scheduled + 0.5 * p.ref.gait.period_s;
      // At the first tick a foot may be scheduled in swing since before now: it lifts now.
      p.liftoff_t[i] = p.first_tick ? std::max(scheduled, t_s) : scheduled;
      p.has_liftoff[i] = true;
    }
    p.prev_stance[i] = stance[i];
  }
  p.first_tick = false;

  // Plan at t.
  VectorXd qp_, vp, ap, fp;
  Vector3d lp;
  Vector6d wp;
  p.interpolate(t_s, qp_, vp, ap, fp, lp, wp);
  VectorXd a_des = ap;
  const VectorXd dq = pinocchio::difference(model, q, qp_);
  a_des.head<6>() += s.base_kp_per_s2 * dq.head<6>() + s.base_kd_per_s * (vp - v).head<6>();
  a_des.tail(kNumMotors) += s.joint_kp_per_s2 * dq.tail(kNumMotors) + s.joint_kd_per_s * (vp - v).tail(kNumMotors);
  // The base acceleration the arm compensates: the desired one, plus (trot) the observed
  // correction, measured (v differences between ticks) less what was assumed a tick earlier,
  // low-passed; reset after a gap of more than kObserverMaxGapS or a new reference.
  Vector6d base_correction = Vector6d::Zero();
  const double tau_obs = s.ee_base_accel_observer_time_constant_s;
  if (s.ee_world_feedback && tau_obs > 0 && p.has_ref && p.ref.gait.kind == GaitKind::kTrot) {
    const double dt = t_s - p.obs_t;
    if (p.obs_valid && dt > 0 && dt <= kObserverMaxGapS) {
      const Vector6d raw = (v.head<6>() - p.obs_v) / dt - p.obs_assumed;
      p.obs_correction += (dt / (tau_obs + dt)) * (raw - p.obs_correction);
    } else {
      p.obs_correction.setZero();
    }
    p.obs_valid = true;
    p.obs_t = t_s;
    p.obs_v = v.head<6>();
    p.obs_assumed = a_des.head<6>();
    base_correction = p.obs_correction;
  } else {
    p.reset_observer();
  }
  if (s.ee_world_feedback) {
    // The arm's desired accelerations hold the end effector on its reference in world,
    // a_e = kp (p_e^d(t) − p_e) + kd (v_b^d − v_e), given the base's desired acceleration
    // (the base bobs with the trot; a hung load feels the EE's acceleration). The joint-space
    // feedback above stays in the arm's null space (damped least squares, kArmDampingM2).
    const auto Jl = Je.topRows<3>();
    const Vector3d pe = d.oMf[p.ee].translation(), ve = Jl * v;
    const Vector3d dJv_e =
        pinocchio::getFrameClassicalAcceleration(model, d, p.ee, pinocchio::LOCAL_WORLD_ALIGNED).linear();
    const Vector3d a_e = s.ee_kp_per_s2 * saturated(p.ref.ee_position_at(t_s) - pe, kEeErrorMaxM) +
                         s.ee_kd_per_s * saturated(p.ref.base_velocity_mps - ve, kEeVelocityErrorMaxMps);
    Eigen::Matrix<double, 3, 7> Ja;
    const Eigen::Matrix<double, 7, 3> Jpinv = arm_damped_pinv(Jl, p.arm_cols, Ja);
    Eigen::Matrix<double, 7, 1> a_arm;
    for (int j = 0; j < 7; ++j) a_arm[j] = a_des[p.arm_cols[j]];
    const Vector3d rhs = a_e - dJv_e - Jl.leftCols<6>() * (a_des.head<6>() + base_correction) - Ja * a_arm;
    a_arm += Jpinv * rhs;  // = J⁺ (rhs + Ja a_arm) + (I − J⁺ Ja) a_arm
    for (int j = 0; j < 7; ++j) a_des[p.arm_cols[j]] = a_arm[j];
  }

  // QP dimensions.
  const SupportMode mode = p.ref.support.mode;
  int ns = 0;
  for (bool st : stance) ns += st;
  const int n_eq = nv + 3 * ns + (mode == SupportMode::kNone ? 0 : 3);
  auto& slot = p.qps[n_eq];
  bool fresh_qp = false;
  if (!slot) {
    slot = std::make_unique<QP>(kNz, n_eq, kNin, true, proxsuite::proxqp::HessianType::Dense);
    fresh_qp = true;
  }
  QP& qp = *slot;
  qp.settings.eps_abs = s.qp_eps_abs;
  qp.settings.eps_rel = 0.0;
  qp.settings.max_iter = s.qp_max_iter;
  qp.settings.initial_guess = proxsuite::proxqp::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;

  MatrixXd H = MatrixXd::Zero(kNz, kNz);
  VectorXd g = VectorXd::Zero(kNz);
  VectorXd w_a = VectorXd::Constant(nv, s.w_joint_acceleration);  // legs
  w_a.head<6>().setConstant(s.w_base_acceleration);
  for (int c : p.arm_cols) w_a[c] = s.w_arm_acceleration;
  for (int j = 0; j < nv; ++j) {
    H(j, j) += w_a[j];
    g[j] -= w_a[j] * a_des[j];
  }
  std::array<Vector3d, kNumFeet> a_sw;
  for (int i = 0; i < kNumFeet; ++i) {
    if (stance[i]) continue;
    const auto [pr, vr, ar] = p.swing(i, t_s);
    const Vector3d vf = Jf[i] * v;
    a_sw[i] = ar + s.swing_kp_per_s2 * (pr - pf[i]) + s.swing_kd_per_s * (vr - vf);
    H.topLeftCorner(nv, nv) += s.w_swing_acceleration * Jf[i].transpose() * Jf[i];
    g.head(nv) += s.w_swing_acceleration * Jf[i].transpose() * (dJv[i] - a_sw[i]);
  }
  for (int j = 0; j < 12; ++j) { H(kZf + j, kZf + j) = s.w_force_per_N2; g[kZf + j] = -s.w_force_per_N2 * fp[j]; }
  for (int j = 0; j < 3; ++j) { H(kZl + j, kZl + j) = s.w_force_per_N2; g[kZl + j] = -s.w_force_per_N2 * lp[j]; }
  for (int j = 0; j < kNumMotors; ++j) H(kZt + j, kZt + j) = s.w_torque_per_Nm2;

  MatrixXd A = MatrixXd::Zero(n_eq, kNz);
  VectorXd b = VectorXd::Zero(n_eq);
  A.block(0, 0, nv, nv) = M;
  for (int i = 0; i < kNumFeet; ++i) A.block(0, kZf + 3 * i, nv, 3) = -Jf[i].transpose();
  A.block(0, kZl, nv, 3) = -Jc.transpose();
  A.block(6, kZt, kNumMotors, kNumMotors) = -MatrixXd::Identity(kNumMotors, kNumMotors);
  b.head(nv) = -nle + Je.transpose() * wp;
  int r = nv;
  for (int i = 0; i < kNumFeet; ++i) {
    if (!stance[i]) continue;
    A.block(r, 0, 3, nv) = Jf[i];
    b.segment<3>(r) = -dJv[i] - s.contact_kd_per_s * (Jf[i] * v);
    r += 3;
  }
  const Vector3d t1 = p.Rs.col(0), t2 = p.Rs.col(1), nn = p.Rs.col(2);
  // Plate normal: n·a_c = −k_d n·v_c − k_p d, d = n·(p_c − p_Π) (k_p term only with a plane point).
  const Vector3d& pp = p.ref.support.point_m;
  const double gap_acc =
      (mode != SupportMode::kNone && pp.allFinite()) ? s.support_gap_kp_per_s2 * nn.dot(pc - pp) : 0.0;
  // Normal direction of the plate: kinematic (the plate's normal acceleration is prescribed,
  // λ_n free) or force-controlled (λ_n prescribed: the plan's normal force, at least
  // support_normal_force_min_N; the normal acceleration is left to the dynamics, so the robot
  // leans on the surface instead of being position-servoed against a stiff, unilateral contact).
  const bool force_n = s.support_normal_force_control;
  const double lam_n = std::min(std::max(nn.dot(lp), s.support_normal_force_min_N), s.support_force_max_N);
  if (mode == SupportMode::kSticking) {
    if (force_n) {
      A.block(r, 0, 1, nv) = t1.transpose() * Jc;
      b[r] = -t1.dot(dJv_c + s.contact_kd_per_s * (Jc * v));
      A.block(r + 1, 0, 1, nv) = t2.transpose() * Jc;
      b[r + 1] = -t2.dot(dJv_c + s.contact_kd_per_s * (Jc * v));
      A.block(r + 2, kZl, 1, 3) = nn.transpose();
      b[r + 2] = lam_n;
    } else {
      A.block(r, 0, 3, nv) = Jc;
      b.segment<3>(r) = -dJv_c - s.contact_kd_per_s * (Jc * v) - gap_acc * nn;
    }
    r += 3;
  } else if (mode == SupportMode::kSliding) {
    if (force_n) {
      A.block(r, kZl, 1, 3) = nn.transpose();
      b[r] = lam_n;
    } else {
      A.block(r, 0, 1, nv) = nn.transpose() * Jc;
      b[r] = -nn.dot(dJv_c + s.contact_kd_per_s * (Jc * v)) - gap_acc;
    }
    A.block(r + 1, kZl, 1, 3) = (t1 + p.ref.support.mu_kinetic * nn).transpose();
    A.block(r + 2, kZl, 1, 3) = t2.transpose();
    r += 3;
  }

  MatrixXd C = MatrixXd::Zero(kNin, kNz);
  VectorXd lo = VectorXd::Constant(kNin, -kBig), up = VectorXd::Constant(kNin, kBig);
  const double mu = s.mu_ground / std::sqrt(2.0);
  for (int i = 0; i < kNumFeet; ++i) {
    const int rr = 4 * i, c = kZf + 3 * i;
    C(rr, c) = 1; C(rr, c + 2) = -mu;
    C(rr + 1, c) = -1; C(rr + 1, c + 2) = -mu;
    C(rr + 2, c + 1) = 1; C(rr + 2, c + 2) = -mu;
    C(rr + 3, c + 1) = -1; C(rr + 3, c + 2) = -mu;
    if (stance[i]) up.segment<4>(rr).setZero();
  }
  const int rp = 4 * kNumFeet;
  if (mode == SupportMode::kSticking) {
    const double ms = p.ref.support.mu_static / std::sqrt(2.0);
    C.block(rp, kZl, 1, 3) = (t1 - ms * nn).transpose();
    C.block(rp + 1, kZl, 1, 3) = (-t1 - ms * nn).transpose();
    C.block(rp + 2, kZl, 1, 3) = (t2 - ms * nn).transpose();
    C.block(rp + 3, kZl, 1, 3) = (-t2 - ms * nn).transpose();
    up.segment<4>(rp).setZero();
  }
  if (mode != SupportMode::kNone) {
    C.block(rp + 4, kZl, 1, 3) = nn.transpose();
    lo[rp + 4] = 0.0;
    up[rp + 4] = s.support_force_max_N;
  }
  VectorXd lbox = VectorXd::Constant(kNz, -kBig), ubox = VectorXd::Constant(kNz, kBig);
  lbox.head(nv).setConstant(-1e4);
  ubox.head(nv).setConstant(1e4);
  for (int i = 0; i < kNumFeet; ++i) {
    const int c = kZf + 3 * i;
    if (stance[i]) {
      lbox.segment<2>(c).setConstant(-s.foot_force_max_N);
      ubox.segment<2>(c).setConstant(s.foot_force_max_N);
      lbox[c + 2] = s.foot_force_min_N;
      ubox[c + 2] = s.foot_force_max_N;
    } else {
      lbox.segment<3>(c).setZero();
      ubox.segment<3>(c).setZero();
    }
  }
  if (mode == SupportMode::kNone) {
    lbox.segment<3>(kZl).setZero();
    ubox.segment<3>(kZl).setZero();
  } else {
    lbox.segment<3>(kZl).setConstant(-s.support_force_max_N);
    ubox.segment<3>(kZl).setConstant(s.support_force_max_N);
  }
  lbox.tail(kNumMotors) = -p.u_max;
  ubox.tail(kNumMotors) = p.u_max;

  if (fresh_qp) qp.init(H, g, A, b, C, lo, up, lbox, ubox);
  else qp.update(H, g, A, b, C, lo, up, lbox, ubox, false);
  qp.solve();
  const VectorXd z = qp.results.x;
  const auto qst = qp.results.info.status;
  const bool ok = qst == proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED && z.allFinite();

  // Report (original units).
  TrackingQpReport& rep = p.report;
  rep.qp_status = qp_status_name(qst);
  rep.a = z.head(nv);
  rep.foot_forces = z.segment<12>(kZf);
  rep.support_force = z.segment<3>(kZl);
  rep.tau = z.tail(kNumMotors);
  rep.ee_wrench = wp;
  rep.a_des = a_des;
  rep.base_accel_correction = base_correction;
  rep.dynamics_residual = (A.topRows(nv) * z - b.head(nv)).cwiseAbs().maxCoeff();
  rep.contact_residual = n_eq > nv ? (A.bottomRows(n_eq - nv) * z - b.tail(n_eq - nv)).cwiseAbs().maxCoeff() : 0.0;
  const VectorXd cz = C * z;
  double fv = 0.0;
  for (int j = 0; j < kNin; ++j) fv = std::max({fv, lo[j] - cz[j], cz[j] - up[j]});
  for (int j = kZf; j < kZt; ++j) fv = std::max({fv, lbox[j] - z[j], z[j] - ubox[j]});
  rep.friction_violation = fv;
  rep.torque_violation = std::max(0.0, (rep.tau.cwiseAbs() - p.u_max).maxCoeff());

  VectorXd tau = rep.tau;
  if (!z.allFinite()) tau.setZero();
  tau = tau.cwiseMax(-p.u_max).cwiseMin(p.u_max);
  cmd.status = ok ? TrackerStatus::kOptimal : TrackerStatus::kInfeasibleClipped;
  cmd.tau_ff = tau;
  cmd.qp_iterations = static_cast<int>(qp.results.info.iter);

  // Joint targets: plan, except swing legs (IK of the swing-foot reference at the measured base).
  cmd.q_des = qp_.tail(kNumMotors);
  cmd.qd_des = vp.tail(kNumMotors);
  if (s.ee_world_feedback) {
    // The arm's joint targets follow the same world task: the plan's arm joints, moved by one
    // damped least-squares step so that, on the measured base, the EE sits at p_e^d(t) and
    // moves at v_b^d (a position-servoed arm gets base-compensated targets; the motor PD of a
    // torque-controlled one then agrees with the QP's a_des).
    VectorXd qm = q, vm = v;
    for (int j = 0; j < 7; ++j) {
      const int c = p.arm_cols[j];
      qm[c + 1] = qp_[c + 1];
      vm[c] = vp[c];
    }
    MatrixXd J = MatrixXd::Zero(6, nv);
    pinocchio::computeFrameJacobian(model, d, qm, p.ee, pinocchio::LOCAL_WORLD_ALIGNED, J);
    const Vector3d pm = pinocchio::updateFramePlacement(model, d, p.ee).translation();
    Eigen::Matrix<double, 3, 7> Ja;
    const Eigen::Matrix<double, 7, 3> Jpinv = arm_damped_pinv(J.topRows<3>(), p.arm_cols, Ja);
    const Eigen::Matrix<double, 7, 1> dqa = Jpinv * saturated(p.ref.ee_position_at(t_s) - pm, kEeErrorMaxM);
    const Eigen::Matrix<double, 7, 1> dva =
        Jpinv * saturated(p.ref.base_velocity_mps - J.topRows<3>() * vm, kEeVelocityErrorMaxMps);
    for (int j = 0; j < 7; ++j) {
      cmd.q_des[p.arm_cols[j] - 6] += dqa[j];
      cmd.qd_des[p.arm_cols[j] - 6] += dva[j];
    }
  }
  VectorXd qik = q;
  for (int i = 0; i < kNumFeet; ++i) {
    if (stance[i]) continue;
    const auto [pr, vr, ar] = p.swing(i, t_s);
    (void)ar;
    for (int c : p.leg_cols[i]) qik[c + 1] = qp_[c + 1];  // start from the plan's leg posture
    Matrix3d Jl;
    for (int it = 0; it < 3; ++it) {
      pinocchio::forwardKinematics(model, d, qik);
      const Vector3d pc = pinocchio::updateFramePlacement(model, d, p.foot[i]).translation();
      MatrixXd J = MatrixXd::Zero(6, nv);
      pinocchio::computeFrameJacobian(model, d, qik, p.foot[i], pinocchio::LOCAL_WORLD_ALIGNED, J);
      for (int c = 0; c < 3; ++c) Jl.col(c) = J.block<3, 1>(0, p.leg_cols[i][c]);
      const Vector3d dqs = (Jl.transpose() * Jl + 1e-6 * Matrix3d::Identity()).ldlt().solve(Jl.transpose() * (pr - pc));
      for (int c = 0; c < 3; ++c) qik[p.leg_cols[i][c] + 1] += dqs[c];
      if (it == 2) {
        Vector3d vrest = J.topRows<3>() * v;
        for (int c = 0; c < 3; ++c) vrest -= Jl.col(c) * v[p.leg_cols[i][c]];
        const Vector3d qdl = (Jl.transpose() * Jl + 1e-6 * Matrix3d::Identity()).ldlt().solve(Jl.transpose() * (vr - vrest));
        for (int c = 0; c < 3; ++c) cmd.qd_des[p.leg_cols[i][c] - 6] = qdl[c];
      }
    }
    for (int c : p.leg_cols[i]) cmd.q_des[c - 6] = qik[c + 1];
  }
  cmd.q_des = cmd.q_des.cwiseMax(p.q_lo).cwiseMin(p.q_hi);
  cmd.qp_time_s = std::chrono::duration<double>(Clock::now() - start).count();
  return cmd;
}

}  // namespace ctcs::mpc
