// Clearance of the robot's links from the scene's solids (docs/candidates.md, "Clearance").
//
// Links are oriented boxes fixed in a model frame (python/ctcs/model/clearance.py fits them to
// the URDF's collision geometry); solids are axis-aligned boxes in the world (the scene's
// Surface.solids_m). Their separation is the separating-axis test over the 15 axes of two
// boxes (the 3 + 3 face normals and the 9 edge cross products), which is complete for two
// boxes: the largest gap along those axes is > 0 exactly when they are disjoint (and then a
// lower bound of their distance), and when they overlap its negative is the least overlap
// along them, the depth by which one must move to clear the other.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace ctcs::candidates {

/// A link box: centre [m] and axes (columns, a rotation) in frame `frame`, half extents [m].
struct LinkBoxSpec {
  std::string frame;
  Eigen::Vector3d centre_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half_extents_m = Eigen::Vector3d::Zero();
};

/// A solid of the scene: the world box [lower_m, upper_m] [m].
struct SolidSpec {
  std::string name;
  Eigen::Vector3d lower_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d upper_m = Eigen::Vector3d::Zero();
};

/// What the clearance filter checks: every link box against every solid.
struct ClearanceSpec {
  std::vector<LinkBoxSpec> links;
  std::vector<SolidSpec> solids;
};

/// Separation [m] of the oriented box (centre c, axes R, half extents e; world) from the
/// axis-aligned box [lo, hi]: the largest gap along the 15 separating axes (header comment).
double box_separation_m(const Eigen::Vector3d& c, const Eigen::Matrix3d& R,
                        const Eigen::Vector3d& e, const Eigen::Vector3d& lo,
                        const Eigen::Vector3d& hi);

}  // namespace ctcs::candidates
