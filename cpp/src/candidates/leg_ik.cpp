#include "ctcs/candidates/leg_ik.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <pinocchio/multibody/joint/joints.hpp>

namespace ctcs::candidates {

namespace {

constexpr double kGeomTol = 1e-9;  // tolerance on "axis-aligned" placements [m, 1]

void require(bool ok, const std::string& msg) {
  if (!ok) throw std::invalid_argument("LegGeometry: " + msg);
}

double wrap_pi(double a) {
  a = std::remainder(a, 2.0 * M_PI);  // (−π, π]
  return a;
}

}  // namespace

LegGeometry LegGeometry::from_model(const pinocchio::Model& model,
                                    pinocchio::FrameIndex foot_frame) {
  require(foot_frame < model.frames.size(), "foot frame index out of range");
  const auto& frame = model.frames[foot_frame];
  const auto calf = frame.parentJoint;
  require(calf > 0, "foot frame '" + frame.name + "' is not attached to a joint");
  const auto thigh = model.parents[calf];
  const auto hip = model.parents[thigh];
  require(thigh > 0 && hip > 0 && model.parents[hip] == 1,
          "foot '" + frame.name + "' is not three joints below the free-flyer root");
  require(model.joints[hip].shortname() == "JointModelRX", "hip of '" + frame.name + "' is not RX");
  require(model.joints[thigh].shortname() == "JointModelRY",
          "thigh of '" + frame.name + "' is not RY");
  require(model.joints[calf].shortname() == "JointModelRY", "calf of '" + frame.name + "' is not RY");
  const int iq = model.joints[hip].idx_q(), iv = model.joints[hip].idx_v();
  require(model.joints[thigh].idx_q() == iq + 1 && model.joints[calf].idx_q() == iq + 2 &&
              model.joints[thigh].idx_v() == iv + 1 && model.joints[calf].idx_v() == iv + 2,
          "joints of '" + frame.name + "' are not consecutive in q and v");
  const auto& Mh = model.jointPlacements[hip];
  const auto& Mt = model.jointPlacements[thigh];
  const auto& Mc = model.jointPlacements[calf];
  const auto& Mf = frame.placement;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  require((Mh.rotation() - I).norm() < kGeomTol && (Mt.rotation() - I).norm() < kGeomTol &&
              (Mc.rotation() - I).norm() < kGeomTol,
          "joint placements of '" + frame.name + "' are rotated");
  const Eigen::Vector3d t = Mt.translation(), c = Mc.translation(), f = Mf.translation();
  require(std::abs(t.x()) < kGeomTol && std::abs(t.z()) < kGeomTol,
          "thigh joint of '" + frame.name + "' is not offset along y only");
  require(std::abs(c.x()) < kGeomTol && std::abs(c.y()) < kGeomTol && c.z() < 0,
          "calf joint of '" + frame.name + "' is not below the thigh joint");
  require(std::abs(f.x()) < kGeomTol && std::abs(f.y()) < kGeomTol && f.z() < 0,
          "foot of '" + frame.name + "' is not below the calf joint");
  LegGeometry g;
  g.foot_frame = foot_frame;
  g.idx_q = iq;
  g.idx_v = iv;
  g.hip_origin_m = Mh.translation();
  g.thigh_offset_m = t.y();
  g.thigh_length_m = -c.z();
  g.calf_length_m = -f.z();
  for (int k = 0; k < 3; ++k) {
    g.lower_rad[k] = model.lowerPositionLimit[iq + k];
    g.upper_rad[k] = model.upperPositionLimit[iq + k];
  }
  return g;
}

Reason solve_leg_ik(const LegGeometry& leg, const Eigen::Vector3d& foot_in_base_m,
                    double extension_max, Eigen::Vector3d& q_leg) {
  const Eigen::Vector3d p = foot_in_base_m - leg.hip_origin_m;
  const double d = leg.thigh_offset_m, L1 = leg.thigh_length_m, L2 = leg.calf_length_m;
  // Abduction: (p_y, p_z) = Rx(q_hip) (d, z) with z < 0 the foot's height in the leg plane.
  const double yz2 = p.y() * p.y() + p.z() * p.z() - d * d;
  if (!(yz2 > 0.0)) return Reason::kLegIk;
  const double z = -std::sqrt(yz2);
  const double q_hip = wrap_pi(std::atan2(p.z(), p.y()) - std::atan2(z, d));
  // Sagittal two-link: (x, z) from the thigh joint; r = |thigh joint → foot|.
  const double x = p.x();
  const double r2 = x * x + z * z;
  const double r = std::sqrt(r2);
  if (r > extension_max * (L1 + L2)) return Reason::kLegExtension;
  const double c3 = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2);
  if (!(c3 >= -1.0 && c3 <= 1.0)) return Reason::kLegIk;
  const double q_calf = -std::acos(c3);  // knee backward
  const double q_thigh =
      std::atan2(-x, -z) - std::atan2(L2 * std::sin(q_calf), L1 + L2 * std::cos(q_calf));
  q_leg << q_hip, wrap_pi(q_thigh), q_calf;
  return Reason::kAccepted;
}

bool within_limits(const LegGeometry& leg, const Eigen::Vector3d& q_leg) {
  return (q_leg.array() >= leg.lower_rad.array()).all() &&
         (q_leg.array() <= leg.upper_rad.array()).all();
}

}  // namespace ctcs::candidates
