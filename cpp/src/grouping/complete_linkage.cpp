#include "ctcs/grouping/complete_linkage.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <numeric>
#include <stdexcept>
#include <string>

#ifdef __linux__
#include <sys/mman.h>
#endif

#include "ctcs/common/parallel.hpp"

namespace ctcs::grouping {

namespace {

constexpr float kInfF = std::numeric_limits<float>::infinity();
/// Rows ahead whose cache line a column write prefetches (the column writes bound the run:
/// one cache line per remaining row per merge).
constexpr int kPrefetchRows = 24;
/// Squared norms above this could overflow a distance held as a float (FLT_MAX ≈ 3.4e38).
constexpr double kMaxSquaredNorm = 1e70;
/// Below this many active clusters the matrix is no longer compacted.
constexpr int kMinCompaction = 256;

struct FreeDeleter {
  void operator()(float* p) const { std::free(p); }
};

/// n x n floats on 2 MB-aligned memory, backed by huge pages where the kernel allows it (the
/// column writes touch one line per row; with 4 KB pages each would also miss the TLB).
std::unique_ptr<float[], FreeDeleter> allocate_matrix(int n) {
  constexpr std::size_t kAlign = std::size_t(2) << 20;
  const std::size_t bytes = sizeof(float) * std::size_t(n) * std::size_t(n);
  const std::size_t padded = (bytes + kAlign - 1) / kAlign * kAlign;
  auto* p = static_cast<float*>(std::aligned_alloc(kAlign, padded));
  if (p == nullptr) throw std::bad_alloc();
#if defined(MADV_HUGEPAGE)
  madvise(p, padded, MADV_HUGEPAGE);  // advice only: failure leaves 4 KB pages
#endif
  return std::unique_ptr<float[], FreeDeleter>(p);
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
// The project builds for baseline x86-64 (no -march=native, BUILD_NOTES); these kernels
// touch no Eigen type, so they may carry their own AVX clones, picked at load time.
#define CTCS_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define CTCS_VECTOR_CLONES
#endif

/// Eight doubles as one GCC vector: one zmm register in the AVX-512 clone, two ymm or four
/// xmm in the others. Named accumulators of this type stay in registers (an array of
/// doubles indexed in loops did not: GCC kept it on the stack, one store per FMA).
typedef double V8 __attribute__((vector_size(64)));

/// v = p[0..8) (by reference: a V8 return value would change the ABI between the clones).
__attribute__((always_inline)) inline void load8(V8& v, const double* p) {
  std::memcpy(&v, p, sizeof v);
}

/// F (n x n, row-major) = the Euclidean distances sqrt(Σ_c (x_jc − x_ic)²), computed in
/// double and rounded to float; +inf on the diagonal. XT (k, np): the points transposed,
/// zero-padded to np = 8⌈n/8⌉ columns; xi (k, 8) scratch. Each 8 x 8 tile (rows i0..,
/// columns j0..) is accumulated in eight vector registers, one per row.
CTCS_VECTOR_CLONES
void distance_tiles(const double* X, const double* XT, int n, int k, int np, double* xi,
                    float* F) {
  constexpr int kT = 8;
  double out[kT][kT];
  for (int i0 = 0; i0 < n; i0 += kT) {
    const int ni = std::min(kT, n - i0);
    for (int c = 0; c < k; ++c)
      for (int r = 0; r < kT; ++r)
        xi[std::size_t(c) * kT + r] = r < ni ? X[std::size_t(i0 + r) * k + c] : 0.0;
    for (int j0 = 0; j0 < n; j0 += kT) {
      const int nj = std::min(kT, n - j0);
      V8 a0 = {}, a1 = {}, a2 = {}, a3 = {}, a4 = {}, a5 = {}, a6 = {}, a7 = {}, x, d;
      for (int c = 0; c < k; ++c) {
        load8(x, XT + std::size_t(c) * np + j0);
        const double* v = xi + std::size_t(c) * kT;
        d = x - v[0]; a0 += d * d;
        d = x - v[1]; a1 += d * d;
        d = x - v[2]; a2 += d * d;
        d = x - v[3]; a3 += d * d;
        d = x - v[4]; a4 += d * d;
        d = x - v[5]; a5 += d * d;
        d = x - v[6]; a6 += d * d;
        d = x - v[7]; a7 += d * d;
      }
      std::memcpy(out[0], &a0, sizeof a0); std::memcpy(out[1], &a1, sizeof a1);
      std::memcpy(out[2], &a2, sizeof a2); std::memcpy(out[3], &a3, sizeof a3);
      std::memcpy(out[4], &a4, sizeof a4); std::memcpy(out[5], &a5, sizeof a5);
      std::memcpy(out[6], &a6, sizeof a6); std::memcpy(out[7], &a7, sizeof a7);
      for (int r = 0; r < ni; ++r)
        for (int l = 0; l < nj; ++l)
          F[std::size_t(i0 + r) * n + j0 + l] = static_cast<float>(std::sqrt(out[r][l]));
    }
  }
  for (int i = 0; i < n; ++i) F[std::size_t(i) * n + i] = kInfF;
}

/// min_j (r[j] + penalty[j]) over j ∈ [0, n), in 16 independent lanes (a single running
/// minimum would be one dependency chain: the compiler may not reassociate floating-point
/// min reductions without -ffast-math).
CTCS_VECTOR_CLONES
float masked_min(const float* r, const float* penalty, int n) {
  constexpr int kL = 16;
  float m[kL];
  for (int l = 0; l < kL; ++l) m[l] = kInfF;
  int j = 0;
  for (; j + kL <= n; j += kL)
    for (int l = 0; l < kL; ++l) m[l] = std::min(m[l], r[j + l] + penalty[j + l]);
  float best = kInfF;
  for (; j < n; ++j) best = std::min(best, r[j] + penalty[j]);
  for (int l = 0; l < kL; ++l) best = std::min(best, m[l]);
  return best;
}

void validate(const PointSet& P, double max_diameter) {
  if (!(max_diameter >= 0.0) || !std::isfinite(max_diameter))
    throw std::invalid_argument("complete_linkage_cut: max_diameter must be finite and >= 0");
  if (P.n < 0 || P.k < 0 || (P.n > 0 && P.X == nullptr))
    throw std::invalid_argument("complete_linkage_cut: bad point set");
  for (int i = 0; i < P.n; ++i) {
    double s = 0.0;
    for (int c = 0; c < P.k; ++c) {
      const double x = P.X[std::size_t(i) * P.k + c];
      if (!std::isfinite(x))
        throw std::invalid_argument("complete_linkage_cut: row " + std::to_string(i) +
                                    " has NaN or inf");
      s += x * x;
    }
    if (!(s <= kMaxSquaredNorm))
      throw std::invalid_argument("complete_linkage_cut: row " + std::to_string(i) +
                                  " is too large (|x|² > 1e70)");
  }
}

/// Scratch of one clustering, kept across the calls of one worker.
struct Workspace {
  std::unique_ptr<float[], FreeDeleter> F;
  int capacity = 0;  //!< F holds capacity x capacity floats
  float* matrix(int n) {
    if (n > capacity) {
      F.reset();
      F = allocate_matrix(n);
      capacity = n;
    }
    return F.get();
  }
};

/// The clustering of one point set (see the header).
///
/// Storage in float, decisions as in double. The matrix holds fl(d), d the double distance
/// and fl round-to-nearest, which is monotone: d < d' ⇒ fl(d) ≤ fl(d'), and
/// fl(max(d, d')) = max(fl(d), fl(d')), so the Lance–Williams update is exact on the stored
/// values. A nearest neighbour whose float value is unique is therefore the double one; when
/// several share the float minimum, or the minimum equals fl(max_diameter), the complete-
/// linkage distances concerned are recomputed in double from the points (max over member
/// pairs) and decide. Half the bytes of a double matrix: the scans, the column writes and
/// the allocation stream half as much.
class Chain {
 public:
  Chain(const PointSet& P, double max_diameter, Workspace& ws)
      : P_(P), delta_(max_diameter), delta_f_(static_cast<float>(max_diameter)), n_(P.n) {
    F_ = ws.matrix(n_);
    const int np = (n_ + 7) / 8 * 8;
    std::vector<double> XT(std::size_t(P.k) * np, 0.0), xi(std::size_t(P.k) * 8);
    for (int i = 0; i < n_; ++i)
      for (int c = 0; c < P.k; ++c) XT[std::size_t(c) * np + i] = P.X[std::size_t(i) * P.k + c];
    distance_tiles(P.X, XT.data(), n_, P.k, np, xi.data(), F_);
    w_ = n_;
    penalty_.assign(n_, 0.0f);
    active_.resize(n_);
    where_.resize(n_);
    point_.resize(n_);
    next_.assign(n_, -1);
    tail_.resize(n_);
    for (int i = 0; i < n_; ++i) active_[i] = where_[i] = point_[i] = tail_[i] = i;
    n_active_ = n_;
    chain_.reserve(n_);
  }

  std::vector<int> run() {
    while (n_active_ > 1) {
      if (n_active_ <= w_ / 2 && n_active_ >= kMinCompaction) compact();
      if (chain_.empty()) chain_.push_back(active_[0]);
      if (static_cast<int>(chain_.size()) > n_active_)
        throw std::logic_error("complete_linkage_cut: nearest-neighbour chain does not close");
      const int a = chain_.back();
      const int prev = chain_.size() >= 2 ? chain_[chain_.size() - 2] : -1;
      const int b = nearest(a, prev);
      if (b != prev) {
        chain_.push_back(b);
        continue;
      }
      chain_.pop_back();
      chain_.pop_back();
      if (above_cut(a, b)) {  // reciprocal pair above the cut: both are final clusters
        retire(a);
        retire(b);
      } else {
        merge(a, b);
      }
    }
    return labels();
  }

 private:
  float* row(int s) const { return F_ + std::size_t(s) * w_; }

  /// The active slot nearest to a (ties: prev, then the lowest slot).
  int nearest(int a, int prev) {
    const float* ra = row(a);
    const float best = masked_min(ra, penalty_.data(), w_);
    ties_.clear();
    for (int j = 0; j < w_; ++j)
      if (ra[j] == best && penalty_[j] == 0.0f && j != a) ties_.push_back(j);
    if (ties_.empty()) throw std::logic_error("complete_linkage_cut: no nearest neighbour");
    if (ties_.size() == 1) return ties_[0];
    // Several share the float minimum: their double distances decide.
    exact_.clear();
    for (int j : ties_) exact_.push_back(exact_distance(a, j));
    const double dmin = *std::min_element(exact_.begin(), exact_.end());
    int b = -1;
    for (std::size_t t = 0; t < ties_.size(); ++t)
      if (exact_[t] == dmin) {
        if (ties_[t] == prev) return prev;
        if (b < 0) b = ties_[t];
      }
    return b;
  }

  bool above_cut(int a, int b) const {
    const float f = row(a)[b];
    if (f != delta_f_) return f > delta_f_;
    return exact_distance(a, b) > delta_;
  }

  /// Complete-linkage distance between the clusters of slots a and b, in double from the
  /// points: max over member pairs of sqrt(Σ_c (x_jc − x_ic)²).
  double exact_distance(int a, int b) const {
    const int k = P_.k;
    double dmax2 = 0.0;
    for (int i = point_[a]; i >= 0; i = next_[i])
      for (int j = point_[b]; j >= 0; j = next_[j]) {
        const double* xi = P_.X + std::size_t(i) * k;
        const double* xj = P_.X + std::size_t(j) * k;
        double s = 0.0;
        for (int c = 0; c < k; ++c) {
          const double d = xj[c] - xi[c];
          s += d * d;
        }
        dmax2 = std::max(dmax2, s);
      }
    return std::sqrt(dmax2);
  }

  void retire(int s) {
    penalty_[s] = kInfF;
    const int p = where_[s], last = active_[n_active_ - 1];
    active_[p] = last;
    where_[last] = p;
    --n_active_;
  }

  /// Merge b into a: row a = max(row a, row b), then column a from row a.
  void merge(int a, int b) {
    float* rw = row(a);
    const float* rb = row(b);
    for (int j = 0; j < w_; ++j) rw[j] = std::max(rw[j], rb[j]);
    rw[a] = kInfF;
    retire(b);
    const int pa = point_[a], pb = point_[b];
    next_[tail_[pa]] = pb;  // append b's members to a's list
    tail_[pa] = tail_[pb];
    const int pre = std::min(kPrefetchRows, n_active_);
    for (int p = 0; p < pre; ++p) __builtin_prefetch(row(active_[p]) + a, 1, 0);
    for (int p = 0; p < n_active_; ++p) {
      if (p + kPrefetchRows < n_active_) __builtin_prefetch(row(active_[p + kPrefetchRows]) + a, 1, 0);
      const int j = active_[p];
      row(j)[a] = rw[j];
    }
  }

  /// Drop the retired slots from the matrix, in place, keeping the slots' order (so ties
  /// resolve as before): row r (stride m) from row old[r] (stride w); old[r] >= r and
  /// w >= 2m, so no source row is overwritten before it is read, and within row 0 the
  /// gather reads ahead of its writes.
  void compact() {
    std::vector<int> old(active_.begin(), active_.begin() + n_active_);
    std::sort(old.begin(), old.end());
    const int m = n_active_;
    for (int r = 0; r < m; ++r) {
      const float* src = F_ + std::size_t(old[r]) * w_;
      float* dst = F_ + std::size_t(r) * m;
      for (int c = 0; c < m; ++c) dst[c] = src[old[c]];
    }
    std::vector<int> slot_of(w_, -1);
    for (int r = 0; r < m; ++r) {
      slot_of[old[r]] = r;
      point_[r] = point_[old[r]];
      active_[r] = where_[r] = r;
      penalty_[r] = 0.0f;
    }
    for (int& c : chain_) c = slot_of[c];
    w_ = m;
  }

  /// Labels from the member lists: each list head (a point no list leads to) is a cluster.
  std::vector<int> labels() const {
    std::vector<char> headed(n_, 0);
    for (int i = 0; i < n_; ++i)
      if (next_[i] >= 0) headed[next_[i]] = 1;
    std::vector<int> root_of(n_);
    for (int r = 0; r < n_; ++r)
      if (!headed[r])
        for (int j = r; j >= 0; j = next_[j]) root_of[j] = r;
    std::vector<int> labels(n_), label_of_root(n_, -1);
    int next = 0;
    for (int i = 0; i < n_; ++i) {
      const int r = root_of[i];
      if (label_of_root[r] < 0) label_of_root[r] = next++;
      labels[i] = label_of_root[r];
    }
    return labels;
  }

  const PointSet& P_;
  const double delta_;
  const float delta_f_;
  const int n_;
  float* F_ = nullptr;
  int w_ = 0;         //!< width of the matrix (slots)
  int n_active_ = 0;
  std::vector<float> penalty_;  //!< 0 for an active slot, +inf for a retired one
  std::vector<int> active_, where_;  //!< active slots, and each slot's place in active_
  std::vector<int> point_;           //!< slot → the head of its cluster's member list
  std::vector<int> next_, tail_;     //!< member lists: root → ... (next_), root → last member
  std::vector<int> chain_, ties_;
  std::vector<double> exact_;
};

std::vector<int> cut(const PointSet& P, double max_diameter, Workspace& ws) {
  if (P.n <= 1) return std::vector<int>(P.n, 0);
  return Chain(P, max_diameter, ws).run();
}

}  // namespace

std::vector<int> complete_linkage_cut(const PointSet& P, double max_diameter) {
  validate(P, max_diameter);
  Workspace ws;
  return cut(P, max_diameter, ws);
}

std::vector<std::vector<int>> complete_linkage_cut_many(const std::vector<PointSet>& sets,
                                                        double max_diameter, int threads) {
  for (const auto& s : sets) validate(s, max_diameter);
  std::vector<int> order(sets.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int x, int y) { return sets[x].n > sets[y].n; });
  std::vector<std::vector<int>> out(sets.size());
  std::vector<Workspace> ws(std::max(1, threads));
  common::parallel_for(static_cast<int>(order.size()), threads,
                       [&](int worker, int i) {
                         out[order[i]] = cut(sets[order[i]], max_diameter, ws[worker]);
                       },
                       /*chunk=*/1);
  return out;
}

}  // namespace ctcs::grouping
