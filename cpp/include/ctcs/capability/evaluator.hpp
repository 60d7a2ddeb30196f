// Exact evaluation of candidates: T1 screening and the directional LPs of SPEC §5, batched
// over candidates and run on several threads (one WholeBodyLp + LP solver per thread).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <functional>
#include <vector>

#include <Eigen/Core>
#include <pinocchio/multibody/model.hpp>

#include "ctcs/capability/whole_body_lp.hpp"
#include "ctcs/lp/dense_lp.hpp"

namespace ctcs::capability {

/// Status codes of one LP in an evaluation (int8 in the output arrays).
enum class EvalStatus : std::int8_t {
  kNotEvaluated = -1,
  kOptimal = 0,
  kInfeasible = 1,
  kUnbounded = 2,
  kIterationLimit = 3,
  kCapped = 4,                ///< optimal at t = t_max (an unbounded direction, reported at its cap)
  kInfeasibleAtAssembly = 5,  ///< a required joint rate alone breaks a joint limit
  kInvalidData = 6,           ///< the assembled LP has non-finite data (e.g. a singular leg)
};

/// One candidate's support (or ground-only when present = false).
struct CandidateSupport {
  SupportData support;
};

struct BatchRequest {
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> q;  ///< (N, nq)
  std::vector<SupportData> supports;  ///< (N,)
  TaskData task;
  std::vector<unsigned> phases;       ///< stance masks, bit i = foot i (FL, FR, RL, RR)
  bool screen_only = false;           ///< T1 only
  int threads = 2;
};

struct BatchResult {
  int num_candidates = 0, num_phases = 0, num_lps = 0;
  std::vector<std::int8_t> status;  ///< (N, P, L)
  std::vector<double> value;        ///< (N, P, L): t (reserve) of directional LPs, 0 for T1
  std::vector<double> margin;       ///< (N, P, L): nondegeneracy margin of the optimal basis
  std::vector<std::int32_t> iterations;  ///< (N, P, L): simplex iterations, both phases
  std::vector<std::int32_t> phase1_iterations;  ///< (N, P, L): of those, phase 1's
  long long lp_solves = 0;
  double seconds = 0.0;             ///< wall time [s]
};

/// The primal–dual pair of one LP, for sensitivities.
struct LpPair {
  EvalStatus status = EvalStatus::kNotEvaluated;
  double value = 0.0;
  double margin = 0.0;
  double primal_margin = 0.0, dual_margin = 0.0;
  Eigen::VectorXd x, y, z;
  lp::Basis basis;
  lp::LpProblem problem;
};

class Evaluator {
 public:
  Evaluator(const std::string& urdf_path, const LpLimits& limits);

  const std::vector<LpSpec>& lps(bool walking) const { return walking ? lps_walk_ : lps_stick_; }

  /// Evaluate a batch (GIL-free, multi-threaded).
  BatchResult evaluate(const BatchRequest& request) const;

  /// Solve one LP of one candidate and return its primal–dual pair and data.
  LpPair solve_one(const Eigen::VectorXd& q, const SupportData& support, const TaskData& task,
                   unsigned stance, const LpSpec& spec) const;

  /// d(reserve t*)/dq (nv,) for one LP at its optimal pair, as the derivative of the LP's
  /// Lagrangian in q with the pair held fixed (central differences of the assembled data
  /// along q ⊕ h e_k, the row set frozen at q). Tangent-space coordinates (nv,).
  Eigen::VectorXd dreserve_dq(const Eigen::VectorXd& q, const SupportData& support,
                              const TaskData& task, unsigned stance, const LpSpec& spec,
                              const LpPair& pair, double h = 1e-6) const;

  /// Gradients of every directional reserve with respect to the realization coordinates θ:
  /// dt*/dθ_k = −(d/ds) L(q ⊕ s Y_k) at the optimal pair held fixed (forward differences of the
  /// assembled data, row set frozen at q). Y: (N, nv·nθ) row-major per candidate (nv, nθ).
  /// Returns (N, P, L, nθ); entries of non-optimal LPs (incl. capped: t at its cap does not
  /// move to first order) are 0. The exact values/statuses are recomputed and returned too.
  /// At each perturbed q one LP per phase and shape is assembled for the wrench and reach LPs
  /// (they differ only in their t column, WholeBodyLp::t_column); mobility LPs one by one.
  struct GradientResult {
    BatchResult exact;
    std::vector<double> grad;  ///< (N, P, L, nθ)
    int n_theta = 0;
  };
  GradientResult gradients(const BatchRequest& request,
                           const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                               Eigen::RowMajor>& Y,
                           int n_theta, double h = 1e-6) const;

  /// Support-point Jacobians J_c(q) (N, 3, nv), LOCAL_WORLD_ALIGNED.
  std::vector<double> support_jacobians(
      const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>& q,
      const std::vector<int>& robot_point, int threads) const;

  const pinocchio::Model& model() const { return model_; }
  const LpLimits& limits() const { return limits_; }

 private:
  /// Called from the worker that solved it, for every optimal (uncapped) directional LP:
  /// (candidate, phase, LP index, its row mask, the solve, the assembled problem).
  using OnOptimal = std::function<void(int, int, int, const RowMask&, const lp::LpResult&,
                                       const lp::LpProblem&)>;
  BatchResult evaluate_impl(const BatchRequest& request, const OnOptimal* on_optimal) const;

  pinocchio::Model model_;
  LpLimits limits_;
  std::vector<LpSpec> lps_stick_, lps_walk_;
};

}  // namespace ctcs::capability
