// Receding-horizon whole-body MPC (SPEC §7): centroidal dynamics with full kinematics,
// solved with Ipopt through a sparse TNLP (formulation: docs/controller.md).
//
// Coarse, OCS2-like API: set_observation, set_reference, solve(deadline). One Mpc is used by
// one thread at a time; the real-time controller runs it on a worker thread.
#pragma once

#include <memory>
#include <string>

#include <Eigen/Core>

#include "ctcs/mpc/types.hpp"

namespace ctcs::mpc {

class Mpc {
 public:
  /// urdf_path: the composite URDF (free-flyer root added); settings validated (throws
  /// std::invalid_argument naming the field).
  Mpc(const std::string& urdf_path, const MpcSettings& settings);
  ~Mpc();
  Mpc(const Mpc&) = delete;
  Mpc& operator=(const Mpc&) = delete;

  /// t_s [s]; q (nq,) with a unit quaternion; v (nv,). Throws on NaN/inf or wrong sizes.
  void set_observation(double t_s, const Eigen::VectorXd& q, const Eigen::VectorXd& v);
  /// Validates (sizes, finite, unit normal, known frame, μ ≥ 0, sliding needs a tangential
  /// base velocity) and stores the reference.
  void set_reference(const Reference& reference);

  /// Solves from the last observation. deadline_s: wall-clock budget [s] from the call
  /// (+inf: none, deterministic). A solve that misses its deadline or fails keeps the previous
  /// plan: the returned Plan then carries the previous arrays with status kDeadlineMissed /
  /// kFailed and this attempt's solve time and iterations.
  Plan solve(double deadline_s = std::numeric_limits<double>::infinity());

  /// The current (last accepted) plan.
  const Plan& plan() const;
  const MpcSettings& settings() const;
  int nq() const;
  int nv() const;
  double total_mass_kg() const;
  int solves() const;           ///< solve() calls
  int deadline_misses() const;  ///< solves stopped at (or finished after) their deadline
  int failures() const;         ///< solves that failed otherwise
  /// Ipopt's return of the latest solve, e.g. "success", "maxiter_exceeded",
  /// "local_infeasibility" ("none" before the first solve).
  std::string last_solver_status() const;
  /// Solves whose warm start failed and that were run again from a cold start.
  int cold_retries() const;
  /// Forget the previous solution: the next solve starts cold.
  void reset_warm_start();

  /// Test hook: maximum absolute difference between the analytic constraint Jacobian and
  /// central finite differences (step h) at the current warm-start point perturbed randomly
  /// (seed), over all rows; the gradient of the objective is checked too (second value).
  std::pair<double, double> derivative_check(double h, unsigned seed);
  /// Number of decision variables and constraint rows of the NLP.
  std::pair<int, int> nlp_size() const;

  struct Impl;  ///< defined in cpp/src/mpc/mpc.cpp

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace ctcs::mpc
