// Small dense linear algebra of the kernels, on Eigen mapped onto the callers' buffers (row-major, n x n):
// the Cholesky factor (LLT, in place) and its triangular solves, LU with partial pivoting (PartialPivLU)
// and the smallest eigenvalue of a small symmetric matrix (SelfAdjointEigenSolver). Fixed sizes where the
// kernels use them (6, 12, 18): no heap allocation for those.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <cmath>
#include <limits>

namespace dk {

template <int N>
using RowMat = Eigen::Matrix<double, N, N, N == 1 ? Eigen::ColMajor : Eigen::RowMajor>;
using DynMat = RowMat<Eigen::Dynamic>;

namespace detail {

// Eigen's LLT stops at a non-positive pivot but passes a NaN one: both are failures here.
template <class M>
bool positive_diagonal(const M& L) {
  for (Eigen::Index k = 0; k < L.rows(); ++k)
    if (!(L(k, k) > 0.0) || !std::isfinite(L(k, k))) return false;
  return true;
}

template <int N>
bool cholesky_fixed(const double* A, double* L) {
  Eigen::Map<RowMat<N>> Lm(L);
  Lm = Eigen::Map<const RowMat<N>>(A);
  Eigen::LLT<Eigen::Ref<RowMat<N>>, Eigen::Lower> llt(Lm);  // in place: Lm holds the factor
  if (llt.info() != Eigen::Success || !positive_diagonal(Lm)) return false;
  Lm.template triangularView<Eigen::StrictlyUpper>().setZero();
  return true;
}

}  // namespace detail

// L L^T = A (lower triangle of L; the upper is zeroed); false if A is not positive definite.
inline bool cholesky(const double* A, int n, double* L) {
  if (n == 6) return detail::cholesky_fixed<6>(A, L);
  if (n == 12) return detail::cholesky_fixed<12>(A, L);
  Eigen::Map<DynMat> Lm(L, n, n);
  Lm = Eigen::Map<const DynMat>(A, n, n);
  Eigen::LLT<Eigen::Ref<DynMat>, Eigen::Lower> llt(Lm);
  if (llt.info() != Eigen::Success || !detail::positive_diagonal(Lm)) return false;
  Lm.triangularView<Eigen::StrictlyUpper>().setZero();
  return true;
}

// out = L^-1 rhs (forward substitution; out may alias rhs)
inline void forward_substitute(const double* L, int n, const double* rhs, double* out) {
  Eigen::Map<Eigen::VectorXd> x(out, n);
  if (out != rhs) x = Eigen::Map<const Eigen::VectorXd>(rhs, n);
  Eigen::Map<const DynMat>(L, n, n).triangularView<Eigen::Lower>().solveInPlace(x);
}

// out = L^-T rhs (back substitution with the transpose; out may alias rhs)
inline void back_substitute_t(const double* L, int n, const double* rhs, double* out) {
  Eigen::Map<Eigen::VectorXd> x(out, n);
  if (out != rhs) x = Eigen::Map<const Eigen::VectorXd>(rhs, n);
  Eigen::Map<const DynMat>(L, n, n).transpose().triangularView<Eigen::Upper>().solveInPlace(x);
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
