// Small dense linear algebra of the kernels on the callers' buffers (row-major, n x n): the Cholesky factor and
// its triangular solves (plain loops), and, on Eigen mapped onto the buffers, LU with partial pivoting
// (PartialPivLU) and the smallest eigenvalue of a small symmetric matrix (SelfAdjointEigenSolver). Fixed
// sizes where the kernels use them (6, 12, 18): no heap allocation for those.
#pragma once

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <cmath>
#include <cstddef>
#include <limits>

namespace dk {

template <int N>
using RowMat = Eigen::Matrix<double, N, N, N == 1 ? Eigen::ColMajor : Eigen::RowMajor>;
using DynMat = RowMat<Eigen::Dynamic>;

// L L^T = A (lower triangle of L; the upper is zeroed); false if A is not positive definite (a pivot <= 0 or not
// finite). Plain loops (Cholesky-Banachiewicz, row by row), as the triangular solves below: at the kernels'
// sizes (6 to 2 nv) Eigen's blocked routines cost more in their set-up than in their arithmetic.
inline bool cholesky(const double* A, int n, double* L) {
  for (int i = 0; i < n; ++i) {
    double* Li = L + static_cast<std::size_t>(n) * i;
    const double* Ai = A + static_cast<std::size_t>(n) * i;
    for (int j = 0; j <= i; ++j) {
      const double* Lj = L + static_cast<std::size_t>(n) * j;
      double acc = Ai[j];
      for (int k = 0; k < j; ++k) acc -= Li[k] * Lj[k];
      if (j < i) {
        Li[j] = acc / Lj[j];
      } else {
        if (!(acc > 0.0) || !std::isfinite(acc)) return false;
        Li[i] = std::sqrt(acc);
      }
    }
    for (int j = i + 1; j < n; ++j) Li[j] = 0.0;
  }
  return true;
}

// out = L^-1 rhs (forward substitution; out may alias rhs)
inline void forward_substitute(const double* L, int n, const double* rhs, double* out) {
  for (int i = 0; i < n; ++i) {
    const double* Li = L + static_cast<std::size_t>(n) * i;
    double acc = rhs[i];
    for (int j = 0; j < i; ++j) acc -= Li[j] * out[j];
    out[i] = acc / Li[i];
  }
}

// out = L^-T rhs (back substitution with the transpose; out may alias rhs)
inline void back_substitute_t(const double* L, int n, const double* rhs, double* out) {
  for (int i = n - 1; i >= 0; --i) {
    double acc = rhs[i];
    for (int j = i + 1; j < n; ++j) acc -= L[static_cast<std::size_t>(n) * j + i] * out[j];
    out[i] = acc / L[static_cast<std::size_t>(n) * i + i];
  }
}

// out = (L L^T)^-1 rhs (out may alias rhs)
inline void cholesky_solve(const double* L, int n, const double* rhs, double* out) {
  forward_substitute(L, n, rhs, out);
  back_substitute_t(L, n, out, out);
}

namespace detail {

// U's diagonal (the pivots): false if one is zero or not finite (a singular matrix), as before Eigen
template <class LU>
bool pivots_nonsingular(const LU& lu) {
  const auto d = lu.matrixLU().diagonal();
  for (Eigen::Index k = 0; k < d.size(); ++k)
    if (d(k) == 0.0 || !std::isfinite(d(k))) return false;
  return true;
}

template <int N>
bool lu_solve_fixed(const double* A, double* b) {
  const Eigen::Map<const RowMat<N>> Am(A);
  Eigen::PartialPivLU<RowMat<N>> lu(Am);
  if (!pivots_nonsingular(lu)) return false;
  Eigen::Map<Eigen::Matrix<double, N, 1>> x(b);
  x = lu.solve(Eigen::Matrix<double, N, 1>(x));
  return true;
}

}  // namespace detail

// Solve A x = b by LU with partial pivoting (A and b are overwritten; x returned in b).
// False if a pivot is exactly zero or not finite (a singular matrix).
inline bool lu_solve(double* A, int n, double* b) {
  if (n == 18) return detail::lu_solve_fixed<18>(A, b);
  Eigen::Map<DynMat> Am(A, n, n);
  Eigen::PartialPivLU<Eigen::Ref<DynMat>> lu(Am);  // in place: Am holds L and U
  if (!detail::pivots_nonsingular(lu)) return false;
  Eigen::Map<Eigen::VectorXd> x(b, n);
  x = lu.permutationP() * x;  // applied in place
  Am.triangularView<Eigen::UnitLower>().solveInPlace(x);
  Am.triangularView<Eigen::Upper>().solveInPlace(x);
  return true;
}

// The smallest eigenvalue of a symmetric n x n matrix (n <= 12; its lower triangle); NaN if the solver fails.
inline double min_eigenvalue(const double* S, int n) {
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 12, 12>;  // on the stack
  if (n == 6) {
    Eigen::SelfAdjointEigenSolver<RowMat<6>> es(Eigen::Map<const RowMat<6>>(S), Eigen::EigenvaluesOnly);
    return es.info() == Eigen::Success ? es.eigenvalues()(0) : std::numeric_limits<double>::quiet_NaN();
  }
  Small M = Eigen::Map<const DynMat>(S, n, n);
  Eigen::SelfAdjointEigenSolver<Small> es(M, Eigen::EigenvaluesOnly);
  return es.info() == Eigen::Success ? es.eigenvalues()(0) : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace dk
