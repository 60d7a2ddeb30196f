#include "ctcs/candidates/arm_ik.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/multibody/joint/joints.hpp>

namespace ctcs::candidates {

ArmChain ArmChain::from_model(const pinocchio::Model& model, pinocchio::FrameIndex ee_frame) {
  if (ee_frame >= model.frames.size())
    throw std::invalid_argument("ArmChain: end-effector frame index out of range");
  const auto& support = model.supports[model.frames[ee_frame].parentJoint];
  // support = [universe, root, arm joints...]
  if (support.size() != 2 + kArmDof || support[1] != 1)
    throw std::invalid_argument("ArmChain: frame '" + model.frames[ee_frame].name +
                                "' is not 7 joints below the free-flyer root");
  ArmChain a;
  a.ee_frame = ee_frame;
  a.idx_q = model.joints[support[2]].idx_q();
  a.idx_v = model.joints[support[2]].idx_v();
  for (int k = 0; k < kArmDof; ++k) {
    const auto& j = model.joints[support[2 + k]];
    if (j.nq() != 1 || j.nv() != 1 || j.idx_q() != a.idx_q + k || j.idx_v() != a.idx_v + k)
      throw std::invalid_argument("ArmChain: arm joints are not 1-DoF and consecutive");
    a.lower_rad[k] = model.lowerPositionLimit[a.idx_q + k];
    a.upper_rad[k] = model.upperPositionLimit[a.idx_q + k];
  }
  return a;
}

bool arm_singular(const Matrix37d& Ja, const ArmIkSettings& settings) {
  const Eigen::JacobiSVD<Matrix37d> svd(Ja);
  return svd.singularValues()(2) < settings.min_singular_value;
}

Matrix7d lagrangian_hessian(const ArmChain& arm, const Eigen::Matrix<double, 6, Eigen::Dynamic>& J,
                            const Eigen::Vector3d& lambda) {
  Matrix7d H;
  for (int i = 0; i < kArmDof; ++i) {
    for (int j = i; j < kArmDof; ++j) {
      // i is the ancestor (or j itself): ∂²p/∂q_i∂q_j = ω_i × v_j.
      const Eigen::Vector3d w = J.template block<3, 1>(3, arm.idx_v + i);
      const Eigen::Vector3d v = J.template block<3, 1>(0, arm.idx_v + j);
      H(i, j) = H(j, i) = lambda.dot(w.cross(v));
    }
  }
  return H;
}

ArmIkResult solve_arm_ik(const pinocchio::Model& model, pinocchio::Data& data, const ArmChain& arm,
                         const Vector7d& q_s, const Eigen::Vector3d& p_d,
                         const ArmIkSettings& settings, Eigen::VectorXd& q, ArmIkWorkspace& ws) {
  ArmIkResult res;
  auto qa = q.segment<kArmDof>(arm.idx_q);
  qa = q_s;
  Eigen::Matrix<double, 10, 10> K;
  Eigen::Matrix<double, 10, 1> rhs;
  Matrix37d Ja;
  Eigen::Vector3d r;
  Eigen::Vector3d lam = Eigen::Vector3d::Zero();
  Vector7d F1;
  for (int it = 0;; ++it) {
    pinocchio::computeFrameJacobian(model, data, q, arm.ee_frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                    ws.J);
    r = p_d - data.oMf[arm.ee_frame].translation();
    Ja = ws.J.template block<3, kArmDof>(0, arm.idx_v);
    const Vector7d e = qa - q_s;
    const Eigen::Matrix3d A = Ja * Ja.transpose();
    const Eigen::LDLT<Eigen::Matrix3d> A_ldlt(A);
    lam = -A_ldlt.solve(Ja * e);  // least-squares multiplier of the stationarity equation
    F1 = e + Ja.transpose() * lam;
    res.residual_m = r.norm();
    res.stationarity = F1.norm();
    res.iterations = it;
    if (!std::isfinite(res.residual_m) || !std::isfinite(res.stationarity)) return res;
    if ((res.residual_m <= settings.polish_tol_m && res.stationarity <= settings.polish_tol_m) ||
        it >= settings.max_iter)
      break;
    Vector7d delta;
    if (res.residual_m < settings.newton_switch_m) {
      // Newton on the KKT system: [H Jᵀ; J 0] [δ; λ⁺] = [−(q_a − q_s); p_d − p].
      K.setZero();
      K.topLeftCorner<7, 7>() = Matrix7d::Identity() + lagrangian_hessian(arm, ws.J, lam);
      K.topRightCorner<7, 3>() = Ja.transpose();
      K.bottomLeftCorner<3, 7>() = Ja;
      rhs.head<7>() = -e;
      rhs.tail<3>() = r;
      delta = K.partialPivLu().solve(rhs).head<7>();
    } else {
      // Gauss–Newton with the minimum-norm correction: δ = −F1 + J⁺ r.
      delta = -F1 + Ja.transpose() * A_ldlt.solve(r);
      const double m = delta.cwiseAbs().maxCoeff();
      if (m > settings.max_step_rad) delta *= settings.max_step_rad / m;
    }
    if (!delta.allFinite()) return res;
    qa += delta;
  }
  res.lambda = lam;
  if (res.residual_m > settings.tol_m || res.stationarity > settings.tol_m) return res;
  // Regularity: full-rank J_a and a positive-definite reduced Hessian.
  if (arm_singular(Ja, settings)) return res;
  const Eigen::HouseholderQR<Eigen::Matrix<double, 7, 3>> qr(Ja.transpose());
  const Matrix7d Q = qr.householderQ() * Matrix7d::Identity();
  const Eigen::Matrix<double, 7, 4> Z = Q.rightCols<4>();
  const Matrix7d H = Matrix7d::Identity() + lagrangian_hessian(arm, ws.J, lam);
  const Eigen::Matrix4d Hr = Z.transpose() * H * Z;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(Hr, Eigen::EigenvaluesOnly);
  if (eig.eigenvalues()(0) < settings.min_reduced_curvature) return res;
  res.converged = true;
  return res;
}

}  // namespace ctcs::candidates
