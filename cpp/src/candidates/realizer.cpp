#include "ctcs/candidates/realizer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody/joint/joints.hpp>

#include "ctcs/common/parallel.hpp"

namespace ctcs::candidates {

namespace {

constexpr double kUnitTol = 1e-9;

void require(bool ok, const std::string& msg) {
  if (!ok) throw std::invalid_argument("Realizer: " + msg);
}

Eigen::Matrix3d rot_x(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix();
}
Eigen::Matrix3d rot_y(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

}  // namespace

Realizer::Workspace::Workspace(const pinocchio::Model& model)
    : data(model), arm(model.nv), J(Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, model.nv)) {}

bool Realizer::Surface::contains(const Eigen::Vector3d& p) const {
  for (int i = 0; i < inward.rows(); ++i)
    if (inward.row(i).dot(p) - offset[i] < 0.0) return false;
  return true;
}

Realizer::Realizer(pinocchio::Model model, const Eigen::VectorXd& q_nominal,
                   std::vector<SurfaceSpec> surfaces, RealizerSettings settings, FrameNames frames,
                   const ClearanceSpec& clearance)
    : model_(std::move(model)), settings_(settings) {
  require(model_.njoints > 1 && model_.joints[1].shortname() == "JointModelFreeFlyer",
          "the model's root joint must be a free flyer");
  require(q_nominal.size() == model_.nq, "q_nominal has size " + std::to_string(q_nominal.size()) +
                                              ", expected nq = " + std::to_string(model_.nq));
  require(q_nominal.allFinite(), "q_nominal contains NaN or inf");
  require(settings_.foot_radius_m >= 0 && std::isfinite(settings_.foot_radius_m),
          "RealizerSettings.foot_radius_m must be finite and >= 0 (set from configs/robot/assembly.yaml)");
  require(settings_.leg_extension_max > 0 && settings_.leg_extension_max <= 1.0,
          "RealizerSettings.leg_extension_max must be in (0, 1] (set from configs/ctcs.yaml, candidates)");
  require(settings_.arm_limit_margin_rad >= 0 && std::isfinite(settings_.arm_limit_margin_rad),
          "RealizerSettings.arm_limit_margin_rad must be finite and >= 0 (set from configs/ctcs.yaml, candidates)");
  require(settings_.check_tol_m >= 0 && std::isfinite(settings_.check_tol_m),
          "check_tol_m must be finite and >= 0");
  require(settings_.clearance_m >= 0 && std::isfinite(settings_.clearance_m),
          "RealizerSettings.clearance_m must be finite and >= 0 (set from configs/ctcs.yaml, candidates)");
  require(frames.feet.size() == kNumFeet, "expected 4 foot frames (FL, FR, RL, RR)");
  auto frame_id = [&](const std::string& name) {
    require(model_.existFrame(name), "unknown frame '" + name + "'");
    return model_.getFrameId(name);
  };
  for (const auto& f : frames.feet) legs_.push_back(LegGeometry::from_model(model_, frame_id(f)));
  for (const LinkBoxSpec& b : clearance.links) {
    const std::string where = "link box on '" + b.frame + "': ";
    const pinocchio::Frame& f = model_.frames[frame_id(b.frame)];
    require(b.centre_m.allFinite() && b.half_extents_m.allFinite() &&
                (b.half_extents_m.array() >= 0).all(),
            where + "centre and half extents must be finite, half extents >= 0");
    require((b.axes.transpose() * b.axes - Eigen::Matrix3d::Identity()).norm() < 1e-9 &&
                b.axes.determinant() > 0,
            where + "axes must be a rotation");
    link_boxes_.push_back({f.parentJoint, f.placement.act(b.centre_m),
                           f.placement.rotation() * b.axes, b.half_extents_m});
  }
  for (const SolidSpec& s : clearance.solids)
    require(s.lower_m.allFinite() && s.upper_m.allFinite() &&
                (s.lower_m.array() <= s.upper_m.array()).all(),
            "solid '" + s.name + "': lower_m <= upper_m, finite");
  solids_ = clearance.solids;
  arm_ = ArmChain::from_model(model_, frame_id(frames.ee));

  // Nominal foothold offsets: the nominal stand's feet relative to its base, in the world xy
  // (the nominal stand is upright with yaw 0, so these are base-frame offsets as well).
  pinocchio::Data data(model_);
  pinocchio::forwardKinematics(model_, data, q_nominal);
  pinocchio::updateFramePlacements(model_, data);
  for (int i = 0; i < kNumFeet; ++i) {
    const Eigen::Vector3d d =
        data.oMf[legs_[i].foot_frame].translation() - data.oMi[1].translation();
    foot_offsets_.row(i) = d.head<2>().transpose();
  }

  for (auto& spec : surfaces) {
    Surface s;
    const std::string where = "surface '" + spec.name + "': ";
    require(std::abs(spec.normal.norm() - 1.0) < kUnitTol, where + "normal is not a unit vector");
    require(std::abs(spec.tangent1.norm() - 1.0) < kUnitTol &&
                std::abs(spec.tangent2.norm() - 1.0) < kUnitTol,
            where + "tangents are not unit vectors");
    require((spec.normal.cross(spec.tangent1) - spec.tangent2).norm() < 1e-9 &&
                std::abs(spec.normal.dot(spec.tangent1)) < 1e-9,
            where + "(t1, t2, n) must be orthonormal with t2 = n × t1");
    require(spec.polygon_m.rows() >= 3 && spec.polygon_m.allFinite(),
            where + "polygon needs >= 3 finite vertices");
    require(spec.point_m.allFinite() && spec.stance_point_m.allFinite() &&
                spec.ee_target_m.allFinite() && std::isfinite(spec.along_anchor_m) &&
                std::isfinite(spec.second_anchor_m),
            where + "non-finite point or anchor");
    require(spec.base_velocity_mps.allFinite() && std::isfinite(spec.walk_duration_s) &&
                spec.walk_duration_s >= 0,
            where + "walking velocity and duration must be finite, duration >= 0");
    s.contact_frame = frame_id(spec.robot_point);
    require(model_.frames[s.contact_frame].parentJoint == 1,
            where + "robot point '" + spec.robot_point + "' is not rigid on the base");
    s.r_c = model_.frames[s.contact_frame].placement.translation();
    const int k = static_cast<int>(spec.polygon_m.rows());
    s.inward.resize(k, 3);
    s.offset.resize(k);
    for (int i = 0; i < k; ++i) {
      const Eigen::Vector3d a = spec.polygon_m.row(i).transpose();
      const Eigen::Vector3d b = spec.polygon_m.row((i + 1) % k).transpose();
      Eigen::Vector3d w = spec.normal.cross(b - a);
      require(w.norm() > 1e-12, where + "degenerate polygon edge");
      w.normalize();
      s.inward.row(i) = w.transpose();
      s.offset[i] = w.dot(a);
    }
    s.spec = std::move(spec);
    surfaces_.push_back(std::move(s));
  }
}

void Realizer::base_pose(const Surface& s, const ThetaVector& th, BasePose& out) const {
  const SurfaceSpec& sp = s.spec;
  const double roll = th[kThetaRoll], pitch = th[kThetaPitch];
  const Eigen::Matrix3d Rx = rot_x(roll), Ry = rot_y(pitch);
  out.R = Ry * Rx;
  const Eigen::Vector3d rc = out.R * s.r_c;  // R r_c (world)
  const bool contact_anchor = sp.second_anchor_of == SecondAnchor::kContactPoint;
  const double c1 = sp.along_anchor_m + th[kThetaAlong];
  const double c2 =
      sp.second_anchor_m + th[kThetaSecond] - (contact_anchor ? sp.tangent2.dot(rc) : 0.0);
  const double cn = sp.normal.dot(sp.point_m) - sp.normal.dot(rc);
  out.p = c1 * sp.tangent1 + c2 * sp.tangent2 + cn * sp.normal;

  out.dp.setZero();
  out.omega_body.setZero();
  out.dp.col(kThetaAlong) = sp.tangent1;
  out.dp.col(kThetaSecond) = sp.tangent2;
  // World rotation axes: ∂R/∂roll = [Ry e_x]× R, ∂R/∂pitch = [e_y]× R.
  const Eigen::Vector3d w_roll = Ry.col(0), w_pitch = Eigen::Vector3d::UnitY();
  const int cols[2] = {kThetaRoll, kThetaPitch};
  const Eigen::Vector3d ws[2] = {w_roll, w_pitch};
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector3d drc = ws[k].cross(rc);
    out.dp.col(cols[k]) = -(contact_anchor ? sp.tangent2.dot(drc) : 0.0) * sp.tangent2 -
                          sp.normal.dot(drc) * sp.normal;
    out.omega_body.col(cols[k]) = out.R.transpose() * ws[k];
  }
}

Eigen::Vector3d Realizer::foothold(const Surface& s, const ThetaVector& th, int foot) const {
  Eigen::Vector3d g = s.spec.stance_point_m;
  g.x() += foot_offsets_(foot, 0) + th[kThetaFeet + 2 * foot];
  g.y() += foot_offsets_(foot, 1) + th[kThetaFeet + 2 * foot + 1];
  g.z() = settings_.foot_radius_m;  // sphere centre on the ground z = 0
  return g;
}

bool Realizer::walk_stays(const Surface& s, const Eigen::Vector3d& p_c) const {
  const SurfaceSpec& sp = s.spec;
  if (!sp.walking) return true;  // sticking: J_c v = 0 holds with v = 0
  const Eigen::Vector3d& v = sp.base_velocity_mps;
  return std::abs(sp.normal.dot(v)) <= settings_.tangent_tol * std::max(1.0, v.norm()) &&
         s.contains(p_c + v * sp.walk_duration_s);
}

bool Realizer::arm_within_margin(const Eigen::VectorXd& q) const {
  const auto qa = q.segment<kArmDof>(arm_.idx_q);
  const double m = settings_.arm_limit_margin_rad;
  return (qa.array() >= arm_.lower_rad.array() + m).all() &&
         (qa.array() <= arm_.upper_rad.array() - m).all();
}

void Realizer::require_surfaces(const std::int32_t* surface, int n) const {
  for (int i = 0; i < n; ++i)
    require(surface[i] >= 0 && surface[i] < num_surfaces(),
            "surface index " + std::to_string(surface[i]) + " out of range [0, " +
                std::to_string(num_surfaces()) + ")");
}

Reason Realizer::solve(const ThetaVector& th, int surface, Workspace& ws, Eigen::VectorXd& q,
                       BasePose& pose, RealizationInfo& info, bool& solvable,
                       bool stop_early) const {
  const Surface& s = surfaces_[surface];
  const SurfaceSpec& sp = s.spec;
  solvable = false;
  q.resize(model_.nq);
  base_pose(s, th, pose);
  q.head<3>() = pose.p;
  Eigen::Quaterniond quat(pose.R);
  quat.normalize();
  if (quat.w() < 0) quat.coeffs() *= -1.0;
  q.segment<4>(3) = quat.coeffs();  // x, y, z, w
  q.segment<kArmDof>(arm_.idx_q) = th.segment<kArmDof>(kThetaArm);

  Reason reason = Reason::kAccepted;
  auto fail = [&](Reason r) {
    if (reason == Reason::kAccepted) reason = r;
  };
  const Eigen::Vector3d p_c = pose.p + pose.R * s.r_c;
  if (!s.contains(p_c)) fail(Reason::kC1Region);
  if (!walk_stays(s, p_c)) fail(Reason::kC2Walk);
  if (stop_early && reason != Reason::kAccepted) return reason;

  for (int i = 0; i < kNumFeet; ++i) {
    const LegGeometry& leg = legs_[i];
    const Eigen::Vector3d g_base = pose.R.transpose() * (foothold(s, th, i) - pose.p);
    Eigen::Vector3d q_leg;
    const Reason r = solve_leg_ik(leg, g_base, settings_.leg_extension_max, q_leg);
    if (r != Reason::kAccepted) {
      fail(r);
      q.segment<3>(leg.idx_q).setZero();
      return reason;  // the leg equations have no solution: not solvable
    }
    q.segment<3>(leg.idx_q) = q_leg;
    if (!within_limits(leg, q_leg)) fail(Reason::kLegLimits);
  }
  if (stop_early && reason != Reason::kAccepted) return reason;

  const ArmIkResult ik = solve_arm_ik(model_, ws.data, arm_, th.segment<kArmDof>(kThetaArm),
                                      sp.ee_target_m, settings_.arm, q, ws.arm);
  info.arm_iterations = ik.iterations;
  info.arm_residual_m = ik.residual_m;
  info.arm_lambda = ik.lambda;
  if (!ik.converged) {
    fail(Reason::kArmIk);
    return reason;
  }
  solvable = true;
  if (!arm_within_margin(q)) fail(Reason::kArmLimits);

  // Self-check at the assembled q: C1 plane, feet on their footholds.
  pinocchio::forwardKinematics(model_, ws.data, q);
  const Eigen::Vector3d pc_fk =
      pinocchio::updateFramePlacement(model_, ws.data, s.contact_frame).translation();
  if (std::abs(sp.normal.dot(pc_fk - sp.point_m)) > settings_.c1_tol_m) fail(Reason::kC1Plane);
  for (int i = 0; i < kNumFeet; ++i) {
    const Eigen::Vector3d f =
        pinocchio::updateFramePlacement(model_, ws.data, legs_[i].foot_frame).translation();
    if ((f - foothold(s, th, i)).norm() > settings_.c1_tol_m) fail(Reason::kLegIk);
  }
  // The costliest filter last, and skipped once a sample is rejected (generation).
  if (!(stop_early && reason != Reason::kAccepted) &&
      link_clearance_m(ws.data) < settings_.clearance_m)
    fail(Reason::kClearance);
  return reason;
}

double Realizer::link_clearance_m(const pinocchio::Data& data) const {
  double best = std::numeric_limits<double>::infinity();
  for (const JointBox& b : link_boxes_) {
    const pinocchio::SE3& M = data.oMi[b.joint];
    const Eigen::Vector3d c = M.act(b.centre);
    const Eigen::Matrix3d R = M.rotation() * b.axes;
    const Eigen::Vector3d reach = R.cwiseAbs() * b.half;  // half size of the box's world AABB
    for (const SolidSpec& s : solids_) {
      // The AABBs' gap bounds the boxes' separation from below: skip what cannot be closer.
      const double gap = std::max((s.lower_m - (c + reach)).maxCoeff(),
                                  ((c - reach) - s.upper_m).maxCoeff());
      if (gap >= best) continue;
      best = std::min(best, box_separation_m(c, R, b.half, s.lower_m, s.upper_m));
    }
  }
  return best;
}

void Realizer::link_clearance_batch(const double* q, int n, double* out, int threads) const {
  require(n >= 0 && threads >= 1, "n must be >= 0 and threads >= 1");
  const int nq = model_.nq;
  const int W = std::max(1, std::min(threads, n));
  std::vector<pinocchio::Data> data(W, pinocchio::Data(model_));
  common::parallel_for(n, threads, [&](int w, int i) {
    const Eigen::VectorXd qi = Eigen::Map<const Eigen::VectorXd>(q + static_cast<long>(i) * nq, nq);
    pinocchio::forwardKinematics(model_, data[w], qi);
    out[i] = link_clearance_m(data[w]);
  });
}

Reason Realizer::realize(const ThetaVector& theta, int surface, Workspace& ws, Eigen::VectorXd& q,
                         RealizationInfo* info, bool complete) const {
  require(surface >= 0 && surface < num_surfaces(), "surface index out of range");
  BasePose pose;
  RealizationInfo local;
  bool solvable = false;
  const Reason r = solve(theta, surface, ws, q, pose, info ? *info : local, solvable, !complete);
  return r;
}

Reason Realizer::sensitivity(const ThetaVector& theta, int surface, Workspace& ws,
                             Eigen::VectorXd& q, SensitivityMatrix& Y, bool& solvable) const {
  require(surface >= 0 && surface < num_surfaces(), "surface index out of range");
  BasePose pose;
  RealizationInfo info;
  const Reason reason = solve(theta, surface, ws, q, pose, info, solvable, false);
  Y.setConstant(model_.nv, kThetaSize, std::numeric_limits<double>::quiet_NaN());
  if (!solvable) return reason;
  Y.setZero();
  // Base: linear rows in the base frame, angular rows = body angular rate.
  Y.topRows<3>() = pose.R.transpose() * pose.dp;
  Y.middleRows<3>(3) = pose.omega_body;
  const Eigen::Matrix<double, 6, kThetaSize> Yb = Y.topRows<6>();

  // Legs: J_f,leg Y_leg = ∂g/∂θ − J_f,base Y_base.
  for (int i = 0; i < kNumFeet; ++i) {
    const LegGeometry& leg = legs_[i];
    ws.J.setZero();
    pinocchio::computeFrameJacobian(model_, ws.data, q, leg.foot_frame,
                                    pinocchio::LOCAL_WORLD_ALIGNED, ws.J);
    Eigen::Matrix<double, 3, kThetaSize> rhs = -ws.J.topLeftCorner<3, 6>() * Yb;
    rhs(0, kThetaFeet + 2 * i) += 1.0;
    rhs(1, kThetaFeet + 2 * i + 1) += 1.0;
    const Eigen::Matrix3d Jleg = ws.J.block<3, 3>(0, leg.idx_v);
    Y.middleRows<3>(leg.idx_v) = Jleg.partialPivLu().solve(rhs);
  }

  // Arm: differentiate the KKT equations.
  auto& J = ws.arm.J;
  pinocchio::computeFrameJacobian(model_, ws.data, q, arm_.ee_frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                  J);
  const Eigen::Vector3d& lam = info.arm_lambda;
  const Matrix37d Ja = J.block<3, kArmDof>(0, arm_.idx_v);
  Eigen::Matrix<double, kArmDof, 6> Mab;
  for (int i = 0; i < kArmDof; ++i)
    for (int j = 0; j < 6; ++j)
      Mab(i, j) = lam.dot(J.block<3, 1>(3, j).cross(J.block<3, 1>(0, arm_.idx_v + i)));
  Eigen::Matrix<double, 10, 10> K = Eigen::Matrix<double, 10, 10>::Zero();
  K.topLeftCorner<7, 7>() = Matrix7d::Identity() + lagrangian_hessian(arm_, J, lam);
  K.topRightCorner<7, 3>() = Ja.transpose();
  K.bottomLeftCorner<3, 7>() = Ja;
  Eigen::Matrix<double, 10, kThetaSize> rhs;
  rhs.topRows<7>() = -Mab * Yb;
  rhs.topRows<7>().middleCols<kArmDof>(kThetaArm) += Matrix7d::Identity();
  rhs.bottomRows<3>() = -J.topLeftCorner<3, 6>() * Yb;
  Y.middleRows<kArmDof>(arm_.idx_v) = K.partialPivLu().solve(rhs).topRows<kArmDof>();
  return reason;
}

Reason Realizer::check(const Eigen::VectorXd& q, int surface, Workspace& ws) const {
  require(surface >= 0 && surface < num_surfaces(), "surface index out of range");
  require(q.size() == model_.nq, "q has size " + std::to_string(q.size()) + ", expected nq = " +
                                     std::to_string(model_.nq));
  const Surface& s = surfaces_[surface];
  const SurfaceSpec& sp = s.spec;
  const double tol = settings_.check_tol_m;
  pinocchio::forwardKinematics(model_, ws.data, q);
  const Eigen::Vector3d p_c =
      pinocchio::updateFramePlacement(model_, ws.data, s.contact_frame).translation();
  if (!(std::abs(sp.normal.dot(p_c - sp.point_m)) <= tol)) return Reason::kC1Plane;
  if (!s.contains(p_c)) return Reason::kC1Region;
  if (!walk_stays(s, p_c)) return Reason::kC2Walk;
  for (const LegGeometry& leg : legs_) {
    const double z =
        pinocchio::updateFramePlacement(model_, ws.data, leg.foot_frame).translation().z();
    if (!(std::abs(z - settings_.foot_radius_m) <= tol)) return Reason::kFootGround;
  }
  for (const LegGeometry& leg : legs_) {
    // |thigh joint → foot| from the knee angle (law of cosines; solve_leg_ik's r).
    const double L1 = leg.thigh_length_m, L2 = leg.calf_length_m;
    const double r2 = L1 * L1 + L2 * L2 + 2.0 * L1 * L2 * std::cos(q[leg.idx_q + 2]);
    if (std::sqrt(std::max(0.0, r2)) > settings_.leg_extension_max * (L1 + L2))
      return Reason::kLegExtension;
  }
  for (const LegGeometry& leg : legs_)
    if (!within_limits(leg, q.segment<3>(leg.idx_q))) return Reason::kLegLimits;
  const Eigen::Vector3d p_ee =
      pinocchio::updateFramePlacement(model_, ws.data, arm_.ee_frame).translation();
  if (!((p_ee - sp.ee_target_m).norm() <= tol)) return Reason::kArmIk;
  auto& J = ws.arm.J;
  J.setZero();
  pinocchio::computeFrameJacobian(model_, ws.data, q, arm_.ee_frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                  J);
  if (arm_singular(J.block<3, kArmDof>(0, arm_.idx_v), settings_.arm)) return Reason::kArmIk;
  if (!arm_within_margin(q)) return Reason::kArmLimits;
  if (link_clearance_m(ws.data) < settings_.clearance_m) return Reason::kClearance;
  return Reason::kAccepted;
}

void Realizer::check_batch(const double* q, const std::int32_t* surface, int n,
                           std::uint8_t* reason, int threads) const {
  require(n >= 0 && threads >= 1, "n must be >= 0 and threads >= 1");
  require_surfaces(surface, n);
  const int nq = model_.nq;
  const int W = std::max(1, std::min(threads, n));
  std::vector<Workspace> ws;
  ws.reserve(W);
  for (int w = 0; w < W; ++w) ws.emplace_back(model_);
  std::vector<Eigen::VectorXd> qs(W, Eigen::VectorXd::Zero(nq));
  common::parallel_for(n, threads, [&](int w, int i) {
    qs[w] = Eigen::Map<const Eigen::VectorXd>(q + static_cast<long>(i) * nq, nq);
    reason[i] = static_cast<std::uint8_t>(check(qs[w], surface[i], ws[w]));
  });
}

void Realizer::realize_batch(const double* theta, const std::int32_t* surface, int n, double* q,
                             std::uint8_t* reason, std::int32_t* arm_iterations,
                             double* arm_residual, int threads, bool complete) const {
  require(n >= 0 && threads >= 1, "n must be >= 0 and threads >= 1");
  require_surfaces(surface, n);
  const int nq = model_.nq;
  std::vector<Workspace> ws;
  ws.reserve(std::max(1, std::min(threads, n)));
  for (int w = 0; w < std::max(1, std::min(threads, n)); ++w) ws.emplace_back(model_);
  std::vector<Eigen::VectorXd> qs(ws.size(), Eigen::VectorXd::Zero(nq));
  common::parallel_for(n, threads, [&](int w, int i) {
    const ThetaVector th = Eigen::Map<const ThetaVector>(theta + static_cast<long>(i) * kThetaSize);
    RealizationInfo info;
    BasePose pose;
    bool solvable = false;
    const Reason r = solve(th, surface[i], ws[w], qs[w], pose, info, solvable, !complete);
    Eigen::Map<Eigen::VectorXd>(q + static_cast<long>(i) * nq, nq) = qs[w];
    reason[i] = static_cast<std::uint8_t>(r);
    if (arm_iterations) arm_iterations[i] = info.arm_iterations;
    if (arm_residual) arm_residual[i] = info.arm_residual_m;
  });
}

void Realizer::sensitivity_batch(const double* theta, const std::int32_t* surface, int n,
                                 double* q, std::uint8_t* reason, double* Y, int threads) const {
  require(n >= 0 && threads >= 1, "n must be >= 0 and threads >= 1");
  require_surfaces(surface, n);
  const int nq = model_.nq, nv = model_.nv;
  const int W = std::max(1, std::min(threads, n));
  std::vector<Workspace> ws;
  ws.reserve(W);
  for (int w = 0; w < W; ++w) ws.emplace_back(model_);
  std::vector<Eigen::VectorXd> qs(W, Eigen::VectorXd::Zero(nq));
  std::vector<SensitivityMatrix> Ys(W, SensitivityMatrix::Zero(nv, kThetaSize));
  common::parallel_for(n, threads, [&](int w, int i) {
    const ThetaVector th = Eigen::Map<const ThetaVector>(theta + static_cast<long>(i) * kThetaSize);
    bool solvable = false;
    const Reason r = sensitivity(th, surface[i], ws[w], qs[w], Ys[w], solvable);
    Eigen::Map<Eigen::VectorXd>(q + static_cast<long>(i) * nq, nq) = qs[w];
    reason[i] = static_cast<std::uint8_t>(r);
    Eigen::Map<SensitivityMatrix>(Y + static_cast<long>(i) * nv * kThetaSize, nv, kThetaSize) =
        Ys[w];
  });
}

}  // namespace ctcs::candidates
