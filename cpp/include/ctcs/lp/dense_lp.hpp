// A dense, exact, allocation-free LP kernel for small LPs (docs/lp_kernel.md).
//
//   min_x  c^T x   s.t.  row_lo <= A x <= row_hi,   col_lo <= x <= col_hi
//
// n structural columns, m rows; bounds may be +-inf (free columns and rows), row_lo == row_hi
// is an equality row, col_lo == col_hi a fixed column. A is dense and ROW-MAJOR, (m, n).
//
// Algorithm: a bounded primal simplex in "active-set" (vertex) form: the basis is the n x n
// matrix of the n active constraints (column bounds and rows) that define the vertex, held as an
// explicit inverse with rank-1 updates and periodic Gauss-Jordan refactorisation; composite
// phase 1 (sum of scaled infeasibilities, long steps over breakpoints), steepest-edge pricing,
// Harris two-pass ratio test, bound flips, Bland's rule after a run of degenerate steps.
//
// Sign convention (KKT):  c - A^T y - z = 0,
//   y_i >= 0 when row i is active at row_lo, y_i <= 0 at row_hi, y_i = 0 when basic;
//   z_j >= 0 when column j is at col_lo,     z_j <= 0 at col_hi, z_j = 0 when basic.
// (For equality rows / fixed columns the sign is free.) This is HiGHS' convention for a
// minimisation.
//
// Scaling-aware quantities: s_i = ||a_i||_2 for a row (1 for a column bound). Primal tolerances
// and distances are measured as (activity gap) / s_i, i.e. as Euclidean distances in x-space;
// dual quantities as |multiplier| * s_i / ||c||_inf (1 when c == 0), i.e. relative to the cost.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace ctcs::lp {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// Solve status. A numerical breakdown that survives refactorisation is reported as
/// kIterationLimit (the LP was not solved), never as a wrong optimum.
enum class LpStatus : std::int8_t { kOptimal = 0, kInfeasible = 1, kUnbounded = 2, kIterationLimit = 3 };

const char* to_string(LpStatus s);

/// Per-variable basis status; the numbering is HiGHS' HighsBasisStatus.
/// kZero: nonbasic free column held at 0 (it has no finite bound).
enum class BasisStatus : std::int8_t { kLower = 0, kBasic = 1, kUpper = 2, kZero = 3 };

/// A basis: exactly m basic entries among the n + m (columns, rows) in a valid basis. Warm-start
/// bases may be anything (wrong counts, singular, statuses that name infinite bounds): the solver
/// repairs them.
struct Basis {
  std::vector<BasisStatus> col_status;  ///< (n,)
  std::vector<BasisStatus> row_status;  ///< (m,)
};

/// Non-owning view of an LP. All arrays contiguous; A row-major (m, n).
struct LpView {
  int n = 0;                       ///< structural columns
  int m = 0;                       ///< rows
  const double* c = nullptr;       ///< (n,)
  const double* A = nullptr;       ///< (m, n) row-major
  const double* row_lo = nullptr;  ///< (m,)
  const double* row_hi = nullptr;  ///< (m,)
  const double* col_lo = nullptr;  ///< (n,)
  const double* col_hi = nullptr;  ///< (n,)
};

/// An LP that owns its data.
struct LpProblem {
  Eigen::VectorXd c;       ///< objective (n,)
  RowMatrixXd A;           ///< constraint matrix (m, n), row-major
  Eigen::VectorXd row_lo;  ///< (m,), may hold -inf
  Eigen::VectorXd row_hi;  ///< (m,), may hold +inf
  Eigen::VectorXd col_lo;  ///< (n,), may hold -inf
  Eigen::VectorXd col_hi;  ///< (n,), may hold +inf

  int num_col() const { return static_cast<int>(c.size()); }
  int num_row() const { return static_cast<int>(row_lo.size()); }
  LpView view() const;
};

/// Returns an empty string when the LP is well formed, else a one-line reason: wrong sizes,
/// NaN anywhere, non-finite c or A, lo > hi, lo == +inf or hi == -inf.
std::string validate(const LpView& lp);

/// One settings struct; defaults live here only.
struct LpSettings {
  double primal_tol = 1e-9;   ///< feasibility, as a distance in x-space (gap / s_i)
  double dual_tol = 1e-10;    ///< dual feasibility, relative: |mult| * s_i / ||c||_inf
  double phase1_dual_tol = 1e-9;  ///< optimality of the phase-1 (infeasibility) objective
  double pivot_tol = 1e-9;    ///< smallest |g_i^T d| / (s_i ||d||_inf) admitted as a pivot
  int max_iterations = 0;     ///< 0: 20 (n + m) + 200
  int refactor_interval = 60; ///< rank-1 updates of B^-1 between refactorisations
  int degenerate_before_bland = 25;  ///< consecutive degenerate steps before Bland's rule
  int max_warm_swaps = 12;    ///< warm start: largest basis change applied by updates, else refactor
  bool crash = true;          ///< cold start: swap equality rows into the slack basis first
  bool portable_kernels = false;  ///< use the scalar kernels even where AVX2+FMA is available
  /// Phase 2 evaluates only the rows that can block ("lazy rows") in LPs of at least this many
  /// rows; in smaller ones it evaluates every row each iteration, which is cheaper there (the
  /// whole-body LPs have 48-110 rows; docs/lp_kernel.md).
  int lazy_rows_min_rows = 256;
};

struct LpResult {
  LpStatus status = LpStatus::kIterationLimit;
  double objective = 0.0;          ///< c^T x (meaningful when optimal)
  Eigen::VectorXd x;               ///< primal (n,)
  Eigen::VectorXd row_activity;    ///< A x (m,)
  Eigen::VectorXd y;               ///< row duals (m,), sign convention above
  Eigen::VectorXd z;               ///< column reduced costs (n,), sign convention above
  Eigen::VectorXd ray;             ///< unbounded: x + s ray feasible for s >= 0, c^T ray < 0,
                                   ///< ||ray||_inf = 1; else zeros (n,)
  Basis basis;                     ///< final basis
  int iterations = 0;              ///< simplex iterations (phase 1 + phase 2, incl. flips)
  int phase1_iterations = 0;
  /// Nondegeneracy margin = min(primal_margin, dual_margin); +inf when both sets are empty.
  double margin = 0.0;
  /// min over basic columns/rows with a finite bound of (distance to nearest bound) / s_i.
  double primal_margin = 0.0;
  /// min over nonbasic columns/rows that are not fixed/equality of |multiplier| s_i / ||c||_inf
  /// (a nonbasic free column counts with its |z_j|, normally 0).
  double dual_margin = 0.0;
  double primal_infeasibility = 0.0;  ///< max scaled bound violation of the returned x
  double dual_infeasibility = 0.0;    ///< max scaled wrong-sign multiplier
  bool warm_started = false;          ///< a warm-start basis was used (after repair)
  int refactorizations = 0;

  bool ok() const { return status == LpStatus::kOptimal; }
};

/// Workspace + algorithm. Construct once for the largest sizes, then call solve() repeatedly:
/// solve() performs no heap allocation once `out` has the problem's shape (LpResult vectors are
/// resized only when n or m change). Not thread-safe: one Solver per thread.
///
/// The solver keeps its last basis factorisation. A warm start whose basis differs from the
/// solver's last final basis by a few swaps, on data that differ in a few columns of A
/// (the directional-LP pattern), is applied by rank-1 updates instead of a refactorisation.
class SolverImpl;  // the workspace (defined in dense_lp.cpp)

class Solver {
 public:
  Solver(int max_n, int max_m, const LpSettings& settings = {});
  ~Solver();
  Solver(const Solver& other);
  Solver& operator=(const Solver& other);
  Solver(Solver&&) noexcept;
  Solver& operator=(Solver&&) noexcept;

  /// warm: optional basis of an LP with the same (n, m). Throws std::invalid_argument if the
  /// LP exceeds the workspace or warm has the wrong sizes (data are NOT validated here; call
  /// validate() at the boundary).
  void solve(const LpView& lp, const Basis* warm, LpResult& out);
  const LpResult& solve(const LpProblem& lp, const Basis* warm = nullptr);
  const LpResult& solve(const LpView& lp, const Basis* warm = nullptr);

  const LpSettings& settings() const;
  /// Name of the dense kernels in use ("avx2+fma" or "generic").
  const char* kernel_name() const;
  int max_n() const;
  int max_m() const;
  /// Forget the cached factorisations (the next warm start refactorises).
  void reset_cache();

 private:
  std::unique_ptr<SolverImpl> impl_;
};

/// Batch of P independent LPs of identical shape (n, m), stacked contiguously, each followed by
/// an optional sequence of V variants (objective and/or one column of A replaced) that are
/// warm-started from each other. Solve s = 0 is the base LP, s = 1..V the variants.
struct BatchInput {
  int num_problems = 0, n = 0, m = 0;
  const double* c = nullptr;       ///< (P, n)
  const double* A = nullptr;       ///< (P, m, n) row-major
  const double* row_lo = nullptr;  ///< (P, m)
  const double* row_hi = nullptr;  ///< (P, m)
  const double* col_lo = nullptr;  ///< (P, n)
  const double* col_hi = nullptr;  ///< (P, n)
  int num_variants = 0;                       ///< V
  const double* variant_c = nullptr;          ///< (P, V, n), or null: variants use c
  int variant_col = -1;                       ///< column of A replaced in variants, or -1
  const double* variant_col_values = nullptr; ///< (P, V, m) when variant_col >= 0
};

/// Where a variant's warm start comes from.
enum class WarmStart : std::int8_t { kNone = 0, kPrevious = 1, kBase = 2 };

/// Caller-allocated outputs, S = 1 + V solves per problem, indexed [p][s]. Any pointer may be
/// null (not written) except status.
struct BatchOutput {
  std::int8_t* status = nullptr;      ///< (P, S) LpStatus values
  double* objective = nullptr;        ///< (P, S)
  double* x = nullptr;                ///< (P, S, n)
  double* row_activity = nullptr;     ///< (P, S, m)
  double* y = nullptr;                ///< (P, S, m)
  double* z = nullptr;                ///< (P, S, n)
  std::int8_t* col_status = nullptr;  ///< (P, S, n) BasisStatus values
  std::int8_t* row_status = nullptr;  ///< (P, S, m)
  std::int32_t* iterations = nullptr; ///< (P, S)
  double* margin = nullptr;           ///< (P, S)
};

/// Solves the batch over `threads` std::threads (one Solver each; problems handed out
/// dynamically). threads <= 1 runs in the calling thread. Validates nothing.
void solve_batch(const BatchInput& in, BatchOutput& out, const LpSettings& settings = {},
                 WarmStart warm = WarmStart::kPrevious, int threads = 2);

}  // namespace ctcs::lp
