// Closed-form foothold IK of a Go2 leg: hip abduction about x, thigh and calf about y.
//
// The geometry is read from the Pinocchio model (never hard-coded): the hip joint's origin
// in the base frame, the thigh joint's lateral offset d along the hip frame's y, the thigh
// length L1 (thigh → calf joint, along −z of the thigh frame) and the calf length L2 (calf
// joint → foot frame, along −z of the calf frame). The foot frame is the foot sphere's centre.
//
// Forward model in the base frame (hip origin h):
//   f − h = Rx(q_hip) [x, d, z]^T,  x = −L1 sin q_t − L2 sin(q_t + q_c),
//                                    z = −L1 cos q_t − L2 cos(q_t + q_c).
// The solution keeps the knee backward (q_c < 0), the branch of the nominal stand.
#pragma once

#include <Eigen/Core>
#include <pinocchio/multibody/model.hpp>

#include "ctcs/candidates/theta.hpp"

namespace ctcs::candidates {

struct LegGeometry {
  pinocchio::FrameIndex foot_frame = 0;
  int idx_q = 0;                  ///< q index of the hip joint; thigh, calf follow (+1, +2)
  int idx_v = 0;                  ///< v index of the hip joint; thigh, calf follow
  Eigen::Vector3d hip_origin_m;   ///< hip joint origin in the base frame [m]
  double thigh_offset_m = 0.0;    ///< d: thigh joint along the hip frame's y [m] (signed)
  double thigh_length_m = 0.0;    ///< L1 [m]
  double calf_length_m = 0.0;     ///< L2 [m]
  Eigen::Vector3d lower_rad, upper_rad;  ///< position limits (hip, thigh, calf) [rad]

  /// Reads the leg behind `foot_frame` from the model; throws std::invalid_argument if the
  /// chain is not (free-flyer root) → RX → RY → RY → foot with axis-aligned placements.
  static LegGeometry from_model(const pinocchio::Model& model, pinocchio::FrameIndex foot_frame);
};

/// Solve for (hip, thigh, calf) [rad] so that the foot centre is at `foot_in_base_m` (the
/// foothold expressed in the base frame, (3,) [m]).
/// Returns kAccepted, kLegIk (out of reach) or kLegExtension (|thigh joint → foot| above
/// extension_max·(L1 + L2)); joint limits are checked separately (within_limits()).
Reason solve_leg_ik(const LegGeometry& leg, const Eigen::Vector3d& foot_in_base_m,
                    double extension_max, Eigen::Vector3d& q_leg);

/// Whether q_leg (hip, thigh, calf) lies inside the leg's position limits.
bool within_limits(const LegGeometry& leg, const Eigen::Vector3d& q_leg);

}  // namespace ctcs::candidates
