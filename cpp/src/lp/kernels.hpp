// Internal dense kernels of the LP kernel, dispatched once at run time: AVX2+FMA versions
// (GCC target attributes, so the build needs no -march flag and Eigen's ABI is untouched) or
// portable scalar fallbacks. All matrices row-major and contiguous; no allocation.
#pragma once

namespace ctcs::lp::kernels {

struct Table {
  /// out[i] = A[i, :] . x for i < m; A (m, n).
  void (*dot_rows)(const double* A, long m, int n, const double* x, double* out);
  /// out = M^T c = sum_i c[i] M[i, :]; M (rows, n), out (n,).
  void (*gemv_t)(const double* M, int rows, int n, const double* c, double* out);
  /// Harris pass 1 over `count` constraints: ratio rr[k] = (hit[k] - r[k]) / delta[k] when
  /// delta[k] > thr, (lot[k] - r[k]) / delta[k] when delta[k] < -thr, else +inf, with
  /// thr = pthr[k] * ptiny (pthr = +inf excludes k). Returns min_k rr[k].
  double (*harris)(const double* delta, const double* r, const double* lot, const double* hit,
                   const double* pthr, double ptiny, int count, double* rr);
  /// Harris pass 2 candidates: indices k with rr[k] < inf and (rr[k] - tmax) |delta[k]| <=
  /// tol scale[k], written to idx; returns their number.
  int (*candidates)(const double* rr, const double* delta, const double* scale, double tol,
                    double tmax, int count, int* idx);
  /// out[k] = A[k - off, :] . x for k in idx[0..cnt)
  void (*dot_rows_idx)(const double* A, int n, int off, const int* idx, int cnt, const double* x,
                       double* out);
  /// harris() restricted to the constraints idx[0..cnt) (rr written there only), fused with the
  /// candidate search: appends to cand (returning their number in *ncand) every k whose exact
  /// ratio rr[k] - tol scale[k] / |delta[k]| is <= the running minimum of rr; the caller keeps
  /// those <= the final minimum (the returned value).
  double (*harris_idx)(const double* delta, const double* r, const double* lot, const double* hit,
                       const double* pthr, const double* scale, double tol, double ptiny,
                       const int* idx, int cnt, double* rr, int* cand, int* ncand);
  /// candidates() restricted to idx[0..cnt); writes constraint indices to out
  int (*candidates_idx)(const double* rr, const double* delta, const double* scale, double tol,
                        double tmax, const int* idx, int cnt, int* out);
  /// Appends k in [k0, k1) with lo <= key[k] < hi to out; returns the new count.
  int (*select_range)(const double* key, double lo, double hi, int k0, int k1, int* out, int cnt);
  /// Phase-1 classification of `count` constraints: v = +1 above hit, -1 below lot, 0 otherwise
  /// (0 when wflag = 1); pthr = +inf if v != 0 or wflag, else scale. Constraints whose v differs
  /// from viol[k] are appended to changed (*nchanged) with viol[k] left at its OLD value; the
  /// violated ones are written to vlist. Returns their number.
  int (*classify)(const double* r, const double* lot, const double* hit, const double* scale,
                  const double* wflag, double* viol, double* pthr, int count, int* vlist,
                  int* changed, int* nchanged, double* vnew);
  /// Steepest-edge pricing: among q with max(pa ls, pb |ls|) > dtol, ls = lam psc icn, the
  /// argmax of lam^2 igamma (first on ties); -1 if none. score (n,) scratch.
  int (*price)(const double* lam, const double* psc, const double* pa, const double* pb,
               const double* igamma, double icn, double dtol, int n, double* score);
  /// Phase-2 keys of rows: key = wflag ? +inf : min(r - lot, hit - r) iscale.
  void (*keys)(const double* r, const double* lot, const double* hit, const double* iscale,
               const double* wflag, int count, double* key);
  /// y += a x
  void (*axpy)(int count, double a, const double* x, double* y);
  /// M -= u v^T (M (n, n)); g2 = squared column norms of the result, ig = 1 / g2 (reciprocal
  /// steepest-edge weights). False if some column vanished.
  bool (*rank1_gamma)(double* M, int n, const double* u, const double* v, double* g2, double* ig,
                      int* scratch);
  /// s[i] = |A[i, :]|_2 (1 for a zero row), is[i] = 1 / s[i]
  void (*row_scales)(const double* A, long m, int n, double* s, double* is);
  /// In-place Gauss-Jordan inversion with partial pivoting of M (n, n); ipiv scratch (n,).
  /// False if a pivot is below `tiny` in magnitude (M is then garbage).
  bool (*invert)(double* M, int n, int* ipiv, double tiny);
  /// g2[q] = sum_i M[i, q]^2, ig = 1 / g2.
  void (*col_norms)(const double* M, int n, double* g2, double* ig);
  /// Bitmask of the columns j < n (n <= 64) where a[j] != b[j].
  unsigned long long (*diff_mask)(const double* a, const double* b, int n);
  /// Over `count` constraints: pinf = max((lo - r) is, (r - hi) is, 0), pmargin = min over
  /// wflag == 0 of min(r - lo, hi - r) is (+inf if none).
  void (*primal_margins)(const double* lo, const double* hi, const double* r, const double* is,
                         const double* wflag, int count, double* pinf, double* pmargin);
  const char* name;
};

/// The best table for this CPU (chosen on first call; thread-safe).
const Table& table();
/// The portable table (tests compare both).
const Table& generic_table();

}  // namespace ctcs::lp::kernels
