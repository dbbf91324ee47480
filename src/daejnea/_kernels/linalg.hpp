// Small dense linear algebra of the kernels, once: Cholesky factor and solve, LU with partial pivoting,
// and the eigenvalues of a small symmetric matrix (cyclic Jacobi). Matrices are row-major, n x n.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace dk {

// L L^T = A (lower triangle of L; the upper is zeroed); false if A is not positive definite.
inline bool cholesky(const double* A, int n, double* L) {
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c <= r; ++c) {
      double acc = A[n * r + c];
      for (int k = 0; k < c; ++k) acc -= L[n * r + k] * L[n * c + k];
      if (r == c) {
        if (!(acc > 0.0)) return false;
        L[n * r + r] = std::sqrt(acc);
      } else {
        L[n * r + c] = acc / L[n * c + c];
      }
    }
    for (int c = r + 1; c < n; ++c) L[n * r + c] = 0.0;
  }
  return true;
}

// out = L^-1 rhs (forward substitution; out may alias rhs)
inline void forward_substitute(const double* L, int n, const double* rhs, double* out) {
  for (int r = 0; r < n; ++r) {
    double acc = rhs[r];
    for (int c = 0; c < r; ++c) acc -= L[n * r + c] * out[c];
    out[r] = acc / L[n * r + r];
  }
}

// out = L^-T rhs (back substitution with the transpose; out may alias rhs)
inline void back_substitute_t(const double* L, int n, const double* rhs, double* out) {
  for (int r = n - 1; r >= 0; --r) {
    double acc = rhs[r];
    for (int c = r + 1; c < n; ++c) acc -= L[n * c + r] * out[c];
    out[r] = acc / L[n * r + r];
  }
}

// out = (L L^T)^-1 rhs (out may alias rhs)
inline void cholesky_solve(const double* L, int n, const double* rhs, double* out) {
  forward_substitute(L, n, rhs, out);
  back_substitute_t(L, n, out, out);
}

// Solve A x = b by LU with partial pivoting (A and b are overwritten; x returned in b).
// False if a pivot is exactly zero or not finite (a singular matrix).
inline bool lu_solve(double* A, int n, double* b) {
  for (int k = 0; k < n; ++k) {
    int p = k;
    double big = std::abs(A[n * k + k]);
    for (int r = k + 1; r < n; ++r)
      if (std::abs(A[n * r + k]) > big) {
        big = std::abs(A[n * r + k]);
        p = r;
      }
    if (!(big > 0.0) || !std::isfinite(big)) return false;
    if (p != k) {
      for (int c = 0; c < n; ++c) std::swap(A[n * k + c], A[n * p + c]);
      std::swap(b[k], b[p]);
    }
    const double inv = 1.0 / A[n * k + k];
    for (int r = k + 1; r < n; ++r) {
      const double f = A[n * r + k] * inv;
      if (f == 0.0) continue;
      A[n * r + k] = f;
      for (int c = k + 1; c < n; ++c) A[n * r + c] -= f * A[n * k + c];
      b[r] -= f * b[k];
    }
  }
  for (int r = n - 1; r >= 0; --r) {
    double acc = b[r];
    for (int c = r + 1; c < n; ++c) acc -= A[n * r + c] * b[c];
    b[r] = acc / A[n * r + r];
  }
  return true;
}

// The smallest eigenvalue of a symmetric n x n matrix (n <= 12), by cyclic Jacobi rotations.
inline double min_eigenvalue(const double* S, int n) {
  std::vector<double> A(S, S + n * n);
  for (int sweep = 0; sweep < 60; ++sweep) {
    double off = 0.0, diag = 0.0;
    for (int r = 0; r < n; ++r)
      for (int c = 0; c < n; ++c) (r == c ? diag : off) += A[n * r + c] * A[n * r + c];
    if (off <= 1e-30 * diag || off == 0.0) break;
    for (int p = 0; p < n - 1; ++p)
      for (int q = p + 1; q < n; ++q) {
        const double apq = A[n * p + q];
        if (apq == 0.0) continue;
        const double theta = (A[n * q + q] - A[n * p + p]) / (2.0 * apq);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < n; ++k) {  // A <- J^T A J
          const double akp = A[n * k + p], akq = A[n * k + q];
          A[n * k + p] = c * akp - s * akq;
          A[n * k + q] = s * akp + c * akq;
        }
        for (int k = 0; k < n; ++k) {
          const double apk = A[n * p + k], aqk = A[n * q + k];
          A[n * p + k] = c * apk - s * aqk;
          A[n * q + k] = s * apk + c * aqk;
        }
      }
  }
  double lo = A[0];
  for (int k = 1; k < n; ++k) lo = std::min(lo, A[n * k + k]);
  return lo;
}

}  // namespace dk
