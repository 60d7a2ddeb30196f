#include "ctcs/model/robot_model.hpp"

#include <stdexcept>

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/joint/joint-free-flyer.hpp>
#include <pinocchio/parsers/urdf.hpp>

namespace ctcs::model {

RobotModel::RobotModel(const std::string& urdf_path) {
  pinocchio::urdf::buildModel(urdf_path, pinocchio::JointModelFreeFlyer(), model_);
  data_ = pinocchio::Data(model_);
}

double RobotModel::total_mass() const {
  double m = 0.0;
  for (const auto& inertia : model_.inertias) m += inertia.mass();
  return m;
}

std::vector<std::string> RobotModel::joint_names() const {
  std::vector<std::string> names;
  for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model_.njoints); ++j)
    names.push_back(model_.names[j]);
  return names;
}

std::vector<std::string> RobotModel::frame_names() const {
  std::vector<std::string> names;
  for (const auto& f : model_.frames) names.push_back(f.name);
  return names;
}

std::vector<std::pair<std::string, double>> RobotModel::body_masses() const {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& f : model_.frames)
    if (f.type == pinocchio::BODY) out.emplace_back(f.name, f.inertia.mass());
  return out;
}

pinocchio::FrameIndex RobotModel::frame_id(const std::string& name) const {
  if (!model_.existFrame(name)) throw std::invalid_argument("unknown frame '" + name + "'");
  return model_.getFrameId(name);
}

void RobotModel::check_q(const Eigen::VectorXd& q) const {
  if (q.size() != model_.nq)
    throw std::invalid_argument("q has size " + std::to_string(q.size()) + ", expected nq = " +
                                std::to_string(model_.nq));
  if (!q.allFinite()) throw std::invalid_argument("q contains NaN or inf");
}

Eigen::VectorXd RobotModel::gravity(const Eigen::VectorXd& q) {
  check_q(q);
  return pinocchio::computeGeneralizedGravity(model_, data_, q);
}

Eigen::MatrixXd RobotModel::frame_jacobian(const Eigen::VectorXd& q, const std::string& frame,
                                           JacobianFrame reference) {
  check_q(q);
  const auto id = frame_id(frame);
  const pinocchio::ReferenceFrame rf = reference == JacobianFrame::kLocal ? pinocchio::LOCAL
                                       : reference == JacobianFrame::kWorld
                                           ? pinocchio::WORLD
                                           : pinocchio::LOCAL_WORLD_ALIGNED;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(6, model_.nv);
  pinocchio::computeFrameJacobian(model_, data_, q, id, rf, J);
  return J;
}

Eigen::Matrix4d RobotModel::frame_placement(const Eigen::VectorXd& q, const std::string& frame) {
  check_q(q);
  const auto id = frame_id(frame);
  pinocchio::forwardKinematics(model_, data_, q);
  return pinocchio::updateFramePlacement(model_, data_, id).toHomogeneousMatrix();
}

Eigen::MatrixXd RobotModel::mass_matrix(const Eigen::VectorXd& q) {
  check_q(q);
  pinocchio::crba(model_, data_, q);
  Eigen::MatrixXd M = data_.M;
  M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
  return M;
}

}  // namespace ctcs::model
