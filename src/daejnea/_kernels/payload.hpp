// The grasped object: rotation series, lever arms, grasp matrix series, eq. (48) about the object frame's
// origin with its derivatives, and the load distribution of eq. (49) with the exact derivatives of the law.
// See daejnea/dynamics/object.py for the formulas.
#pragma once

#include <algorithm>
#include <vector>

#include "linalg.hpp"
#include "spatial.hpp"

namespace dk {

// Rs (K+1, 3, 3): R^(n+1) = sum_j C(n, j) S(omega^(j)) R^(n-j), from omega .. omega^(K-1) (K, 3)
inline void rotation_series(const double* R, const double* omegas, int K, double* Rs) {
  for (int c = 0; c < 9; ++c) Rs[c] = R[c];
  for (int n = 0; n < K; ++n) {
    double* out = Rs + 9 * (n + 1);
    for (int c = 0; c < 9; ++c) out[c] = 0.0;
    for (int j = 0; j <= n; ++j) {
      const double c = BINOM(n, j);
      const double* w = omegas + 3 * j;
      const double* P = Rs + 9 * (n - j);
      for (int col = 0; col < 3; ++col) {  // S(w) P[:, col] = w x P[:, col]
        out[col] += c * (w[1] * P[6 + col] - w[2] * P[3 + col]);
        out[3 + col] += c * (w[2] * P[col] - w[0] * P[6 + col]);
        out[6 + col] += c * (w[0] * P[3 + col] - w[1] * P[col]);
      }
    }
  }
}

// r_k^(j) = R_c^(j) r_k^c (2, m+1, 3) from omega .. omega^(m-1) (m, 3); r_obj (2, 3) in object axes
inline void lever_arm_series(const double* R, const double* r_obj, const double* omegas, int m, double* r) {
  double* Rs = scratch<1>(9 * (m + 1));
  rotation_series(R, omegas, m, Rs);
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j <= m; ++j)
      for (int a = 0; a < 3; ++a) {
        const double* Rj = Rs + 9 * j + 3 * a;
        r[(k * (m + 1) + j) * 3 + a] = Rj[0] * r_obj[3 * k] + Rj[1] * r_obj[3 * k + 1] + Rj[2] * r_obj[3 * k + 2];
      }
}

// G^(j) (K1, 6, 12) from the lever arms (2, K1, 3): [[I, 0, I, 0], [S(r_a^(j))^T, I, S(r_b^(j))^T, I]]
// (identity blocks only for j = 0; eq. (8) transposed and differentiated)
inline void grasp_series(const double* r, int K1, double* G) {
  for (int c = 0; c < K1 * 72; ++c) G[c] = 0.0;
  for (int j = 0; j < K1; ++j)
    for (int k = 0; k < 2; ++k) {
      const double* rk = r + (k * K1 + j) * 3;
      double* Gj = G + 72 * j;
      const int c = 6 * k;
      Gj[3 * 12 + c + 1] = rk[2];  // S(r)^T = S(-r)
      Gj[3 * 12 + c + 2] = -rk[1];
      Gj[4 * 12 + c + 0] = -rk[2];
      Gj[4 * 12 + c + 2] = rk[0];
      Gj[5 * 12 + c + 0] = rk[1];
      Gj[5 * 12 + c + 1] = -rk[0];
      if (j == 0)
        for (int i = 0; i < 6; ++i) Gj[i * 12 + c + i] = 1.0;
    }
}

// The packed wrenches -F_k .. -F_k^(n-1) on the hands (2, n+1, 6) (the arms feel -F, eqs 52-54)
inline void packed_wrenches(const double* heads, const double* Fs, int n, double* wf) {
  for (int e = 0; e < 2; ++e) {
    double* we = wf + e * (n + 1) * 6;
    for (int c = 0; c < 6; ++c) we[c] = heads[6 * e + c];
    for (int j = 0; j < n; ++j)
      for (int c = 0; c < 6; ++c) we[6 * (1 + j) + c] = -Fs[12 * j + 6 * e + c];
  }
}

struct PayloadModel {
  double mass;
  const double* Ic;   // (3, 3) about the centre of mass, object axes
  const double* com;  // (3,) the centre of mass in the object frame
  const double* g;    // (3,) gravity, base axes
};

// Eq. (48) about the object frame's origin and its derivatives: w (order+1, 6) from R (3, 3) and
// Vs (>= order+2, 6); f^(n) = m (p_o^(n+2) + rho^(n+2)) - m g delta_n0, rho = R com,
// w^(n) = [f^(n); h^(n+1) + sum_j C(n, j) rho^(j) x f^(n-j)], h = I_B omega.
inline void wrench(const PayloadModel& p, const double* R, const double* Vs, int order, double* w) {
  const int N = order + 1;  // need h .. h^(N), rho .. rho^(N+1)
  double* omegas = scratch<2>(3 * (N + 1));
  double* Rs = scratch<3>(9 * (N + 2));
  double* rho = scratch<4>(3 * (N + 2));
  double* X = scratch<5>(9 * (N + 1));
  double* IB = scratch<6>(9 * (N + 1));
  std::fill(IB, IB + 9 * (N + 1), 0.0);
  for (int n = 0; n <= N; ++n)
    for (int i = 0; i < 3; ++i) omegas[3 * n + i] = Vs[6 * n + 3 + i];
  rotation_series(R, omegas, N + 1, Rs);  // R .. R^(N+1)
  for (int k = 0; k < N + 2; ++k)
    for (int a = 0; a < 3; ++a) {
      const double* Rk = Rs + 9 * k + 3 * a;
      rho[3 * k + a] = Rk[0] * p.com[0] + Rk[1] * p.com[1] + Rk[2] * p.com[2];
    }
  for (int j = 0; j <= N; ++j)  // X_j = R^(j) I_c
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 3; ++c) acc += Rs[9 * j + 3 * a + c] * p.Ic[3 * c + b];
        X[9 * j + 3 * a + b] = acc;
      }
  for (int n = 0; n <= N; ++n)  // I_B^(n) = sum_j C(n, j) R^(j) I_c R^(n-j)^T
    for (int j = 0; j <= n; ++j) {
      const double cnj = BINOM(n, j);
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
          double acc = 0.0;
          for (int c = 0; c < 3; ++c) acc += X[9 * j + 3 * a + c] * Rs[9 * (n - j) + 3 * b + c];
          IB[9 * n + 3 * a + b] += cnj * acc;
        }
    }
  for (int n = 0; n <= order; ++n)
    for (int i = 0; i < 3; ++i) {
      w[6 * n + i] = p.mass * Vs[6 * (n + 1) + i] + p.mass * rho[3 * (n + 2) + i];  // m p_c^(n+2)
      double h = 0.0;  // h^(n+1) = sum_j C(n+1, j) I_B^(j) omega^(n+1-j)
      for (int j = 0; j <= n + 1; ++j) {
        const double cj = BINOM(n + 1, j);
        for (int c = 0; c < 3; ++c) h += cj * IB[9 * j + 3 * i + c] * omegas[3 * (n + 1 - j) + c];
      }
      w[6 * n + 3 + i] = h;  // eq. (48): I_B omega' + omega x I_B omega and its derivatives
    }
  for (int i = 0; i < 3; ++i) w[i] -= p.mass * p.g[i];  // eq. (48): - m g
  for (int n = 0; n <= order; ++n)  // + sum_j C(n, j) rho^(j) x f^(n-j): the moment of f about p_o
    for (int j = 0; j <= n; ++j) {
      const double c = BINOM(n, j);
      double m3[3];
      cross3(rho + 3 * j, w + 6 * (n - j), m3);
      for (int r = 0; r < 3; ++r) w[6 * n + 3 + r] += c * m3[r];
    }
}

// F^(n), n = 0..K (K+1, 12): the y-series of (G W^-1 G^T) y = w and F = W^-1 G^T y + F_I (Leibniz rule).
// r (2, K+1, 3) lever arms, w (K+1, 6); Winv (12, 12) or null (identity); squeeze s [N]. False (F not
// written) if G W^-1 G^T is not positive definite: a weight too ill-conditioned to have inverted well.
inline bool forces(const double* r, const double* w, int K, const double* Winv, double squeeze, double* F) {
  const int K1 = K + 1;
  double* G = scratch<7>(72 * K1);
  double* WG = scratch<8>(72 * K1);
  double* A = scratch<9>(36 * K1);
  double* ys = scratch<10>(6 * K1);
  std::fill(A, A + 36 * K1, 0.0);
  std::fill(ys, ys + 6 * K1, 0.0);
  grasp_series(r, K1, G);
  for (int j = 0; j < K1; ++j)  // W^-1 G^(j)T (12, 6)
    for (int a = 0; a < 12; ++a)
      for (int b = 0; b < 6; ++b) {
        double acc;
        if (Winv == nullptr) {
          acc = G[72 * j + 12 * b + a];
        } else {
          acc = 0.0;
          for (int c = 0; c < 12; ++c) acc += Winv[12 * a + c] * G[72 * j + 12 * b + c];
        }
        WG[72 * j + 6 * a + b] = acc;
      }
  for (int j = 0; j < K1; ++j)  // A^(j) = sum_i C(j, i) G^(i) W^-1 G^(j-i)T
    for (int i = 0; i <= j; ++i) {
      const double cji = BINOM(j, i);
      for (int a = 0; a < 6; ++a)
        for (int b = 0; b < 6; ++b) {
          double acc = 0.0;
          for (int c = 0; c < 12; ++c) acc += G[72 * i + 12 * a + c] * WG[72 * (j - i) + 6 * c + b];
          A[36 * j + 6 * a + b] += cji * acc;
        }
    }
  double L[36];
  if (!cholesky(A, 6, L)) return false;  // A^(0) = G W^-1 G^T: positive definite if W^-1 is
  for (int c = 0; c < K1 * 12; ++c) F[c] = 0.0;
  const double d0[3] = {r[0] - r[3 * K1], r[1] - r[3 * K1 + 1], r[2] - r[3 * K1 + 2]};
  const double dist = std::sqrt(d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2]);
  for (int n = 0; n < K1; ++n) {
    double rhs[6];
    for (int a = 0; a < 6; ++a) rhs[a] = w[6 * n + a];
    for (int j = 1; j <= n; ++j)
      for (int a = 0; a < 6; ++a) {
        double acc = 0.0;
        for (int b = 0; b < 6; ++b) acc += A[36 * j + 6 * a + b] * ys[6 * (n - j) + b];
        rhs[a] -= BINOM(n, j) * acc;
      }
    cholesky_solve(L, 6, rhs, ys + 6 * n);  // A y^(n) = w^(n) - sum_j C(n, j) A^(j) y^(n-j)
    for (int j = 0; j <= n; ++j) {  // eq. (49) and its exact derivatives
      const double cnj = BINOM(n, j);
      for (int a = 0; a < 12; ++a) {
        double acc = 0.0;
        for (int b = 0; b < 6; ++b) acc += WG[72 * j + 6 * a + b] * ys[6 * (n - j) + b];
        F[12 * n + a] += cnj * acc;
      }
    }
    for (int i = 0; i < 3; ++i) {  // F_I^(n) = s [u^(n); 0; -u^(n); 0], u = (r_a - r_b) / |r_a - r_b|
      const double u = (r[3 * n + i] - r[3 * (K1 + n) + i]) / dist;
      F[12 * n + i] += squeeze * u;
      F[12 * n + 6 + i] -= squeeze * u;
    }
  }
  return true;
}

// The object's motion -> F .. F^(order) (order+1, 12): lever arms, eq. (48) and eq. (49) in one call.
// oMc (4, 4) row-major, Vs (>= order+2, 6), r_obj (2, 3). False as forces.
inline bool motion_forces(const PayloadModel& p, const double* oMc, const double* Vs, const double* r_obj,
                          const double* Winv, double squeeze, int order, double* F) {
  const double R[9] = {oMc[0], oMc[1], oMc[2], oMc[4], oMc[5], oMc[6], oMc[8], oMc[9], oMc[10]};
  double* omegas = scratch<11>(3 * order);
  double* r = scratch<12>(6 * (order + 1));
  double* w = scratch<13>(6 * (order + 1));
  for (int n = 0; n < order; ++n)
    for (int i = 0; i < 3; ++i) omegas[3 * n + i] = Vs[6 * n + 3 + i];
  lever_arm_series(R, r_obj, omegas, order, r);  // r_k .. r_k^(order)
  wrench(p, R, Vs, order, w);
  return forces(r, w, order, Winv, squeeze, F);
}

}  // namespace dk
