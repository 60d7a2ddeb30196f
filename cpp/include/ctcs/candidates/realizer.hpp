// Candidate realization q(θ) and its sensitivity Y = D_θ q (SPEC §4), batched over threads.
//
// For a surface Π with unit normal n and tangents t1 (world x), t2 = n × t1, orthonormal:
//   * base orientation R = Ry(pitch) Rx(roll) (yaw 0);
//   * base position p = c1 t1 + c2 t2 + cn n with
//       c1 = along_anchor + θ_along,
//       c2 = second_anchor + θ_second                 (second_anchor_of = kBase), or
//       c2 = second_anchor + θ_second − t2·(R r_c)    (kContactPoint: p_c's t2-coordinate),
//       cn = n·p_Π − n·(R r_c)                        (C1 in closed form: n·(p_c − p_Π) = 0),
//     where p_c = p + R r_c is the surface's robot point (plate_face / plate_edge), rigid on
//     the base;
//   * legs: closed-form foothold IK (leg_ik.hpp) to g_i = stance + nominal offset_i +
//     (dx_i, dy_i, 0), with g_i,z = foot radius (the foot sphere on the ground z = 0);
//   * arm: IK to p_d (world) nearest the seed q_s (arm_ik.hpp).
// Filters, in order (the first failure is the reason): C1 region (p_c ∈ A_Π), C2 walk
// (walking: n·v = 0 and p_c + v T ∈ A_Π; sticking is trivially compatible: the stance feet are
// fixed and the base is still, so J_c v = 0 holds with v = 0), leg IK / extension, leg
// limits, arm IK, arm limits (margin), a final self-check of C1 at the assembled q, and the
// clearance of the links from the scene's solids (clearance.hpp).
//
// Sensitivity (tangent space, q(θ + dθ) ≈ integrate(q, Y dθ)), implicit function theorem:
//   base rows: linear R^T ∂p/∂θ, angular ω (body) of ∂R/∂θ = R[ω]×;
//   legs: J_f,leg Y_leg = ∂g/∂θ − J_f,base Y_base for each foot (LWA linear Jacobians);
//   arm: [H  J_aᵀ; J_a 0] [Y_a; ∂λ/∂θ] = [E_s − M_ab Y_base; −J_b Y_base], with
//        H = I + Σλ_k ∇²_aa p_k, (M_ab)_ij = λ·(ω_j × v_i) (base column j, arm column i),
//        E_s = ∂q_s/∂θ = [I_7 0].
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include "ctcs/candidates/arm_ik.hpp"
#include "ctcs/candidates/clearance.hpp"
#include "ctcs/candidates/leg_ik.hpp"
#include "ctcs/candidates/theta.hpp"
#include "ctcs/common/unset.hpp"

namespace ctcs::candidates {

using ThetaVector = Eigen::Matrix<double, kThetaSize, 1>;
/// Y: (nv, 19), row-major storage matches numpy (N, 25, 19) batches.
using SensitivityMatrix = Eigen::Matrix<double, Eigen::Dynamic, kThetaSize, Eigen::RowMajor>;

/// How θ_second positions the robot along t2.
enum class SecondAnchor : std::uint8_t {
  kBase = 0,          ///< the base's t2-coordinate is second_anchor + θ_second
  kContactPoint = 1,  ///< the contact point's t2-coordinate is second_anchor + θ_second
};

/// One surface as the realizer needs it (world frame, SI units). Built by the Python side
/// from the scene and the task (python/ctcs/candidates/realization.py).
struct SurfaceSpec {
  std::string name;
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();    ///< n_Π, unit, toward the robot
  Eigen::Vector3d tangent1 = Eigen::Vector3d::UnitX();  ///< t1 (world x)
  Eigen::Vector3d tangent2 = Eigen::Vector3d::UnitY();  ///< t2 = n × t1
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();    ///< p_Π [m]
  Eigen::Matrix<double, Eigen::Dynamic, 3> polygon_m;   ///< A_Π (k, 3), counter-clockwise about n
  std::string robot_point;                              ///< "plate_face" or "plate_edge"
  Eigen::Vector3d stance_point_m = Eigen::Vector3d::Zero();  ///< support-frame origin [m]
  Eigen::Vector3d ee_target_m = Eigen::Vector3d::Zero();     ///< p_e^d in the world [m]
  double along_anchor_m = 0.0;   ///< nominal base coordinate along t1 [m]
  double second_anchor_m = 0.0;  ///< nominal t2-coordinate of the base or the contact point [m]
  SecondAnchor second_anchor_of = SecondAnchor::kBase;
  bool walking = false;
  Eigen::Vector3d base_velocity_mps = Eigen::Vector3d::Zero();  ///< v_b^d (walking) [m/s]
  double walk_duration_s = 0.0;  ///< T of the C2 check [s]
};

/// Filter parameters and numerical tolerances. The first three have their values in the
/// configuration (configs/robot/assembly.yaml, configs/ctcs.yaml `candidates`; set by
/// python/ctcs/candidates/realization.py): unset (NaN) here, and rejected by the Realizer
/// until set. The tolerances are the realizer's own and live here.
struct RealizerSettings {
  double foot_radius_m = kUnset;        ///< foot sphere radius: the foothold's height [m]
  double leg_extension_max = kUnset;    ///< |thigh joint → foot| ≤ this × (thigh + calf)
  double arm_limit_margin_rad = kUnset; ///< realised arm joints keep this margin to the limits [rad]
  double clearance_m = kUnset;          ///< least separation of a link box from a solid [m]
  double c1_tol_m = 1e-9;             ///< |n·(p_c − p_Π)| at the assembled q [m]
  double tangent_tol = 1e-9;          ///< |n·v| ≤ tangent_tol·max(1, |v|) for walking
  /// Realizer::check of a given q: |n·(p_c − p_Π)|, each foot centre's height above the
  /// ground minus the foot radius, and ‖p_ee − p_e^d‖ must be within this [m].
  double check_tol_m = 1e-6;
  ArmIkSettings arm;
};

/// Names of the model frames the realizer uses.
struct FrameNames {
  std::vector<std::string> feet = {"FL_foot", "FR_foot", "RL_foot", "RR_foot"};
  std::string ee = "ee";
};

/// Per-sample diagnostics of a realization.
struct RealizationInfo {
  int arm_iterations = 0;
  double arm_residual_m = 0.0;
  Eigen::Vector3d arm_lambda = Eigen::Vector3d::Zero();
};

class Realizer {
 public:
  /// model: the composite robot (free-flyer root); q_nominal (nq,): the nominal stand, whose
  /// foot positions relative to its base are the nominal foothold offsets. Throws
  /// std::invalid_argument on a bad surface, frame or size.
  /// clearance: the link boxes and the scene's solids of the clearance filter (empty: none).
  Realizer(pinocchio::Model model, const Eigen::VectorXd& q_nominal,
           std::vector<SurfaceSpec> surfaces, RealizerSettings settings,
           FrameNames frames = FrameNames(), const ClearanceSpec& clearance = ClearanceSpec());

  const pinocchio::Model& model() const { return model_; }
  int num_surfaces() const { return static_cast<int>(surfaces_.size()); }
  const SurfaceSpec& surface(int i) const { return surfaces_.at(i).spec; }
  const RealizerSettings& settings() const { return settings_; }
  /// Nominal foothold offsets from the base (xy) [m], (4, 2), FL, FR, RL, RR.
  Eigen::Matrix<double, kNumFeet, 2> nominal_foot_offsets_m() const { return foot_offsets_; }
  /// Contact point r_c of surface i in the base frame [m].
  Eigen::Vector3d contact_offset_m(int i) const { return surfaces_.at(i).r_c; }

  /// Scratch for one worker.
  struct Workspace {
    pinocchio::Data data;
    ArmIkWorkspace arm;
    Eigen::Matrix<double, 6, Eigen::Dynamic> J;  ///< (6, nv) scratch frame Jacobian
    explicit Workspace(const pinocchio::Model& model);
  };
  Workspace make_workspace() const { return Workspace(model_); }

  /// Realise one θ on surface `surface`; q (nq,) receives the configuration. Returns the
  /// first failing check or kAccepted. complete = false stops at the first failing filter (q
  /// then holds what was built so far: generation); complete = true solves every equation that
  /// has a solution even past a failing region or limit filter (finite differences, diagnosis).
  Reason realize(const ThetaVector& theta, int surface, Workspace& ws, Eigen::VectorXd& q,
                 RealizationInfo* info = nullptr, bool complete = false) const;

  /// Realise and differentiate: Y (nv, 19). Y is computed whenever the realization equations
  /// are solved (legs and arm IK succeeded), even if a region filter rejects the sample;
  /// `solvable` says whether it was. Returns the realization's reason.
  Reason sensitivity(const ThetaVector& theta, int surface, Workspace& ws, Eigen::VectorXd& q,
                     SensitivityMatrix& Y, bool& solvable) const;

  /// Whether a given configuration q (nq,) is a candidate on surface `surface`: the same
  /// conditions a realization meets, checked on q itself (no θ), positions to
  /// settings().check_tol_m. In order, the first failure is returned: kC1Plane (the robot point
  /// is off the plane), kC1Region (outside A_Π), kC2Walk (walking: v_b^d not tangent, or the
  /// point leaves A_Π over the walk), kFootGround (a foot centre not at foot_radius_m above the
  /// ground z = 0), kLegExtension, kLegLimits, kArmIk (the end effector is not at p_e^d, or the
  /// arm is singular there), kArmLimits (within arm_limit_margin_rad of a limit), kClearance;
  /// else kAccepted. The base quaternion must be unit (the caller checks; q is not normalised).
  Reason check(const Eigen::VectorXd& q, int surface, Workspace& ws) const;

  /// Least separation [m] of any link box from any solid at the joint placements in `data`
  /// (forward kinematics done); +inf without boxes or solids. Negative: the least overlap.
  double link_clearance_m(const pinocchio::Data& data) const;
  /// link_clearance_m of q (n, nq) row-major → out (n,). threads ≥ 1.
  void link_clearance_batch(const double* q, int n, double* out, int threads) const;

  /// Batches: theta (n, 19) row-major, surface (n,); outputs q (n, nq), reason (n,),
  /// arm_iterations (n,), arm_residual (n,) (any output may be null except q and reason).
  /// threads ≥ 1 std::threads (one Workspace each); deterministic for any thread count.
  void realize_batch(const double* theta, const std::int32_t* surface, int n, double* q,
                     std::uint8_t* reason, std::int32_t* arm_iterations, double* arm_residual,
                     int threads, bool complete = false) const;
  /// check() of q (n, nq) row-major on surface (n,); reason (n,). threads ≥ 1.
  void check_batch(const double* q, const std::int32_t* surface, int n, std::uint8_t* reason,
                   int threads) const;
  /// Y (n, nv, 19) row-major; NaN where the realization equations could not be solved.
  void sensitivity_batch(const double* theta, const std::int32_t* surface, int n, double* q,
                         std::uint8_t* reason, double* Y, int threads) const;

 private:
  struct Surface {
    SurfaceSpec spec;
    pinocchio::FrameIndex contact_frame = 0;
    Eigen::Vector3d r_c;  ///< contact point in the base frame [m]
    Eigen::Matrix<double, Eigen::Dynamic, 3> inward;  ///< unit inward normals of A_Π's edges
    Eigen::VectorXd offset;                           ///< inward_i · a_i
    bool contains(const Eigen::Vector3d& p) const;    ///< Surface.contains (margin 0)
  };
  struct BasePose {
    Eigen::Matrix3d R;
    Eigen::Vector3d p;
    Eigen::Matrix<double, 3, kThetaSize> dp;         ///< ∂p/∂θ (world)
    Eigen::Matrix<double, 3, kThetaSize> omega_body; ///< body angular rate per unit θ
  };
  void base_pose(const Surface& s, const ThetaVector& theta, BasePose& out) const;
  /// C2 (walking): v_b^d tangent to Π and p_c + v_b^d T inside A_Π; true in sticking mode.
  bool walk_stays(const Surface& s, const Eigen::Vector3d& p_c) const;
  /// Every arm joint of q at least arm_limit_margin_rad inside its limits.
  bool arm_within_margin(const Eigen::VectorXd& q) const;
  /// Throws unless every surface[i] (i < n) indexes a surface.
  void require_surfaces(const std::int32_t* surface, int n) const;
  Eigen::Vector3d foothold(const Surface& s, const ThetaVector& theta, int foot) const;
  /// stop_early: return at the first failing filter (generation); otherwise keep solving
  /// through region and limit filters so that Y exists wherever the equations are solvable.
  Reason solve(const ThetaVector& theta, int surface, Workspace& ws, Eigen::VectorXd& q,
               BasePose& pose, RealizationInfo& info, bool& solvable, bool stop_early) const;

  /// A link box in its parent joint's frame.
  struct JointBox {
    pinocchio::JointIndex joint = 0;
    Eigen::Vector3d centre;
    Eigen::Matrix3d axes;
    Eigen::Vector3d half;
  };

  pinocchio::Model model_;
  std::vector<Surface> surfaces_;
  std::vector<JointBox> link_boxes_;
  std::vector<SolidSpec> solids_;
  RealizerSettings settings_;
  std::vector<LegGeometry> legs_;
  ArmChain arm_;
  Eigen::Matrix<double, kNumFeet, 2> foot_offsets_;
  pinocchio::FrameIndex base_frame_ = 0;
};

}  // namespace ctcs::candidates
