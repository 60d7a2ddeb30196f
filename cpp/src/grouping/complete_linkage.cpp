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

constexpr double kInf = std::numeric_limits<double>::infinity();
/// Rows ahead whose cache line a column write prefetches (the writes are latency-bound:
/// one line per row of the n x n matrix).
constexpr int kPrefetchRows = 24;
/// Squared norms above this could overflow a squared distance.
constexpr double kMaxSquaredNorm = 1e300;

struct FreeDeleter {
  void operator()(double* p) const { std::free(p); }
};

/// n x n doubles on 2 MB-aligned memory, backed by huge pages where the kernel allows it (the
/// column writes touch one line per row; with 4 KB pages each would also miss the TLB).
std::unique_ptr<double[], FreeDeleter> allocate_matrix(int n) {
  constexpr std::size_t kAlign = std::size_t(2) << 20;
  const std::size_t bytes = sizeof(double) * std::size_t(n) * std::size_t(n);
  const std::size_t padded = (bytes + kAlign - 1) / kAlign * kAlign;
  auto* p = static_cast<double*>(std::aligned_alloc(kAlign, padded));
  if (p == nullptr) throw std::bad_alloc();
#if defined(MADV_HUGEPAGE) && !defined(CTCS_NO_HUGE)
  madvise(p, padded, MADV_HUGEPAGE);  // advice only: failure leaves 4 KB pages
#endif
  return std::unique_ptr<double[], FreeDeleter>(p);
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
// The project builds for baseline x86-64 (no -march=native, BUILD_NOTES); this kernel
// touches no Eigen type, so it may carry its own AVX clones, picked at load time.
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

/// D (n x n, row-major) of Euclidean distances sqrt(Σ_c (x_jc − x_ic)²), +inf on the
/// diagonal. XT (k, np): the points transposed, zero-padded to np = 8⌈n/8⌉ columns. Each
/// 8 x 8 tile (rows i0.., columns j0..) is accumulated in eight vector registers, one per
/// row, over up to kChunk coordinates at a time; more coordinates carry partial sums in D.
CTCS_VECTOR_CLONES
void distance_tiles(const double* X, const double* XT, int n, int k, int np, double* D) {
  constexpr int kT = 8, kChunk = 64;
  double xi[kChunk][kT];  // the tile's 8 rows, coordinate-major
  double out[kT][kT];
  for (int i0 = 0; i0 < n; i0 += kT) {
    const int ni = std::min(kT, n - i0);
    for (int c0 = 0; c0 < std::max(k, 1); c0 += kChunk) {
      const int kc = std::min(kChunk, k - c0);
      const bool first = c0 == 0, last = c0 + kChunk >= k;
      for (int c = 0; c < kc; ++c)
        for (int r = 0; r < kT; ++r)
          xi[c][r] = r < ni ? X[std::size_t(i0 + r) * k + c0 + c] : 0.0;
      for (int j0 = 0; j0 < n; j0 += kT) {
        const int nj = std::min(kT, n - j0);
        for (int r = 0; r < kT; ++r)
          for (int l = 0; l < kT; ++l)
            out[r][l] = (!first && r < ni && l < nj) ? D[std::size_t(i0 + r) * n + j0 + l] : 0.0;
        V8 a0, a1, a2, a3, a4, a5, a6, a7, x, d;
        load8(a0, out[0]), load8(a1, out[1]), load8(a2, out[2]), load8(a3, out[3]);
        load8(a4, out[4]), load8(a5, out[5]), load8(a6, out[6]), load8(a7, out[7]);
        for (int c = 0; c < kc; ++c) {
          load8(x, XT + std::size_t(c0 + c) * np + j0);
          const double* v = xi[c];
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
            D[std::size_t(i0 + r) * n + j0 + l] = last ? std::sqrt(out[r][l]) : out[r][l];
      }
    }
  }
  for (int i = 0; i < n; ++i) D[std::size_t(i) * n + i] = kInf;
}

/// min_j (r[j] + penalty[j]) over j ∈ [0, n), in 8 independent lanes (a single running
/// minimum would be one dependency chain: the compiler may not reassociate floating-point
/// min reductions without -ffast-math).
CTCS_VECTOR_CLONES
double masked_min(const double* r, const double* penalty, int n) {
  constexpr int kL = 8;
  double m[kL];
  for (int l = 0; l < kL; ++l) m[l] = kInf;
  int j = 0;
  for (; j + kL <= n; j += kL)
    for (int l = 0; l < kL; ++l) m[l] = std::min(m[l], r[j + l] + penalty[j + l]);
  double best = kInf;
  for (; j < n; ++j) best = std::min(best, r[j] + penalty[j]);
  for (int l = 0; l < kL; ++l) best = std::min(best, m[l]);
  return best;
}

void distance_matrix(const PointSet& P, double* D) {
  const int n = P.n, k = P.k, np = (n + 7) / 8 * 8;
  std::vector<double> XT(std::size_t(k) * np, 0.0);
  for (int i = 0; i < n; ++i)
    for (int c = 0; c < k; ++c) XT[std::size_t(c) * np + i] = P.X[std::size_t(i) * k + c];
  distance_tiles(P.X, XT.data(), n, k, np, D);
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
                                  " is too large (|x|² > 1e300)");
  }
}

}  // namespace

namespace {

/// Scratch of one clustering: the distance matrix, kept across calls of one worker.
struct Workspace {
  std::unique_ptr<double[], FreeDeleter> D;
  int capacity = 0;  //!< the matrix holds capacity x capacity doubles
  double* matrix(int n) {
    if (n > capacity) {
      D.reset();
      D = allocate_matrix(n);
      capacity = n;
    }
    return D.get();
  }
};

/// Below this many active clusters the matrix is no longer compacted.
constexpr int kMinCompaction = 256;

std::vector<int> cut(const PointSet& P, double max_diameter, Workspace& ws) {
  const int n = P.n;
  std::vector<int> labels(n, 0);
  if (n <= 1) return labels;
  double* D = ws.matrix(n);
  distance_matrix(P, D);

  // Active clusters live in slots 0..w-1, the rows of the w x w matrix D; point[s] is the
  // point (union-find root) a slot stands for. penalty[s] is 0 for an active slot and +inf
  // for a retired one, so a row scan is min_j (D[a][j] + penalty[j]). When half the slots
  // are retired the matrix is compacted in place (slots keep their order, so ties resolve
  // the same way), which halves the rows that scans and merges stream through.
  int w = n;
  std::vector<double> penalty(n, 0.0);
  std::vector<int> active(n), where(n), point(n), parent(n);
  std::iota(active.begin(), active.end(), 0);
  std::iota(where.begin(), where.end(), 0);
  std::iota(point.begin(), point.end(), 0);
  std::iota(parent.begin(), parent.end(), 0);
  int n_active = n;
  auto retire = [&](int s) {
    penalty[s] = kInf;
    const int p = where[s], last = active[n_active - 1];
    active[p] = last;
    where[last] = p;
    --n_active;
  };
  std::vector<int> chain, slot_of;
  chain.reserve(n);
  auto compact = [&]() {
    std::vector<int> old(active.begin(), active.begin() + n_active);
    std::sort(old.begin(), old.end());
    const int m = n_active;
    // Row r (stride m) from row old[r] (stride w): old[r] >= r and w >= 2m, so no source
    // row is overwritten before it is read; within row 0 the gather reads ahead of writes.
    for (int r = 0; r < m; ++r) {
      const double* src = D + std::size_t(old[r]) * w;
      double* dst = D + std::size_t(r) * m;
      for (int c = 0; c < m; ++c) dst[c] = src[old[c]];
    }
    slot_of.assign(w, -1);
    for (int r = 0; r < m; ++r) {
      slot_of[old[r]] = r;
      point[r] = point[old[r]];
      active[r] = where[r] = r;
      penalty[r] = 0.0;
    }
    for (int& c : chain) c = slot_of[c];
    w = m;
  };

  while (n_active > 1) {
    if (n_active <= w / 2 && n_active >= kMinCompaction) compact();
    if (chain.empty()) chain.push_back(active[0]);
    const int a = chain.back();
    const int prev = chain.size() >= 2 ? chain[chain.size() - 2] : -1;
    const double* ra = D + std::size_t(a) * w;
    const double best = masked_min(ra, penalty.data(), w);
    // Ties go to the previous chain element (so reciprocal pairs are found), then to the
    // lowest slot.
    int b = -1;
    if (prev >= 0 && ra[prev] == best) {
      b = prev;
    } else {
      for (int j = 0; j < w; ++j)
        if (penalty[j] == 0.0 && j != a && ra[j] == best) {
          b = j;
          break;
        }
    }
    if (b < 0) throw std::logic_error("complete_linkage_cut: no nearest neighbour");
    if (b != prev) {
      chain.push_back(b);
      continue;
    }
    chain.pop_back();
    chain.pop_back();
    if (best > max_diameter) {  // reciprocal pair above the cut: both are final clusters
      retire(a);
      retire(b);
      continue;
    }
    // Merge b into a: row a = max(row a, row b), then column a from row a.
    double* rw = D + std::size_t(a) * w;
    const double* rb = D + std::size_t(b) * w;
    for (int j = 0; j < w; ++j) rw[j] = std::max(rw[j], rb[j]);
    rw[a] = kInf;
    retire(b);
    parent[point[b]] = point[a];
    const int pre = std::min(kPrefetchRows, n_active);
    for (int p = 0; p < pre; ++p) __builtin_prefetch(D + std::size_t(active[p]) * w + a, 1, 0);
    for (int p = 0; p < n_active; ++p) {
      if (p + kPrefetchRows < n_active)
        __builtin_prefetch(D + std::size_t(active[p + kPrefetchRows]) * w + a, 1, 0);
      const int j = active[p];
      D[std::size_t(j) * w + a] = rw[j];
    }
  }

  auto find = [&](int x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  };
  std::vector<int> label_of_root(n, -1);
  int next = 0;
  for (int i = 0; i < n; ++i) {
    const int r = find(i);
    if (label_of_root[r] < 0) label_of_root[r] = next++;
    labels[i] = label_of_root[r];
  }
  return labels;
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
