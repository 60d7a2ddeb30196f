#include "kernels.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define CTCS_LP_X86 1
#else
#define CTCS_LP_X86 0
#endif

namespace ctcs::lp::kernels {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Bodies shared by both tables: always inlined, so inside an AVX2 function they are compiled
// (and auto-vectorised) for AVX2.
__attribute__((always_inline)) inline bool invert_body(double* M, int n, int* ipiv, double tiny) {
  for (int k = 0; k < n; ++k) {
    int piv = k;
    double pv = std::abs(M[static_cast<long>(k) * n + k]);
    for (int i = k + 1; i < n; ++i) {
      const double v = std::abs(M[static_cast<long>(i) * n + k]);
      if (v > pv) {
        pv = v;
        piv = i;
      }
    }
    if (!(pv >= tiny)) return false;
    ipiv[k] = piv;
    double* rk = M + static_cast<long>(k) * n;
    if (piv != k) {
      double* rp = M + static_cast<long>(piv) * n;
      for (int j = 0; j < n; ++j) std::swap(rk[j], rp[j]);
    }
    const double inv = 1.0 / rk[k];
    rk[k] = 1.0;
    for (int j = 0; j < n; ++j) rk[j] *= inv;
    for (int i = 0; i < n; ++i) {
      if (i == k) continue;
      double* ri = M + static_cast<long>(i) * n;
      const double f = ri[k];
      if (f == 0.0) continue;
      ri[k] = 0.0;
      for (int j = 0; j < n; ++j) ri[j] -= f * rk[j];
    }
  }
  for (int k = n - 1; k >= 0; --k) {
    const int pk = ipiv[k];
    if (pk == k) continue;
    for (int i = 0; i < n; ++i) std::swap(M[static_cast<long>(i) * n + k], M[static_cast<long>(i) * n + pk]);
  }
  return true;
}

__attribute__((always_inline)) inline double harris_idx_body(const double* delta, const double* r,
                                                             const double* lot, const double* hit,
                                                             const double* pthr, const double* scale,
                                                             double tol, double ptiny, const int* idx,
                                                             int cnt, double* rr, int* cand, int* ncand) {
  double tmin = kInf;
  int c = *ncand;
  for (int t = 0; t < cnt; ++t) {
    const int k = idx[t];
    const double dk = delta[k];
    const double ad = std::abs(dk);
    const double num = dk > 0.0 ? hit[k] - r[k] : lot[k] - r[k];
    const bool ok = ad > pthr[k] * ptiny;
    const double q = ok ? num / dk : kInf;
    rr[k] = q;
    tmin = q < tmin ? q : tmin;
    // exact ratio q - tol s / |d| <= running min (the min only decreases)
    cand[c] = k;
    c += ok & ((q - tmin) * ad <= tol * scale[k]);
  }
  *ncand = c;
  return tmin;
}

__attribute__((always_inline)) inline int select_range_body(const double* key, double lo, double hi,
                                                            int k0, int k1, int* out, int cnt) {
  for (int k = k0; k < k1; ++k) {
    out[cnt] = k;
    cnt += (key[k] >= lo) & (key[k] < hi);
  }
  return cnt;
}

__attribute__((always_inline)) inline int candidates_idx_body(const double* rr, const double* delta,
                                                              const double* scale, double tol,
                                                              double tmax, const int* idx, int cnt,
                                                              int* out) {
  int c = 0;
  for (int t = 0; t < cnt; ++t) {
    const int k = idx[t];
    const double q = rr[k];
    out[c] = k;
    c += (q < kInf) & ((q - tmax) * std::abs(delta[k]) <= tol * scale[k]);
  }
  return c;
}

__attribute__((always_inline)) inline int price_body(const double* lam, const double* psc, const double* pa,
                                                    const double* pb, const double* igamma, double icn,
                                                    double dtol, int n, double* score) {
  for (int q = 0; q < n; ++q) {
    const double l = lam[q];
    const double ls = l * psc[q] * icn;
    const double inf = std::max(pa[q] * ls, pb[q] * std::abs(ls));
    score[q] = inf > dtol ? l * l * igamma[q] : 0.0;
  }
  double best = 0.0;
  for (int q = 0; q < n; ++q) best = score[q] > best ? score[q] : best;
  if (best <= 0.0) return -1;
  int p = 0;
  while (score[p] != best) ++p;
  return p;
}

__attribute__((always_inline)) inline void keys_body(const double* r, const double* lot, const double* hit,
                                                    const double* iscale, const double* wflag, int count,
                                                    double* key) {
  for (int k = 0; k < count; ++k) {
    const double kk = std::min(r[k] - lot[k], hit[k] - r[k]) * iscale[k];
    key[k] = wflag[k] != 0.0 ? kInf : kk;
  }
}

void primal_margins_generic(const double* lo, const double* hi, const double* r, const double* is,
                            const double* wflag, int count, double* pinf, double* pmargin) {
  double pi = 0.0, pm = kInf;
  for (int k = 0; k < count; ++k) {
    const double below = (lo[k] - r[k]) * is[k], above = (r[k] - hi[k]) * is[k];
    pi = std::max(pi, std::max(below, above));
    if (wflag[k] == 0.0) pm = std::min(pm, std::min(-below, -above));
  }
  *pinf = pi;
  *pmargin = pm;
}

// ---------------------------------------------------------------- portable versions
int price_generic(const double* lam, const double* psc, const double* pa, const double* pb,
                  const double* igamma, double icn, double dtol, int n, double* score) {
  return price_body(lam, psc, pa, pb, igamma, icn, dtol, n, score);
}
void keys_generic(const double* r, const double* lot, const double* hit, const double* iscale,
                  const double* wflag, int count, double* key) {
  keys_body(r, lot, hit, iscale, wflag, count, key);
}
int classify_generic(const double* r, const double* lot, const double* hit, const double* scale,
                     const double* wflag, double* viol, double* pthr, int count, int* vlist,
                     int* changed, int* nchanged, double* vnew) {
  int nv = 0, nc = 0;
  for (int k = 0; k < count; ++k) {
    const bool in_w = wflag[k] != 0.0;
    const double v = in_w ? 0.0 : (r[k] > hit[k] ? 1.0 : (r[k] < lot[k] ? -1.0 : 0.0));
    pthr[k] = (in_w || v != 0.0) ? kInf : scale[k];
    vnew[k] = v;
    changed[nc] = k;
    nc += v != viol[k];
    vlist[nv] = k;
    nv += v != 0.0;
  }
  *nchanged = nc;
  return nv;
}

int select_range_generic(const double* key, double lo, double hi, int k0, int k1, int* out, int cnt) {
  return select_range_body(key, lo, hi, k0, k1, out, cnt);
}
double harris_idx_generic(const double* delta, const double* r, const double* lot, const double* hit,
                          const double* pthr, const double* scale, double tol, double ptiny,
                          const int* idx, int cnt, double* rr, int* cand, int* ncand) {
  return harris_idx_body(delta, r, lot, hit, pthr, scale, tol, ptiny, idx, cnt, rr, cand, ncand);
}
int candidates_idx_generic(const double* rr, const double* delta, const double* scale, double tol,
                           double tmax, const int* idx, int cnt, int* out) {
  return candidates_idx_body(rr, delta, scale, tol, tmax, idx, cnt, out);
}
void dot_rows_idx_generic(const double* A, int n, int off, const int* idx, int cnt, const double* x,
                          double* out) {
  for (int t = 0; t < cnt; ++t) {
    const double* a = A + static_cast<long>(idx[t] - off) * n;
    double s0 = 0.0, s1 = 0.0;
    int j = 0;
    for (; j + 2 <= n; j += 2) {
      s0 += a[j] * x[j];
      s1 += a[j + 1] * x[j + 1];
    }
    if (j < n) s0 += a[j] * x[j];
    out[idx[t]] = s0 + s1;
  }
}

bool invert_generic(double* M, int n, int* ipiv, double tiny) { return invert_body(M, n, ipiv, tiny); }

void row_scales_generic(const double* A, long m, int n, double* out, double* iout) {
  for (long i = 0; i < m; ++i) {
    const double* a = A + i * n;
    double s0 = 0.0, s1 = 0.0;
    int j = 0;
    for (; j + 2 <= n; j += 2) {
      s0 += a[j] * a[j];
      s1 += a[j + 1] * a[j + 1];
    }
    if (j < n) s0 += a[j] * a[j];
    const double s2 = s0 + s1;
    out[i] = s2 > 0.0 ? std::sqrt(s2) : 1.0;
    iout[i] = 1.0 / out[i];
  }
}

void dot_rows_generic(const double* A, long m, int n, const double* x, double* out) {
  for (long i = 0; i < m; ++i) {
    const double* a = A + i * n;
    double s0 = 0.0, s1 = 0.0;
    int j = 0;
    for (; j + 2 <= n; j += 2) {
      s0 += a[j] * x[j];
      s1 += a[j + 1] * x[j + 1];
    }
    if (j < n) s0 += a[j] * x[j];
    out[i] = s0 + s1;
  }
}

void gemv_t_generic(const double* M, int rows, int n, const double* c, double* out) {
  for (int j = 0; j < n; ++j) out[j] = 0.0;
  for (int i = 0; i < rows; ++i) {
    const double ci = c[i];
    if (ci == 0.0) continue;
    const double* mi = M + static_cast<long>(i) * n;
    for (int j = 0; j < n; ++j) out[j] += ci * mi[j];
  }
}

double harris_generic(const double* delta, const double* r, const double* lot, const double* hit,
                      const double* pthr, double ptiny, int count, double* rr) {
  double tmin = kInf;
  for (int k = 0; k < count; ++k) {
    const double dk = delta[k];
    double q = kInf;
    if (std::abs(dk) > pthr[k] * ptiny) q = (dk > 0.0 ? hit[k] - r[k] : lot[k] - r[k]) / dk;
    rr[k] = q;
    tmin = q < tmin ? q : tmin;
  }
  return tmin;
}

int candidates_generic(const double* rr, const double* delta, const double* scale, double tol,
                       double tmax, int count, int* idx) {
  int c = 0;
  for (int k = 0; k < count; ++k) {
    const double q = rr[k];
    if (q < kInf && (q - tmax) * std::abs(delta[k]) <= tol * scale[k]) idx[c++] = k;
  }
  return c;
}

void axpy_generic(int count, double a, const double* x, double* y) {
  for (int k = 0; k < count; ++k) y[k] += a * x[k];
}

bool rank1_gamma_generic(double* M, int n, const double* u, const double* v, double* g2, double* ig,
                         int*) {
  for (int q = 0; q < n; ++q) g2[q] = 0.0;
  for (int i = 0; i < n; ++i) {
    const double ui = u[i];
    double* mi = M + static_cast<long>(i) * n;
    for (int q = 0; q < n; ++q) {
      const double b = mi[q] - ui * v[q];
      mi[q] = b;
      g2[q] += b * b;
    }
  }
  bool ok = true;
  for (int q = 0; q < n; ++q) {
    ok = ok && g2[q] > 0.0;
    ig[q] = 1.0 / g2[q];
  }
  return ok;
}

void col_norms_generic(const double* M, int n, double* g2, double* ig) {
  for (int q = 0; q < n; ++q) g2[q] = 0.0;
  for (int i = 0; i < n; ++i) {
    const double* mi = M + static_cast<long>(i) * n;
    for (int q = 0; q < n; ++q) g2[q] += mi[q] * mi[q];
  }
  for (int q = 0; q < n; ++q) ig[q] = 1.0 / g2[q];
}

unsigned long long diff_mask_generic(const double* a, const double* b, int n) {
  unsigned long long m = 0;
  for (int j = 0; j < n; ++j)
    if (a[j] != b[j]) m |= 1ull << j;
  return m;
}

#if CTCS_LP_X86
// ---------------------------------------------------------------- AVX2 + FMA versions
#define CTCS_AVX2 __attribute__((target("avx2,fma")))

CTCS_AVX2 inline __m256i tail_mask(int rem) {
  // lanes < rem all-ones
  const __m256i idx = _mm256_set_epi64x(3, 2, 1, 0);
  return _mm256_cmpgt_epi64(_mm256_set1_epi64x(rem), idx);
}

CTCS_AVX2 inline double hsum(__m256d v) {
  const __m128d lo = _mm256_castpd256_pd128(v);
  const __m128d hi = _mm256_extractf128_pd(v, 1);
  const __m128d s = _mm_add_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)));
}

CTCS_AVX2 void dot_rows_avx2(const double* A, long m, int n, const double* x, double* out) {
  const int n4 = n & ~3;
  const int rem = n - n4;
  const __m256i mask = tail_mask(rem);
  const __m256d xt = rem ? _mm256_maskload_pd(x + n4, mask) : _mm256_setzero_pd();
  long i = 0;
  for (; i + 4 <= m; i += 4) {
    const double* a0 = A + i * n;
    const double* a1 = a0 + n;
    const double* a2 = a1 + n;
    const double* a3 = a2 + n;
    __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd(), s2 = _mm256_setzero_pd(),
            s3 = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) {
      const __m256d xv = _mm256_loadu_pd(x + j);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + j), xv, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + j), xv, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + j), xv, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + j), xv, s3);
    }
    if (rem) {
      s0 = _mm256_fmadd_pd(_mm256_maskload_pd(a0 + n4, mask), xt, s0);
      s1 = _mm256_fmadd_pd(_mm256_maskload_pd(a1 + n4, mask), xt, s1);
      s2 = _mm256_fmadd_pd(_mm256_maskload_pd(a2 + n4, mask), xt, s2);
      s3 = _mm256_fmadd_pd(_mm256_maskload_pd(a3 + n4, mask), xt, s3);
    }
    const __m256d t0 = _mm256_hadd_pd(s0, s1);
    const __m256d t1 = _mm256_hadd_pd(s2, s3);
    const __m256d lo = _mm256_permute2f128_pd(t0, t1, 0x20);
    const __m256d hi = _mm256_permute2f128_pd(t0, t1, 0x31);
    _mm256_storeu_pd(out + i, _mm256_add_pd(lo, hi));
  }
  for (; i < m; ++i) {
    const double* a = A + i * n;
    __m256d s = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) s = _mm256_fmadd_pd(_mm256_loadu_pd(a + j), _mm256_loadu_pd(x + j), s);
    if (rem) s = _mm256_fmadd_pd(_mm256_maskload_pd(a + n4, mask), xt, s);
    out[i] = hsum(s);
  }
}

// out = sum_i c_i M[i, :], accumulated in registers over blocks of 8 columns (two chains each:
// even and odd rows), so no store-to-load dependency runs through `out`.
CTCS_AVX2 void gemv_t_avx2(const double* M, int rows, int n, const double* c, double* out) {
  int q = 0;
  for (; q + 8 <= n; q += 8) {
    __m256d a0 = _mm256_setzero_pd(), a1 = _mm256_setzero_pd(), b0 = _mm256_setzero_pd(),
            b1 = _mm256_setzero_pd();
    int i = 0;
    for (; i + 2 <= rows; i += 2) {
      const double* m0 = M + static_cast<long>(i) * n + q;
      const double* m1 = m0 + n;
      const __m256d c0 = _mm256_set1_pd(c[i]), c1 = _mm256_set1_pd(c[i + 1]);
      a0 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(m0), a0);
      a1 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(m0 + 4), a1);
      b0 = _mm256_fmadd_pd(c1, _mm256_loadu_pd(m1), b0);
      b1 = _mm256_fmadd_pd(c1, _mm256_loadu_pd(m1 + 4), b1);
    }
    if (i < rows) {
      const double* m0 = M + static_cast<long>(i) * n + q;
      const __m256d c0 = _mm256_set1_pd(c[i]);
      a0 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(m0), a0);
      a1 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(m0 + 4), a1);
    }
    _mm256_storeu_pd(out + q, _mm256_add_pd(a0, b0));
    _mm256_storeu_pd(out + q + 4, _mm256_add_pd(a1, b1));
  }
  if (q < n) {
    const int rem = n - q;
    const __m256i mk0 = tail_mask(rem), mk1 = tail_mask(rem - 4);
    __m256d a0 = _mm256_setzero_pd(), a1 = _mm256_setzero_pd();
    for (int i = 0; i < rows; ++i) {
      const double* m0 = M + static_cast<long>(i) * n + q;
      const __m256d c0 = _mm256_set1_pd(c[i]);
      a0 = _mm256_fmadd_pd(c0, _mm256_maskload_pd(m0, mk0), a0);
      if (rem > 4) a1 = _mm256_fmadd_pd(c0, _mm256_maskload_pd(m0 + 4, mk1), a1);
    }
    _mm256_maskstore_pd(out + q, mk0, a0);
    if (rem > 4) _mm256_maskstore_pd(out + q + 4, mk1, a1);
  }
}

CTCS_AVX2 double harris_avx2(const double* delta, const double* r, const double* lot,
                             const double* hit, const double* pthr, double ptiny, int count,
                             double* rr) {
  const __m256d inf = _mm256_set1_pd(kInf);
  const __m256d zero = _mm256_setzero_pd();
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d pt = _mm256_set1_pd(ptiny);
  __m256d tmin = inf;
  int k = 0;
  for (; k + 4 <= count; k += 4) {
    const __m256d dk = _mm256_loadu_pd(delta + k);
    const __m256d rk = _mm256_loadu_pd(r + k);
    const __m256d ad = _mm256_andnot_pd(sign, dk);
    const __m256d thr = _mm256_mul_pd(_mm256_loadu_pd(pthr + k), pt);
    const __m256d valid = _mm256_cmp_pd(ad, thr, _CMP_GT_OQ);
    const __m256d pos = _mm256_cmp_pd(dk, zero, _CMP_GT_OQ);
    const __m256d num = _mm256_blendv_pd(_mm256_sub_pd(_mm256_loadu_pd(lot + k), rk),
                                         _mm256_sub_pd(_mm256_loadu_pd(hit + k), rk), pos);
    const __m256d q = _mm256_blendv_pd(inf, _mm256_div_pd(num, dk), valid);
    _mm256_storeu_pd(rr + k, q);
    tmin = _mm256_min_pd(tmin, q);
  }
  alignas(32) double t[4];
  _mm256_store_pd(t, tmin);
  double m = std::min(std::min(t[0], t[1]), std::min(t[2], t[3]));
  for (; k < count; ++k) {
    const double dk = delta[k];
    double q = kInf;
    if (std::abs(dk) > pthr[k] * ptiny) q = (dk > 0.0 ? hit[k] - r[k] : lot[k] - r[k]) / dk;
    rr[k] = q;
    m = q < m ? q : m;
  }
  return m;
}

CTCS_AVX2 void axpy_avx2(int count, double a, const double* x, double* y) {
  const __m256d av = _mm256_set1_pd(a);
  int k = 0;
  for (; k + 4 <= count; k += 4)
    _mm256_storeu_pd(y + k, _mm256_fmadd_pd(av, _mm256_loadu_pd(x + k), _mm256_loadu_pd(y + k)));
  for (; k < count; ++k) y[k] += a * x[k];
}

// M -= u v^T and the squared column norms, by blocks of 8 columns (two rows per step) with the
// norms in registers; ig = 1 / g2.
CTCS_AVX2 bool rank1_gamma_avx2(double* M, int n, const double* u, const double* v, double* gamma,
                                double* ig, int*) {
  int q = 0;
  for (; q + 8 <= n; q += 8) {
    const __m256d v0 = _mm256_loadu_pd(v + q), v1 = _mm256_loadu_pd(v + q + 4);
    __m256d g0 = _mm256_setzero_pd(), g1 = _mm256_setzero_pd(), h0 = _mm256_setzero_pd(),
            h1 = _mm256_setzero_pd();
    int i = 0;
    for (; i + 2 <= n; i += 2) {
      double* m0 = M + static_cast<long>(i) * n + q;
      double* m1 = m0 + n;
      const __m256d nu0 = _mm256_set1_pd(-u[i]), nu1 = _mm256_set1_pd(-u[i + 1]);
      const __m256d b00 = _mm256_fmadd_pd(nu0, v0, _mm256_loadu_pd(m0));
      const __m256d b01 = _mm256_fmadd_pd(nu0, v1, _mm256_loadu_pd(m0 + 4));
      const __m256d b10 = _mm256_fmadd_pd(nu1, v0, _mm256_loadu_pd(m1));
      const __m256d b11 = _mm256_fmadd_pd(nu1, v1, _mm256_loadu_pd(m1 + 4));
      _mm256_storeu_pd(m0, b00);
      _mm256_storeu_pd(m0 + 4, b01);
      _mm256_storeu_pd(m1, b10);
      _mm256_storeu_pd(m1 + 4, b11);
      g0 = _mm256_fmadd_pd(b00, b00, g0);
      g1 = _mm256_fmadd_pd(b01, b01, g1);
      h0 = _mm256_fmadd_pd(b10, b10, h0);
      h1 = _mm256_fmadd_pd(b11, b11, h1);
    }
    if (i < n) {
      double* m0 = M + static_cast<long>(i) * n + q;
      const __m256d nu0 = _mm256_set1_pd(-u[i]);
      const __m256d b00 = _mm256_fmadd_pd(nu0, v0, _mm256_loadu_pd(m0));
      const __m256d b01 = _mm256_fmadd_pd(nu0, v1, _mm256_loadu_pd(m0 + 4));
      _mm256_storeu_pd(m0, b00);
      _mm256_storeu_pd(m0 + 4, b01);
      g0 = _mm256_fmadd_pd(b00, b00, g0);
      g1 = _mm256_fmadd_pd(b01, b01, g1);
    }
    _mm256_storeu_pd(gamma + q, _mm256_add_pd(g0, h0));
    _mm256_storeu_pd(gamma + q + 4, _mm256_add_pd(g1, h1));
  }
  if (q < n) {
    const int rem = n - q;
    const __m256i mk0 = tail_mask(rem), mk1 = tail_mask(rem - 4);
    const __m256d v0 = _mm256_maskload_pd(v + q, mk0);
    const __m256d v1 = rem > 4 ? _mm256_maskload_pd(v + q + 4, mk1) : _mm256_setzero_pd();
    __m256d g0 = _mm256_setzero_pd(), g1 = _mm256_setzero_pd();
    for (int i = 0; i < n; ++i) {
      double* m0 = M + static_cast<long>(i) * n + q;
      const __m256d nu0 = _mm256_set1_pd(-u[i]);
      const __m256d b00 = _mm256_fmadd_pd(nu0, v0, _mm256_maskload_pd(m0, mk0));
      _mm256_maskstore_pd(m0, mk0, b00);
      g0 = _mm256_fmadd_pd(b00, b00, g0);
      if (rem > 4) {
        const __m256d b01 = _mm256_fmadd_pd(nu0, v1, _mm256_maskload_pd(m0 + 4, mk1));
        _mm256_maskstore_pd(m0 + 4, mk1, b01);
        g1 = _mm256_fmadd_pd(b01, b01, g1);
      }
    }
    _mm256_maskstore_pd(gamma + q, mk0, g0);
    if (rem > 4) _mm256_maskstore_pd(gamma + q + 4, mk1, g1);
  }
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
  int bad = 0;
  q = 0;
  for (; q + 4 <= n; q += 4) {
    const __m256d g = _mm256_loadu_pd(gamma + q);
    bad |= _mm256_movemask_pd(_mm256_cmp_pd(g, zero, _CMP_NGT_UQ));
    _mm256_storeu_pd(ig + q, _mm256_div_pd(one, g));
  }
  for (; q < n; ++q) {
    bad |= !(gamma[q] > 0.0);
    ig[q] = 1.0 / gamma[q];
  }
  return bad == 0;
}

CTCS_AVX2 void col_norms_avx2(const double* M, int n, double* g2, double* ig) {
  for (int q = 0; q < n; ++q) g2[q] = 0.0;
  for (int i = 0; i < n; ++i) {
    const double* mi = M + static_cast<long>(i) * n;
    for (int q = 0; q < n; ++q) g2[q] += mi[q] * mi[q];
  }
  for (int q = 0; q < n; ++q) ig[q] = 1.0 / g2[q];
}

CTCS_AVX2 unsigned long long diff_mask_avx2(const double* a, const double* b, int n) {
  unsigned long long m = 0;
  int j = 0;
  for (; j + 4 <= n; j += 4) {
    const int bits = _mm256_movemask_pd(_mm256_cmp_pd(_mm256_loadu_pd(a + j), _mm256_loadu_pd(b + j), _CMP_NEQ_UQ));
    m |= static_cast<unsigned long long>(bits) << j;
  }
  for (; j < n; ++j)
    if (a[j] != b[j]) m |= 1ull << j;
  return m;
}

CTCS_AVX2 int candidates_avx2(const double* rr, const double* delta, const double* scale, double tol,
                              double tmax, int count, int* idx) {
  const __m256d inf = _mm256_set1_pd(kInf);
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d tm = _mm256_set1_pd(tmax);
  const __m256d tv = _mm256_set1_pd(tol);
  int c = 0, k = 0;
  for (; k + 4 <= count; k += 4) {
    const __m256d q = _mm256_loadu_pd(rr + k);
    const __m256d ad = _mm256_andnot_pd(sign, _mm256_loadu_pd(delta + k));
    const __m256d lhs = _mm256_mul_pd(_mm256_sub_pd(q, tm), ad);
    const __m256d rhs = _mm256_mul_pd(tv, _mm256_loadu_pd(scale + k));
    const __m256d ok = _mm256_and_pd(_mm256_cmp_pd(q, inf, _CMP_LT_OQ), _mm256_cmp_pd(lhs, rhs, _CMP_LE_OQ));
    int bits = _mm256_movemask_pd(ok);
    while (bits) {
      const int b = __builtin_ctz(bits);
      idx[c++] = k + b;
      bits &= bits - 1;
    }
  }
  for (; k < count; ++k) {
    const double q = rr[k];
    if (q < kInf && (q - tmax) * std::abs(delta[k]) <= tol * scale[k]) idx[c++] = k;
  }
  return c;
}

CTCS_AVX2 bool invert_avx2(double* M, int n, int* ipiv, double tiny) {
  const int n4 = n & ~3;
  const int rem = n - n4;
  const __m256i mask = tail_mask(rem);
  for (int k = 0; k < n; ++k) {
    int piv = k;
    double pv = std::abs(M[static_cast<long>(k) * n + k]);
    for (int i = k + 1; i < n; ++i) {
      const double v = std::abs(M[static_cast<long>(i) * n + k]);
      if (v > pv) {
        pv = v;
        piv = i;
      }
    }
    if (!(pv >= tiny)) return false;
    ipiv[k] = piv;
    double* rk = M + static_cast<long>(k) * n;
    if (piv != k) {
      double* rp = M + static_cast<long>(piv) * n;
      for (int j = 0; j < n; ++j) std::swap(rk[j], rp[j]);
    }
    const double inv = 1.0 / rk[k];
    rk[k] = 1.0;
    for (int j = 0; j < n; ++j) rk[j] *= inv;
    for (int i = 0; i < n; ++i) {
      if (i == k) continue;
      double* ri = M + static_cast<long>(i) * n;
      const double f = ri[k];
      if (f == 0.0) continue;
      ri[k] = 0.0;
      const __m256d nf = _mm256_set1_pd(-f);
      int j = 0;
      for (; j < n4; j += 4)
        _mm256_storeu_pd(ri + j, _mm256_fmadd_pd(nf, _mm256_loadu_pd(rk + j), _mm256_loadu_pd(ri + j)));
      if (rem)
        _mm256_maskstore_pd(ri + j, mask, _mm256_fmadd_pd(nf, _mm256_maskload_pd(rk + j, mask),
                                                          _mm256_maskload_pd(ri + j, mask)));
    }
  }
  for (int k = n - 1; k >= 0; --k) {
    const int pk = ipiv[k];
    if (pk == k) continue;
    for (int i = 0; i < n; ++i) std::swap(M[static_cast<long>(i) * n + k], M[static_cast<long>(i) * n + pk]);
  }
  return true;
}

CTCS_AVX2 void row_scales_avx2(const double* A, long m, int n, double* out, double* iout) {
  const int n4 = n & ~3;
  const int rem = n - n4;
  const __m256i mask = tail_mask(rem);
  const __m256d one = _mm256_set1_pd(1.0);
  long i = 0;
  for (; i + 4 <= m; i += 4) {
    const double* a0 = A + i * n;
    const double* a1 = a0 + n;
    const double* a2 = a1 + n;
    const double* a3 = a2 + n;
    __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd(), s2 = _mm256_setzero_pd(),
            s3 = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) {
      const __m256d x0 = _mm256_loadu_pd(a0 + j), x1 = _mm256_loadu_pd(a1 + j);
      const __m256d x2 = _mm256_loadu_pd(a2 + j), x3 = _mm256_loadu_pd(a3 + j);
      s0 = _mm256_fmadd_pd(x0, x0, s0);
      s1 = _mm256_fmadd_pd(x1, x1, s1);
      s2 = _mm256_fmadd_pd(x2, x2, s2);
      s3 = _mm256_fmadd_pd(x3, x3, s3);
    }
    if (rem) {
      const __m256d x0 = _mm256_maskload_pd(a0 + n4, mask), x1 = _mm256_maskload_pd(a1 + n4, mask);
      const __m256d x2 = _mm256_maskload_pd(a2 + n4, mask), x3 = _mm256_maskload_pd(a3 + n4, mask);
      s0 = _mm256_fmadd_pd(x0, x0, s0);
      s1 = _mm256_fmadd_pd(x1, x1, s1);
      s2 = _mm256_fmadd_pd(x2, x2, s2);
      s3 = _mm256_fmadd_pd(x3, x3, s3);
    }
    const __m256d t0 = _mm256_hadd_pd(s0, s1);
    const __m256d t1 = _mm256_hadd_pd(s2, s3);
    __m256d tot = _mm256_add_pd(_mm256_permute2f128_pd(t0, t1, 0x20), _mm256_permute2f128_pd(t0, t1, 0x31));
    const __m256d zero_row = _mm256_cmp_pd(tot, _mm256_setzero_pd(), _CMP_LE_OQ);
    tot = _mm256_blendv_pd(_mm256_sqrt_pd(tot), one, zero_row);
    _mm256_storeu_pd(out + i, tot);
    _mm256_storeu_pd(iout + i, _mm256_div_pd(one, tot));
  }
  for (; i < m; ++i) {
    const double* a = A + i * n;
    __m256d acc = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) {
      const __m256d v = _mm256_loadu_pd(a + j);
      acc = _mm256_fmadd_pd(v, v, acc);
    }
    if (rem) {
      const __m256d v = _mm256_maskload_pd(a + n4, mask);
      acc = _mm256_fmadd_pd(v, v, acc);
    }
    const double s2 = hsum(acc);
    out[i] = s2 > 0.0 ? std::sqrt(s2) : 1.0;
    iout[i] = 1.0 / out[i];
  }
}

CTCS_AVX2 double harris_idx_avx2(const double* delta, const double* r, const double* lot,
                                 const double* hit, const double* pthr, const double* scale, double tol,
                                 double ptiny, const int* idx, int cnt, double* rr, int* cand,
                                 int* ncand) {
  const __m256d inf = _mm256_set1_pd(kInf);
  const __m256d zero = _mm256_setzero_pd();
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d pt = _mm256_set1_pd(ptiny);
  const __m256d tv = _mm256_set1_pd(tol);
  const __m256d all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
  double tmin = kInf;
  int c = *ncand;
  int t = 0;
  alignas(32) double qs[4];
  for (; t + 4 <= cnt; t += 4) {
    const __m128i vi = _mm_loadu_si128(reinterpret_cast<const __m128i*>(idx + t));
    const __m256d dk = _mm256_mask_i32gather_pd(zero, delta, vi, all, 8);
    const __m256d rk = _mm256_mask_i32gather_pd(zero, r, vi, all, 8);
    const __m256d ad = _mm256_andnot_pd(sign, dk);
    const __m256d ok = _mm256_cmp_pd(ad, _mm256_mul_pd(_mm256_mask_i32gather_pd(zero, pthr, vi, all, 8), pt), _CMP_GT_OQ);
    const __m256d pos = _mm256_cmp_pd(dk, zero, _CMP_GT_OQ);
    const __m256d num = _mm256_blendv_pd(_mm256_sub_pd(_mm256_mask_i32gather_pd(zero, lot, vi, all, 8), rk),
                                         _mm256_sub_pd(_mm256_mask_i32gather_pd(zero, hit, vi, all, 8), rk), pos);
    const __m256d q = _mm256_blendv_pd(inf, _mm256_div_pd(num, dk), ok);
    _mm256_store_pd(qs, q);
    rr[idx[t]] = qs[0];
    rr[idx[t + 1]] = qs[1];
    rr[idx[t + 2]] = qs[2];
    rr[idx[t + 3]] = qs[3];
    tmin = std::min(std::min(std::min(qs[0], qs[1]), std::min(qs[2], qs[3])), tmin);
    const __m256d lhs = _mm256_mul_pd(_mm256_sub_pd(q, _mm256_set1_pd(tmin)), ad);
    const __m256d rhs = _mm256_mul_pd(tv, _mm256_mask_i32gather_pd(zero, scale, vi, all, 8));
    int bits = _mm256_movemask_pd(_mm256_and_pd(ok, _mm256_cmp_pd(lhs, rhs, _CMP_LE_OQ)));
    while (bits) {
      cand[c++] = idx[t + __builtin_ctz(bits)];
      bits &= bits - 1;
    }
  }
  for (; t < cnt; ++t) {
    const int k = idx[t];
    const double dk = delta[k];
    const double ad = std::abs(dk);
    const double num = dk > 0.0 ? hit[k] - r[k] : lot[k] - r[k];
    const bool ok = ad > pthr[k] * ptiny;
    const double q = ok ? num / dk : kInf;
    rr[k] = q;
    tmin = q < tmin ? q : tmin;
    cand[c] = k;
    c += ok & ((q - tmin) * ad <= tol * scale[k]);
  }
  *ncand = c;
  return tmin;
}

CTCS_AVX2 int candidates_idx_avx2(const double* rr, const double* delta, const double* scale, double tol,
                                  double tmax, const int* idx, int cnt, int* out) {
  return candidates_idx_body(rr, delta, scale, tol, tmax, idx, cnt, out);
}

CTCS_AVX2 void dot_rows_idx_avx2(const double* A, int n, int off, const int* idx, int cnt,
                                 const double* x, double* out) {
  const int n4 = n & ~3;
  const int rem = n - n4;
  const __m256i mask = tail_mask(rem);
  const __m256d xt = rem ? _mm256_maskload_pd(x + n4, mask) : _mm256_setzero_pd();
  int t = 0;
  for (; t + 4 <= cnt; t += 4) {
    const double* a0 = A + static_cast<long>(idx[t] - off) * n;
    const double* a1 = A + static_cast<long>(idx[t + 1] - off) * n;
    const double* a2 = A + static_cast<long>(idx[t + 2] - off) * n;
    const double* a3 = A + static_cast<long>(idx[t + 3] - off) * n;
    __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd(), s2 = _mm256_setzero_pd(),
            s3 = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) {
      const __m256d xv = _mm256_loadu_pd(x + j);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(a0 + j), xv, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(a1 + j), xv, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(a2 + j), xv, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(a3 + j), xv, s3);
    }
    if (rem) {
      s0 = _mm256_fmadd_pd(_mm256_maskload_pd(a0 + n4, mask), xt, s0);
      s1 = _mm256_fmadd_pd(_mm256_maskload_pd(a1 + n4, mask), xt, s1);
      s2 = _mm256_fmadd_pd(_mm256_maskload_pd(a2 + n4, mask), xt, s2);
      s3 = _mm256_fmadd_pd(_mm256_maskload_pd(a3 + n4, mask), xt, s3);
    }
    const __m256d t0 = _mm256_hadd_pd(s0, s1);
    const __m256d t1 = _mm256_hadd_pd(s2, s3);
    alignas(32) double res[4];
    _mm256_store_pd(res, _mm256_add_pd(_mm256_permute2f128_pd(t0, t1, 0x20),
                                       _mm256_permute2f128_pd(t0, t1, 0x31)));
    out[idx[t]] = res[0];
    out[idx[t + 1]] = res[1];
    out[idx[t + 2]] = res[2];
    out[idx[t + 3]] = res[3];
  }
  for (; t < cnt; ++t) {
    const double* a = A + static_cast<long>(idx[t] - off) * n;
    __m256d s = _mm256_setzero_pd();
    for (int j = 0; j < n4; j += 4) s = _mm256_fmadd_pd(_mm256_loadu_pd(a + j), _mm256_loadu_pd(x + j), s);
    if (rem) s = _mm256_fmadd_pd(_mm256_maskload_pd(a + n4, mask), xt, s);
    out[idx[t]] = hsum(s);
  }
}

CTCS_AVX2 int select_range_avx2(const double* key, double lo, double hi, int k0, int k1, int* out, int cnt) {
  const __m256d lv = _mm256_set1_pd(lo), hv = _mm256_set1_pd(hi);
  int k = k0;
  for (; k + 4 <= k1; k += 4) {
    const __m256d kv = _mm256_loadu_pd(key + k);
    int bits = _mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd(kv, lv, _CMP_GE_OQ), _mm256_cmp_pd(kv, hv, _CMP_LT_OQ)));
    while (bits) {
      out[cnt++] = k + __builtin_ctz(bits);
      bits &= bits - 1;
    }
  }
  for (; k < k1; ++k) {
    out[cnt] = k;
    cnt += (key[k] >= lo) & (key[k] < hi);
  }
  return cnt;
}

CTCS_AVX2 int classify_avx2(const double* r, const double* lot, const double* hit, const double* scale,
                            const double* wflag, double* viol, double* pthr, int count, int* vlist,
                            int* changed, int* nchanged, double* vnew) {
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd(), inf = _mm256_set1_pd(kInf);
  int nv = 0, nc = 0, k = 0;
  for (; k + 4 <= count; k += 4) {
    const __m256d rk = _mm256_loadu_pd(r + k);
    const __m256d out_w = _mm256_cmp_pd(_mm256_loadu_pd(wflag + k), zero, _CMP_EQ_OQ);
    const __m256d above = _mm256_and_pd(out_w, _mm256_cmp_pd(rk, _mm256_loadu_pd(hit + k), _CMP_GT_OQ));
    const __m256d below = _mm256_and_pd(out_w, _mm256_cmp_pd(rk, _mm256_loadu_pd(lot + k), _CMP_LT_OQ));
    const __m256d v = _mm256_sub_pd(_mm256_and_pd(above, one), _mm256_and_pd(below, one));
    const __m256d bad = _mm256_or_pd(above, below);
    _mm256_storeu_pd(pthr + k, _mm256_blendv_pd(inf, _mm256_loadu_pd(scale + k), _mm256_andnot_pd(bad, out_w)));
    _mm256_storeu_pd(vnew + k, v);
    int cb = _mm256_movemask_pd(_mm256_cmp_pd(v, _mm256_loadu_pd(viol + k), _CMP_NEQ_OQ));
    while (cb) {
      changed[nc++] = k + __builtin_ctz(cb);
      cb &= cb - 1;
    }
    int vb = _mm256_movemask_pd(bad);
    while (vb) {
      vlist[nv++] = k + __builtin_ctz(vb);
      vb &= vb - 1;
    }
  }
  for (; k < count; ++k) {
    const bool in_w = wflag[k] != 0.0;
    const double v = in_w ? 0.0 : (r[k] > hit[k] ? 1.0 : (r[k] < lot[k] ? -1.0 : 0.0));
    pthr[k] = (in_w || v != 0.0) ? kInf : scale[k];
    vnew[k] = v;
    changed[nc] = k;
    nc += v != viol[k];
    vlist[nv] = k;
    nv += v != 0.0;
  }
  *nchanged = nc;
  return nv;
}

CTCS_AVX2 int price_avx2(const double* lam, const double* psc, const double* pa, const double* pb,
                         const double* igamma, double icn, double dtol, int n, double* score) {
  const __m256d sign = _mm256_set1_pd(-0.0);
  const __m256d ic = _mm256_set1_pd(icn), dt = _mm256_set1_pd(dtol);
  __m256d bv = _mm256_setzero_pd();
  int q = 0;
  for (; q + 4 <= n; q += 4) {
    const __m256d l = _mm256_loadu_pd(lam + q);
    const __m256d ls = _mm256_mul_pd(_mm256_mul_pd(l, _mm256_loadu_pd(psc + q)), ic);
    const __m256d inf = _mm256_max_pd(_mm256_mul_pd(_mm256_loadu_pd(pa + q), ls),
                                      _mm256_mul_pd(_mm256_loadu_pd(pb + q), _mm256_andnot_pd(sign, ls)));
    const __m256d sc = _mm256_and_pd(_mm256_cmp_pd(inf, dt, _CMP_GT_OQ),
                                     _mm256_mul_pd(_mm256_mul_pd(l, l), _mm256_loadu_pd(igamma + q)));
    _mm256_storeu_pd(score + q, sc);
    bv = _mm256_max_pd(bv, sc);
  }
  alignas(32) double b4[4];
  _mm256_store_pd(b4, bv);
  double best = std::max(std::max(b4[0], b4[1]), std::max(b4[2], b4[3]));
  for (; q < n; ++q) {
    const double l = lam[q];
    const double ls = l * psc[q] * icn;
    const double inf = std::max(pa[q] * ls, pb[q] * std::abs(ls));
    score[q] = inf > dtol ? l * l * igamma[q] : 0.0;
    best = score[q] > best ? score[q] : best;
  }
  if (!(best > 0.0)) return -1;
  const __m256d bb = _mm256_set1_pd(best);
  int p = 0;
  for (; p + 4 <= n; p += 4) {
    const int bits = _mm256_movemask_pd(_mm256_cmp_pd(_mm256_loadu_pd(score + p), bb, _CMP_EQ_OQ));
    if (bits) return p + __builtin_ctz(bits);
  }
  while (score[p] != best) ++p;
  return p;
}
CTCS_AVX2 void keys_avx2(const double* r, const double* lot, const double* hit, const double* iscale,
                         const double* wflag, int count, double* key) {
  const __m256d inf = _mm256_set1_pd(kInf), zero = _mm256_setzero_pd();
  int k = 0;
  for (; k + 4 <= count; k += 4) {
    const __m256d rk = _mm256_loadu_pd(r + k);
    const __m256d kk = _mm256_mul_pd(_mm256_min_pd(_mm256_sub_pd(rk, _mm256_loadu_pd(lot + k)),
                                                   _mm256_sub_pd(_mm256_loadu_pd(hit + k), rk)),
                                     _mm256_loadu_pd(iscale + k));
    const __m256d in_w = _mm256_cmp_pd(_mm256_loadu_pd(wflag + k), zero, _CMP_NEQ_OQ);
    _mm256_storeu_pd(key + k, _mm256_blendv_pd(kk, inf, in_w));
  }
  keys_body(r + k, lot + k, hit + k, iscale + k, wflag + k, count - k, key + k);
}

CTCS_AVX2 void primal_margins_avx2(const double* lo, const double* hi, const double* r, const double* is,
                                   const double* wflag, int count, double* pinf, double* pmargin) {
  const __m256d inf = _mm256_set1_pd(kInf), zero = _mm256_setzero_pd();
  __m256d pi = zero, pm = inf;
  int k = 0;
  for (; k + 4 <= count; k += 4) {
    const __m256d rk = _mm256_loadu_pd(r + k), sk = _mm256_loadu_pd(is + k);
    const __m256d below = _mm256_mul_pd(_mm256_sub_pd(_mm256_loadu_pd(lo + k), rk), sk);
    const __m256d above = _mm256_mul_pd(_mm256_sub_pd(rk, _mm256_loadu_pd(hi + k)), sk);
    pi = _mm256_max_pd(pi, _mm256_max_pd(below, above));
    const __m256d dist = _mm256_min_pd(_mm256_sub_pd(zero, below), _mm256_sub_pd(zero, above));
    const __m256d basic = _mm256_cmp_pd(_mm256_loadu_pd(wflag + k), zero, _CMP_EQ_OQ);
    pm = _mm256_min_pd(pm, _mm256_blendv_pd(inf, dist, basic));
  }
  alignas(32) double a[4], b[4];
  _mm256_store_pd(a, pi);
  _mm256_store_pd(b, pm);
  double tpi, tpm;
  primal_margins_generic(lo + k, hi + k, r + k, is + k, wflag + k, count - k, &tpi, &tpm);
  *pinf = std::max(std::max(std::max(a[0], a[1]), std::max(a[2], a[3])), tpi);
  *pmargin = std::min(std::min(std::min(b[0], b[1]), std::min(b[2], b[3])), tpm);
}

bool cpu_has_avx2_fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#endif

const Table kGeneric{dot_rows_generic,    gemv_t_generic,      harris_generic,
                     candidates_generic,  dot_rows_idx_generic, harris_idx_generic,
                     candidates_idx_generic, select_range_generic, classify_generic, price_generic, keys_generic, axpy_generic, rank1_gamma_generic,
                     row_scales_generic,  invert_generic,      col_norms_generic,
                     diff_mask_generic,   primal_margins_generic, "generic"};
#if CTCS_LP_X86
const Table kAvx2{dot_rows_avx2,    gemv_t_avx2,   harris_avx2,      candidates_avx2,
                  dot_rows_idx_avx2, harris_idx_avx2, candidates_idx_avx2, select_range_avx2, classify_avx2, price_avx2, keys_avx2, axpy_avx2,        rank1_gamma_avx2, row_scales_avx2, invert_avx2, col_norms_avx2,
                  diff_mask_avx2, primal_margins_avx2, "avx2+fma"};
#endif

}  // namespace

const Table& generic_table() { return kGeneric; }

const Table& table() {
#if CTCS_LP_X86
  static const Table& t = cpu_has_avx2_fma() ? kAvx2 : kGeneric;
  return t;
#else
  return kGeneric;
#endif
}

}  // namespace ctcs::lp::kernels
