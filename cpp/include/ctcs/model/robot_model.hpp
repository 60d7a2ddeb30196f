// Composite robot model (Go2 + NERO arm + support plate) on Pinocchio's C++ library.
//
// The model is built from the composite URDF that the Python side assembles from the
// files in configs/robot (python/ctcs/model/description.py); C++ and Python load the very
// same file, so there is one description. The root joint is a free flyer:
// q = (p_base [m] (3), quat_base xyzw (4), joints [rad] (19)), nq = 26;
// v = (v_base [m/s] in the base frame (3), w_base [rad/s] in the base frame (3),
// joint rates [rad/s] (19)), nv = 25.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

namespace ctcs::model {

/// Reference frame in which a frame Jacobian is expressed (Pinocchio's names).
enum class JacobianFrame { kLocal, kWorld, kLocalWorldAligned };

class RobotModel {
 public:
  /// urdf_path: composite URDF; the root gets a free-flyer joint.
  explicit RobotModel(const std::string& urdf_path);

  const pinocchio::Model& model() const { return model_; }
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  /// Total mass [kg].
  double total_mass() const;
  /// Names of the joints with at least one DoF, in tree order (root_joint first).
  std::vector<std::string> joint_names() const;
  /// Names of all frames, in Pinocchio order.
  std::vector<std::string> frame_names() const;
  /// Mass [kg] of each body frame (link), keyed as frame_names order of BODY frames.
  std::vector<std::pair<std::string, double>> body_masses() const;
  /// Frame id; throws std::invalid_argument for an unknown name.
  pinocchio::FrameIndex frame_id(const std::string& name) const;

  // Single-threaded convenience API on an internal scratch Data (not thread safe;
  // the batch kernels own one pinocchio::Data per worker).

  /// Generalized gravity g(q) [N, N·m], (nv,). q: (nq,).
  Eigen::VectorXd gravity(const Eigen::VectorXd& q);
  /// Frame Jacobian (6, nv), rows (linear [m/s], angular [rad/s]) per unit v.
  Eigen::MatrixXd frame_jacobian(const Eigen::VectorXd& q, const std::string& frame,
                                 JacobianFrame reference);
  /// World placement of a frame as a 4x4 homogeneous matrix [m].
  Eigen::Matrix4d frame_placement(const Eigen::VectorXd& q, const std::string& frame);
  /// Joint-space inertia matrix M(q) (nv, nv), symmetric.
  Eigen::MatrixXd mass_matrix(const Eigen::VectorXd& q);

 private:
  void check_q(const Eigen::VectorXd& q) const;

  pinocchio::Model model_;
  pinocchio::Data data_;
};

}  // namespace ctcs::model
