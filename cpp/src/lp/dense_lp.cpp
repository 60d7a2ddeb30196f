// Dense bounded primal simplex in active-set form (see dense_lp.hpp and docs/lp_kernel.md).
//
// Notation. Constraints k in [0, n + m): k < n is the bound of column k (normal e_k), k >= n is
// row i = k - n (normal a_i). Each has an interval [lo_k, hi_k] and an activity r_k = g_k^T x.
// The working set W holds n linearly independent active constraints; position p of W holds
// constraint wk_[p] at value wb_[p]; B (n x n) has the normals as rows, so x = B^-1 wb and the
// multipliers are lam = B^-T c (c = sum_p lam_p g_{wk[p]}). Leaving position p along
// d = sigma B^-1 e_p moves constraint wk_[p] off its bound (B d = sigma e_p) and keeps the
// others active; the objective changes at rate sigma lam_p.
#include "ctcs/lp/dense_lp.hpp"

#include "kernels.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <thread>

namespace ctcs::lp {

namespace {

using ConstVecMap = Eigen::Map<const Eigen::VectorXd>;
using VecMap = Eigen::Map<Eigen::VectorXd>;
using ConstRowMatMap = Eigen::Map<const RowMatrixXd>;
using RowMatMap = Eigen::Map<RowMatrixXd>;

inline double dot(const double* a, const double* b, int n) {
  return ConstVecMap(a, n).dot(ConstVecMap(b, n));
}

}  // namespace

const char* to_string(LpStatus s) {
  switch (s) {
    case LpStatus::kOptimal: return "optimal";
    case LpStatus::kInfeasible: return "infeasible";
    case LpStatus::kUnbounded: return "unbounded";
    case LpStatus::kIterationLimit: return "iteration_limit";
  }
  return "iteration_limit";
}

LpView LpProblem::view() const {
  LpView v;
  v.n = num_col();
  v.m = num_row();
  v.c = c.data();
  v.A = A.data();
  v.row_lo = row_lo.data();
  v.row_hi = row_hi.data();
  v.col_lo = col_lo.data();
  v.col_hi = col_hi.data();
  return v;
}

namespace {
// True when every entry is finite (exponent bits not all ones). Integer ors and no early exit,
// so the loop vectorises (validate runs on every assembled LP).
bool all_finite(const double* a, long k) {
  constexpr std::uint64_t kExp = 0x7ff0000000000000ULL;
  std::uint64_t bad = 0;
  for (long i = 0; i < k; ++i) {
    std::uint64_t b;
    std::memcpy(&b, a + i, sizeof b);
    bad |= static_cast<std::uint64_t>((b & kExp) == kExp);
  }
  return bad == 0;
}

// True when no bound pair is NaN, crossed, +inf below or −inf above (the cases validate names).
bool bounds_ok(const double* lo, const double* hi, int k) {
  bool ok = true;
  for (int i = 0; i < k; ++i) ok &= (lo[i] <= hi[i]) & (lo[i] != kInf) & (hi[i] != -kInf);
  return ok;
}
}  // namespace

std::string validate(const LpView& lp) {
  if (lp.n < 0 || lp.m < 0) return "negative dimensions";
  // Fast path: one branch-free pass; the messages below are built only for a bad LP.
  if (all_finite(lp.c, lp.n) && all_finite(lp.A, static_cast<long>(lp.m) * lp.n) &&
      bounds_ok(lp.col_lo, lp.col_hi, lp.n) && bounds_ok(lp.row_lo, lp.row_hi, lp.m))
    return {};
  auto bounds = [](const char* what, const double* lo, const double* hi, int k) -> std::string {
    for (int i = 0; i < k; ++i) {
      const double l = lo[i], h = hi[i];
      if (std::isnan(l) || std::isnan(h))
        return std::string(what) + " bound " + std::to_string(i) + " is NaN";
      if (l > h)
        return std::string(what) + " " + std::to_string(i) + ": lower bound " + std::to_string(l) +
               " > upper bound " + std::to_string(h);
      if (l == kInf) return std::string(what) + " " + std::to_string(i) + ": lower bound is +inf";
      if (h == -kInf) return std::string(what) + " " + std::to_string(i) + ": upper bound is -inf";
    }
    return {};
  };
  for (int j = 0; j < lp.n; ++j)
    if (!std::isfinite(lp.c[j])) return "c[" + std::to_string(j) + "] is not finite";
  for (long e = 0; e < static_cast<long>(lp.m) * lp.n; ++e)
    if (!std::isfinite(lp.A[e]))
      return "A[" + std::to_string(e / lp.n) + ", " + std::to_string(e % lp.n) + "] is not finite";
  std::string s = bounds("column", lp.col_lo, lp.col_hi, lp.n);
  if (!s.empty()) return s;
  return bounds("row", lp.row_lo, lp.row_hi, lp.m);
}

// ---------------------------------------------------------------------------------------------
// The workspace behind Solver. Everything is allocated in the constructor for (max_n, max_m).
class SolverImpl {
 public:
  SolverImpl(int max_n, int max_m, const LpSettings& settings);
  void solve(const LpView& lp, const Basis* warm, LpResult& out);
  void reset_cache() { cache_valid_ = sv_valid_ = false; }
  const char* kernel_name() const { return K_->name; }

  enum Side : std::int8_t { kAtLower = 0, kAtUpper = 1, kAtFixed = 2, kAtZero = 3 };

  // set-up
  void load(const LpView& lp);
  void choose_working_set(const Basis* warm);
  void install_working_set();
  bool refactor();
  void repair_working_set();
  bool try_update_to_target();
  int count_leaving(const int* wk) const;
  void crash_equalities();
  void restore_saved();
  void save_current();
  // algorithm
  void iterate(LpResult& out);
  double recompute_primal(bool refine = true);
  void recompute_duals(const double* cost);
  void classify_all();
  void reclassify();
  void refresh_gamma();
  void refresh_keys();
  void build_watch(double limit);
  void set_side(int p, std::int8_t side);
  void swap_update(int p, int k_enter, const double* d = nullptr, double sigma = 1.0);
  void left_mul_binv(const double* c, double* out);
  void row_of(int k, double* dst) const;
  void finish(LpStatus status, LpResult& out);

  LpSettings settings_;
  const kernels::Table* K_;  // dense kernels (AVX2+FMA or portable)
  int max_n_, max_m_;
  int n_ = 0, m_ = 0, nm_ = 0;
  LpView lp_{};
  double cost_norm_ = 1.0;
  int max_iter_ = 0;

  // per constraint k in [0, n+m): k < n column bound, else row k - n
  std::vector<double> lo_, hi_, scale_, iscale_, r_, delta_;
  bool duals_fresh_ = false;       // lam_ = refined B^-T c for the final working set
  std::vector<double> lot_, hit_;  // Harris-relaxed bounds lo - tol s, hi + tol s
  std::vector<double> pthr_;       // s_k, or +inf for constraints in W / violated (ratio test)
  std::vector<double> rr_;         // relaxed ratios of the last ratio test
  std::vector<double> viol_;       // -1 below, +1 above its relaxed bounds, 0 otherwise
  std::vector<double> wflag_;      // 1 for constraints in W, else 0 (mirror of pos_ >= 0)
  std::vector<int> vlist_;         // violated constraints
  // phase 2 "lazy rows": row k cannot block while key_[k] > path_ + step length, where
  // key_ = relaxed geometric slack at the last exact evaluation + path_ at that time and path_ is
  // the x-space path length walked since (|x - x_eval| <= path length).
  std::vector<double> key_;
  std::vector<int> list_;          // ratio-test constraints of the current iteration
  std::vector<int> watch_;         // rows whose key was < watch_limit_ (keys never decrease)
  std::vector<char> in_watch_;
  int watch_n_ = 0;
  double watch_limit_ = -kInf;
  std::vector<int> row_epoch_;     // r_[k] is exact iff row_epoch_[k] == epoch_ ...
  int epoch_ = 0, all_exact_epoch_ = -1;  // ... or all_exact_epoch_ == epoch_
  bool gamma_valid_ = false;       // gamma_ matches Binv_ (the last rank-1 update computed it)
  double path_ = 0.0, step_ema_ = 0.0;
  std::vector<double> psc_, pa_, pb_, score_;  // pricing: scale, wrong-sign coefficients, scores
  int nviol_ = 0;
  std::vector<int> pos_;       // position in the working set or -1
  std::vector<std::int8_t> target_side_;  // warm start: desired side, -1 if basic
  // working set (n positions)
  std::vector<int> wk_;              // constraint at position p
  std::vector<std::int8_t> wside_;   // Side
  std::vector<double> wb_;           // right-hand side (bound value) at position p
  std::vector<double> B_;            // (n, n) row-major: row p = normal of wk_[p]
  std::vector<double> Binv_;         // (n, n) row-major inverse of B_
  std::vector<double> lam_, gamma_, gamma2_, d_, u_, w_, v_, cost1_, tmpn_, tmpn2_, tmpc_;
  std::vector<int> rows_scratch_;
  std::vector<double> lu_;           // (n, n) scratch
  std::vector<int> ipiv_, order_;
  std::vector<double> bp_theta_, bp_weight_;
  std::vector<int> bp_k_, bp_idx_;
  std::vector<char> colmask_;
  std::vector<int> fpos_, fcol_, grow_;  // refactor: column → F index, F columns, general rows
  std::vector<double> rkcol_;            // refactor: one column of R_K
  // second factorisation slot: the start of the last warm-started solve (so that a sequence of
  // LPs warm-started from one base basis does not refactorise)
  std::vector<int> sv_wk_;
  std::vector<double> sv_B_, sv_Binv_, sv_gamma_, sv_gamma2_;
  bool sv_gamma_valid_ = false;
  bool sv_valid_ = false;
  int sv_updates_ = 0;
  bool cache_valid_ = false;
  int cache_n_ = -1, cache_m_ = -1;
  int updates_since_refactor_ = 0;
  int iterations_ = 0, phase1_iterations_ = 0, refactorizations_ = 0;
  bool warm_used_ = false;
  LpResult own_result_;
  friend class Solver;
};

// ---------------------------------------------------------------------------------------------
SolverImpl::SolverImpl(int max_n, int max_m, const LpSettings& settings)
    : settings_(settings),
      K_(settings.portable_kernels ? &kernels::generic_table() : &kernels::table()),
      max_n_(max_n),
      max_m_(max_m) {
  if (max_n < 0 || max_m < 0) throw std::invalid_argument("Solver: negative capacity");
  const std::size_t nm = static_cast<std::size_t>(max_n) + max_m;
  const std::size_t nn = static_cast<std::size_t>(max_n) * max_n;
  lo_.assign(nm, 0.0);
  hi_.assign(nm, 0.0);
  scale_.assign(nm, 1.0);
  iscale_.assign(nm, 1.0);
  r_.assign(nm, 0.0);
  delta_.assign(nm, 0.0);
  lot_.assign(nm, 0.0);
  hit_.assign(nm, 0.0);
  pthr_.assign(nm, 0.0);
  rr_.assign(nm, 0.0);
  viol_.assign(nm, 0.0);
  wflag_.assign(nm, 0.0);
  vlist_.assign(nm, 0);
  key_.assign(nm, 0.0);
  watch_.assign(nm, 0);
  in_watch_.assign(nm, 0);
  row_epoch_.assign(nm, 0);
  list_.assign(nm + 1, 0);
  pos_.assign(nm, -1);
  target_side_.assign(nm, -1);
  wk_.assign(max_n, -1);
  wside_.assign(max_n, kAtLower);
  wb_.assign(max_n, 0.0);
  B_.assign(nn, 0.0);
  Binv_.assign(nn, 0.0);
  sv_wk_.assign(max_n, -1);
  sv_B_.assign(nn, 0.0);
  sv_Binv_.assign(nn, 0.0);
  sv_gamma_.assign(max_n, 0.0);
  sv_gamma2_.assign(max_n, 0.0);
  lu_.assign(nn, 0.0);
  for (auto* v : {&lam_, &gamma_, &gamma2_, &d_, &u_, &w_, &v_, &cost1_, &tmpn_, &tmpn2_, &tmpc_, &psc_,
                  &pa_, &pb_, &score_})
    v->assign(max_n, 0.0);
  rows_scratch_.assign(max_n, 0);
  ipiv_.assign(max_n, 0);
  order_.assign(nm, 0);
  bp_theta_.assign(nm, 0.0);
  bp_weight_.assign(nm, 0.0);
  bp_k_.assign(nm, 0);
  bp_idx_.assign(2 * nm, 0);  // hard blocks followed by sorted breakpoints
  colmask_.assign(max_n, 0);
  fpos_.assign(max_n, 0);
  fcol_.assign(max_n, 0);
  grow_.assign(max_n, 0);
  rkcol_.assign(max_n, 0.0);
}


Solver::Solver(int max_n, int max_m, const LpSettings& settings)
    : impl_(std::make_unique<SolverImpl>(max_n, max_m, settings)) {}
Solver::~Solver() = default;
Solver::Solver(const Solver& other) : impl_(std::make_unique<SolverImpl>(*other.impl_)) {}
Solver& Solver::operator=(const Solver& other) {
  if (this != &other) impl_ = std::make_unique<SolverImpl>(*other.impl_);
  return *this;
}
Solver::Solver(Solver&&) noexcept = default;
Solver& Solver::operator=(Solver&&) noexcept = default;

void Solver::solve(const LpView& lp, const Basis* warm, LpResult& out) { impl_->solve(lp, warm, out); }

const LpResult& Solver::solve(const LpProblem& lp, const Basis* warm) {
  if (lp.A.rows() != lp.num_row() || lp.A.cols() != lp.num_col() ||
      lp.row_hi.size() != lp.row_lo.size() || lp.col_lo.size() != lp.c.size() ||
      lp.col_hi.size() != lp.c.size())
    throw std::invalid_argument("LpProblem: inconsistent sizes");
  impl_->solve(lp.view(), warm, impl_->own_result_);
  return impl_->own_result_;
}

const LpResult& Solver::solve(const LpView& lp, const Basis* warm) {
  impl_->solve(lp, warm, impl_->own_result_);
  return impl_->own_result_;
}

const LpSettings& Solver::settings() const { return impl_->settings_; }
const char* Solver::kernel_name() const { return impl_->kernel_name(); }
int Solver::max_n() const { return impl_->max_n_; }
int Solver::max_m() const { return impl_->max_m_; }
void Solver::reset_cache() { impl_->reset_cache(); }

void SolverImpl::solve(const LpView& lp, const Basis* warm, LpResult& out) {
  if (lp.n > max_n_ || lp.m > max_m_ || lp.n < 0 || lp.m < 0)
    throw std::invalid_argument("Solver: LP (" + std::to_string(lp.n) + " cols, " +
                                std::to_string(lp.m) + " rows) exceeds the workspace (" +
                                std::to_string(max_n_) + ", " + std::to_string(max_m_) + ")");
  if (warm && (warm->col_status.size() != static_cast<std::size_t>(lp.n) ||
               warm->row_status.size() != static_cast<std::size_t>(lp.m)))
    throw std::invalid_argument("Solver: warm-start basis has the wrong sizes");
  load(lp);
  iterations_ = phase1_iterations_ = refactorizations_ = 0;
  if (!warm) sv_valid_ = false;  // a cold solve starts a new problem: forget its start slot
  choose_working_set(warm);
  install_working_set();
  if (!warm && settings_.crash) crash_equalities();
  iterate(out);
}

// Cold start: equality rows must be active at any feasible point, so swap them into the slack
// basis directly (one rank-1 update each, no ratio test). Each replaces a column bound, free
// columns first, then the largest pivot |g_i^T B^-1 e_p| (stability).
void SolverImpl::crash_equalities() {
  const int n = n_;
  for (int i = 0; i < m_; ++i) {
    const int k = n + i;
    if (lo_[k] != hi_[k] || !std::isfinite(lo_[k]) || pos_[k] >= 0) continue;
    left_mul_binv(lp_.A + static_cast<long>(i) * n, w_.data());
    double wmax = 0.0;
    for (int p = 0; p < n; ++p) wmax = std::max(wmax, std::abs(w_[p]));
    if (wmax == 0.0) continue;
    int best = -1;
    double bv = 0.0;
    for (int p = 0; p < n; ++p) {
      if (wk_[p] >= n) continue;  // keep rows already in W
      const double a = std::abs(w_[p]);
      if (a < 1e-3 * wmax) continue;
      const double score = a * (wside_[p] == kAtZero ? 1e3 : 1.0);
      if (score > bv) {
        bv = score;
        best = p;
      }
    }
    if (best < 0) continue;
    swap_update(best, k);
    set_side(best, kAtFixed);
    wb_[best] = lo_[k];
  }
}

void SolverImpl::load(const LpView& lp) {
  if (lp.n != cache_n_ || lp.m != cache_m_) cache_valid_ = sv_valid_ = false;
  lp_ = lp;
  n_ = lp.n;
  m_ = lp.m;
  nm_ = n_ + m_;
  std::memcpy(lo_.data(), lp.col_lo, sizeof(double) * n_);
  std::memcpy(hi_.data(), lp.col_hi, sizeof(double) * n_);
  std::memcpy(lo_.data() + n_, lp.row_lo, sizeof(double) * m_);
  std::memcpy(hi_.data() + n_, lp.row_hi, sizeof(double) * m_);
  for (int j = 0; j < n_; ++j) scale_[j] = iscale_[j] = 1.0;
  if (m_ > 0) K_->row_scales(lp.A, m_, n_, scale_.data() + n_, iscale_.data() + n_);
  const double tol = settings_.primal_tol;
  for (int k = 0; k < nm_; ++k) {
    lot_[k] = lo_[k] - tol * scale_[k];
    hit_[k] = hi_[k] + tol * scale_[k];
  }
  double cn = 0.0;
  for (int j = 0; j < n_; ++j) cn = std::max(cn, std::abs(lp.c[j]));
  cost_norm_ = cn > 0.0 ? cn : 1.0;
  max_iter_ = settings_.max_iterations > 0 ? settings_.max_iterations : 20 * nm_ + 200;
}

void SolverImpl::row_of(int k, double* dst) const {
  if (k < n_) {
    std::fill(dst, dst + n_, 0.0);
    dst[k] = 1.0;
  } else {
    std::memcpy(dst, lp_.A + static_cast<long>(k - n_) * n_, sizeof(double) * n_);
  }
}

// Side for a nonbasic constraint asked to sit at `want_upper`, given its finite bounds.
// Returns -1 if the constraint cannot be nonbasic (a row without finite bounds).
static std::int8_t side_for(double lo, double hi, bool want_upper, bool is_col) {
  const bool lf = std::isfinite(lo), hf = std::isfinite(hi);
  if (lf && hf && lo == hi) return 2;  // kAtFixed
  if (want_upper) {
    if (hf) return 1;
    if (lf) return 0;
  } else {
    if (lf) return 0;
    if (hf) return 1;
  }
  return is_col ? 3 : -1;  // kAtZero for a free column
}

void SolverImpl::choose_working_set(const Basis* warm) {
  warm_used_ = warm != nullptr;
  std::memset(target_side_.data(), -1, static_cast<std::size_t>(nm_));
  if (warm) {
    for (int j = 0; j < n_; ++j) {
      switch (warm->col_status[j]) {
        case BasisStatus::kBasic: break;
        case BasisStatus::kLower: target_side_[j] = side_for(lo_[j], hi_[j], false, true); break;
        case BasisStatus::kUpper: target_side_[j] = side_for(lo_[j], hi_[j], true, true); break;
        case BasisStatus::kZero:
          target_side_[j] = side_for(lo_[j], hi_[j], std::abs(hi_[j]) < std::abs(lo_[j]), true);
          break;
      }
    }
    for (int i = 0; i < m_; ++i) {
      const int k = n_ + i;
      const BasisStatus s = warm->row_status[i];
      if (s == BasisStatus::kBasic) continue;
      if (s == BasisStatus::kLower) target_side_[k] = side_for(lo_[k], hi_[k], false, false);
      if (s == BasisStatus::kUpper) target_side_[k] = side_for(lo_[k], hi_[k], true, false);
    }
  } else {
    // Slack basis: every column at the bound its cost prefers (dual feasible where possible).
    for (int j = 0; j < n_; ++j) target_side_[j] = side_for(lo_[j], hi_[j], lp_.c[j] < 0.0, true);
  }
}

static double bound_value(std::int8_t side, double lo, double hi) {
  switch (side) {
    case 0: return lo;
    case 1: return hi;
    case 2: return lo;
    default: return 0.0;
  }
}

int SolverImpl::count_leaving(const int* wk) const {
  int c = 0;
  for (int p = 0; p < n_; ++p) c += target_side_[wk[p]] < 0;
  return c;
}

void SolverImpl::restore_saved() {
  const long nn = static_cast<long>(n_) * n_;
  std::memcpy(wk_.data(), sv_wk_.data(), sizeof(int) * n_);
  std::memcpy(B_.data(), sv_B_.data(), sizeof(double) * nn);
  std::memcpy(Binv_.data(), sv_Binv_.data(), sizeof(double) * nn);
  std::memcpy(gamma_.data(), sv_gamma_.data(), sizeof(double) * n_);
  std::memcpy(gamma2_.data(), sv_gamma2_.data(), sizeof(double) * n_);
  gamma_valid_ = sv_gamma_valid_;
  for (int k = 0; k < nm_; ++k) pos_[k] = -1;
  for (int p = 0; p < n_; ++p) pos_[wk_[p]] = p;
  updates_since_refactor_ = sv_updates_;
  cache_valid_ = true;
}

void SolverImpl::save_current() {
  const long nn = static_cast<long>(n_) * n_;
  std::memcpy(sv_wk_.data(), wk_.data(), sizeof(int) * n_);
  std::memcpy(sv_B_.data(), B_.data(), sizeof(double) * nn);
  std::memcpy(sv_Binv_.data(), Binv_.data(), sizeof(double) * nn);
  std::memcpy(sv_gamma_.data(), gamma_.data(), sizeof(double) * n_);
  std::memcpy(sv_gamma2_.data(), gamma2_.data(), sizeof(double) * n_);
  sv_gamma_valid_ = gamma_valid_;
  sv_updates_ = updates_since_refactor_;
  sv_valid_ = true;
}

void SolverImpl::install_working_set() {
  bool done = false, keep_saved = false;
  if (warm_used_) {
    const int from_last = cache_valid_ ? count_leaving(wk_.data()) : nm_;
    const int from_saved = sv_valid_ ? count_leaving(sv_wk_.data()) : nm_;
    if (from_saved < from_last) {
      restore_saved();
      keep_saved = from_saved == 0;  // the slot stays a valid start (data updates are redone)
    }
    if (cache_valid_ && 2 * updates_since_refactor_ < settings_.refactor_interval)
      done = try_update_to_target();
  }
  if (!done) {
    int count = 0;
    for (int k = 0; k < nm_; ++k) pos_[k] = -1;
    for (int k = 0; k < nm_ && count <= n_; ++k)
      if (target_side_[k] >= 0) {
        if (count < n_) {
          wk_[count] = k;
          pos_[k] = count;
        }
        ++count;
      }
    bool ok = false;
    if (count == n_) {
      for (int p = 0; p < n_; ++p) row_of(wk_[p], &B_[static_cast<long>(p) * n_]);
      ok = refactor();
    }
    if (!ok) {
      repair_working_set();
      if (!refactor()) {
        // Last resort: the slack basis (always nonsingular).
        for (int k = 0; k < nm_; ++k) target_side_[k] = -1;
        for (int j = 0; j < n_; ++j) target_side_[j] = side_for(lo_[j], hi_[j], false, true);
        for (int k = 0; k < nm_; ++k) pos_[k] = -1;
        for (int j = 0; j < n_; ++j) {
          wk_[j] = j;
          pos_[j] = j;
          row_of(j, &B_[static_cast<long>(j) * n_]);
        }
        refactor();
      }
    }
  }
  for (int p = 0; p < n_; ++p) {
    const int k = wk_[p];
    std::int8_t s = target_side_[k];
    if (s < 0) s = side_for(lo_[k], hi_[k], false, k < n_);
    if (s < 0) s = kAtZero;  // cannot happen: rows without bounds are never candidates
    set_side(p, s);
    wb_[p] = bound_value(s, lo_[k], hi_[k]);
  }
  cache_valid_ = true;
  cache_n_ = n_;
  cache_m_ = m_;
  if (warm_used_ && !(done && keep_saved)) save_current();
}

// Greedy choice of a nonsingular working set from the target: candidates in priority order
// (equalities and fixed columns, then other rows, then column bounds) are accepted when
// independent of those accepted before (elimination on normalised rows); missing directions
// are filled with column bounds.
void SolverImpl::repair_working_set() {
  int nc = 0;
  for (int pass = 0; pass < 3; ++pass)
    for (int k = 0; k < nm_; ++k) {
      if (target_side_[k] < 0) continue;
      const bool fixed = target_side_[k] == kAtFixed;
      const int cls = fixed ? 0 : (k >= n_ ? 1 : 2);
      if (cls == pass) order_[nc++] = k;
    }
  int acc = 0;  // accepted rows in lu_, pivot columns in ipiv_
  double* E = lu_.data();
  for (int k = 0; k < nm_; ++k) pos_[k] = -1;
  for (int j = 0; j < n_; ++j) colmask_[j] = 0;
  for (int t = 0; t < nc && acc < n_; ++t) {
    const int k = order_[t];
    double* row = E + static_cast<long>(acc) * n_;
    row_of(k, row);
    const double s = 1.0 / scale_[k];
    for (int j = 0; j < n_; ++j) row[j] *= s;
    for (int a = 0; a < acc; ++a) {
      const double* ea = E + static_cast<long>(a) * n_;
      const int pc = ipiv_[a];
      const double f = row[pc] / ea[pc];
      if (f != 0.0)
        for (int j = 0; j < n_; ++j) row[j] -= f * ea[j];
      row[pc] = 0.0;
    }
    int best = -1;
    double bv = 1e-9;
    for (int j = 0; j < n_; ++j)
      if (std::abs(row[j]) > bv) {
        bv = std::abs(row[j]);
        best = j;
      }
    if (best < 0) {
      target_side_[k] = -1;
      continue;
    }
    ipiv_[acc] = best;
    colmask_[best] = 1;
    wk_[acc] = k;
    pos_[k] = acc;
    ++acc;
  }
  for (int t = 0; t < nc; ++t)
    if (pos_[order_[t]] < 0) target_side_[order_[t]] = -1;
  for (int j = 0; j < n_ && acc < n_; ++j) {
    if (colmask_[j]) continue;
    // Column bounds of non-pivot columns complete the accepted rows to a nonsingular matrix.
    target_side_[j] = side_for(lo_[j], hi_[j], false, true);
    wk_[acc] = j;
    pos_[j] = acc;
    ++acc;
  }
  for (int p = 0; p < n_; ++p) row_of(wk_[p], &B_[static_cast<long>(p) * n_]);
}

// B⁻¹ of the working set: bound rows eliminated exactly, Gauss-Jordan with partial pivoting on
// the rest (D R_F, D: row normalisation).
bool SolverImpl::refactor() {
  const int n = n_;
  gamma_valid_ = false;
  ++refactorizations_;
  updates_since_refactor_ = 0;
  bool all_bounds = true;
  for (int p = 0; p < n && all_bounds; ++p) all_bounds = wk_[p] < n;
  if (all_bounds) {  // B is a permutation matrix
    std::fill(Binv_.begin(), Binv_.begin() + static_cast<long>(n) * n, 0.0);
    for (int p = 0; p < n; ++p) Binv_[static_cast<long>(wk_[p]) * n + p] = 1.0;
    return true;
  }
  // Bound rows (normals e_j) are eliminated exactly. With K the columns they fix, F the other
  // columns and R the general rows of B split by columns into R_K and R_F (r × r, r = |F|),
  // x_K = b_K and x_F = R_F⁻¹ (b_R − R_K b_K): only R_F is inverted (r³ + |K| r² flops instead
  // of n³; a T1 vertex has ~17 of its 25 working-set members on column bounds).
  int* fpos = fpos_.data();  // column → its index in F, or −1 for a column of K
  for (int j = 0; j < n; ++j) fpos[j] = 0;
  int r = 0;
  for (int p = 0; p < n; ++p) {
    const int k = wk_[p];
    if (k >= n) {
      grow_[r++] = p;
    } else if (fpos[k] < 0) {
      return false;  // the same column bound twice: B is singular
    } else {
      fpos[k] = -1;
    }
  }
  for (int j = 0, f = 0; j < n; ++j)
    if (fpos[j] == 0) {
      fcol_[f] = j;
      fpos[j] = f++;
    }
  // M = D R_F (D: normalisation of the general rows), inverted in place: M⁻¹ = R_F⁻¹ D⁻¹.
  double* M = lu_.data();
  for (int a = 0; a < r; ++a) {
    const int p = grow_[a];
    const double s = iscale_[wk_[p]];
    const double* b = &B_[static_cast<long>(p) * n];
    double* mr = M + static_cast<long>(a) * r;
    for (int c = 0; c < r; ++c) mr[c] = b[fcol_[c]] * s;
  }
  if (!K_->invert(M, r, ipiv_.data(), 1e-12)) return false;
  // R_F⁻¹ = M⁻¹ D, in place.
  for (int a = 0; a < r; ++a) {
    const double s = iscale_[wk_[grow_[a]]];
    for (int c = 0; c < r; ++c) M[static_cast<long>(c) * r + a] *= s;
  }
  std::fill(Binv_.begin(), Binv_.begin() + static_cast<long>(n) * n, 0.0);
  for (int c = 0; c < r; ++c) {
    const double* mr = M + static_cast<long>(c) * r;
    double* br = &Binv_[static_cast<long>(fcol_[c]) * n];
    for (int a = 0; a < r; ++a) br[grow_[a]] = mr[a];
  }
  for (int p = 0; p < n; ++p) {
    const int j = wk_[p];
    if (j >= n) continue;
    Binv_[static_cast<long>(j) * n + p] = 1.0;
    // column p of B⁻¹ on F: −R_F⁻¹ (column j of R_K)
    for (int a = 0; a < r; ++a) rkcol_[a] = B_[static_cast<long>(grow_[a]) * n + j];
    for (int c = 0; c < r; ++c) {
      const double* mr = M + static_cast<long>(c) * r;
      double acc = 0.0;
      for (int a = 0; a < r; ++a) acc += mr[a] * rkcol_[a];
      Binv_[static_cast<long>(fcol_[c]) * n + p] = -acc;
    }
  }
  return true;
}

// Bring the cached factorisation (of the last solve's final working set, on the last LP's data)
// to the target working set on the new data by rank-1 updates. False: refactorise instead.
bool SolverImpl::try_update_to_target() {
  const int n = n_;
  // 1) data changes in the rows of B (a few changed columns of A: Sherman-Morrison each).
  for (int j = 0; j < n; ++j) colmask_[j] = 0;
  int changed = 0;
  for (int p = 0; p < n; ++p) {
    const int k = wk_[p];
    if (k < n) continue;
    const double* a = lp_.A + static_cast<long>(k - n) * n;
    const double* b = &B_[static_cast<long>(p) * n];
    if (std::memcmp(a, b, sizeof(double) * n) == 0) continue;
    if (n <= 64) {
      unsigned long long mk = K_->diff_mask(a, b, n);
      while (mk) {
        const int j = __builtin_ctzll(mk);
        mk &= mk - 1;
        if (!colmask_[j]) {
          colmask_[j] = 1;
          ++changed;
        }
      }
    } else {
      for (int j = 0; j < n; ++j)
        if (a[j] != b[j] && !colmask_[j]) {
          colmask_[j] = 1;
          ++changed;
        }
    }
  }
  if (changed > 4) return false;
  for (int j = 0; j < n && changed > 0; ++j) {
    if (!colmask_[j]) continue;
    double unorm = 0.0;
    for (int p = 0; p < n; ++p) {
      const int k = wk_[p];
      tmpn_[p] = k < n ? 0.0 : lp_.A[static_cast<long>(k - n) * n + j] - B_[static_cast<long>(p) * n + j];
      unorm = std::max(unorm, std::abs(tmpn_[p]));
    }
    if (unorm == 0.0) continue;
    // B' = B + u e_j^T:  B'^-1 = B^-1 - (B^-1 u)(e_j^T B^-1) / (1 + e_j^T B^-1 u)
    double* v = w_.data();
    K_->dot_rows(Binv_.data(), n, n, tmpn_.data(), v);
    const double denom = 1.0 + v[j];
    if (!(std::abs(denom) > 1e-6)) return false;
    for (int i = 0; i < n; ++i) u_[i] = v[i] / denom;
    std::memcpy(v_.data(), &Binv_[static_cast<long>(j) * n], sizeof(double) * n);
    if (!K_->rank1_gamma(Binv_.data(), n, u_.data(), v_.data(), gamma2_.data(), gamma_.data(),
                         rows_scratch_.data()))
      gamma_valid_ = false;
    for (int p = 0; p < n; ++p) B_[static_cast<long>(p) * n + j] += tmpn_[p];
    ++updates_since_refactor_;
  }
  // 2) basis changes: pair each entering constraint with a leaving position (largest pivot).
  int nleave = 0, nenter = 0;
  for (int p = 0; p < n; ++p)
    if (target_side_[wk_[p]] < 0) bp_idx_[nleave++] = p;
  for (int k = 0; k < nm_; ++k) {
    bp_k_[nenter] = k;
    nenter += (target_side_[k] >= 0) & (pos_[k] < 0);
  }
  if (nleave != nenter || nenter > settings_.max_warm_swaps) return false;
  for (int e = 0; e < nenter; ++e) {
    const int k = bp_k_[e];
    if (k < n) {
      std::memcpy(w_.data(), &Binv_[static_cast<long>(k) * n], sizeof(double) * n);
    } else {
      left_mul_binv(lp_.A + static_cast<long>(k - n) * n, w_.data());
    }
    double wmax = 0.0;
    for (int p = 0; p < n; ++p) wmax = std::max(wmax, std::abs(w_[p]));
    int best = -1;
    double bv = 0.0;
    for (int t = 0; t < nleave; ++t) {
      const int p = bp_idx_[t];
      if (p < 0) continue;
      if (std::abs(w_[p]) > bv) {
        bv = std::abs(w_[p]);
        best = t;
      }
    }
    if (best < 0 || bv < 1e-7 * wmax || bv == 0.0) return false;
    const int p = bp_idx_[best];
    bp_idx_[best] = -1;
    pos_[wk_[p]] = -1;
    swap_update(p, k);
  }
  return true;
}

// Replace the constraint at position p by k (w_ must hold g_k^T B^-1, w_[p] != 0). Updates B_,
// Binv_ (B'^-1 = B^-1 - u v^T, u = B^-1 e_p, v = (w - e_p) / w_p), pos_, wk_ and the
// steepest-edge weights gamma_ (squared column norms of B^-1). Leaves v in v_.
void SolverImpl::swap_update(int p, int k, const double* d, double sigma) {
  const int n = n_;
  const double ia = 1.0 / w_[p];
  if (d) {  // d = sigma B^-1 e_p was gathered by the caller
    for (int i = 0; i < n; ++i) u_[i] = sigma * d[i];
  } else {
    for (int i = 0; i < n; ++i) u_[i] = Binv_[static_cast<long>(i) * n + p];
  }
  for (int q = 0; q < n; ++q) v_[q] = w_[q] * ia;
  v_[p] = (w_[p] - 1.0) * ia;
  if (!K_->rank1_gamma(Binv_.data(), n, u_.data(), v_.data(), gamma2_.data(), gamma_.data(),
                       rows_scratch_.data()))
    gamma_valid_ = false;  // a vanished column: recomputed before pricing
  if (k < n) {  // the entering column bound's row of B^-1 is exactly e_p^T
    double* row = &Binv_[static_cast<long>(k) * n];
    for (int q = 0; q < n; ++q) row[q] = 0.0;
    row[p] = 1.0;
  }
  row_of(k, &B_[static_cast<long>(p) * n]);
  const int old = wk_[p];
  pos_[old] = -1;
  wflag_[old] = 0.0;
  wk_[p] = k;
  pos_[k] = p;
  wflag_[k] = 1.0;
  ++updates_since_refactor_;
}

// Side of position p and its pricing coefficients: the wrong-sign measure of the scaled
// multiplier ls is max(pa ls, pb |ls|) (lower: -ls, upper: ls, free: |ls|, fixed: never).
void SolverImpl::set_side(int p, std::int8_t side) {
  wside_[p] = side;
  psc_[p] = scale_[wk_[p]];
  pa_[p] = side == kAtLower ? -1.0 : (side == kAtUpper ? 1.0 : 0.0);
  pb_[p] = side == kAtZero ? 1.0 : 0.0;
}

void SolverImpl::build_watch(double limit) {
  for (int t = 0; t < watch_n_; ++t) in_watch_[watch_[t]] = 0;
  watch_limit_ = limit;
  watch_n_ = K_->select_range(key_.data(), -kInf, limit, n_, nm_, watch_.data(), 0);
  for (int t = 0; t < watch_n_; ++t) in_watch_[watch_[t]] = 1;
}

void SolverImpl::refresh_keys() {
  path_ = 0.0;
  watch_limit_ = -kInf;  // keys restart from path 0: rebuild the watch list
  ++epoch_;
  all_exact_epoch_ = epoch_;
  if (m_ < settings_.lazy_rows_min_rows) return;  // the dense ratio test reads no keys
  K_->keys(r_.data() + n_, lot_.data() + n_, hit_.data() + n_, iscale_.data() + n_,
                        wflag_.data() + n_, m_, key_.data() + n_);
}

void SolverImpl::refresh_gamma() {
  K_->col_norms(Binv_.data(), n_, gamma2_.data(), gamma_.data());  // gamma_ = reciprocal weights
  gamma_valid_ = true;
}

// out = c^T B^-1 (out_q = sum_j c_j B^-1[j, q]).
void SolverImpl::left_mul_binv(const double* c, double* out) { K_->gemv_t(Binv_.data(), n_, n_, c, out); }

// x = B^-1 wb with one step of iterative refinement against the exact rows B_, then the row
// activities. Returns the refinement correction relative to max(1, |x|_inf) (inverse accuracy).
double SolverImpl::recompute_primal(bool refine) {
  const auto& K = *K_;
  const int n = n_;
  double* x = r_.data();
  K.dot_rows(Binv_.data(), n, n, wb_.data(), x);
  if (!refine) {
    if (m_ > 0) K.dot_rows(lp_.A, m_, n, x, r_.data() + n);
    for (int p = 0; p < n; ++p) r_[wk_[p]] = wb_[p];
    return 0.0;
  }
  K.dot_rows(B_.data(), n, n, x, tmpn_.data());
  for (int p = 0; p < n; ++p) tmpn_[p] = wb_[p] - tmpn_[p];
  K.dot_rows(Binv_.data(), n, n, tmpn_.data(), tmpn2_.data());
  double corr = 0.0, xn = 1.0;
  for (int j = 0; j < n; ++j) {
    x[j] += tmpn2_[j];
    corr = std::max(corr, std::abs(tmpn2_[j]));
    xn = std::max(xn, std::abs(x[j]));
  }
  if (m_ > 0) K.dot_rows(lp_.A, m_, n, x, r_.data() + n);
  for (int p = 0; p < n; ++p) r_[wk_[p]] = wb_[p];  // active constraints sit on their bounds
  return corr / xn;
}

// lam = B^-T cost with one step of iterative refinement.
void SolverImpl::recompute_duals(const double* cost) {
  const auto& K = *K_;
  const int n = n_;
  left_mul_binv(cost, lam_.data());
  K.gemv_t(B_.data(), n, n, lam_.data(), tmpn_.data());
  for (int j = 0; j < n; ++j) tmpn_[j] = cost[j] - tmpn_[j];
  left_mul_binv(tmpn_.data(), tmpn2_.data());
  for (int j = 0; j < n; ++j) lam_[j] += tmpn2_[j];
}

// Violation status of every constraint outside W, the phase-1 cost and the ratio-test mask.
void SolverImpl::classify_all() {
  const int n = n_;
  for (int k = 0; k < nm_; ++k) {
    wflag_[k] = pos_[k] >= 0 ? 1.0 : 0.0;
    viol_[k] = 0.0;
  }
  for (int j = 0; j < n; ++j) cost1_[j] = 0.0;
  reclassify();
}

// After a phase-1 step: update statuses, the phase-1 cost (incrementally) and the mask.
void SolverImpl::reclassify() {
  const int n = n_;
  int nch = 0;
  int* changed = bp_k_.data();
  double* vnew = rr_.data();  // scratch (phase 1 recomputes rr_ every iteration)
  nviol_ = K_->classify(r_.data(), lot_.data(), hit_.data(), scale_.data(), wflag_.data(),
                                     viol_.data(), pthr_.data(), nm_, vlist_.data(), changed, &nch, vnew);
  for (int t = 0; t < nch; ++t) {
    const int k = changed[t];
    const double dv = vnew[k] - viol_[k];
    if (k < n) cost1_[k] += dv;
    else K_->axpy(n, dv * iscale_[k], lp_.A + static_cast<long>(k - n) * n, cost1_.data());
    viol_[k] = vnew[k];
  }
}

void SolverImpl::iterate(LpResult& out) {
  const auto& K = *K_;
  const int n = n_, m = m_, nm = nm_;
  const double ptol = settings_.primal_tol;
  int degenerate = 0, trouble = 0;
  bool bland = false, refined = true, phase1 = false;
  step_ema_ = 0.0;
  duals_fresh_ = false;

  // Fresh primal/dual state from the current factorisation.
  auto refresh = [&]() {
    refresh_gamma();
    recompute_primal();
    classify_all();
    refresh_keys();
    phase1 = nviol_ > 0;
    if (!phase1) left_mul_binv(lp_.c, lam_.data());
    refined = true;
  };
  // Refactorise from the current working set (repairing it if singular).
  auto numerical_trouble = [&]() -> bool {
    if (++trouble > 3) return false;
    for (int k = 0; k < nm; ++k) target_side_[k] = -1;
    for (int p = 0; p < n; ++p) target_side_[wk_[p]] = wside_[p];
    if (!refactor()) {
      repair_working_set();
      if (!refactor()) return false;
      for (int p = 0; p < n; ++p) {
        const int k = wk_[p];
        std::int8_t s = target_side_[k];
        if (s < 0) s = side_for(lo_[k], hi_[k], false, k < n);
        set_side(p, s);
        wb_[p] = bound_value(s, lo_[k], hi_[k]);
      }
    }
    refresh();
    return true;
  };

  // rows list_[a..b) whose stored activity is stale get r = a_k^T x (x is always exact)
  auto refresh_stale = [&](int a, int b) {
    if (all_exact_epoch_ == epoch_) return;
    int ns = 0;
    int* st = bp_k_.data();
    for (int t = a; t < b; ++t) {
      const int k = list_[t];
      st[ns] = k;
      ns += row_epoch_[k] != epoch_;
    }
    if (ns) K.dot_rows_idx(lp_.A, n, n, st, ns, r_.data(), r_.data());
  };

  if (!gamma_valid_) refresh_gamma();
  // unrefined: the refined recomputation before any exit checks the inverse (refined = false)
  recompute_primal(false);
  refined = false;
  classify_all();
  refresh_keys();
  phase1 = nviol_ > 0;
  if (!phase1) left_mul_binv(lp_.c, lam_.data());

  for (;;) {
    if (iterations_ >= max_iter_) return finish(LpStatus::kIterationLimit, out);
    if (!gamma_valid_) refresh_gamma();
    if (phase1) left_mul_binv(cost1_.data(), lam_.data());
    // --- pricing: steepest edge in x-space (rate |lam_p| / |B^-1 e_p|); Bland when cycling
    const double dtol = phase1 ? settings_.phase1_dual_tol : settings_.dual_tol;
    const double icn = phase1 ? 1.0 : 1.0 / cost_norm_;
    int p;
    if (bland) {
      p = -1;
      for (int q = 0; q < n; ++q) {
        const double ls = lam_[q] * psc_[q] * icn;
        if (std::max(pa_[q] * ls, pb_[q] * std::abs(ls)) > dtol && (p < 0 || wk_[q] < wk_[p])) p = q;
      }
    } else {
      p = K.price(lam_.data(), psc_.data(), pa_.data(), pb_.data(), gamma_.data(), icn, dtol, n, score_.data());
    }
    if (p < 0) {
      if (!refined) {  // confirm on refined values; refactorise if the inverse has drifted
        if (recompute_primal() > 1e-9 && updates_since_refactor_ > 0) {
          if (!numerical_trouble()) return finish(LpStatus::kIterationLimit, out);
          continue;
        }
        classify_all();
        refresh_keys();
        phase1 = nviol_ > 0;
        if (!phase1) {
          recompute_duals(lp_.c);
          duals_fresh_ = true;
        }
        refined = true;
        continue;
      }
      if (!phase1 && !duals_fresh_) {  // price once more on refined multipliers
        recompute_duals(lp_.c);
        duals_fresh_ = true;
        continue;
      }
      return finish(phase1 ? LpStatus::kInfeasible : LpStatus::kOptimal, out);
    }
    // --- direction d = sigma B^-1 e_p
    const int kp = wk_[p];
    const std::int8_t sp = wside_[p];
    const double sigma =
        sp == kAtLower ? 1.0 : (sp == kAtUpper ? -1.0 : (lam_[p] > 0.0 ? -1.0 : 1.0));
    double dnorm = 0.0, d2 = 0.0;
    for (int i = 0; i < n; ++i) {
      const double di = sigma * Binv_[static_cast<long>(i) * n + p];
      d_[i] = di;
      delta_[i] = di;
      dnorm = std::max(dnorm, std::abs(di));
      d2 += di * di;
    }
    d2 = std::sqrt(d2);
    const double ptiny = settings_.pivot_tol * dnorm;
    double theta_flip = kInf;
    if ((sp == kAtLower || sp == kAtUpper) && lo_[kp] > -kInf && hi_[kp] < kInf)
      theta_flip = hi_[kp] - lo_[kp];

    double theta_max;
    int nl = 0;     // phase 2: constraints in list_[0..nl) take part in the ratio test
    int ncand = 0;  // phase 2: pass-2 candidates (superset) in order_[0..ncand)
    int nh = 0, nb = 0;
    // phase 2 of an LP of at least lazy_rows_min_rows rows: only the rows that can block
    const bool lazy = !phase1 && m >= settings_.lazy_rows_min_rows;
    if (lazy) {
      // --- phase 2: columns outside W and the rows that could block (lazy rows)
      // columns: contiguous (W columns are masked by pthr = inf); candidates appended
      theta_max = K.harris(delta_.data(), r_.data(), lot_.data(), hit_.data(), pthr_.data(), ptiny, n,
                           rr_.data());
      ncand = K.candidates(rr_.data(), delta_.data(), scale_.data(), ptol, theta_max, n, order_.data());
      double lim = path_ + 2.0 * step_ema_;
      if (!(lim <= watch_limit_)) build_watch(lim + 6.0 * step_ema_);
      int first = nl;
      for (int t = 0; t < watch_n_; ++t) {
        const int k = watch_[t];
        list_[nl] = k;
        nl += key_[k] < lim;
      }
      refresh_stale(first, nl);
      K.dot_rows_idx(lp_.A, n, n, &list_[first], nl - first, d_.data(), delta_.data());
      theta_max = std::min(theta_max, K.harris_idx(delta_.data(), r_.data(), lot_.data(), hit_.data(),
                                                   pthr_.data(), scale_.data(), ptol, ptiny, list_.data(),
                                                   nl, rr_.data(), order_.data(), &ncand));
      for (;;) {  // rows beyond the horizon that the step might reach
        const double hard = std::min(theta_max, theta_flip);
        const double need = hard == kInf ? kInf : path_ + hard * d2 + 2.0 * ptol;
        if (need <= lim) break;
        first = nl;
        if (!(need <= watch_limit_)) build_watch(need + 6.0 * step_ema_);
        for (int t = 0; t < watch_n_; ++t) {
          const int k = watch_[t];
          list_[nl] = k;
          nl += (key_[k] >= lim) & (key_[k] < need);
        }
        lim = need;
        if (nl == first) break;
        refresh_stale(first, nl);
        K.dot_rows_idx(lp_.A, n, n, &list_[first], nl - first, d_.data(), delta_.data());
        // the new rows' candidates are tested against their own running minimum: a superset
        theta_max = std::min(theta_max, K.harris_idx(delta_.data(), r_.data(), lot_.data(), hit_.data(),
                                                     pthr_.data(), scale_.data(), ptol, ptiny,
                                                     &list_[first], nl - first, rr_.data(),
                                                     order_.data(), &ncand));
      }
    } else {
      // --- every constraint (activities stay exact); Harris pass 1 over the feasible ones ...
      if (m > 0) K.dot_rows(lp_.A, m, n, d_.data(), delta_.data() + n);
      theta_max = K.harris(delta_.data(), r_.data(), lot_.data(), hit_.data(), pthr_.data(), ptiny, nm,
                           rr_.data());
      // ... the violated ones (phase 1; nviol_ is 0 in phase 2): breakpoints, and far bounds
      // as hard blocks
      for (int t = 0; t < nviol_; ++t) {
        const int k = vlist_[t];
        const double dk = delta_[k];
        if (std::abs(dk) <= ptiny * scale_[k]) continue;
        const bool eq = hi_[k] - lo_[k] <= ptol * scale_[k];
        if (viol_[k] < 0 && dk > 0.0) {
          bp_theta_[nb] = (lo_[k] - r_[k]) / dk;
          bp_weight_[nb] = (eq ? 2.0 : 1.0) * dk * iscale_[k];
          bp_k_[nb++] = k;
          if (!eq && hi_[k] < kInf) {
            theta_max = std::min(theta_max, (hit_[k] - r_[k]) / dk);
            bp_idx_[nh++] = k;
          }
        } else if (viol_[k] > 0 && dk < 0.0) {
          bp_theta_[nb] = (hi_[k] - r_[k]) / dk;
          bp_weight_[nb] = (eq ? 2.0 : 1.0) * (-dk) * iscale_[k];
          bp_k_[nb++] = ~k;  // reaches its upper bound
          if (!eq && lo_[k] > -kInf) {
            theta_max = std::min(theta_max, (lot_[k] - r_[k]) / dk);
            bp_idx_[nh++] = k;
          }
        }
      }
    }

    int k_enter = -1;
    bool enter_upper = false, flip = false;
    double theta = 0.0;
    if (nb > 0) {
      // walk the breakpoints before the hard block while the phase-1 slope stays negative
      double slope = sigma * lam_[p];
      const double hard = std::min(theta_max, theta_flip);
      int cnt = 0;
      int* idx = &bp_idx_[nh];
      for (int b = 0; b < nb; ++b)
        if (bp_theta_[b] <= hard) idx[cnt++] = b;
      std::sort(idx, idx + cnt, [&](int a, int b) { return bp_theta_[a] < bp_theta_[b]; });
      for (int t = 0; t < cnt; ++t) {
        const int b = idx[t];
        slope += bp_weight_[b];
        if (slope >= -1e-12) {
          const int kk = bp_k_[b];
          k_enter = kk >= 0 ? kk : ~kk;
          enter_upper = kk < 0;
          theta = std::max(bp_theta_[b], 0.0);
          break;
        }
      }
    }
    if (k_enter < 0) {
      if (theta_max == kInf && theta_flip == kInf) {
        if (phase1) {
          if (!numerical_trouble()) return finish(LpStatus::kIterationLimit, out);
          continue;
        }
        // unbounded: d is a ray of the feasible set with c^T d = sigma lam_p < 0
        for (int j = 0; j < n; ++j) tmpn2_[j] = d_[j] / dnorm;
        ++iterations_;
        return finish(LpStatus::kUnbounded, out);
      }
      if (theta_flip <= theta_max) {
        flip = true;
        theta = theta_flip;
      } else {
        // Harris pass 2: among blocks whose exact ratio is <= theta_max, the largest scaled pivot
        double bestpiv = -1.0;
        int* cand = order_.data();
        const int nc = lazy ? ncand
                            : K.candidates(rr_.data(), delta_.data(), scale_.data(), ptol, theta_max, nm, cand);
        for (int t = 0; t < nc; ++t) {
          const int k = cand[t];
          const double q = rr_[k];
          const double ad = std::abs(delta_[k]);
          if ((q - theta_max) * ad > ptol * scale_[k]) continue;  // phase 2: superset
          const double piv = ad * iscale_[k];
          if (bland ? (k_enter < 0 || k < k_enter) : piv > bestpiv) {
            bestpiv = piv;
            k_enter = k;
            enter_upper = delta_[k] > 0.0;
            theta = std::max(q - ptol * scale_[k] / ad, 0.0);
          }
        }
        for (int t = 0; t < nh; ++t) {  // far bounds of violated constraints
          const int k = bp_idx_[t];
          const double dk = delta_[k];
          const bool up = viol_[k] < 0;
          const double ratio = ((up ? hi_[k] : lo_[k]) - r_[k]) / dk;
          if (ratio > theta_max) continue;
          const double piv = std::abs(dk) * iscale_[k];
          if (bland ? (k_enter < 0 || k < k_enter) : piv > bestpiv) {
            bestpiv = piv;
            k_enter = k;
            enter_upper = up;
            theta = std::max(ratio, 0.0);
          }
        }
        if (k_enter < 0) {  // cannot happen: the argmin of pass 1 qualifies
          if (!numerical_trouble()) return finish(LpStatus::kIterationLimit, out);
          continue;
        }
      }
    }

    // --- step
    ++iterations_;
    if (phase1) ++phase1_iterations_;
    refined = false;
    duals_fresh_ = false;
    if (theta > 0.0) {
      degenerate = 0;
      bland = false;
    } else if (++degenerate > settings_.degenerate_before_bland) {
      bland = true;
    }
    if (!lazy) {
      if (theta > 0.0) K.axpy(nm, theta, delta_.data(), r_.data());
    } else {
      // only the evaluated constraints move; the others keep their (stale) activity and key
      const double step = theta * d2;
      path_ += step;
      if (step > 0.0) {
        step_ema_ = step_ema_ == 0.0 ? step : 0.7 * step_ema_ + 0.3 * step;
        ++epoch_;  // rows outside the list are stale from here on
      }
      // columns: all move (W columns by ~0: their d_j vanishes up to rounding)
      K.axpy(n, theta, d_.data(), r_.data());
      for (int t = 0; t < nl; ++t) {
        const int k = list_[t];
        const double rk = r_[k] + theta * delta_[k];
        r_[k] = rk;
        key_[k] = std::min(rk - lot_[k], hit_[k] - rk) * iscale_[k] + path_;
        row_epoch_[k] = epoch_;
      }
      // the leaving row moves off its bound (g_kp^T d = sigma); it was not in the list
      if (kp >= n) r_[kp] += theta * sigma;
      if (kp >= n) {
        key_[kp] = std::min(r_[kp] - lot_[kp], hit_[kp] - r_[kp]) * iscale_[kp] + path_;
        row_epoch_[kp] = epoch_;
        if (!in_watch_[kp]) {  // its key dropped from +inf: watch it
          in_watch_[kp] = 1;
          watch_[watch_n_++] = kp;
        }
      }
    }
    if (flip) {
      set_side(p, sp == kAtLower ? kAtUpper : kAtLower);
      wb_[p] = wside_[p] == kAtLower ? lo_[kp] : hi_[kp];
      r_[kp] = wb_[p];
      if (kp >= n) key_[kp] = kInf;
    } else {
      // basis change: position p <- k_enter; w = g_enter^T B^-1 (its p-th entry is the pivot)
      if (k_enter < n)
        std::memcpy(w_.data(), &Binv_[static_cast<long>(k_enter) * n], sizeof(double) * n);
      else
        left_mul_binv(lp_.A + static_cast<long>(k_enter - n) * n, w_.data());
      const double alpha_ratio = delta_[k_enter] * sigma;
      if (w_[p] == 0.0 ||
          std::abs(w_[p] - alpha_ratio) > 1e-7 * std::max(1.0, std::abs(alpha_ratio))) {
        if (!numerical_trouble()) return finish(LpStatus::kIterationLimit, out);
        continue;
      }
      const double lam_p = lam_[p];
      pos_[kp] = -1;
      pthr_[kp] = scale_[kp];
      viol_[kp] = 0.0;
      swap_update(p, k_enter, d_.data(), sigma);
      pthr_[k_enter] = kInf;
      key_[k_enter] = kInf;
      row_epoch_[k_enter] = epoch_;
      set_side(p, lo_[k_enter] == hi_[k_enter] ? kAtFixed : (enter_upper ? kAtUpper : kAtLower));
      wb_[p] = enter_upper ? hi_[k_enter] : lo_[k_enter];
      r_[k_enter] = wb_[p];
      if (!phase1)  // lam' = B'^-T c = lam - v (u^T c) = lam - v lam_p
        for (int q = 0; q < n; ++q) lam_[q] -= v_[q] * lam_p;
      if (updates_since_refactor_ >= settings_.refactor_interval) {
        if (!refactor()) {
          if (!numerical_trouble()) return finish(LpStatus::kIterationLimit, out);
          continue;
        }
        refresh();
        refined = false;
        continue;
      }
    }
    if (phase1) {
      reclassify();
      if (nviol_ == 0) {  // phase 2 from here: all activities are exact
        phase1 = false;
        refresh_keys();
        left_mul_binv(lp_.c, lam_.data());
      }
    }
  }
}

void SolverImpl::finish(LpStatus status, LpResult& out) {
  const int n = n_, m = m_;
  if (out.x.size() != n) out.x.resize(n);
  if (out.z.size() != n) out.z.resize(n);
  if (out.ray.size() != n) out.ray.resize(n);
  if (out.row_activity.size() != m) out.row_activity.resize(m);
  if (out.y.size() != m) out.y.resize(m);
  if (out.basis.col_status.size() != static_cast<std::size_t>(n)) out.basis.col_status.resize(n);
  if (out.basis.row_status.size() != static_cast<std::size_t>(m)) out.basis.row_status.resize(m);
  out.status = status;
  if (status == LpStatus::kUnbounded) {
    for (int j = 0; j < n; ++j) out.ray[j] = tmpn2_[j];
  } else {
    out.ray.setZero();
  }
  if (status == LpStatus::kOptimal) {
    if (!duals_fresh_) recompute_duals(lp_.c);
  } else {
    for (int q = 0; q < n; ++q) lam_[q] = 0.0;
    // phase 2 leaves far rows' activities stale: recompute them from x
    if (m > 0) K_->dot_rows(lp_.A, m, n, r_.data(), r_.data() + n);
    for (int p = 0; p < n; ++p) r_[wk_[p]] = wb_[p];
  }
  if (n) std::memcpy(out.x.data(), r_.data(), sizeof(double) * n);
  if (m) std::memcpy(out.row_activity.data(), r_.data() + n, sizeof(double) * m);
  out.y.setZero();
  out.z.setZero();
  BasisStatus* cs = out.basis.col_status.data();
  BasisStatus* rs = out.basis.row_status.data();
  // primal: violations of all constraints, distances of the basic ones
  double primal_margin, pinf;
  for (int k = 0; k < nm_; ++k) wflag_[k] = pos_[k] >= 0 ? 1.0 : 0.0;
  K_->primal_margins(lo_.data(), hi_.data(), r_.data(), iscale_.data(), wflag_.data(), nm_, &pinf,
                     &primal_margin);
  for (int j = 0; j < n; ++j) cs[j] = BasisStatus::kBasic;
  for (int i = 0; i < m; ++i) rs[i] = BasisStatus::kBasic;
  // dual: multipliers of the working set
  double dual_margin = kInf, dinf = 0.0;
  const double icn = 1.0 / cost_norm_;
  for (int p = 0; p < n; ++p) {
    const int k = wk_[p];
    const double lam = lam_[p];
    const std::int8_t s = wside_[p];
    const double ls = lam * scale_[k] * icn;
    BasisStatus bs;
    double wrong;
    switch (s) {
      case kAtLower: bs = BasisStatus::kLower; wrong = -ls; break;
      case kAtUpper: bs = BasisStatus::kUpper; wrong = ls; break;
      case kAtZero: bs = BasisStatus::kZero; wrong = std::abs(ls); break;
      default: bs = lam >= 0.0 ? BasisStatus::kLower : BasisStatus::kUpper; wrong = 0.0; break;
    }
    if (s != kAtFixed) dual_margin = std::min(dual_margin, std::abs(ls));
    dinf = std::max(dinf, wrong);
    if (k < n) {
      out.z[k] = lam;
      cs[k] = bs;
    } else {
      out.y[k - n] = lam;
      rs[k - n] = bs;
    }
  }
  out.primal_infeasibility = std::max(pinf, 0.0);
  out.dual_infeasibility = dinf;
  out.objective = ConstVecMap(lp_.c, n).dot(ConstVecMap(r_.data(), n));
  out.primal_margin = std::max(primal_margin, 0.0);  // within-tolerance violations count as 0
  out.dual_margin = dual_margin;
  out.margin = std::min(out.primal_margin, dual_margin);
  out.iterations = iterations_;
  out.phase1_iterations = phase1_iterations_;
  out.warm_started = warm_used_;
  out.refactorizations = refactorizations_;
}

// ---------------------------------------------------------------------------------------------
void solve_batch(const BatchInput& in, BatchOutput& out, const LpSettings& settings, WarmStart warm,
                 int threads) {
  const int P = in.num_problems, n = in.n, m = in.m, V = std::max(in.num_variants, 0);
  const int S = 1 + V;
  if (P <= 0) return;
  std::atomic<int> next{0};
  auto worker = [&]() {
    Solver solver(n, m, settings);
    LpResult res, base;
    RowMatrixXd A(m, n);
    Eigen::VectorXd cbuf(n);
    Basis warm_basis;
    for (;;) {
      const int pi = next.fetch_add(1);
      if (pi >= P) break;
      std::memcpy(A.data(), in.A + static_cast<long>(pi) * m * n, sizeof(double) * m * n);
      LpView view;
      view.n = n;
      view.m = m;
      view.A = A.data();
      view.c = in.c + static_cast<long>(pi) * n;
      view.row_lo = in.row_lo + static_cast<long>(pi) * m;
      view.row_hi = in.row_hi + static_cast<long>(pi) * m;
      view.col_lo = in.col_lo + static_cast<long>(pi) * n;
      view.col_hi = in.col_hi + static_cast<long>(pi) * n;
      for (int s = 0; s < S; ++s) {
        const Basis* wb = nullptr;
        if (s > 0) {
          const int v = s - 1;
          if (in.variant_c) view.c = in.variant_c + (static_cast<long>(pi) * V + v) * n;
          if (in.variant_col >= 0 && in.variant_col_values) {
            const double* col = in.variant_col_values + (static_cast<long>(pi) * V + v) * m;
            for (int i = 0; i < m; ++i) A(i, in.variant_col) = col[i];
          }
          if (warm == WarmStart::kPrevious) wb = &res.basis;
          else if (warm == WarmStart::kBase) wb = &base.basis;
        }
        if (wb) {
          warm_basis = *wb;  // the result is overwritten by the solve (no allocation: same sizes)
          wb = &warm_basis;
        }
        solver.solve(view, wb, res);
        if (s == 0 && warm == WarmStart::kBase) base = res;
        const long o = static_cast<long>(pi) * S + s;
        out.status[o] = static_cast<std::int8_t>(res.status);
        if (out.objective) out.objective[o] = res.objective;
        if (out.iterations) out.iterations[o] = res.iterations;
        if (out.margin) out.margin[o] = res.margin;
        if (out.x) std::memcpy(out.x + o * n, res.x.data(), sizeof(double) * n);
        if (out.z) std::memcpy(out.z + o * n, res.z.data(), sizeof(double) * n);
        if (out.row_activity) std::memcpy(out.row_activity + o * m, res.row_activity.data(), sizeof(double) * m);
        if (out.y) std::memcpy(out.y + o * m, res.y.data(), sizeof(double) * m);
        if (out.col_status)
          for (int j = 0; j < n; ++j) out.col_status[o * n + j] = static_cast<std::int8_t>(res.basis.col_status[j]);
        if (out.row_status)
          for (int i = 0; i < m; ++i) out.row_status[o * m + i] = static_cast<std::int8_t>(res.basis.row_status[i]);
      }
    }
  };
  const int T = std::max(1, std::min(threads, P));
  if (T == 1) {
    worker();
    return;
  }
  std::vector<std::thread> pool;
  pool.reserve(T - 1);
  for (int t = 0; t < T - 1; ++t) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
}

}  // namespace ctcs::lp
