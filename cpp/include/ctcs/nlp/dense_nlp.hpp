// A small dense NLP front end to Ipopt (3.11, Debian coinor-libipopt-dev).
//
//   min_x f(x)  s.t.  g_l <= g(x) <= g_u,  x_l <= x <= x_u
//
// Callbacks are plain C++ (no Python inside solver loops). The Hessian of the
// Lagrangian is optional: without it Ipopt runs limited-memory quasi-Newton.
#pragma once

#include <functional>
#include <string>

#include <Eigen/Core>

namespace ctcs::nlp {

enum class NlpStatus { kSolved, kAcceptable, kInfeasible, kIterationLimit, kTimeLimit, kError };

const char* to_string(NlpStatus s);

struct DenseNlp {
  int n = 0;  ///< number of variables
  int m = 0;  ///< number of constraints
  std::function<double(const Eigen::VectorXd&)> f;
  std::function<void(const Eigen::VectorXd&, Eigen::VectorXd&)> grad_f;           // (n,)
  std::function<void(const Eigen::VectorXd&, Eigen::VectorXd&)> g;                // (m,)
  std::function<void(const Eigen::VectorXd&, Eigen::MatrixXd&)> jac_g;            // (m, n)
  /// Optional: H = sigma ∇²f + Σ λ_i ∇²g_i, (n, n) symmetric.
  std::function<void(const Eigen::VectorXd&, double, const Eigen::VectorXd&, Eigen::MatrixXd&)>
      hess_lagrangian;
  Eigen::VectorXd x_l, x_u, g_l, g_u, x0;
};

struct IpoptSettings {
  double tol = 1e-8;
  int max_iter = 200;
  double max_cpu_time_s = 10.0;  ///< [s]
  int print_level = 0;
};

struct NlpResult {
  NlpStatus status = NlpStatus::kError;
  Eigen::VectorXd x;        ///< primal (n,)
  Eigen::VectorXd lambda;   ///< constraint multipliers (m,), Ipopt sign convention
  Eigen::VectorXd z_l, z_u; ///< bound multipliers (n,)
  double objective = 0.0;
  int iterations = 0;
  bool ok() const { return status == NlpStatus::kSolved || status == NlpStatus::kAcceptable; }
};

/// Validates the problem (sizes, finite x0, bounds ordered) and solves it with Ipopt.
NlpResult solve(const DenseNlp& problem, const IpoptSettings& settings = {});

/// Hock–Schittkowski problem 71, the classic Ipopt example: optimum f* = 17.0140173
/// at x* = (1, 4.7429994, 3.8211503, 1.3794082). A self-check of the Ipopt link.
DenseNlp hs071();

}  // namespace ctcs::nlp
