// Candidate parameters θ (SPEC §4) and the typed reasons a sample is rejected.
//
// θ ∈ R^19 (docs/candidates.md, python/ctcs/candidates/theta.py):
//   [0:7)   q_s: arm posture seed, nero_joint1..7 [rad] (redundancy target of the arm IK)
//   7       base offset along the surface's first tangent t1 (world x) [m]
//   8       base offset along the second tangent t2 [m]: vertical surfaces (t2 = z) the base
//           height (wall) or the contact point's height (rails); horizontal tops (t2 = y) the
//           lateral base position
//   9, 10   base roll, pitch [rad]; yaw is 0 (the robot faces +x, the surface on its left)
//   [11:19) foothold offsets (dx, dy) [m] for FL, FR, RL, RR, from the nominal footholds
#pragma once

#include <array>
#include <cstdint>

namespace ctcs::candidates {

inline constexpr int kThetaSize = 19;
inline constexpr int kThetaArm = 0;     ///< first of the 7 arm-seed entries
inline constexpr int kArmDof = 7;
inline constexpr int kThetaAlong = 7;   ///< base offset along t1 [m]
inline constexpr int kThetaSecond = 8;  ///< offset along t2 [m]
inline constexpr int kThetaRoll = 9;    ///< [rad]
inline constexpr int kThetaPitch = 10;  ///< [rad]
inline constexpr int kThetaFeet = 11;   ///< (dx, dy) of FL, FR, RL, RR [m]
inline constexpr int kNumFeet = 4;

/// Why a sample was rejected (the first failing check, in this order of evaluation), or why a
/// given configuration is not a candidate (Realizer::check, its own order).
enum class Reason : std::uint8_t {
  kAccepted = 0,
  kC1Region = 1,     ///< the contact point p_c lies outside A_Π
  kC2Walk = 2,       ///< walking: v_b^d not tangent to Π, or p_c + v_b^d T leaves A_Π
  kLegIk = 3,        ///< a foothold is out of the leg's reach (no closed-form solution)
  kLegExtension = 4, ///< |thigh joint → foot| > leg_extension_max (thigh + calf)
  kLegLimits = 5,    ///< a leg joint outside its position limits
  kArmIk = 6,        ///< arm IK did not converge, or its solution is singular / not a minimiser
  kArmLimits = 7,    ///< an arm joint within arm_limit_margin_rad of its limits
  kC1Plane = 8,      ///< |n·(p_c − p_Π)| above tolerance at the assembled q (self-check)
  kFootGround = 9,   ///< a given q (Realizer::check): a foot centre is not on the ground
  kClearance = 10,   ///< a link box within clearance_m of a scene solid (clearance.hpp)
};
inline constexpr int kNumReasons = 11;

/// Lower-case names, indexed by Reason (the Python side reads these, never its own copy).
inline constexpr std::array<const char*, kNumReasons> kReasonNames = {
    "accepted", "c1_region", "c2_walk", "leg_ik", "leg_extension",
    "leg_limits", "arm_ik", "arm_limits", "c1_plane", "foot_ground", "clearance"};

inline const char* to_string(Reason r) { return kReasonNames[static_cast<int>(r)]; }

}  // namespace ctcs::candidates
