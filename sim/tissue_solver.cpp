#include "sim/tissue_solver.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Eigenvalues>
#include <Eigen/Sparse>
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>
#include <type_traits>
#include <vector>

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "sim/fork_join.h"
#include "sim/tet_fem.h"

#if defined(__x86_64__)
#include <immintrin.h>
#define ACUS_X86_KERNELS 1
#endif

// OpenBLAS's own threads do not speed CHOLMOD up at these sizes and fight the step for the two
// cores (DESIGN.md); pin BLAS to one thread when the library is OpenBLAS.
extern "C" void openblas_set_num_threads(int) __attribute__((weak));
// Debian's CHOLMOD is built with OpenMP, and its supernodal factorisation opens parallel
// regions with a fixed num_threads(4) clause (CHOLMOD_OMP_NUM_THREADS) that omp_set_num_threads
// cannot lower: each factorisation started a team of 4 on this 2-core machine, whose spinning
// threads stole the step's core (and made the factorisation itself slower: 94 -> 55 ms at 10k
// DOF). A max-active-levels of 0 makes every parallel region of the calling thread run on that
// thread alone; it is a per-thread setting in libgomp, so every thread that calls CHOLMOD sets
// it (serial_openmp below).
extern "C" void omp_set_max_active_levels(int) __attribute__((weak));

// The SIMD lanes of the block product (Lanes below) are internal to this file and never cross a
// non-inlined call, so GCC's note that passing them by value would change the ABI without
// AVX-512 does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace acus::sim {

namespace {

using Clock = std::chrono::steady_clock;
using SpMat = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

// Forward and backward supernodal triangular solves over a copy of CHOLMOD's supernodal LLᵀ
// factor whose values are stored as T (float halves the memory traffic of these
// bandwidth-bound solves), the arithmetic in double. Solves A x = b with P A Pᵀ = L Lᵀ.
// The single-precision copy serves as the PCG's preconditioner: an exactly applied SPD
// M = L_f L_fᵀ, so PCG's theory holds; its error (~1e-7 relative) is far below the stale
// factor's own (~1e-4 when the tissue moves).
template <typename T>
class SupernodalSolve {
 public:
  bool valid() const { return n > 0; }

  // true when the CPU has AVX2 and FMA (the kernels that make these solves faster than CHOLMOD's)
  static bool fast() {
#if ACUS_X86_KERNELS
    return pick().axpy == &axpy_avx2;
#else
    return false;
#endif
  }

  // copies the structure and (converted) values of a supernodal LLᵀ factor
  void copy_from(const cholmod_factor* f) {
    n = 0;
    if (!f || !f->is_super || !f->is_ll || f->xtype != CHOLMOD_REAL || !f->x) return;
    nsuper = static_cast<int>(f->nsuper);
    const int* sp = static_cast<const int*>(f->super);
    const int* pip = static_cast<const int*>(f->pi);
    const int* pxp = static_cast<const int*>(f->px);
    const int* ss = static_cast<const int*>(f->s);
    const int* pp = static_cast<const int*>(f->Perm);
    super.assign(sp, sp + nsuper + 1);
    pi.assign(pip, pip + nsuper + 1);
    px.assign(pxp, pxp + nsuper + 1);
    s.assign(ss, ss + pi[nsuper]);
    perm.assign(pp, pp + f->n);
    const double* x = static_cast<const double*>(f->x);
    lx.resize(f->xsize);
    for (size_t i = 0; i < f->xsize; ++i) lx[i] = static_cast<T>(x[i]);
    y.resize(f->n);
    maxrows = 0;
    for (int k = 0; k < nsuper; ++k) maxrows = std::max(maxrows, pi[k + 1] - pi[k]);
    n = static_cast<int>(f->n);
    // the supernodal elimination tree (for the sparse forward solves of solve_columns): the
    // parent of supernode k is the supernode of its first row below its own columns; the
    // inverse permutation maps a row of b to its row of P b
    iperm.resize(n);
    for (int i = 0; i < n; ++i) iperm[perm[i]] = i;
    col_super.resize(n);
    for (int k = 0; k < nsuper; ++k) {
      for (int j = super[k]; j < super[k + 1]; ++j) col_super[j] = k;
    }
    sparent.assign(nsuper, -1);
    for (int k = 0; k < nsuper; ++k) {
      const int nscol = super[k + 1] - super[k];
      if (pi[k + 1] - pi[k] > nscol) sparent[k] = col_super[s[pi[k] + nscol]];
    }
    mark.assign(nsuper, 0);
    all.resize(nsuper);
    for (int k = 0; k < nsuper; ++k) all[k] = k;
    plan_parts();
  }

  // Solves A X = B for the nc columns of B (n x nc, column-major) into X, each factor column
  // applied to all of them while it is in cache. With P A Pᵀ = L Lᵀ, X = Pᵀ L⁻ᵀ (L⁻¹ P B): the
  // forward solve L Z = P B only visits the supernodes on the elimination-tree paths from B's
  // non-zero rows to the root, the only ones where Z is not zero (Gilbert's reach of a sparse
  // right-hand side, what cholmod_solve2 does with a sparse Bset); the backward solve is dense.
  // `rows` lists B's non-zero rows (any order); the other rows of B must be zero. With `fj`,
  // the two cores share the work (see plan_parts). Returns the number of supernodes the forward
  // solve visited.
  int solve_columns(const double* b, double* x, int nc, const std::vector<int>& rows,
                    ForkJoin* fj = nullptr) {
    const size_t nn = static_cast<size_t>(n);
    ycols.assign(nn * nc, 0.0);
    double* yy = ycols.data();
    for (int c = 0; c < nc; ++c) {
      for (int r : rows) yy[nn * c + iperm[r]] = b[nn * c + r];
    }
    // the reach: every supernode on the path from a non-zero row to the root
    reach.clear();
    ++mark_stamp;
    for (int r : rows) {
      for (int k = col_super[iperm[r]]; k >= 0 && mark[k] != mark_stamp; k = sparent[k]) {
        mark[k] = mark_stamp;
        reach.push_back(k);
      }
    }
    // children before parents (a supernode's parent has a larger index)
    std::sort(reach.begin(), reach.end());
    forward(reach, yy, nc, fj);
    backward(yy, nc, fj);
    for (int c = 0; c < nc; ++c) {
      for (int i = 0; i < n; ++i) x[nn * c + perm[i]] = yy[nn * c + i];
    }
    return static_cast<int>(reach.size());
  }

  // Solves A x = b for one dense b (the PCG's preconditioner), on both cores with `fj`.
  void solve(const double* b, double* out, ForkJoin* fj = nullptr) {
    double* yy = y.data();
    for (int i = 0; i < n; ++i) yy[i] = b[perm[i]];
    forward(all, yy, 1, fj);
    backward(yy, 1, fj);
    for (int i = 0; i < n; ++i) out[perm[i]] = yy[i];
  }

  // whether the solves can be split between two cores (the tree has two balanced parts)
  bool splits() const { return !part_nodes[0].empty() && !part_nodes[1].empty(); }

  int supernodes() const { return nsuper; }

 private:
  // Columns per panel of the supernodal solves below: a supernode's columns (each ld long, its
  // own rows first, then the rows below it) are taken kPanel at a time, so that one pass over
  // the rows below a panel applies all its columns and w is read and written once per panel
  // rather than once per column (3 dense columns: 3.5-5.3 ms -> 3.5-3.9 ms in alternate runs
  // of acus_bench's CompliancePointColumns under load; README "Performance", session 8).
  static constexpr int kPanel = 4;

  // Forward substitution L w = z over panel j0 of a supernode (lk its values, ld its rows,
  // nscol its columns) for one vector w of ld entries: the panel's own lower triangle by
  // columns, then w[below] -= L[below, panel] w[panel] in one pass.
  void forward_panel(const T* lk, int ld, int nscol, int j0, double* w) const {
    const int pw = std::min(kPanel, nscol - j0), r0 = j0 + pw, nb = ld - r0;
    for (int j = j0; j < r0; ++j) {
      const T* col = lk + static_cast<size_t>(j) * ld;
      const double wj = w[j] / static_cast<double>(col[j]);
      w[j] = wj;
      for (int i = j + 1; i < r0; ++i) w[i] -= static_cast<double>(col[i]) * wj;
    }
    if (nb <= 0) return;
    const T* c0 = lk + static_cast<size_t>(j0) * ld + r0;
    if (pw == kPanel) {
      // a sparse right-hand side leaves whole panels at zero (solve_columns' reach)
      if (w[j0] != 0.0 || w[j0 + 1] != 0.0 || w[j0 + 2] != 0.0 || w[j0 + 3] != 0.0) {
        kernels.panel_axpy(c0, ld, w + j0, w + r0, nb);
      }
    } else {
      for (int q = 0; q < pw; ++q) {
        if (w[j0 + q] != 0.0) kernels.axpy(c0 + static_cast<size_t>(q) * ld, -w[j0 + q], w + r0, nb);
      }
    }
  }

  // Backward substitution Lᵀ w = z over panel j0 (the panels after it done): w[panel] -=
  // L[below, panel]ᵀ w[below] in one pass, then the panel's own upper triangle (Lᵀ) by columns.
  void backward_panel(const T* lk, int ld, int nscol, int j0, double* w) const {
    const int pw = std::min(kPanel, nscol - j0), r0 = j0 + pw, nb = ld - r0;
    if (nb > 0) {
      const T* c0 = lk + static_cast<size_t>(j0) * ld + r0;
      if (pw == kPanel) {
        double d[kPanel];
        kernels.panel_dot(c0, ld, w + r0, nb, d);
        for (int q = 0; q < kPanel; ++q) w[j0 + q] -= d[q];
      } else {
        for (int q = 0; q < pw; ++q) {
          w[j0 + q] -= kernels.dot(c0 + static_cast<size_t>(q) * ld, w + r0, nb);
        }
      }
    }
    for (int j = r0 - 1; j >= j0; --j) {
      const T* col = lk + static_cast<size_t>(j) * ld;
      double sum = w[j];
      for (int i = j + 1; i < r0; ++i) sum -= static_cast<double>(col[i]) * w[i];
      w[j] = sum / static_cast<double>(col[j]);
    }
  }

  // Forward substitution over supernode k for the nc columns of yy (n x nc, permuted rows)
  // with w (maxrows x nc) as scratch: w = [its own rows | zero], the panels, then its own rows
  // back into yy and the rows below added into their supernodes' rows, except that updates of
  // the rows of the top part go to `top` (n x nc) when it is given (the parallel forward
  // solve: each part keeps its own).
  void forward_supernode(int k, double* yy, int nc, double* w, double* top) const {
    const size_t nn = static_cast<size_t>(n), mr = static_cast<size_t>(maxrows);
    const int k1 = super[k], nscol = super[k + 1] - k1, psi = pi[k], ld = pi[k + 1] - psi;
    const T* lk = lx.data() + px[k];
    const int* srows = s.data() + psi;
    for (int c = 0; c < nc; ++c) {
      double* wc = w + mr * c;
      std::copy(yy + nn * c + k1, yy + nn * c + k1 + nscol, wc);
      std::fill(wc + nscol, wc + ld, 0.0);
    }
    for (int j0 = 0; j0 < nscol; j0 += kPanel) {
      for (int c = 0; c < nc; ++c) forward_panel(lk, ld, nscol, j0, w + mr * c);
    }
    for (int c = 0; c < nc; ++c) {
      const double* wc = w + mr * c;
      double* yc = yy + nn * c;
      std::copy(wc, wc + nscol, yc + k1);
      if (top) {
        double* tc = top + nn * c;
        for (int i = nscol; i < ld; ++i) {
          const int r = srows[i];
          (part_of[col_super[r]] == kTop ? tc : yc)[r] += wc[i];
        }
      } else {
        for (int i = nscol; i < ld; ++i) yc[srows[i]] += wc[i];
      }
    }
  }

  // Backward substitution over supernode k (its ancestors done) for the nc columns of yy.
  void backward_supernode(int k, double* yy, int nc, double* w) const {
    const size_t nn = static_cast<size_t>(n), mr = static_cast<size_t>(maxrows);
    const int k1 = super[k], nscol = super[k + 1] - k1, psi = pi[k], ld = pi[k + 1] - psi;
    const T* lk = lx.data() + px[k];
    const int* srows = s.data() + psi;
    for (int c = 0; c < nc; ++c) {
      double* wc = w + mr * c;
      const double* yc = yy + nn * c;
      std::copy(yc + k1, yc + k1 + nscol, wc);
      for (int i = nscol; i < ld; ++i) wc[i] = yc[srows[i]];
    }
    for (int j0 = (nscol - 1) / kPanel * kPanel; j0 >= 0; j0 -= kPanel) {
      for (int c = 0; c < nc; ++c) backward_panel(lk, ld, nscol, j0, w + mr * c);
    }
    for (int c = 0; c < nc; ++c) std::copy(w + mr * c, w + mr * c + nscol, yy + nn * c + k1);
  }

  void ensure_scratch(int nc) {
    const size_t need = static_cast<size_t>(maxrows) * nc;
    for (auto& sc : scratch) {
      if (sc.w.size() < need) sc.w.resize(need);
      if (sc.top.size() < static_cast<size_t>(n) * nc) sc.top.assign(static_cast<size_t>(n) * nc, 0.0);
    }
  }

  // L Z = Y over the supernodes of `order` (ascending). Split: the two parts' supernodes (whole
  // subtrees, so that a part's updates fall on its own rows or on the top part's) on the two
  // cores, each adding its updates of the top part's rows into its own buffer; then the
  // buffers into Y, in a fixed order (the same sum whichever core ran which part), and the top
  // part's supernodes on the caller.
  void forward(const std::vector<int>& order, double* yy, int nc, ForkJoin* fj) {
    ensure_scratch(nc);
    if (!fj || !fj->parallel() || !splits()) {
      for (int k : order) forward_supernode(k, yy, nc, scratch[0].w.data(), nullptr);
      return;
    }
    for (auto& l : lists) l.clear();
    for (int k : order) lists[part_of[k]].push_back(k);
    const size_t nn = static_cast<size_t>(n);
    fj->run(2, [&](int p) {
      Scratch& sc = scratch[p];
      for (int c = 0; c < nc; ++c) {
        for (int r : top_rows) sc.top[nn * c + r] = 0.0;
      }
      for (int k : lists[p]) forward_supernode(k, yy, nc, sc.w.data(), sc.top.data());
    });
    for (int c = 0; c < nc; ++c) {
      double* yc = yy + nn * c;
      const double *t0 = scratch[0].top.data() + nn * c, *t1 = scratch[1].top.data() + nn * c;
      for (int r : top_rows) yc[r] += t0[r] + t1[r];
    }
    for (int k : lists[kTop]) forward_supernode(k, yy, nc, scratch[0].w.data(), nullptr);
  }

  // Lᵀ X = Z, dense: the top part on the caller, then the two parts on the two cores (each reads
  // only its own rows and the top part's, and writes its own).
  void backward(double* yy, int nc, ForkJoin* fj) {
    ensure_scratch(nc);
    if (!fj || !fj->parallel() || !splits()) {
      for (int k = nsuper - 1; k >= 0; --k) backward_supernode(k, yy, nc, scratch[0].w.data());
      return;
    }
    for (auto it = part_nodes[kTop].rbegin(); it != part_nodes[kTop].rend(); ++it) {
      backward_supernode(*it, yy, nc, scratch[0].w.data());
    }
    fj->run(2, [&](int p) {
      const std::vector<int>& l = part_nodes[p];
      for (auto it = l.rbegin(); it != l.rend(); ++it) backward_supernode(*it, yy, nc, scratch[p].w.data());
    });
  }

  // The split of the supernodal elimination tree for the two cores: the top part (a few
  // supernodes around the root, solved on one core) and two parts of whole subtrees below it
  // of about equal work (entries of L). Starting from the roots, the subtree of most work is
  // opened (its root moved to the top part, its children become candidates) while that lowers
  // the estimated time top + max(part 0, part 1) of the best greedy packing of the candidates
  // into two parts; the best split seen is kept. Nothing is split when it would not gain 20%.
  void plan_parts() {
    part_of.assign(nsuper, kTop);
    for (auto& l : part_nodes) l.clear();
    top_rows.clear();
    std::vector<double> work(nsuper), sub(nsuper, 0.0);
    std::vector<std::vector<int>> kids(nsuper);
    std::vector<int> roots;
    for (int k = 0; k < nsuper; ++k) {
      work[k] = static_cast<double>(super[k + 1] - super[k]) * (pi[k + 1] - pi[k]);
      if (sparent[k] >= 0) {
        kids[sparent[k]].push_back(k);
      } else {
        roots.push_back(k);
      }
    }
    for (int k = 0; k < nsuper; ++k) {  // children first
      sub[k] += work[k];
      if (sparent[k] >= 0) sub[sparent[k]] += sub[k];
    }
    double total = 0.0;
    for (int r : roots) total += sub[r];
    std::vector<int> cand = roots, best_bin0, best_bin1;
    double top_work = 0.0, best = total;
    for (int step = 0; step < 256 && !cand.empty(); ++step) {
      // greedy packing, largest first
      std::sort(cand.begin(), cand.end(), [&](int a, int b) { return sub[a] > sub[b]; });
      double b0 = 0.0, b1 = 0.0;
      std::vector<int> bin0, bin1;
      for (int k : cand) {
        if (b0 <= b1) {
          b0 += sub[k];
          bin0.push_back(k);
        } else {
          b1 += sub[k];
          bin1.push_back(k);
        }
      }
      const double est = top_work + std::max(b0, b1);
      if (est < best && !bin0.empty() && !bin1.empty()) {
        best = est;
        best_bin0 = bin0;
        best_bin1 = bin1;
      }
      // open the largest candidate
      const int k = cand.front();
      cand.erase(cand.begin());
      top_work += work[k];  // k joins the top part
      if (top_work >= best) break;
      for (int c : kids[k]) cand.push_back(c);
    }
    if (best > 0.8 * total) return;  // no useful split: everything stays serial
    // label whole subtrees (children have smaller indices, so a descending pass reaches every
    // supernode after its parent)
    // (a part's root keeps its label: its parent is in the top part)
    for (int r : best_bin0) part_of[r] = 0;
    for (int r : best_bin1) part_of[r] = 1;
    for (int k = nsuper - 1; k >= 0; --k) {
      if (sparent[k] >= 0 && part_of[sparent[k]] != kTop) part_of[k] = part_of[sparent[k]];
    }
    for (int k = 0; k < nsuper; ++k) {
      part_nodes[part_of[k]].push_back(k);
      if (part_of[k] == kTop) {
        for (int j = super[k]; j < super[k + 1]; ++j) top_rows.push_back(j);
      }
    }
  }

 private:
  // t[i] += c[i] a and Σ c[i] t[i]: SSE2 (every x86-64), or AVX2 + FMA when the CPU has them
  // (chosen at run time; the build stays generic)
  struct Kernels {
    void (*axpy)(const T*, double, double*, int);
    double (*dot)(const T*, const double*, int);
    // t[i] -= Σ_q c[q ld + i] a[q] and d[q] = Σ_i c[q ld + i] t[i], q < kPanel (a panel's
    // columns, ld apart)
    void (*panel_axpy)(const T*, int, const double*, double*, int);
    void (*panel_dot)(const T*, int, const double*, int, double*);
  };

  static void panel_axpy_scalar(const T* c, int ld, const double* a, double* t, int nb) {
    const T *c0 = c, *c1 = c + ld, *c2 = c + 2 * static_cast<size_t>(ld),
            *c3 = c + 3 * static_cast<size_t>(ld);
    for (int i = 0; i < nb; ++i) {
      t[i] -= static_cast<double>(c0[i]) * a[0] + static_cast<double>(c1[i]) * a[1] +
              static_cast<double>(c2[i]) * a[2] + static_cast<double>(c3[i]) * a[3];
    }
  }

  static void panel_dot_scalar(const T* c, int ld, const double* t, int nb, double* d) {
    for (int q = 0; q < kPanel; ++q) d[q] = dot_scalar(c + static_cast<size_t>(q) * ld, t, nb);
  }

  static void axpy_scalar(const T* c, double a, double* t, int nb) {
    for (int i = 0; i < nb; ++i) t[i] += static_cast<double>(c[i]) * a;
  }

  static double dot_scalar(const T* c, const double* t, int nb) {
    double r = 0.0;
    for (int i = 0; i < nb; ++i) r += static_cast<double>(c[i]) * t[i];
    return r;
  }

#if ACUS_X86_KERNELS
  static void axpy_sse2(const T* c, double a, double* t, int nb) {
    int i = 0;
    const __m128d av = _mm_set1_pd(a);
    if constexpr (std::is_same_v<T, float>) {
      for (; i + 4 <= nb; i += 4) {
        const __m128 v = _mm_loadu_ps(c + i);
        const __m128d lo = _mm_cvtps_pd(v), hi = _mm_cvtps_pd(_mm_movehl_ps(v, v));
        _mm_storeu_pd(t + i, _mm_add_pd(_mm_loadu_pd(t + i), _mm_mul_pd(lo, av)));
        _mm_storeu_pd(t + i + 2, _mm_add_pd(_mm_loadu_pd(t + i + 2), _mm_mul_pd(hi, av)));
      }
    } else {
      for (; i + 4 <= nb; i += 4) {
        _mm_storeu_pd(t + i, _mm_add_pd(_mm_loadu_pd(t + i), _mm_mul_pd(_mm_loadu_pd(c + i), av)));
        _mm_storeu_pd(t + i + 2, _mm_add_pd(_mm_loadu_pd(t + i + 2),
                                            _mm_mul_pd(_mm_loadu_pd(c + i + 2), av)));
      }
    }
    for (; i < nb; ++i) t[i] += static_cast<double>(c[i]) * a;
  }

  static double dot_sse2(const T* c, const double* t, int nb) {
    int i = 0;
    __m128d a0 = _mm_setzero_pd(), a1 = _mm_setzero_pd();
    if constexpr (std::is_same_v<T, float>) {
      for (; i + 4 <= nb; i += 4) {
        const __m128 v = _mm_loadu_ps(c + i);
        a0 = _mm_add_pd(a0, _mm_mul_pd(_mm_cvtps_pd(v), _mm_loadu_pd(t + i)));
        a1 = _mm_add_pd(a1, _mm_mul_pd(_mm_cvtps_pd(_mm_movehl_ps(v, v)), _mm_loadu_pd(t + i + 2)));
      }
    } else {
      for (; i + 4 <= nb; i += 4) {
        a0 = _mm_add_pd(a0, _mm_mul_pd(_mm_loadu_pd(c + i), _mm_loadu_pd(t + i)));
        a1 = _mm_add_pd(a1, _mm_mul_pd(_mm_loadu_pd(c + i + 2), _mm_loadu_pd(t + i + 2)));
      }
    }
    a0 = _mm_add_pd(a0, a1);
    double r = _mm_cvtsd_f64(a0) + _mm_cvtsd_f64(_mm_unpackhi_pd(a0, a0));
    for (; i < nb; ++i) r += static_cast<double>(c[i]) * t[i];
    return r;
  }

  __attribute__((target("avx2,fma"))) static void axpy_avx2(const T* c, double a, double* t,
                                                             int nb) {
    int i = 0;
    const __m256d av = _mm256_set1_pd(a);
    for (; i + 8 <= nb; i += 8) {
      __m256d c0, c1;
      if constexpr (std::is_same_v<T, float>) {
        const __m256 v = _mm256_loadu_ps(c + i);
        c0 = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
        c1 = _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1));
      } else {
        c0 = _mm256_loadu_pd(c + i);
        c1 = _mm256_loadu_pd(c + i + 4);
      }
      _mm256_storeu_pd(t + i, _mm256_fmadd_pd(c0, av, _mm256_loadu_pd(t + i)));
      _mm256_storeu_pd(t + i + 4, _mm256_fmadd_pd(c1, av, _mm256_loadu_pd(t + i + 4)));
    }
    for (; i < nb; ++i) t[i] += static_cast<double>(c[i]) * a;
  }

  __attribute__((target("avx2,fma"))) static double dot_avx2(const T* c, const double* t,
                                                              int nb) {
    int i = 0;
    // four independent accumulators hide the FMA latency
    __m256d a0 = _mm256_setzero_pd(), a1 = _mm256_setzero_pd(), a2 = _mm256_setzero_pd(),
            a3 = _mm256_setzero_pd();
    for (; i + 16 <= nb; i += 16) {
      __m256d c0, c1, c2, c3;
      if constexpr (std::is_same_v<T, float>) {
        const __m256 v = _mm256_loadu_ps(c + i), u = _mm256_loadu_ps(c + i + 8);
        c0 = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
        c1 = _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1));
        c2 = _mm256_cvtps_pd(_mm256_castps256_ps128(u));
        c3 = _mm256_cvtps_pd(_mm256_extractf128_ps(u, 1));
      } else {
        c0 = _mm256_loadu_pd(c + i);
        c1 = _mm256_loadu_pd(c + i + 4);
        c2 = _mm256_loadu_pd(c + i + 8);
        c3 = _mm256_loadu_pd(c + i + 12);
      }
      a0 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(t + i), a0);
      a1 = _mm256_fmadd_pd(c1, _mm256_loadu_pd(t + i + 4), a1);
      a2 = _mm256_fmadd_pd(c2, _mm256_loadu_pd(t + i + 8), a2);
      a3 = _mm256_fmadd_pd(c3, _mm256_loadu_pd(t + i + 12), a3);
    }
    for (; i + 4 <= nb; i += 4) {
      __m256d c0;
      if constexpr (std::is_same_v<T, float>) {
        c0 = _mm256_cvtps_pd(_mm_loadu_ps(c + i));
      } else {
        c0 = _mm256_loadu_pd(c + i);
      }
      a0 = _mm256_fmadd_pd(c0, _mm256_loadu_pd(t + i), a0);
    }
    a0 = _mm256_add_pd(_mm256_add_pd(a0, a1), _mm256_add_pd(a2, a3));
    const __m128d h = _mm_add_pd(_mm256_castpd256_pd128(a0), _mm256_extractf128_pd(a0, 1));
    double r = _mm_cvtsd_f64(h) + _mm_cvtsd_f64(_mm_unpackhi_pd(h, h));
    for (; i < nb; ++i) r += static_cast<double>(c[i]) * t[i];
    return r;
  }

  // four float (or double) columns as doubles, rows i .. i+7
  __attribute__((target("avx2,fma"))) static void load8(const T* c, __m256d& lo, __m256d& hi) {
    if constexpr (std::is_same_v<T, float>) {
      const __m256 v = _mm256_loadu_ps(c);
      lo = _mm256_cvtps_pd(_mm256_castps256_ps128(v));
      hi = _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1));
    } else {
      lo = _mm256_loadu_pd(c);
      hi = _mm256_loadu_pd(c + 4);
    }
  }

  __attribute__((target("avx2,fma"))) static void panel_axpy_avx2(const T* c, int ld,
                                                                   const double* a, double* t,
                                                                   int nb) {
    const size_t l = static_cast<size_t>(ld);
    const __m256d a0 = _mm256_set1_pd(a[0]), a1 = _mm256_set1_pd(a[1]),
                  a2 = _mm256_set1_pd(a[2]), a3 = _mm256_set1_pd(a[3]);
    int i = 0;
    for (; i + 8 <= nb; i += 8) {
      __m256d t0 = _mm256_loadu_pd(t + i), t1 = _mm256_loadu_pd(t + i + 4), lo, hi;
      load8(c + i, lo, hi);
      t0 = _mm256_fnmadd_pd(lo, a0, t0);
      t1 = _mm256_fnmadd_pd(hi, a0, t1);
      load8(c + l + i, lo, hi);
      t0 = _mm256_fnmadd_pd(lo, a1, t0);
      t1 = _mm256_fnmadd_pd(hi, a1, t1);
      load8(c + 2 * l + i, lo, hi);
      t0 = _mm256_fnmadd_pd(lo, a2, t0);
      t1 = _mm256_fnmadd_pd(hi, a2, t1);
      load8(c + 3 * l + i, lo, hi);
      t0 = _mm256_fnmadd_pd(lo, a3, t0);
      t1 = _mm256_fnmadd_pd(hi, a3, t1);
      _mm256_storeu_pd(t + i, t0);
      _mm256_storeu_pd(t + i + 4, t1);
    }
    for (; i < nb; ++i) {
      t[i] -= static_cast<double>(c[i]) * a[0] + static_cast<double>(c[l + i]) * a[1] +
              static_cast<double>(c[2 * l + i]) * a[2] + static_cast<double>(c[3 * l + i]) * a[3];
    }
  }

  __attribute__((target("avx2,fma"))) static void panel_dot_avx2(const T* c, int ld,
                                                                  const double* t, int nb,
                                                                  double* d) {
    const size_t l = static_cast<size_t>(ld);
    // two accumulators per column: eight independent chains hide the FMA latency
    __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0, s3 = s0, u0 = s0, u1 = s0, u2 = s0,
            u3 = s0;
    int i = 0;
    for (; i + 8 <= nb; i += 8) {
      const __m256d t0 = _mm256_loadu_pd(t + i), t1 = _mm256_loadu_pd(t + i + 4);
      __m256d lo, hi;
      load8(c + i, lo, hi);
      s0 = _mm256_fmadd_pd(lo, t0, s0);
      u0 = _mm256_fmadd_pd(hi, t1, u0);
      load8(c + l + i, lo, hi);
      s1 = _mm256_fmadd_pd(lo, t0, s1);
      u1 = _mm256_fmadd_pd(hi, t1, u1);
      load8(c + 2 * l + i, lo, hi);
      s2 = _mm256_fmadd_pd(lo, t0, s2);
      u2 = _mm256_fmadd_pd(hi, t1, u2);
      load8(c + 3 * l + i, lo, hi);
      s3 = _mm256_fmadd_pd(lo, t0, s3);
      u3 = _mm256_fmadd_pd(hi, t1, u3);
    }
    // horizontal sums of the four columns' accumulators at once
    s0 = _mm256_add_pd(s0, u0);
    s1 = _mm256_add_pd(s1, u1);
    s2 = _mm256_add_pd(s2, u2);
    s3 = _mm256_add_pd(s3, u3);
    const __m256d h01 = _mm256_hadd_pd(s0, s1), h23 = _mm256_hadd_pd(s2, s3);
    const __m256d sum = _mm256_add_pd(_mm256_permute2f128_pd(h01, h23, 0x20),
                                      _mm256_permute2f128_pd(h01, h23, 0x31));
    _mm256_storeu_pd(d, sum);
    for (; i < nb; ++i) {
      d[0] += static_cast<double>(c[i]) * t[i];
      d[1] += static_cast<double>(c[l + i]) * t[i];
      d[2] += static_cast<double>(c[2 * l + i]) * t[i];
      d[3] += static_cast<double>(c[3 * l + i]) * t[i];
    }
  }

#endif

  static Kernels pick() {
#if ACUS_X86_KERNELS
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
      return {&axpy_avx2, &dot_avx2, &panel_axpy_avx2, &panel_dot_avx2};
    }
    return {&axpy_sse2, &dot_sse2, &panel_axpy_scalar, &panel_dot_scalar};
#else
    return {&axpy_scalar, &dot_scalar, &panel_axpy_scalar, &panel_dot_scalar};
#endif
  }

  Kernels kernels = pick();
  int n = 0, nsuper = 0;
  std::vector<int> super, pi, px, s, perm;
  std::vector<T> lx;
  std::vector<double> y;
  int maxrows = 0;  // rows of the tallest supernode (the scratch's length per column)
  // solve_columns: inverse permutation, supernode of each column, supernodal etree, scratch
  std::vector<int> iperm, col_super, sparent, mark, reach;
  int mark_stamp = 0;
  std::vector<double> ycols;
  // the split for two cores (plan_parts): per supernode its part (0, 1 or kTop), each part's
  // supernodes ascending, the rows (columns of L) of the top part
  static constexpr int kTop = 2;
  std::vector<int> part_of, all, top_rows;
  std::array<std::vector<int>, 3> part_nodes, lists;
  struct Scratch {
    std::vector<double> w, top;
  };
  std::array<Scratch, 2> scratch;
};

// CHOLMOD supernodal LLᵀ through Eigen, plus a symbolic analysis from a given fill-reducing
// permutation: the worker's factors reuse the ordering of the step's first one instead of
// running METIS again (~100 ms at 10k DOF)
class Factor : public Eigen::CholmodSupernodalLLT<SpMat, Eigen::Lower> {
 public:
  // CHOLMOD's supernodal factor (after factorize)
  const cholmod_factor* raw() const { return m_cholmodFactor; }

  // the element rotations of the matrix it was made from
  std::vector<Eigen::Quaterniond> rotations;

  // a single-precision copy for the PCG's preconditioner solves (when `single_ready`)
  SupernodalSolve<float> single;
  bool single_ready = false;

  // makes the single-precision copy, when its solves beat CHOLMOD's double ones here
  void make_single() {
    single_ready = false;
    if (!SupernodalSolve<float>::fast()) return;
    single.copy_from(m_cholmodFactor);
    single_ready = single.valid();
  }

  // the fill-reducing permutation of the analysis (n entries), empty before it
  std::vector<int> permutation() const {
    if (!m_cholmodFactor || !m_cholmodFactor->Perm) return {};
    const int* p = static_cast<const int*>(m_cholmodFactor->Perm);
    return std::vector<int>(p, p + m_cholmodFactor->n);
  }

  // analyzePattern with the ordering `perm` (the supernodes are found again; fast)
  void analyze_with(const SpMat& m, std::vector<int> perm) {
    cholmod_common& c = cholmod();
    if (m_cholmodFactor) {
      cholmod_free_factor(&m_cholmodFactor, &c);
      m_cholmodFactor = nullptr;
    }
    cholmod_sparse a = Eigen::viewAsCholmod(m.selfadjointView<Eigen::Lower>());
    c.nmethods = 1;
    c.method[0].ordering = CHOLMOD_GIVEN;
    m_cholmodFactor = cholmod_analyze_p(&a, perm.data(), nullptr, 0, &c);
    m_isInitialized = true;
    m_info = m_cholmodFactor ? Eigen::Success : Eigen::NumericalIssue;
    m_analysisIsOk = m_cholmodFactor != nullptr;
    m_factorizationIsOk = false;
  }
};

// relative residual above which a stale-factor PCG answer that missed its tolerance (the
// iteration cap) is rejected and A refactorised; an answer within a looser tolerance is kept
constexpr double kCgFallbackResidual = 1e-5;

// an extrapolated initial guess worse than this relative residual is replaced by the stale
// factor's direct answer (after a jump in the motion; it costs the wasted product)
constexpr double kGuessAcceptable = 1e-2;

// the stale factor's direct answer is taken from its single-precision copy while the last one's
// relative residual was above this (its staleness error then dwarfs float's ~1e-7 and the PCG
// iterates anyway; below it, the double answer may meet the tolerance on its own)
constexpr double kSingleDirectResidual = 1e-5;

// PCG iterations made with element-by-element products before A is assembled for the rest
// (measured: assembling 1.15 ms, one sparse product 0.17 ms, one matrix-free product 0.33 ms)
constexpr int kMatrixFreeIterations = 7;


// the stale factor is asked to be replaced once its direct answer's residual passes this fraction
// of the PCG tolerance (before it starts to cost iterations); at rest it is never replaced
constexpr double kRefreshFraction = 0.1;

// nice value of the asynchronous factorisation worker (0 is the step's). Measured on
// bench-needle (acus_needle_profile, 200 steps, two runs each): nice 0 11.8-11.9 ms per step
// (the worker and the step's helper share the second core, so the helper's parts wait),
// 10: 8.85-8.9 ms, 19: 8.4-8.8 ms (p99 11.9-12.3 ms). 10, not 19: when other work fills both
// cores (the GUI's rendering, a build), a worker at 19 gets ~1.5% of a core against a nice-0
// thread and its factor grows old (6 PCG iterations per step seen under a build), at 10 ~10%.
constexpr int kWorkerNice = 10;

double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// CHOLMOD's OpenMP regions on the calling thread run serially (see omp_set_max_active_levels)
void serial_openmp() {
  thread_local bool done = false;
  if (done) return;
  done = true;
  if (omp_set_max_active_levels) omp_set_max_active_levels(0);
  if (openblas_set_num_threads) openblas_set_num_threads(1);
}

// per element data read by every pass, packed
struct ElementData {
  std::array<int, 4> node;   // node indices
  double g[9];               // gradients of the shape functions of nodes 1..3 (3 each) [1/m];
                             // node 0's is minus their sum
  double volume;             // rest volume [m^3]
  double lambda, mu;         // Lamé parameters of the element's layer [Pa]
  double beta;               // Rayleigh stiffness coefficient [s]
  bool all_free;             // no DOF of the element is fixed (every entry has a slot)
};

// A = cm M + cm_alpha (α M) + Σ_e (ck + cb β_e) R_e K_e R_eᵀ, M lumped, α per node
struct Coefficients {
  double cm = 0.0, cm_alpha = 0.0, ck = 1.0, cb = 0.0;
};

// rotated gradients R ∇N_k of nodes 1..3 of one element (node 0's is minus their sum)
using Rotated = std::array<double, 9>;

// what the element-by-element product reads per element, packed (112 bytes)
struct ElementOp {
  std::array<int, 4> node;   // node indices
  Rotated w;                 // rotated gradients, from the element pass
  double vl, vm;             // V λ and V μ [N m]
  double beta;               // Rayleigh stiffness coefficient [s]
};

// lower-triangle entries of the co-rotated element matrix (see corotated_stiffness): block
// (i, j), i != j, 9 entries row-major, and block (i, i), its 6 entries with a >= b
inline void off_block(double* out, const double* wi, const double* wj, double la, double mu) {
  const double dd = mu * (wi[0] * wj[0] + wi[1] * wj[1] + wi[2] * wj[2]);
  const double l0 = la * wi[0], l1 = la * wi[1], l2 = la * wi[2];
  const double m0 = mu * wj[0], m1 = mu * wj[1], m2 = mu * wj[2];
  out[0] = l0 * wj[0] + m0 * wi[0] + dd;
  out[1] = l0 * wj[1] + m0 * wi[1];
  out[2] = l0 * wj[2] + m0 * wi[2];
  out[3] = l1 * wj[0] + m1 * wi[0];
  out[4] = l1 * wj[1] + m1 * wi[1] + dd;
  out[5] = l1 * wj[2] + m1 * wi[2];
  out[6] = l2 * wj[0] + m2 * wi[0];
  out[7] = l2 * wj[1] + m2 * wi[1];
  out[8] = l2 * wj[2] + m2 * wi[2] + dd;
}

inline void diag_block(double* out, const double* wi, double lm, double mu) {
  const double dd = mu * (wi[0] * wi[0] + wi[1] * wi[1] + wi[2] * wi[2]);
  const double l0 = lm * wi[0], l1 = lm * wi[1], l2 = lm * wi[2];
  out[0] = l0 * wi[0] + dd;
  out[1] = l1 * wi[0];
  out[2] = l1 * wi[1] + dd;
  out[3] = l2 * wi[0];
  out[4] = l2 * wi[1];
  out[5] = l2 * wi[2] + dd;
}

// the 78 lower-triangle entries of an element matrix, in the order assemble() produces them:
// blocks (i, j), i >= j, row-major over i then j; a diagonal block gives its 6 entries with
// a >= b, an off-diagonal block its 9 entries
constexpr int kElementEntries = 78;

// Solutions kept for the initial guess (see Impl::history_guess), one SIMD lane each.
constexpr int kHistory = 8;
typedef double Lanes __attribute__((vector_size(kHistory * sizeof(double)), aligned(8)));

inline Lanes load_lanes(const double* p) {
  Lanes v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

inline void store_lanes(double* p, const Lanes& v) { std::memcpy(p, &v, sizeof v); }

// y += K x for kHistory vectors at once, x and y interleaved per DOF (x[kHistory * (3 node + c) +
// lane], fixed nodes included): the element-by-element product of matrix_free_product with the
// lanes side by side, so that one pass over the element data serves every vector and the
// arithmetic runs on whole SIMD registers. K = Σ_e (ck + cb β_e) K_e(R_e).
void block_stiffness_generic(const ElementOp* op, int n_el, double ck, double cb,
                             const double* x, double* y) {
  constexpr int L = kHistory;
  for (int e = 0; e < n_el; ++e) {
    const ElementOp& o = op[e];
    const double sc = ck + cb * o.beta;
    const double la = sc * o.vl, mu = sc * o.vm;
    const double* w = o.w.data();
    const double* xn[4];
    double* yn[4];
    for (int k = 0; k < 4; ++k) {
      xn[k] = x + 3 * L * o.node[k];
      yn[k] = y + 3 * L * o.node[k];
    }
    for (int l = 0; l < L; ++l) {
      double pm[3][3];
      for (int i = 0; i < 3; ++i) {
        const double a0 = xn[0][L * i + l];
        const double e1 = xn[1][L * i + l] - a0, e2 = xn[2][L * i + l] - a0,
                     e3 = xn[3][L * i + l] - a0;
        for (int j = 0; j < 3; ++j) pm[i][j] = e1 * w[j] + e2 * w[3 + j] + e3 * w[6 + j];
      }
      const double lt = la * (pm[0][0] + pm[1][1] + pm[2][2]);
      const double sxx = lt + 2.0 * mu * pm[0][0], syy = lt + 2.0 * mu * pm[1][1],
                   szz = lt + 2.0 * mu * pm[2][2];
      const double sxy = mu * (pm[0][1] + pm[1][0]), syz = mu * (pm[1][2] + pm[2][1]),
                   szx = mu * (pm[2][0] + pm[0][2]);
      for (int k = 0; k < 3; ++k) {
        const double* gk = w + 3 * k;
        const double f0 = sxx * gk[0] + sxy * gk[1] + szx * gk[2];
        const double f1 = sxy * gk[0] + syy * gk[1] + syz * gk[2];
        const double f2 = szx * gk[0] + syz * gk[1] + szz * gk[2];
        yn[k + 1][l] += f0;
        yn[k + 1][L + l] += f1;
        yn[k + 1][2 * L + l] += f2;
        yn[0][l] -= f0;
        yn[0][L + l] -= f1;
        yn[0][2 * L + l] -= f2;
      }
    }
  }
}

#if ACUS_X86_KERNELS
// the same with AVX2 + FMA, four lanes per register
__attribute__((target("avx2,fma"))) void block_stiffness_avx2(const ElementOp* op, int n_el,
                                                               double ck, double cb,
                                                               const double* x, double* y) {
  constexpr int L = kHistory;
  static_assert(L % 4 == 0, "whole registers");
  for (int e = 0; e < n_el; ++e) {
    const ElementOp& o = op[e];
    const double sc = ck + cb * o.beta;
    const __m256d la = _mm256_set1_pd(sc * o.vl), mu = _mm256_set1_pd(sc * o.vm),
                  mu2 = _mm256_set1_pd(2.0 * sc * o.vm);
    const double* w = o.w.data();
    for (int h = 0; h < L; h += 4) {
      const double* x0 = x + 3 * L * o.node[0] + h;
      const double* x1 = x + 3 * L * o.node[1] + h;
      const double* x2 = x + 3 * L * o.node[2] + h;
      const double* x3 = x + 3 * L * o.node[3] + h;
      __m256d pm[3][3];  // P = Σ_k (p_k - p_0) g_kᵀ
      for (int i = 0; i < 3; ++i) {
        const __m256d a0 = _mm256_loadu_pd(x0 + L * i);
        const __m256d e1 = _mm256_sub_pd(_mm256_loadu_pd(x1 + L * i), a0);
        const __m256d e2 = _mm256_sub_pd(_mm256_loadu_pd(x2 + L * i), a0);
        const __m256d e3 = _mm256_sub_pd(_mm256_loadu_pd(x3 + L * i), a0);
        for (int j = 0; j < 3; ++j) {
          pm[i][j] = _mm256_fmadd_pd(
              e3, _mm256_broadcast_sd(w + 6 + j),
              _mm256_fmadd_pd(e2, _mm256_broadcast_sd(w + 3 + j),
                              _mm256_mul_pd(e1, _mm256_broadcast_sd(w + j))));
        }
      }
      const __m256d lt =
          _mm256_mul_pd(la, _mm256_add_pd(_mm256_add_pd(pm[0][0], pm[1][1]), pm[2][2]));
      const __m256d sxx = _mm256_fmadd_pd(mu2, pm[0][0], lt);
      const __m256d syy = _mm256_fmadd_pd(mu2, pm[1][1], lt);
      const __m256d szz = _mm256_fmadd_pd(mu2, pm[2][2], lt);
      const __m256d sxy = _mm256_mul_pd(mu, _mm256_add_pd(pm[0][1], pm[1][0]));
      const __m256d syz = _mm256_mul_pd(mu, _mm256_add_pd(pm[1][2], pm[2][1]));
      const __m256d szx = _mm256_mul_pd(mu, _mm256_add_pd(pm[2][0], pm[0][2]));
      __m256d s0 = _mm256_setzero_pd(), s1 = s0, s2 = s0;
      for (int k = 0; k < 3; ++k) {
        const __m256d g0 = _mm256_broadcast_sd(w + 3 * k), g1 = _mm256_broadcast_sd(w + 3 * k + 1),
                      g2 = _mm256_broadcast_sd(w + 3 * k + 2);
        const __m256d f0 =
            _mm256_fmadd_pd(szx, g2, _mm256_fmadd_pd(sxy, g1, _mm256_mul_pd(sxx, g0)));
        const __m256d f1 =
            _mm256_fmadd_pd(syz, g2, _mm256_fmadd_pd(syy, g1, _mm256_mul_pd(sxy, g0)));
        const __m256d f2 =
            _mm256_fmadd_pd(szz, g2, _mm256_fmadd_pd(syz, g1, _mm256_mul_pd(szx, g0)));
        double* yk = y + 3 * L * o.node[k + 1] + h;
        _mm256_storeu_pd(yk, _mm256_add_pd(_mm256_loadu_pd(yk), f0));
        _mm256_storeu_pd(yk + L, _mm256_add_pd(_mm256_loadu_pd(yk + L), f1));
        _mm256_storeu_pd(yk + 2 * L, _mm256_add_pd(_mm256_loadu_pd(yk + 2 * L), f2));
        s0 = _mm256_add_pd(s0, f0);
        s1 = _mm256_add_pd(s1, f1);
        s2 = _mm256_add_pd(s2, f2);
      }
      double* y0 = y + 3 * L * o.node[0] + h;
      _mm256_storeu_pd(y0, _mm256_sub_pd(_mm256_loadu_pd(y0), s0));
      _mm256_storeu_pd(y0 + L, _mm256_sub_pd(_mm256_loadu_pd(y0 + L), s1));
      _mm256_storeu_pd(y0 + 2 * L, _mm256_sub_pd(_mm256_loadu_pd(y0 + 2 * L), s2));
    }
  }
}
#endif

// The pass over the DOFs of the history guess: with q = A v per DOF (stiffness part qa from
// the block product plus the mass term m v), t = T q (the lanes' combinations, 8 x 8, row o the
// o-th backward difference) and the sums G += t tᵀ, g += b t. The rows of the DOFs are given by
// `rows` (kHistory * (3 node + c) for free DOF i = 0, 1, ...) with their mass terms `mt`.
struct GramInput {
  const double* qa;       // stiffness part of A v, interleaved
  const double* va;       // the solutions v, interleaved
  const int* rows;        // per free DOF: its row offset in qa, va
  const double* mt;       // per free DOF: its mass term
  const double* b;        // right-hand side, per free DOF
  int n;                  // free DOFs
  const double* t;        // T, row-major kHistory x kHistory
};

void gram_generic(const GramInput& in, double* gram, double* gb) {
  constexpr int L = kHistory;
  for (int i = 0; i < in.n; ++i) {
    const double* qa = in.qa + in.rows[i];
    const double* va = in.va + in.rows[i];
    double q[L], t[L];
    for (int l = 0; l < L; ++l) q[l] = qa[l] + in.mt[i] * va[l];
    for (int o = 0; o < L; ++o) {
      double acc = 0.0;
      for (int l = 0; l < L; ++l) acc += in.t[L * o + l] * q[l];
      t[o] = acc;
    }
    for (int j = 0; j < L; ++j) {
      gb[j] += in.b[i] * t[j];
      for (int l = 0; l < L; ++l) gram[L * j + l] += t[j] * t[l];
    }
  }
}

#if ACUS_X86_KERNELS
__attribute__((target("avx2,fma"))) void gram_avx2(const GramInput& in, double* gram,
                                                    double* gb) {
  constexpr int L = kHistory;
  static_assert(L == 8, "two registers per row");
  // T's columns (tc[l] = T[., l]) as pairs of registers, G's rows and g as accumulators
  alignas(32) double tcol[L][L];
  for (int l = 0; l < L; ++l) {
    for (int o = 0; o < L; ++o) tcol[l][o] = in.t[L * o + l];
  }
  __m256d g_lo[L], g_hi[L];
  for (int j = 0; j < L; ++j) g_lo[j] = g_hi[j] = _mm256_setzero_pd();
  __m256d b_lo = _mm256_setzero_pd(), b_hi = b_lo;
  alignas(32) double q[L], t[L];
  for (int i = 0; i < in.n; ++i) {
    const double* qa = in.qa + in.rows[i];
    const double* va = in.va + in.rows[i];
    const __m256d m = _mm256_set1_pd(in.mt[i]);
    _mm256_store_pd(q, _mm256_fmadd_pd(m, _mm256_loadu_pd(va), _mm256_loadu_pd(qa)));
    _mm256_store_pd(q + 4, _mm256_fmadd_pd(m, _mm256_loadu_pd(va + 4), _mm256_loadu_pd(qa + 4)));
    __m256d t_lo = _mm256_setzero_pd(), t_hi = t_lo;
    for (int l = 0; l < L; ++l) {
      const __m256d ql = _mm256_broadcast_sd(q + l);
      t_lo = _mm256_fmadd_pd(ql, _mm256_load_pd(tcol[l]), t_lo);
      t_hi = _mm256_fmadd_pd(ql, _mm256_load_pd(tcol[l] + 4), t_hi);
    }
    _mm256_store_pd(t, t_lo);
    _mm256_store_pd(t + 4, t_hi);
    for (int j = 0; j < L; ++j) {
      const __m256d tj = _mm256_broadcast_sd(t + j);
      g_lo[j] = _mm256_fmadd_pd(tj, t_lo, g_lo[j]);
      g_hi[j] = _mm256_fmadd_pd(tj, t_hi, g_hi[j]);
    }
    const __m256d bi = _mm256_set1_pd(in.b[i]);
    b_lo = _mm256_fmadd_pd(bi, t_lo, b_lo);
    b_hi = _mm256_fmadd_pd(bi, t_hi, b_hi);
  }
  for (int j = 0; j < L; ++j) {
    _mm256_storeu_pd(gram + L * j, g_lo[j]);
    _mm256_storeu_pd(gram + L * j + 4, g_hi[j]);
  }
  _mm256_storeu_pd(gb, b_lo);
  _mm256_storeu_pd(gb + 4, b_hi);
}
#endif

using Gram = void (*)(const GramInput&, double*, double*);

Gram pick_gram() {
#if ACUS_X86_KERNELS
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return &gram_avx2;
#endif
  return &gram_generic;
}

using BlockStiffness = void (*)(const ElementOp*, int, double, double, const double*, double*);

BlockStiffness pick_block_stiffness() {
#if ACUS_X86_KERNELS
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
    return &block_stiffness_avx2;
  }
#endif
  return &block_stiffness_generic;
}

}  // namespace

struct TissueSolver::Impl {
  const Model& model;
  TissueSolverSettings settings;
  int n_nodes = 0;
  int n_free = 0;
  std::vector<int> dof;                  // node*3+k -> free index or -1
  std::vector<TetRest> rest;             // per element
  std::vector<ElementData> el;           // per element, packed for the passes
  std::vector<Mat6> d;                   // elasticity per element's layer
  std::vector<Eigen::Quaterniond> rot_q; // current rotation per element (warm start of extraction)
  Eigen::VectorXd mass;                  // lumped mass per node
  Eigen::VectorXd alpha_node;            // mass-weighted Rayleigh alpha per node
  SpMat a;                               // system matrix (lower triangle), fixed pattern
  std::vector<std::array<int, kElementEntries>> slot;  // value index per element entry, -1 = none
  std::vector<int> diag_slot;            // value index of each free DOF's diagonal

  // Element pass cache: rotations (rot_q, op[].w), internal forces, von Mises and the first
  // bad element at the positions `pass_x`. Valid while the positions asked for are bitwise
  // equal to pass_x, so whoever changes a State (the step, a rollback, a reset, a caller)
  // needs no notification; reset_rotations discards it.
  bool pass_valid = false;
  Eigen::Matrix3Xd pass_x;
  std::vector<ElementOp> op;             // rotated gradients and the product's element data
  Eigen::VectorXd pass_f;                // f_int, 3 per node (fixed nodes included) [N]
  std::vector<std::array<double, 12>> pass_fe;  // nodal forces of each element [N]
  std::vector<unsigned char> bad_flag;   // per element: non-finite or det F <= 0
  std::vector<int> node_el_ptr, node_el; // elements of each node (4 e + local index), CSR
  std::vector<int> changed, touched;     // scratch of the partial pass
  std::vector<unsigned> el_stamp, node_stamp;
  unsigned stamp = 0;
  Eigen::VectorXd pass_vm;               // von Mises per element [Pa]
  int pass_bad = -1;

  // the system of the current solve: A's coefficients at the pass's rotations; `a` holds its
  // values only when a factorisation needed them (a_current), the PCG's products are made
  // element by element otherwise
  Coefficients coef;
  bool a_current = false;

  // factorisation
  std::unique_ptr<Factor> factor;        // the factor the step uses
  std::vector<int> ordering;             // fill-reducing permutation of the first analysis
  double factor_key = -1.0;              // matrix formula it was made for (h, or 0 for static)
  int steps_since_factor = 0;
  long generation = 0;                   // solves so far; a factor's generation is the solve
  long factor_gen = 0;                   // whose matrix it was made from
  long factor_serial = 0;                // +1 whenever `factor` changes (compliance caches)
  // the step's second core: the triangular solves of the single-precision factor split over
  // two threads (SupernodalSolve::plan_parts)
  std::unique_ptr<ForkJoin> fork;

  // async worker
  std::thread worker;
  std::mutex mutex;
  std::condition_variable cv;
  bool stop = false;
  bool request = false;                  // a new system is waiting in pending_w / pending_coef
  std::vector<Rotated> pending_w;        // rotated gradients of the system to factorise next
  std::vector<Eigen::Quaterniond> pending_q;  // and its element rotations
  Coefficients pending_coef;             // and its coefficients
  double pending_key = -1.0;             // and its formula key
  long pending_gen = 0, ready_gen = 0;   // and generations
  double ready_key = -1.0;               // formula key of `ready`
  std::unique_ptr<Factor> ready;         // a finished factor waiting to be swapped in
  std::unique_ptr<Factor> spare;         // a retired factor the worker may reuse
  bool busy = false;                     // the worker is assembling or factorising
  bool want_refresh = true;              // the factor in use is getting stale
  std::atomic<int> async_factorisations{0};

  // the last kHistory solutions of the formula history_key (see history_guess), interleaved
  // per DOF: hist[kHistory * (3 node + c) + slot], zero for fixed DOFs and empty slots; slots
  // are filled in turn, so the `history` filled ones are 0 .. history-1 and hist_head - 1 is
  // the newest
  std::vector<double> hist, hist_a;       // solutions and (block product scratch) A times them
  int history = 0, hist_head = 0;
  double history_key = -1.0;
  BlockStiffness block_stiffness = pick_block_stiffness();
  Gram gram = pick_gram();
  std::vector<int> free_rows;             // per free DOF: its row in hist, hist_a
  Eigen::VectorXd free_mt;                // per free DOF: the mass term of A
  int guess_skip = 0, guess_backoff = 1;  // steps without trying the guess after it failed
  bool direct_single = false;            // the next direct answer from the float factor copy
  long factor_solves = 0;                // factor solves on the step's thread (report)

  // rotation correction of the stale factor (see compute_warp)
  bool warp = false, warp_done = false;
  std::vector<Eigen::Vector4d> el_dq;  // compute_warp: per element its rotation change
  std::vector<Eigen::Matrix3d> node_r;

  // scratch
  Eigen::VectorXd rhs, sol, r, z, p, q, fext, pf, qf, qf2, wtmp;
  Eigen::MatrixXd column_in, column_out; // factor_solve_columns: right-hand sides, solutions
  std::vector<int> column_rows;          // and their non-zero rows

  Impl(const Model& m, const TissueSolverSettings& s)
      : model(m), settings(s), fork(std::make_unique<ForkJoin>(s.threads >= 2)) {}

  ~Impl() {
    if (worker.joinable()) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        stop = true;
      }
      cv.notify_all();
      worker.join();
    }
  }

  void build() {
    const TetMesh& mesh = model.mesh;
    n_nodes = static_cast<int>(mesh.nodes.cols());
    const int n_el = static_cast<int>(mesh.tets.size());
    dof.assign(3 * n_nodes, 0);
    for (int i : model.fixed_nodes) dof[3 * i] = dof[3 * i + 1] = dof[3 * i + 2] = -1;
    n_free = 0;
    for (int& k : dof) {
      if (k == 0) k = n_free++;
    }
    std::vector<Mat6> layer_d;
    for (const Material& mat : model.layers) {
      layer_d.push_back(isotropic_elasticity(mat.young_modulus, mat.poisson_ratio));
    }
    rest.resize(n_el);
    el.resize(n_el);
    d.resize(n_el);
    rot_q.assign(n_el, Eigen::Quaterniond::Identity());
    op.resize(n_el);
    mass = Eigen::VectorXd::Zero(n_nodes);
    Eigen::VectorXd alpha_mass = Eigen::VectorXd::Zero(n_nodes);
    for (int e = 0; e < n_el; ++e) {
      const auto& t = mesh.tets[e];
      rest[e] = tet_rest(mesh.nodes.col(t[0]), mesh.nodes.col(t[1]), mesh.nodes.col(t[2]),
                         mesh.nodes.col(t[3]));
      const Material& mat = model.layers[mesh.tet_layer[e]];
      d[e] = layer_d[mesh.tet_layer[e]];
      const Lame lame = lame_parameters(mat.young_modulus, mat.poisson_ratio);
      ElementData& ed = el[e];
      ed.all_free = true;
      for (int k = 0; k < 4; ++k) {
        ed.node[k] = t[k];
        ed.all_free = ed.all_free && dof[3 * t[k]] >= 0;
      }
      for (int k = 0; k < 3; ++k) {
        for (int c = 0; c < 3; ++c) ed.g[3 * k + c] = rest[e].grad(k + 1, c);
      }
      ed.volume = rest[e].volume;
      ed.lambda = lame.lambda;
      ed.mu = lame.mu;
      ed.beta = mat.rayleigh_stiffness;
      op[e].node = ed.node;
      op[e].vl = ed.volume * ed.lambda;
      op[e].vm = ed.volume * ed.mu;
      op[e].beta = ed.beta;
      op[e].w.fill(0.0);
      const double m4 = 0.25 * mat.density * rest[e].volume;  // lumped: a quarter per node
      for (int k = 0; k < 4; ++k) {
        mass[t[k]] += m4;
        alpha_mass[t[k]] += mat.rayleigh_mass * m4;
      }
    }
    alpha_node = alpha_mass.cwiseQuotient(mass.cwiseMax(1e-300));

    // sparsity pattern of the free-DOF matrix, lower triangle (row >= col)
    std::vector<Eigen::Triplet<double, int>> trip;
    trip.reserve(static_cast<size_t>(n_el) * 78 + n_free);
    for (int i = 0; i < n_free; ++i) trip.emplace_back(i, i, 0.0);
    for (int e = 0; e < n_el; ++e) {
      const auto& t = mesh.tets[e];
      for (int a_ = 0; a_ < 12; ++a_) {
        const int ra = dof[3 * t[a_ / 3] + a_ % 3];
        if (ra < 0) continue;
        for (int b_ = 0; b_ < 12; ++b_) {
          const int cb = dof[3 * t[b_ / 3] + b_ % 3];
          if (cb < 0 || ra < cb) continue;
          trip.emplace_back(ra, cb, 0.0);
        }
      }
    }
    a.resize(n_free, n_free);
    a.setFromTriplets(trip.begin(), trip.end());
    a.makeCompressed();
    auto find_slot = [&](int row, int col) {
      const int* begin = a.innerIndexPtr() + a.outerIndexPtr()[col];
      const int* end = a.innerIndexPtr() + a.outerIndexPtr()[col + 1];
      const int* it = std::lower_bound(begin, end, row);
      return static_cast<int>(it - a.innerIndexPtr());
    };
    slot.resize(n_el);
    for (int e = 0; e < n_el; ++e) {
      const auto& t = mesh.tets[e];
      int n = 0;
      for (int i = 0; i < 4; ++i) {
        for (int j = 0; j <= i; ++j) {
          for (int a_ = 0; a_ < 3; ++a_) {
            for (int b_ = 0; b_ < (i == j ? a_ + 1 : 3); ++b_) {
              const int ra = dof[3 * t[i] + a_], cb = dof[3 * t[j] + b_];
              slot[e][n++] =
                  (ra < 0 || cb < 0) ? -1 : find_slot(std::max(ra, cb), std::min(ra, cb));
            }
          }
        }
      }
    }
    diag_slot.resize(n_free);
    for (int i = 0; i < n_free; ++i) diag_slot[i] = find_slot(i, i);

    rhs.resize(n_free);
    sol.resize(n_free);
    r.resize(n_free);
    z.resize(n_free);
    p.resize(n_free);
    q.resize(n_free);
    pf.resize(3 * n_nodes);
    qf.resize(3 * n_nodes);
    pass_f.resize(3 * n_nodes);
    pass_vm.resize(n_el);
    pass_fe.resize(n_el);
    bad_flag.assign(n_el, 0);
    el_stamp.assign(n_el, 0);
    node_stamp.assign(n_nodes, 0);
    node_el_ptr.assign(n_nodes + 1, 0);
    for (int e = 0; e < n_el; ++e) {
      for (int k = 0; k < 4; ++k) ++node_el_ptr[el[e].node[k] + 1];
    }
    for (int i = 0; i < n_nodes; ++i) node_el_ptr[i + 1] += node_el_ptr[i];
    node_el.resize(4 * static_cast<size_t>(n_el));
    {
      std::vector<int> fill(node_el_ptr.begin(), node_el_ptr.end() - 1);
      for (int e = 0; e < n_el; ++e) {
        for (int k = 0; k < 4; ++k) node_el[fill[el[e].node[k]]++] = 4 * e + k;
      }
    }
  }

  // The element pass at positions x: every element's rotation (warm-started from the last
  // one) and rotated gradients, its co-rotated stress σ = D (sym(Rᵀ F) - I), von Mises, the
  // internal force f_int = -Σ R K_e (R_eᵀ x_e - X_e) (seed 000) computed as the nodal forces
  // of σ, -V R σ ∇N_k (K_e u = V Cᵀ D C u and Cᵀ σ = σ ∇N_k per node), and the first element
  // with non-finite positions or det F <= 0. One pass serves the step's linearisation, the
  // stress report and the inversion check. The element forces are kept per element and summed
  // per node in a fixed order, so that a partial pass (the elements of the nodes that moved)
  // gives bitwise the same forces as a full one.
  // Element e's deformation gradient F at positions xp and det F; false when one of its 12
  // coordinates is not finite (F is then not computed). Shared by element_kernel and
  // first_inverted, so that both judge an element alike.
  bool deformation(int e, const double* xp, Eigen::Matrix3d& fm, double& det) const {
    const ElementData& ed = el[e];
    const double* x0 = xp + 3 * ed.node[0];
    const double* x1 = xp + 3 * ed.node[1];
    const double* x2 = xp + 3 * ed.node[2];
    const double* x3 = xp + 3 * ed.node[3];
    const double d1[3] = {x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]};
    const double d2[3] = {x2[0] - x0[0], x2[1] - x0[1], x2[2] - x0[2]};
    const double d3[3] = {x3[0] - x0[0], x3[1] - x0[1], x3[2] - x0[2]};
    const double check = x0[0] + x0[1] + x0[2] + d1[0] + d1[1] + d1[2] + d2[0] + d2[1] + d2[2] +
                         d3[0] + d3[1] + d3[2];
    if (!std::isfinite(check)) return false;  // NaN or Inf somewhere among the 12 coordinates
    const double* g = ed.g;
    // F = Σ_k (x_k - x_0) ∇N_kᵀ
    fm(0, 0) = d1[0] * g[0] + d2[0] * g[3] + d3[0] * g[6];
    fm(0, 1) = d1[0] * g[1] + d2[0] * g[4] + d3[0] * g[7];
    fm(0, 2) = d1[0] * g[2] + d2[0] * g[5] + d3[0] * g[8];
    fm(1, 0) = d1[1] * g[0] + d2[1] * g[3] + d3[1] * g[6];
    fm(1, 1) = d1[1] * g[1] + d2[1] * g[4] + d3[1] * g[7];
    fm(1, 2) = d1[1] * g[2] + d2[1] * g[5] + d3[1] * g[8];
    fm(2, 0) = d1[2] * g[0] + d2[2] * g[3] + d3[2] * g[6];
    fm(2, 1) = d1[2] * g[1] + d2[2] * g[4] + d3[2] * g[7];
    fm(2, 2) = d1[2] * g[2] + d2[2] * g[5] + d3[2] * g[8];
    det = fm(0, 0) * (fm(1, 1) * fm(2, 2) - fm(1, 2) * fm(2, 1)) -
          fm(0, 1) * (fm(1, 0) * fm(2, 2) - fm(1, 2) * fm(2, 0)) +
          fm(0, 2) * (fm(1, 0) * fm(2, 1) - fm(1, 1) * fm(2, 0));
    return true;
  }

  // The first element with non-finite positions or det F <= 0 at positions x, or -1: the
  // element pass's check without its rotations, forces and stress (two halves on the two
  // cores; the first half's find, if any, is the first)
  int first_inverted(const Eigen::Matrix3Xd& x) const {
    const int n_el = static_cast<int>(el.size());
    const double* xp = x.data();
    int found[2] = {-1, -1};
    fork->run(2, [&](int h) {
      Eigen::Matrix3d fm;
      double det = 0.0;
      for (int e = half_begin(n_el, h); e < half_begin(n_el, h + 1); ++e) {
        if (!deformation(e, xp, fm, det) || !(det > 0.0)) {
          found[h] = e;
          return;
        }
      }
    });
    return found[0] >= 0 ? found[0] : found[1];
  }

  void element_kernel(int e, const double* xp) {
    const ElementData& ed = el[e];
    double* fe = pass_fe[e].data();
    Eigen::Matrix3d fm;
    double det = 0.0;
    if (!deformation(e, xp, fm, det)) {
      bad_flag[e] = 1;
      pass_vm[e] = std::numeric_limits<double>::quiet_NaN();
      std::fill(fe, fe + 12, 0.0);
      return;  // keeps its rotation: a warm start for when the positions are sane again
    }
    const double* g = ed.g;
    bad_flag[e] = det > 0.0 ? 0 : 1;
    Eigen::Matrix3d r = rot_q[e].toRotationMatrix();
    extract_rotation(fm, rot_q[e], r);
    // co-rotated small strain and stress (local axes): sym(Rᵀ F) - I
    const double r00 = r(0, 0), r01 = r(0, 1), r02 = r(0, 2);
    const double r10 = r(1, 0), r11 = r(1, 1), r12 = r(1, 2);
    const double r20 = r(2, 0), r21 = r(2, 1), r22 = r(2, 2);
    auto rtf = [&](int i, int j) {
      return r(0, i) * fm(0, j) + r(1, i) * fm(1, j) + r(2, i) * fm(2, j);
    };
    const double exx = rtf(0, 0) - 1.0, eyy = rtf(1, 1) - 1.0, ezz = rtf(2, 2) - 1.0;
    const double exy = 0.5 * (rtf(0, 1) + rtf(1, 0)), eyz = 0.5 * (rtf(1, 2) + rtf(2, 1)),
                 ezx = 0.5 * (rtf(2, 0) + rtf(0, 2));
    const double lt = ed.lambda * (exx + eyy + ezz), m2 = 2.0 * ed.mu;
    const double sxx = lt + m2 * exx, syy = lt + m2 * eyy, szz = lt + m2 * ezz;
    const double sxy = m2 * exy, syz = m2 * eyz, szx = m2 * ezx;
    {
      const double dxy = sxx - syy, dyz = syy - szz, dzx = szz - sxx;
      pass_vm[e] = std::sqrt(0.5 * (dxy * dxy + dyz * dyz + dzx * dzx) +
                             3.0 * (sxy * sxy + syz * syz + szx * szx));
    }
    // S = -V R σ: nodal forces S ∇N_k (node 0 balancing the others); rotated gradients R ∇N_k
    const double v = -ed.volume;
    const double s00 = v * (r00 * sxx + r01 * sxy + r02 * szx);
    const double s01 = v * (r00 * sxy + r01 * syy + r02 * syz);
    const double s02 = v * (r00 * szx + r01 * syz + r02 * szz);
    const double s10 = v * (r10 * sxx + r11 * sxy + r12 * szx);
    const double s11 = v * (r10 * sxy + r11 * syy + r12 * syz);
    const double s12 = v * (r10 * szx + r11 * syz + r12 * szz);
    const double s20 = v * (r20 * sxx + r21 * sxy + r22 * szx);
    const double s21 = v * (r20 * sxy + r21 * syy + r22 * syz);
    const double s22 = v * (r20 * szx + r21 * syz + r22 * szz);
    double* w = op[e].w.data();
    double f00 = 0.0, f01 = 0.0, f02 = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double g0 = g[3 * k], g1 = g[3 * k + 1], g2 = g[3 * k + 2];
      const double a0 = s00 * g0 + s01 * g1 + s02 * g2;
      const double a1 = s10 * g0 + s11 * g1 + s12 * g2;
      const double a2 = s20 * g0 + s21 * g1 + s22 * g2;
      fe[3 * k + 3] = a0;
      fe[3 * k + 4] = a1;
      fe[3 * k + 5] = a2;
      f00 += a0;
      f01 += a1;
      f02 += a2;
      w[3 * k] = r00 * g0 + r01 * g1 + r02 * g2;
      w[3 * k + 1] = r10 * g0 + r11 * g1 + r12 * g2;
      w[3 * k + 2] = r20 * g0 + r21 * g1 + r22 * g2;
    }
    fe[0] = -f00;
    fe[1] = -f01;
    fe[2] = -f02;
  }

  // f_int at `node`: the sum of its elements' nodal forces, in the fixed adjacency order
  void gather_force(int node) {
    double f0 = 0.0, f1 = 0.0, f2 = 0.0;
    for (int j = node_el_ptr[node]; j < node_el_ptr[node + 1]; ++j) {
      const double* fe = pass_fe[node_el[j] >> 2].data() + 3 * (node_el[j] & 3);
      f0 += fe[0];
      f1 += fe[1];
      f2 += fe[2];
    }
    pass_f[3 * node] = f0;
    pass_f[3 * node + 1] = f1;
    pass_f[3 * node + 2] = f2;
  }

  void first_bad() {
    const auto it = std::find(bad_flag.begin(), bad_flag.end(), 1);
    pass_bad = it == bad_flag.end() ? -1 : static_cast<int>(it - bad_flag.begin());
  }

  // the elements, then the nodes, in two halves on the two cores (each writes only its own
  // elements' or nodes' results: the same bits whichever core runs which half)
  void element_pass(const Eigen::Matrix3Xd& x) {
    const int n_el = static_cast<int>(el.size());
    const double* xp = x.data();
    fork->run(2, [&](int h) {
      for (int e = half_begin(n_el, h); e < half_begin(n_el, h + 1); ++e) element_kernel(e, xp);
    });
    fork->run(2, [&](int h) {
      for (int i = half_begin(n_nodes, h); i < half_begin(n_nodes, h + 1); ++i) gather_force(i);
    });
    first_bad();
  }

  // start of half h (0, 1; 2 is the end) of n items
  static int half_begin(int n, int h) { return static_cast<int>(static_cast<long>(n) * h / 2); }

  // makes the pass results those of positions x: nothing when they are bitwise the last
  // pass's, the elements of the nodes that changed when few did (prescribed boundary nodes
  // moved between compute_stress and the next step), else the full pass
  void ensure_pass(const Eigen::Matrix3Xd& x) {
    if (!pass_valid || x.cols() != pass_x.cols()) {
      element_pass(x);
      pass_x = x;
      pass_valid = true;
      return;
    }
    changed.clear();
    const double* xp = x.data();
    const double* pp = pass_x.data();
    for (int i = 0; i < n_nodes; ++i) {
      if (std::memcmp(xp + 3 * i, pp + 3 * i, 3 * sizeof(double)) != 0) {
        changed.push_back(i);
        if (static_cast<int>(changed.size()) * 8 > n_nodes) break;  // many: the full pass
      }
    }
    if (changed.empty()) return;
    if (static_cast<int>(changed.size()) * 8 > n_nodes) {
      element_pass(x);
      pass_x = x;
      return;
    }
    ++stamp;
    touched.clear();
    for (int i : changed) {
      for (int j = node_el_ptr[i]; j < node_el_ptr[i + 1]; ++j) {
        const int e = node_el[j] >> 2;
        if (el_stamp[e] == stamp) continue;
        el_stamp[e] = stamp;
        element_kernel(e, xp);
        for (int k = 0; k < 4; ++k) {
          const int nd = el[e].node[k];
          if (node_stamp[nd] != stamp) {
            node_stamp[nd] = stamp;
            touched.push_back(nd);
          }
        }
      }
    }
    for (int nd : touched) gather_force(nd);
    for (int i : changed) pass_x.col(i) = x.col(i);
    first_bad();
  }

  // mass term of A's diagonal at node i
  double mass_term(const Coefficients& c, int node) const {
    return mass[node] * (c.cm + c.cm_alpha * alpha_node[node]);
  }

  // A (coefficients c, rotated gradients w) into v, the values of the fixed pattern. The
  // co-rotated element blocks come in closed form (isotropic material, see
  // corotated_stiffness): V [λ g_i g_jᵀ + μ g_j g_iᵀ + μ (g_i · g_j) I] with g_k = R ∇N_k.
  // Reads only data fixed after build(), so the worker may call it on its own matrix.
  template <typename W>
  void assemble_into(double* v, W w, const Coefficients& c) const {
    std::fill(v, v + a.nonZeros(), 0.0);
    const int n_el = static_cast<int>(el.size());
    for (int e = 0; e < n_el; ++e) {
      const ElementData& ed = el[e];
      const double sc = (c.ck + c.cb * ed.beta) * ed.volume;
      const double la = sc * ed.lambda, mu = sc * ed.mu, lm = la + mu;
      const double* w1 = w(e);
      const double* w2 = w1 + 3;
      const double* w3 = w1 + 6;
      const double w0[3] = {-(w1[0] + w2[0] + w3[0]), -(w1[1] + w2[1] + w3[1]),
                            -(w1[2] + w2[2] + w3[2])};
      double vals[kElementEntries];
      diag_block(vals, w0, lm, mu);
      off_block(vals + 6, w1, w0, la, mu);
      diag_block(vals + 15, w1, lm, mu);
      off_block(vals + 21, w2, w0, la, mu);
      off_block(vals + 30, w2, w1, la, mu);
      diag_block(vals + 39, w2, lm, mu);
      off_block(vals + 45, w3, w0, la, mu);
      off_block(vals + 54, w3, w1, la, mu);
      off_block(vals + 63, w3, w2, la, mu);
      diag_block(vals + 72, w3, lm, mu);
      const int* sl = slot[e].data();
      if (ed.all_free) {
        for (int k = 0; k < kElementEntries; ++k) v[sl[k]] += vals[k];
      } else {
        for (int k = 0; k < kElementEntries; ++k) {
          if (sl[k] >= 0) v[sl[k]] += vals[k];
        }
      }
    }
    for (int node = 0; node < n_nodes; ++node) {
      const double m = mass_term(c, node);
      for (int k = 0; k < 3; ++k) {
        const int i = dof[3 * node + k];
        if (i >= 0) v[diag_slot[i]] += m;
      }
    }
  }

  void ensure_assembled() {
    if (a_current) return;
    assemble_into(a.valuePtr(), [this](int e) { return op[e].w.data(); }, coef);
    a_current = true;
  }

  // out = A p element by element, without the assembled matrix: per element, with the rotated
  // gradients g_k, the strain of p is sym(P), P = Σ_k p_k g_kᵀ, its stress
  // s (λ tr P I + μ (P + Pᵀ)) and the nodal forces V σ g_k: the same operator as the
  // assembled blocks (isotropic elasticity commutes with the rotation)
  // The two halves of the elements go to the two cores, each into its own nodal sums (qf,
  // qf2), added per DOF at the end: the same bits whichever core runs which half.
  void matrix_free_product(const Eigen::VectorXd& in, Eigen::VectorXd& out) {
    double* pp = pf.data();
    for (int j = 0; j < 3 * n_nodes; ++j) pp[j] = dof[j] >= 0 ? in[dof[j]] : 0.0;
    if (qf2.size() != qf.size()) qf2.resize(qf.size());
    const int n_el = static_cast<int>(el.size());
    fork->run(2, [&](int h) {
      Eigen::VectorXd& qv = h == 0 ? qf : qf2;
      qv.setZero();
      element_products(pp, qv.data(), half_begin(n_el, h), half_begin(n_el, h + 1));
    });
    const double* q1 = qf.data();
    const double* q2 = qf2.data();
    for (int node = 0; node < n_nodes; ++node) {
      const double m = mass_term(coef, node);
      for (int k = 0; k < 3; ++k) {
        const int i = dof[3 * node + k];
        if (i >= 0) out[i] = (q1[3 * node + k] + q2[3 * node + k]) + m * in[i];
      }
    }
  }

  // qq += Σ_e K_e p over elements e0 .. e1-1 (all nodes' DOFs, p in pp)
  void element_products(const double* pp, double* qq, int e0, int e1) const {
    for (int e = e0; e < e1; ++e) {
      const ElementOp& ed = op[e];
      const double sc = coef.ck + coef.cb * ed.beta;
      const double la = sc * ed.vl, mu = sc * ed.vm;
      const double* w = ed.w.data();
      const double* p0 = pp + 3 * ed.node[0];
      const double* p1 = pp + 3 * ed.node[1];
      const double* p2 = pp + 3 * ed.node[2];
      const double* p3 = pp + 3 * ed.node[3];
      double pm[3][3];  // P = Σ_k (p_k - p_0) g_kᵀ
      for (int i = 0; i < 3; ++i) {
        const double e1 = p1[i] - p0[i], e2 = p2[i] - p0[i], e3 = p3[i] - p0[i];
        for (int j = 0; j < 3; ++j) pm[i][j] = e1 * w[j] + e2 * w[3 + j] + e3 * w[6 + j];
      }
      const double lt = la * (pm[0][0] + pm[1][1] + pm[2][2]);
      const double sxx = lt + 2.0 * mu * pm[0][0], syy = lt + 2.0 * mu * pm[1][1],
                   szz = lt + 2.0 * mu * pm[2][2];
      const double sxy = mu * (pm[0][1] + pm[1][0]), syz = mu * (pm[1][2] + pm[2][1]),
                   szx = mu * (pm[2][0] + pm[0][2]);
      double* q0 = qq + 3 * ed.node[0];
      double* qk[3] = {qq + 3 * ed.node[1], qq + 3 * ed.node[2], qq + 3 * ed.node[3]};
      double s0[3] = {0.0, 0.0, 0.0};
      for (int k = 0; k < 3; ++k) {
        const double* gk = w + 3 * k;
        const double f0 = sxx * gk[0] + sxy * gk[1] + szx * gk[2];
        const double f1 = sxy * gk[0] + syy * gk[1] + syz * gk[2];
        const double f2 = szx * gk[0] + syz * gk[1] + szz * gk[2];
        qk[k][0] += f0;
        qk[k][1] += f1;
        qk[k][2] += f2;
        s0[0] += f0;
        s0[1] += f1;
        s0[2] += f2;
      }
      q0[0] -= s0[0];
      q0[1] -= s0[1];
      q0[2] -= s0[2];
    }
  }

  // out = A in, with the assembled matrix when it is current, element by element otherwise
  void product(const Eigen::VectorXd& in, Eigen::VectorXd& out) {
    if (a_current) {
      out.noalias() = a.selfadjointView<Eigen::Lower>() * in;
    } else {
      matrix_free_product(in, out);
    }
  }

  double relative_residual(const Eigen::VectorXd& b, const Eigen::VectorXd& x) {
    product(x, r);
    return (r - b).norm() / std::max(b.norm(), 1e-300);
  }

  std::unique_ptr<Factor> new_factor(const SpMat& m) {
    auto f = std::make_unique<Factor>();
    f->analyzePattern(m);
    if (ordering.empty()) ordering = f->permutation();
    f->factorize(m);
    return f;
  }

  // The worker assembles and factorises the systems the step hands it, one at a time. The
  // step hands one over only when the worker is idle and the factor in use has become stale
  // (its direct answer's residual passed kRefreshFraction of the PCG tolerance), so at rest
  // the worker sleeps and leaves the memory bandwidth to the step's triangular solves, and
  // the step copies the rotated gradients once per factorisation, not every step.
  void start_worker() {
    // the worker's own copies of the pattern and the ordering, made here: the step goes on
    // assembling into `a` while the worker starts (ThreadSanitizer saw the copy race with it)
    SpMat pattern = a;
    std::vector<int> order = ordering;  // fixed once made (before the worker starts)
    worker = std::thread([this, local = std::move(pattern), perm = std::move(order)]() mutable {
      serial_openmp();
      // The factorisations are background work: below the step, its helper and the device
      // loops, so that when they want both cores the worker waits rather than they (the
      // factor in use then ages a little and costs the PCG an iteration more, no more).
      // Linux applies a thread's nice value to that thread alone.
      setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), kWorkerNice);
      // `local` has A's pattern; its values are replaced for every request
      std::vector<Rotated> w;
      std::vector<Eigen::Quaterniond> q_local;
      std::unique_ptr<Factor> f;
      for (;;) {
        double key = -1.0;
        long gen = 0;
        Coefficients c;
        {
          std::unique_lock<std::mutex> lock(mutex);
          cv.wait(lock, [this] { return stop || request; });
          if (stop) return;
          w.swap(pending_w);
          q_local.swap(pending_q);
          c = pending_coef;
          key = pending_key;
          gen = pending_gen;
          request = false;
          busy = true;
          if (!f && spare) f = std::move(spare);
        }
        // the long part, without the lock
        assemble_into(local.valuePtr(), [&w](int e) { return w[e].data(); }, c);
        if (!f) {
          f = std::make_unique<Factor>();
          if (perm.empty()) {
            f->analyzePattern(local);
          } else {
            f->analyze_with(local, perm);
          }
        }
        f->factorize(local);
        f->rotations.swap(q_local);
        if (f->info() == Eigen::Success) f->make_single();
        std::lock_guard<std::mutex> lock(mutex);
        busy = false;
        if (f->info() == Eigen::Success) {
          std::swap(ready, f);  // an unconsumed older factor comes back for reuse
          ready_key = key;
          ready_gen = gen;
          async_factorisations.fetch_add(1, std::memory_order_relaxed);
        }
      }
    });
  }

  // swaps in the newest finished factor made for the same formula; the one it replaces
  // becomes the worker's spare
  void async_take_ready(double key) {
    std::lock_guard<std::mutex> lock(mutex);
    take_ready_locked(key);
  }

  void take_ready_locked(double key) {
    if (ready && ready_key == key && (factor_key != key || ready_gen > factor_gen)) {
      std::swap(factor, ready);
      spare = std::move(ready);
      factor_key = key;
      factor_gen = ready_gen;
      ++factor_serial;
    }
  }

  // Factorises the dynamic matrix of the model's time step at the current pass (at load time,
  // after the static equilibrium), so that the first dynamic step of the asynchronous and
  // every-n policies has a factor for it instead of making one on its own time.
  void prefactorise_dynamic() {
    const RefactorPolicy pol = settings.refactor;
    if (pol == RefactorPolicy::EveryStep || model.solver.mode != IntegrationMode::Dynamic ||
        !(model.solver.time_step > 0.0) || !factor) {
      return;
    }
    const double h = model.solver.time_step;
    coef = dynamic_coefficients(h);
    a_current = false;
    ++generation;
    TissueSolveReport ignored;
    if (factorise_now(ignored, h)) factor->make_single();  // for the PCG iterations
  }

  static Coefficients dynamic_coefficients(double h) {
    Coefficients c;
    c.cm = 1.0 / (h * h);
    c.cm_alpha = 1.0 / h;
    c.ck = 1.0;
    c.cb = 1.0 / h;
    return c;
  }

  // hands the current system to the worker if it is idle
  void async_submit(double key) {
    if (!worker.joinable()) start_worker();
    std::lock_guard<std::mutex> lock(mutex);
    if (busy || request) return;
    take_ready_locked(key);  // a factor finished since this step began: its object is reused
    pending_w.resize(op.size());
    for (size_t e = 0; e < op.size(); ++e) pending_w[e] = op[e].w;
    pending_q.assign(rot_q.begin(), rot_q.end());
    pending_coef = coef;
    pending_key = key;
    pending_gen = generation;
    request = true;
    want_refresh = false;
    cv.notify_one();
  }

  // Per-node rotation from the factor's matrix to the current one (Courtecuisse et al.'s
  // rotation-corrected preconditioner): A changes from step to step only through the element
  // rotations, so with R_n the average of the rotation changes R_e R_e,factorᵀ of the node's
  // elements, A ≈ R A_f Rᵀ and R A_f⁻¹ Rᵀ is a better preconditioner than A_f⁻¹ (exact for a
  // rigid rotation). R is block-diagonal and orthogonal, so the preconditioner stays SPD.
  bool compute_warp() {
    const std::vector<Eigen::Quaterniond>& qf = factor->rotations;
    if (qf.size() != rot_q.size() || factor_gen == generation) return false;
    // per element its rotation change, then per node the sum over its elements in ascending
    // order (the adjacency's), each in two halves on the two cores
    const int n_el = static_cast<int>(el.size());
    el_dq.resize(n_el);
    fork->run(2, [&](int h) {
      for (int e = half_begin(n_el, h); e < half_begin(n_el, h + 1); ++e) {
        el_dq[e] = (rot_q[e] * qf[e].conjugate()).coeffs();
      }
    });
    node_r.resize(n_nodes);
    fork->run(2, [&](int h) {
      for (int i = half_begin(n_nodes, h); i < half_begin(n_nodes, h + 1); ++i) {
        Eigen::Vector4d acc = Eigen::Vector4d::Zero();
        for (int j = node_el_ptr[i]; j < node_el_ptr[i + 1]; ++j) {
          const Eigen::Vector4d& dq = el_dq[node_el[j] >> 2];
          if (acc.dot(dq) < 0.0) {
            acc -= dq;
          } else {
            acc += dq;
          }
        }
        const double nrm = acc.norm();
        node_r[i] = nrm > 0.0 ? Eigen::Quaterniond(acc / nrm).toRotationMatrix()
                              : Eigen::Matrix3d::Identity();
      }
    });
    return true;
  }

  // out = (R) F⁻¹ (Rᵀ) in, the stale factor's solve, rotation-corrected when `warp`; from its
  // single-precision copy when it has one and `single` (the PCG iterations: the stale factor's
  // own error is orders above float's), in double otherwise (its direct answer)
  void factor_solve(const Eigen::VectorXd& in, Eigen::VectorXd& out, bool single) {
    ++factor_solves;
    if (single && factor->single_ready) {
      out.resize(in.size());
      factor->single.solve(in.data(), out.data(), fork.get());
    } else {
      out = factor->solve(in);
    }
  }

  void precondition(const Eigen::VectorXd& in, Eigen::VectorXd& out, bool single = true) {
    if (!warp_done) {
      warp = compute_warp();
      warp_done = true;
    }
    if (!warp) {
      factor_solve(in, out, single);
      return;
    }
    wtmp.resize(in.size());
    for (int i = 0; i < n_nodes; ++i) {
      const int d0 = dof[3 * i];
      if (d0 < 0) continue;
      wtmp.segment<3>(d0) = node_r[i].transpose() * in.segment<3>(d0);
    }
    factor_solve(wtmp, out, single);
    for (int i = 0; i < n_nodes; ++i) {
      const int d0 = dof[3 * i];
      if (d0 < 0) continue;
      const Eigen::Vector3d v = out.segment<3>(d0);
      out.segment<3>(d0) = node_r[i] * v;
    }
  }

  // The initial guess from the last solutions of the same formula: the combination x = V c of
  // the last kHistory solutions V that minimises the residual |b - A V c|. The tissue moves
  // smoothly from step to step, so the span holds the polynomial extrapolations (quadratic
  // extrapolation: relative residual ~1e-8 with the bench indenter, against ~7e-4 per step of
  // age for the stale factor's F⁻¹ b), and the extra solutions let the combination cancel
  // part of the last solves' own errors (measured at 28k DOF: 1e-9 .. 4e-9 with 8 solutions,
  // 1e-8 .. 4e-8 for the quadratic extrapolation; the PCG tolerance is 1e-8). A V comes from
  // one block product over the elements (every solution in its own SIMD lane, at the cost of
  // about two single products) and the small least-squares problem from its normal
  // equations in the basis (v_newest, v_j - v_newest), whose Gram matrix is much better
  // conditioned than that of the raw solutions, all in one pass over the DOFs. x and the
  // residual r = b - A x come out together; the residual is the one of the exact products,
  // up to rounding in the combination, which is bounded and required far below the tolerance.
  // Returns the relative residual, or a negative number when there is no guess.
  double history_guess(const Eigen::VectorXd& b, Eigen::VectorXd& x) {
    if (history == 0) return -1.0;
    constexpr int L = kHistory;
    // A V (stiffness part element by element, the mass part per DOF)
    hist_a.assign(hist.size(), 0.0);
    block_stiffness(op.data(), static_cast<int>(op.size()), coef.ck, coef.cb, hist.data(),
                    hist_a.data());
    // the filled slots from the newest back: slot[a] holds the solution a steps old
    const int nh = history;
    int slot[L];
    for (int a = 0; a < nh; ++a) slot[a] = (hist_head + 2 * L - 1 - a) % L;
    // Gram matrix G = Dᵀ D and Dᵀ b of D = A [v_0, ∇v_0, ∇²v_0, ...] (backward differences of
    // the solutions, newest first), accumulated row by row. The differences are formed per
    // entry before the products are summed, so the small high-order columns keep their
    // relative precision (the raw solutions are nearly parallel: their normal equations lose
    // the directions that matter at the tolerance's level).
    double tm[L * L] = {};  // T: row o = the o-th backward difference of the lanes
    for (int o = 0; o < nh; ++o) {
      double binom = 1.0;
      for (int a = 0; a <= o; ++a) {
        tm[L * o + slot[a]] = (a & 1) ? -binom : binom;
        binom = binom * (o - a) / (a + 1);
      }
    }
    if (free_rows.empty()) {
      for (int j = 0; j < 3 * n_nodes; ++j) {
        if (dof[j] >= 0) free_rows.push_back(L * j);
      }
    }
    free_mt.resize(n_free);
    for (int node = 0; node < n_nodes; ++node) {
      const double mt = mass_term(coef, node);
      for (int k = 0; k < 3; ++k) {
        if (dof[3 * node + k] >= 0) free_mt[dof[3 * node + k]] = mt;
      }
    }
    double gram_flat[L * L] = {};
    double gb[L] = {};
    gram(GramInput{hist_a.data(), hist.data(), free_rows.data(), free_mt.data(), b.data(), n_free,
                   tm},
         gram_flat, gb);
    auto gram_at = [&](int j, int l) { return gram_flat[L * j + l]; };
    // solve G c = Dᵀ b, scaled to a unit diagonal; directions the normal equations cannot
    // resolve (eigenvalues below 1e-14 of the largest) are dropped
    Eigen::MatrixXd g(nh, nh);
    Eigen::VectorXd rhs_c(nh), scale(nh);
    for (int j = 0; j < nh; ++j) {
      scale[j] = gram_at(j, j) > 0.0 ? 1.0 / std::sqrt(gram_at(j, j)) : 0.0;
    }
    for (int j = 0; j < nh; ++j) {
      rhs_c[j] = scale[j] * gb[j];
      for (int l = 0; l <= j; ++l) g(j, l) = g(l, j) = scale[j] * scale[l] * gram_at(j, l);
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(g);
    if (eig.info() != Eigen::Success) return -1.0;
    const Eigen::VectorXd& lam = eig.eigenvalues();
    const double lmax = lam.maxCoeff();
    Eigen::VectorXd proj = eig.eigenvectors().transpose() * rhs_c;
    for (int j = 0; j < nh; ++j) proj[j] = lam[j] > 1e-14 * lmax ? proj[j] / lam[j] : 0.0;
    const Eigen::VectorXd cd = (eig.eigenvectors() * proj).cwiseProduct(scale);
    // back to the raw solutions: x = Σ_o c_o (T v)_o = Σ_l (Tᵀ c)_l v_l
    Lanes a = {};
    for (int o = 0; o < nh; ++o) {
      for (int l = 0; l < L; ++l) a[l] += tm[L * o + l] * cd[o];
    }
    // x, r = b - A x and the rounding bound of the combination
    Lanes aabs = a;
    for (int j = 0; j < L; ++j) aabs[j] = std::abs(a[j]);
    double err = 0.0;
    x.resize(n_free);
    r.resize(n_free);
    for (int node = 0; node < n_nodes; ++node) {
      for (int k = 0; k < 3; ++k) {
        const int i = dof[3 * node + k];
        if (i < 0) continue;
        const size_t row = static_cast<size_t>(L) * (3 * node + k);
        const Lanes v = load_lanes(hist.data() + row);
        const Lanes q = load_lanes(hist_a.data() + row) + free_mt[i] * v;
        const Lanes av = a * v, aq = a * q, aqa = aabs * q;
        double sx = 0.0, sq = 0.0, sa = 0.0;
        for (int j = 0; j < L; ++j) {
          sx += av[j];
          sq += aq[j];
          sa += std::abs(aqa[j]);
        }
        x[i] = sx;
        r[i] = b[i] - sq;
        err = std::max(err, sa);
      }
    }
    const double bnorm = b.norm();
    const double res = r.norm() / bnorm;
    // |rounding of r| <= ~L eps Σ_j |a_j| |A v_j| per entry: trusted only far below the
    // tolerance (otherwise the residual is recomputed from x)
    const double bound = 2.0 * L * std::numeric_limits<double>::epsilon() * err *
                         std::sqrt(static_cast<double>(n_free)) / bnorm;
    if (bound > 1e-3 * settings.cg_tolerance) {
      product(x, r);
      r = b - r;
      return r.norm() / bnorm;
    }
    return res;
  }

  void clear_history() {
    history = 0;
    hist_head = 0;
  }

  void push_history(const Eigen::VectorXd& x, double key) {
    constexpr int L = kHistory;
    if (key != history_key || history == 0) {
      history = 0;
      hist_head = 0;
      history_key = key;
      hist.assign(static_cast<size_t>(L) * 3 * n_nodes, 0.0);
    }
    for (int j = 0; j < 3 * n_nodes; ++j) {
      hist[static_cast<size_t>(L) * j + hist_head] = dof[j] >= 0 ? x[dof[j]] : 0.0;
    }
    hist_head = (hist_head + 1) % L;
    history = std::min(history + 1, L);
  }

  // PCG on A preconditioned by the (rotation-corrected) factor from the extrapolated guess, or
  // from the factor's direct answer when there is no guess or it is poor; returns iterations.
  // *first_residual: the relative residual of the initial guess.
  int pcg(const Eigen::VectorXd& b, Eigen::VectorXd& x, double key, double* rel_residual,
          double* first_residual, bool* from_guess, double* reduction) {
    const double bnorm = b.norm();
    if (bnorm == 0.0) {
      x.setZero();
      *rel_residual = *first_residual = 0.0;
      return 0;
    }
    warp_done = false;  // computed at the first use of the preconditioner (not needed when the
                        // guess meets the tolerance)
    double res = 0.0;
    bool guessed = false;
    if (guess_skip > 0) {
      --guess_skip;
    } else if (key == history_key && (res = history_guess(b, x)) >= 0.0) {
      guessed = res <= kGuessAcceptable;
      // at rest the solutions are noise and the guess is useless: try it again later, less
      // and less often while it keeps failing (not while the history is still filling: the
      // first, constant and linear, guesses are poor when a motion starts)
      if (guessed) {
        guess_backoff = 1;
      } else if (history >= 3) {
        guess_backoff = std::min(2 * guess_backoff, 32);
        guess_skip = guess_backoff;
      }
    }
    if (!guessed) {
      // the stale factor's answer: from its single-precision copy while the last such answer
      // was far from the tolerance anyway (moving tissue: the PCG iterates whatever the
      // answer's precision, and the float solve costs ~1.7 ms here against ~3.0 ms for
      // CHOLMOD's double one), in double once it came close (at rest the double answer of a
      // recent factor often meets the tolerance without any iteration; float's ~1e-7 would not)
      precondition(b, x, direct_single);
      product(x, r);
      r = b - r;
      res = r.norm() / bnorm;
      direct_single = res > kSingleDirectResidual;
    }
    *first_residual = res;
    *from_guess = guessed;
    *reduction = 0.0;
    int it = 0;
    if (res <= settings.cg_tolerance) {
      *rel_residual = res;
      return 0;
    }
    precondition(r, z);
    p = z;
    double rz = r.dot(z);
    for (it = 1; it <= settings.cg_max_iterations; ++it) {
      // assembling costs about 7 element-by-element products more than the sparse ones save
      if (it == kMatrixFreeIterations) ensure_assembled();
      product(p, q);
      const double alpha = rz / p.dot(q);
      x += alpha * p;
      r -= alpha * q;
      const double before = res;
      res = r.norm() / bnorm;
      if (it == 1) *reduction = res / before;
      if (res <= settings.cg_tolerance) break;
      precondition(r, z);
      const double rz_new = r.dot(z);
      p = z + (rz_new / rz) * p;
      rz = rz_new;
    }
    *rel_residual = res;
    return std::min(it, settings.cg_max_iterations);
  }

  // Solves A x = b, A = the system of coefficients c at the pass's rotations, with the
  // refactorisation policy. `key` identifies the matrix formula (the time step for dynamics,
  // 0 for statics): a factor made for another key is a poor preconditioner, so a change of
  // key refactorises at once.
  bool solve(const Coefficients& c, const Eigen::VectorXd& b, Eigen::VectorXd& x,
             TissueSolveReport& rep, bool force_factor, double key) {
    coef = c;
    a_current = false;
    ++generation;
    const RefactorPolicy pol = settings.refactor;
    const bool async = pol == RefactorPolicy::Async;
    if (async && factor && !force_factor) async_take_ready(key);
    const bool need = !factor || force_factor || key != factor_key ||
                      pol == RefactorPolicy::EveryStep ||
                      (pol == RefactorPolicy::EveryN &&
                       steps_since_factor >= settings.refactor_interval);
    if (need && !factorise_now(rep, key)) return false;
    ++steps_since_factor;
    const auto t1 = Clock::now();
    if (rep.factorised) {
      x = factor->solve(b);
      ++factor_solves;
      rep.residual = relative_residual(b, x);
      rep.solve_seconds += since(t1);
      return finish(x, key, rep);
    }
    double first = 0.0, reduction = 0.0;
    bool from_guess = false;
    const int it = pcg(b, x, key, &rep.residual, &first, &from_guess, &reduction);
    rep.cg_iterations += it;
    rep.guess_residual = first;
    rep.from_guess = from_guess;
    // the stale factor was not good enough: refactorise now rather than return a poor answer
    if (rep.residual > std::max(kCgFallbackResidual, settings.cg_tolerance)) {
      rep.solve_seconds += since(t1);
      if (!factorise_now(rep, key)) return false;
      const auto t2 = Clock::now();
      x = factor->solve(b);
      ++factor_solves;
      rep.residual = relative_residual(b, x);
      rep.solve_seconds += since(t2);
      return finish(x, key, rep);
    }
    // A factor is replaced when it costs iterations: from the history guess (moving tissue)
    // when one iteration was not enough; from the factor's own answer (at rest), when that
    // answer's residual nears the tolerance. The history guess leaves the stale factor only
    // the components the last solutions do not span, on which its first iteration reduces the
    // residual by 0.1 .. 0.6 whatever its age (measured at 28k DOF, ages 20 .. 80 steps), so
    // that reduction no longer tells its age; refactorising for it kept the worker busy all
    // the time, competing with the step for the two cores and the memory bandwidth.
    const bool stale = from_guess ? it > 1
                                  : (it > 0 || first > kRefreshFraction * settings.cg_tolerance);
    if (async && (want_refresh || stale)) {
      want_refresh = true;
      async_submit(key);
    }
    rep.solve_seconds += since(t1);
    return finish(x, key, rep);
  }

  bool finish(const Eigen::VectorXd& x, double key, TissueSolveReport& rep) {
    if (!check_finite(x, rep)) {
      clear_history();
      return false;
    }
    push_history(x, key);
    return true;
  }

  // assembles the current system (rep.assemble_seconds) and factorises it (factor_seconds)
  bool factorise_now(TissueSolveReport& rep, double key) {
    serial_openmp();
    const auto ta = Clock::now();
    ensure_assembled();
    rep.assemble_seconds += since(ta);
    const auto t0 = Clock::now();
    if (!factor) {
      factor = new_factor(a);
    } else {
      factor->factorize(a);
    }
    factor->rotations.assign(rot_q.begin(), rot_q.end());
    factor->single_ready = false;  // its copy (if any) is of the old values
    ++factor_serial;
    rep.factor_seconds += since(t0);
    rep.factorised = true;
    steps_since_factor = 0;
    factor_key = key;
    factor_gen = generation;
    want_refresh = false;
    if (factor->info() != Eigen::Success) {
      rep.ok = false;
      rep.problem = "CHOLMOD factorisation failed (matrix not positive definite)";
      factor.reset();
      return false;
    }
    return true;
  }

  static bool check_finite(const Eigen::VectorXd& x, TissueSolveReport& rep) {
    if (x.allFinite()) return true;
    rep.ok = false;
    rep.problem = "the linear solve produced non-finite values";
    return false;
  }

  // gravity (lumped: m_i g, equal to the consistent load of a linear tetrahedron) plus the
  // state's external nodal forces
  void external_forces(const State& s, Eigen::VectorXd& f) const {
    f.resize(3 * n_nodes);
    const bool has_ext = s.f_ext.cols() == n_nodes;
    for (int i = 0; i < n_nodes; ++i) {
      f.segment<3>(3 * i) = mass[i] * model.solver.gravity;
      if (has_ext) f.segment<3>(3 * i) += s.f_ext.col(i);
    }
  }
};

TissueSolver::TissueSolver(const Model& model, const TissueSolverSettings& settings)
    : impl_(std::make_unique<Impl>(model, settings)) {
  impl_->build();
}

TissueSolver::~TissueSolver() = default;

const Eigen::VectorXd& TissueSolver::lumped_mass() const { return impl_->mass; }

long TissueSolver::factor_serial() const { return impl_->factor ? impl_->factor_serial : 0; }

int TissueSolver::node_dof(int node) const {
  const Impl& m = *impl_;
  if (node < 0 || 3 * node >= static_cast<int>(m.dof.size())) return -1;
  return m.dof[3 * node];
}

bool TissueSolver::factor_solve_columns(Eigen::Ref<Eigen::MatrixXd> b) {
  Impl& m = *impl_;
  if (!m.factor || b.rows() != m.n_free) return false;
  if (m.factor->single_ready && b.cols() > 0) {
    // all columns at once through the single-precision copy, the forward solve only where
    // L⁻¹ P b is not zero (a constraint point's columns touch a few nodes)
    std::vector<int>& rows = m.column_rows;
    rows.clear();
    for (Eigen::Index i = 0; i < b.rows(); ++i) {
      if ((b.row(i).array() != 0.0).any()) rows.push_back(static_cast<int>(i));
    }
    m.column_in = b;
    m.column_out.resize(b.rows(), b.cols());
    m.factor->single.solve_columns(m.column_in.data(), m.column_out.data(),
                                   static_cast<int>(b.cols()), rows, m.fork.get());
    b = m.column_out;
    return true;
  }
  Eigen::VectorXd in(m.n_free), out(m.n_free);
  for (Eigen::Index j = 0; j < b.cols(); ++j) {
    in = b.col(j);
    m.factor_solve(in, out, true);
    b.col(j) = out;
  }
  return true;
}
ForkJoin& TissueSolver::fork_join() { return *impl_->fork; }

int TissueSolver::solve_parts() const {
  const Impl& m = *impl_;
  return m.factor && m.factor->single_ready && m.factor->single.splits() && m.fork->parallel()
             ? 2
             : 1;
}

int TissueSolver::free_dofs() const { return impl_->n_free; }

TissueSolveReport TissueSolver::dynamic_step(State& s, double h) {
  Impl& m = *impl_;
  TissueSolveReport rep;
  const auto t0 = Clock::now();
  m.ensure_pass(s.x);  // usually done already by the last step's compute_stress
  m.external_forces(s, m.fext);
  // (M/h² + D/h + K) dx = f_ext + f_int(x) + M v / h, D = αM + βK
  const Coefficients c = Impl::dynamic_coefficients(h);
  for (int node = 0; node < m.n_nodes; ++node) {
    for (int k = 0; k < 3; ++k) {
      const int i = m.dof[3 * node + k];
      if (i >= 0) {
        m.rhs[i] = m.pass_f[3 * node + k] + m.fext[3 * node + k] + m.mass[node] * s.v(k, node) / h;
      }
    }
  }
  rep.assemble_seconds = since(t0);
  const long solves0 = m.factor_solves;
  const bool solved = m.solve(c, m.rhs, m.sol, rep, false, h);
  rep.factor_solves = static_cast<int>(m.factor_solves - solves0);
  if (!solved) return rep;
  for (int node = 0; node < m.n_nodes; ++node) {
    for (int k = 0; k < 3; ++k) {
      const int i = m.dof[3 * node + k];
      const double dx = i >= 0 ? m.sol[i] : 0.0;
      s.x(k, node) += dx;
      s.v(k, node) = dx / h;
    }
  }
  return rep;
}

TissueSolveReport TissueSolver::static_solve(State& s) {
  Impl& m = *impl_;
  TissueSolveReport rep;
  Eigen::VectorXd& g = m.fext;
  m.external_forces(s, g);
  double scale = g.norm();  // residuals are relative to the loads (or the first internal force)
  for (int it = 0; it < m.settings.newton_max_iterations; ++it) {
    const auto t0 = Clock::now();
    m.ensure_pass(s.x);
    const Eigen::VectorXd& f = m.pass_f;
    if (it == 0) scale = std::max({scale, f.norm(), 1e-300});
    for (int node = 0; node < m.n_nodes; ++node) {
      for (int k = 0; k < 3; ++k) {
        const int i = m.dof[3 * node + k];
        if (i >= 0) m.rhs[i] = f[3 * node + k] + g[3 * node + k];
      }
    }
    const double res = m.rhs.norm() / scale;
    rep.residual = res;
    rep.newton_iterations = it;
    if (res <= m.settings.newton_tolerance) break;
    rep.assemble_seconds += since(t0);
    TissueSolveReport inner;
    if (!m.solve(Coefficients{}, m.rhs, m.sol, inner, true, 0.0)) {
      rep.ok = false;
      rep.problem = inner.problem;
      return rep;
    }
    rep.assemble_seconds += inner.assemble_seconds;
    rep.factor_seconds += inner.factor_seconds;
    rep.solve_seconds += inner.solve_seconds;
    rep.factorised = true;
    for (int node = 0; node < m.n_nodes; ++node) {
      for (int k = 0; k < 3; ++k) {
        const int i = m.dof[3 * node + k];
        if (i >= 0) s.x(k, node) += m.sol[i];
      }
    }
    rep.newton_iterations = it + 1;
  }
  s.v.setZero();
  if (rep.residual > m.settings.newton_tolerance) {
    std::ostringstream msg;
    msg << "static solve did not converge in " << m.settings.newton_max_iterations
        << " iterations (relative residual " << rep.residual << ")";
    rep.ok = false;
    rep.problem = msg.str();
    return rep;
  }
  // a dynamic simulation starting from this equilibrium: its first factor is made off the step
  m.ensure_pass(s.x);
  m.prefactorise_dynamic();
  return rep;
}

Eigen::VectorXd TissueSolver::system_product(const State& s, double h, const Eigen::VectorXd& p,
                                             bool matrix_free) {
  Impl& m = *impl_;
  m.ensure_pass(s.x);
  m.coef = Impl::dynamic_coefficients(h);
  m.a_current = false;
  if (!matrix_free) m.ensure_assembled();
  Eigen::VectorXd out(m.n_free);
  m.product(p, out);
  m.a_current = false;  // the assembled values belong to no solve now
  return out;
}

namespace {

// Cauchy stress in world axes from the co-rotated small strain: σ = R (D C (Rᵀ x_e - X_e)) Rᵀ.
Vec6 corotated_stress(const Eigen::Matrix3d& r, const TetRest& rest, const Mat6& d,
                      const Eigen::Matrix3Xd& x, const Eigen::Matrix3Xd& x_rest,
                      const std::array<int, 4>& t) {
  Vec12 u;
  for (int k = 0; k < 4; ++k) u.segment<3>(3 * k) = r.transpose() * x.col(t[k]) - x_rest.col(t[k]);
  const Vec6 sl = d * (strain_displacement(rest) * u);
  Eigen::Matrix3d m;
  m << sl(0), sl(3), sl(5), sl(3), sl(1), sl(4), sl(5), sl(4), sl(2);
  const Eigen::Matrix3d w = r * m * r.transpose();
  Vec6 out;
  out << w(0, 0), w(1, 1), w(2, 2), w(0, 1), w(1, 2), w(2, 0);
  return out;
}

}  // namespace

Eigen::Matrix<double, 6, 1> TissueSolver::element_stress(const State& s, int e) const {
  const Impl& m = *impl_;
  const auto& t = m.model.mesh.tets[e];
  Eigen::Quaterniond q = m.rot_q[e];
  const Eigen::Matrix3d r = extract_rotation(
      deformation_gradient(m.rest[e], s.x.col(t[0]), s.x.col(t[1]), s.x.col(t[2]), s.x.col(t[3])),
      q);
  return corotated_stress(r, m.rest[e], m.d[e], s.x, m.model.mesh.nodes, t);
}

void TissueSolver::compute_stress(State& s) {
  Impl& m = *impl_;
  const int n_el = static_cast<int>(m.model.mesh.tets.size());
  if (s.tet_von_mises.size() != n_el) s.tet_von_mises.resize(n_el);
  // the rotations at the final positions are also the next step's linearisation point: the
  // next dynamic_step finds this pass done when the positions have not changed since
  m.ensure_pass(s.x);
  s.tet_von_mises = m.pass_vm;
}

void TissueSolver::reset_rotations(const State& s) {
  Impl& m = *impl_;
  const auto& tets = m.model.mesh.tets;
  for (size_t e = 0; e < tets.size(); ++e) {
    const auto& t = tets[e];
    const Eigen::Matrix3d f = deformation_gradient(m.rest[e], s.x.col(t[0]), s.x.col(t[1]),
                                                   s.x.col(t[2]), s.x.col(t[3]));
    m.rot_q[e] = f.allFinite() ? Eigen::Quaterniond(polar_rotation(f))
                               : Eigen::Quaterniond::Identity();
  }
  m.pass_valid = false;
  m.clear_history();  // a rolled-back state: the last solutions no longer lead up to it
}

int TissueSolver::find_bad_element(const State& s) const {
  // the element pass at these positions (kept for compute_stress and the next step)
  impl_->ensure_pass(s.x);
  return impl_->pass_bad;
}

int TissueSolver::find_inverted_element(const State& s) const {
  const Impl& m = *impl_;
  if (m.pass_valid && s.x.cols() == m.pass_x.cols() &&
      std::memcmp(s.x.data(), m.pass_x.data(), sizeof(double) * s.x.size()) == 0) {
    return m.pass_bad;
  }
  return m.first_inverted(s.x);
}

}  // namespace acus::sim
