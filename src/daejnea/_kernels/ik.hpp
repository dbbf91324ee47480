// One sample of the closed-chain high-order inverse kinematics (eqs 8-13; see daejnea/planning/ik.py):
// a 4th-order Taylor step, a Newton projection onto the closure, the hand Jacobians and their time
// derivatives level by level, and the levels
//   drift_n = sum_{j=1..n} C(n, j) J^(j) q^(n+1-j),   tdrift_n = sum_{j=1..n} C(n, j) J^(j)T y^(n-j),
//   (J J^T) y^(n) = b^(n) - drift_n - J tdrift_n - J z^(n),     q^(n+1) = J^T y^(n) + tdrift_n + z^(n)
// (the paper's form: tdrift = 0, z = 0). z(q) is the null-space term of the velocity law q' = J^T y + z
// (the gradient projection of a joint-limit potential, see nullspace_terms; z = 0 for the minimum norm), and
// z^(n) its n-th time derivative along q(t) (Faa di Bruno), so that q^(n+1) stays the derivative of q^(n).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "kinematics.hpp"
#include "linalg.hpp"
#include "payload.hpp"
#include "status.hpp"

namespace dk {

// per-hand float row: placement in its joint (12), cMk (16, row-major), r_k^c (3)
enum : int { H_FF = 0, H_CMK = 12, H_R = 28, H_N = 31 };

// A hand's row (H_N) from its frame's placement row ff (12) and, unless null, the object's placement in the
// hand kMo (4, 4, row-major): cMk = kMo^-1 = [R^T, -R^T p] and r_k = R^T p (object axes; zero without kMo)
inline void hand_row(const double* ff, const double* kMo, double* row) {
  for (int c = 0; c < H_N; ++c) row[c] = 0.0;
  for (int c = 0; c < 12; ++c) row[H_FF + c] = ff[c];
  if (kMo == nullptr) return;
  double* C = row + H_CMK;
  for (int r = 0; r < 3; ++r) {
    const double t = kMo[r] * kMo[3] + kMo[4 + r] * kMo[7] + kMo[8 + r] * kMo[11];  // (R^T p)_r
    for (int c = 0; c < 3; ++c) C[4 * r + c] = kMo[4 * c + r];
    C[4 * r + 3] = -t;
    row[H_R + r] = t;
  }
  C[15] = 1.0;
}

// log6 of the SE3 (R, p) into out (6) [linear, angular]; false if the angle is near pi
inline bool log6(const double* R, const double* p, double* out) {
  const double s0 = 0.5 * (R[7] - R[5]), s1 = 0.5 * (R[2] - R[6]), s2 = 0.5 * (R[3] - R[1]);
  const double sn = std::sqrt(s0 * s0 + s1 * s1 + s2 * s2);
  const double th = std::atan2(sn, 0.5 * (R[0] + R[4] + R[8] - 1.0));
  if (th > 3.0) return false;
  const double t2 = th * th;
  double f, alpha;
  if (th < 1e-2) {  // series (the closed forms cancel)
    f = 1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0 + 31.0 * t2 * t2 * t2 / 15120.0;  // theta / sin(theta)
    alpha = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0 + t2 * t2 * t2 / 1209600.0;
  } else {  // alpha = (1 - x cot(x)) / theta^2, x = theta / 2
    f = th / sn;
    const double x = 0.5 * th;
    alpha = (1.0 - x * std::cos(x) / std::sin(x)) / t2;
  }
  const double w[3] = {f * s0, f * s1, f * s2};
  double c[3], d[3];  // v = V^-1 p, V^-1 = I - S(w)/2 + alpha S(w)^2
  cross3(w, p, c);
  cross3(w, c, d);
  for (int r = 0; r < 3; ++r) out[r] = p[r] - 0.5 * c[r] + alpha * d[r];
  out[3] = w[0];
  out[4] = w[1];
  out[5] = w[2];
  return true;
}

struct ClosedChain {
  const Model& mdl;
  const double* hands;           // (2, H_N)
  const int64_t* ii;             // (2, 1 + nj): the hand's joint, then 1 for the joints supporting it
  int nj, nv;
  std::vector<double> X, oR, op, S, V, pe, Js, A, L, ys, b, drift, tdrift, rhs, Rf, pf, fz, zn;
  std::vector<double> PV;  // (nj, 6) u_i^(n): the world velocity's n-th derivative less its S q^(n+1) terms
  double Ys[2 * 4 * 6];    // per hand the series Y^(m) (m = 0..3) of [f; tau + p_e x f], y^(m) = [f; tau]
  // The null-space term's rows (3, nv): the lower limits, the upper limits (a joint whose limits are not both
  // finite has no term) and the configuration where the term vanishes (q0); null: no term
  const double* qlim = nullptr;
  std::vector<unsigned char> flags;
  // The velocity indices [lo[e], hi[e]) span the joints that move hand e: its Jacobian rows are zero
  // outside (for two arms on a common base, each hand's half), and the products below skip the rest.
  int lo[2], hi[2];
  ClosedChain(const Model& m, const double* h, const int64_t* ii_)
      : mdl(m), hands(h), ii(ii_), nj(m.nj), nv(m.nv), X(12 * nj), oR(9 * nj), op(3 * nj), S(24 * nj), V(18 * nj),
        pe(24), Js(4 * 12 * nv, 0.0), A(144), L(144), ys(48), b(48), drift(12), tdrift(nv), rhs(12), Rf(18), pf(6),
        fz(4 * nv), zn(nv), PV(6 * nj, 0.0), flags(2 * nj) {
    for (int e = 0; e < 2; ++e) {
      lo[e] = nv;
      hi[e] = 0;
      for (int i = 0; i < nj; ++i) {
        flags[e * nj + i] = ii[e * (1 + nj) + 1 + i] != 0;
        if (i > 0 && flags[e * nj + i]) {
          lo[e] = std::min(lo[e], mdl.vidx(i));
          hi[e] = std::max(hi[e], mdl.vidx(i) + 1);
        }
      }
      if (hi[e] == 0) lo[e] = 0;
    }
  }
  // sum_k Jn[r, k] x[k] (row r of a (12, nv) hand-Jacobian level)
  double row_dot(const double* Jn, int r, const double* x) const {
    const int e = r / 6;
    double acc = 0.0;
    for (int k = lo[e]; k < hi[e]; ++k) acc += Jn[nv * r + k] * x[k];
    return acc;
  }
  // out[k] += w sum_r Jn[r, k] y[r]
  void add_transposed(const double* Jn, const double* y, double w, double* out) const {
    for (int r = 0; r < 12; ++r) {
      const int e = r / 6;
      const double yr = w * y[r];
      for (int k = lo[e]; k < hi[e]; ++k) out[k] += Jn[nv * r + k] * yr;
    }
  }
  int hand_joint(int e) const { return static_cast<int>(ii[e * (1 + nj)]); }
  double* s(int i, int n) { return S.data() + (4 * i + n) * 6; }
  double* vel(int i, int m) { return V.data() + (3 * i + m) * 6; }
  double* p_e(int e, int n) { return pe.data() + (4 * e + n) * 3; }
  double* J(int n) { return Js.data() + 12 * nv * n; }

  void kinematics(const double* q) {
    forward_kinematics(mdl, q, X.data(), oR.data(), op.data());
    spatial_axes(mdl, oR.data(), op.data(), 4, S.data());
    for (int e = 0; e < 2; ++e)
      frame_placement(oR.data(), op.data(), hand_joint(e), hands + H_N * e + H_FF, Rf.data() + 9 * e, pf.data() + 3 * e);
  }

  // Js[n] (12, nv) = n-th derivative of [J_a; J_b] from S[:, 0..n] and pe[:, 0..n]
  void jacobian_level(int n) {
    double* Jn = J(n);
    for (int e = 0; e < 2; ++e)
      for (int i = 1; i < nj; ++i) {
        const int k = mdl.vidx(i);
        if (!flags[e * nj + i]) continue;  // zero from the start
        double l[3] = {s(i, n)[0], s(i, n)[1], s(i, n)[2]};
        for (int m = 0; m <= n; ++m) {  // + sum_m C(n, m) S_ang^(m) x p_e^(n-m)
          double c[3];
          cross3(s(i, m) + 3, p_e(e, n - m), c);
          for (int r = 0; r < 3; ++r) l[r] += BINOM(n, m) * c[r];
        }
        for (int r = 0; r < 3; ++r) {
          Jn[nv * (6 * e + r) + k] = l[r];
          Jn[nv * (6 * e + 3 + r) + k] = s(i, n)[3 + r];
        }
      }
  }

  // With q .. q^(n) known: spatial velocities V[:, n-1], axes S[:, n], hand origins pe[:, n]
  void advance(const double* qs, int n) {
    const int m = n - 1;
    for (int i = 1; i < nj; ++i) {
      const int lam = mdl.parent(i), k = mdl.vidx(i);
      for (int c = 0; c < 6; ++c) {  // v_i^(m) = v_p^(m) + sum_j C(m, j) S_i^(j) q_i^(m+1-j)
        double acc = lam > 0 ? vel(lam, m)[c] : 0.0;
        for (int j = 0; j <= m; ++j) acc += BINOM(m, j) * s(i, j)[c] * qs[(m + 1 - j) * nv + k];
        vel(i, m)[c] = acc;
      }
      double* sn = s(i, n);
      for (int c = 0; c < 6; ++c) sn[c] = 0.0;
      if (lam > 0)
        for (int j = 0; j <= m; ++j) {  // S_i^(n) = sum_j C(m, j) v_p^(j) x S_i^(m-j)
          double c6[6];
          mcross(vel(lam, j), s(i, m - j), c6);
          for (int c = 0; c < 6; ++c) sn[c] += BINOM(m, j) * c6[c];
        }
    }
    for (int e = 0; e < 2; ++e) {  // p_e^(n) = v_j,lin^(m) + sum_j C(m, j) omega_j^(j) x p_e^(m-j)
      const int bj = hand_joint(e);
      double* out = p_e(e, n);
      for (int r = 0; r < 3; ++r) out[r] = vel(bj, m)[r];
      for (int j = 0; j <= m; ++j) {
        double c[3];
        cross3(vel(bj, j) + 3, p_e(e, m - j), c);
        for (int r = 0; r < 3; ++r) out[r] += BINOM(m, j) * c[r];
      }
    }
  }

  // drift_n (12) = d^n (J q')/dt^n - J q^(n+1) (eq. 13's drift), n >= 1, after advance(qs, n), from the world
  // velocities rather than the Jacobian's derivatives: hand e, fixed in body j at p_e, has J_e q' = [v_l + v_a x
  // p_e; v_a] with v = v_j, so with u = v^(n) - sum_k S_k q_k^(n+1) (the only terms of order n + 1)
  //   drift_e = [u_l + u_a x p_e + sum_{i=1..n} C(n, i) v_a^(n-i) x p_e^(i); u_a],
  //   u_i = u_p + sum_{j=1..n} C(n, j) S_i^(j) q_i^(n+1-j)   (down the tree, as v_i^(n)).
  void velocity_drift(const double* qs, int n, double* out) {
    for (int i = 1; i < nj; ++i) {
      const int lam = mdl.parent(i), k = mdl.vidx(i);
      double* u = PV.data() + 6 * i;
      const double* up = PV.data() + 6 * lam;  // row 0 (the universe) stays zero
      double w[4];
      for (int j = 1; j <= n; ++j) w[j] = BINOM(n, j) * qs[(n + 1 - j) * nv + k];
      for (int c = 0; c < 6; ++c) {
        double acc = up[c];
        for (int j = 1; j <= n; ++j) acc += w[j] * s(i, j)[c];
        u[c] = acc;
      }
    }
    for (int e = 0; e < 2; ++e) {
      const int bj = hand_joint(e);
      const double* u = PV.data() + 6 * bj;
      double l[3];
      cross3(u + 3, p_e(e, 0), l);
      for (int r = 0; r < 3; ++r) l[r] += u[r];
      for (int i = 1; i <= n; ++i) {
        double c[3];
        cross3(vel(bj, n - i) + 3, p_e(e, i), c);
        for (int r = 0; r < 3; ++r) l[r] += BINOM(n, i) * c[r];
      }
      for (int r = 0; r < 3; ++r) {
        out[6 * e + r] = l[r];
        out[6 * e + 3 + r] = u[3 + r];
      }
    }
  }

  // The world-origin wrench Y_e^(n) = [f^(n); tau^(n) + sum_{i=0..n} C(n, i) p_e^(i) x f^(n-i)] of each hand from
  // y^(n) = [f^(n); tau^(n)] (ys row n, both hands; J_e^T y = S^T Y), after advance(qs, n)
  void wrench_level(int n) {
    for (int e = 0; e < 2; ++e) {
      const double* y = ys.data() + 12 * n + 6 * e;
      double* Y = Ys + 6 * (4 * e + n);
      double m[3] = {y[3], y[4], y[5]};
      for (int i = 0; i <= n; ++i) {
        double c[3];
        cross3(p_e(e, i), ys.data() + 12 * (n - i) + 6 * e, c);
        for (int r = 0; r < 3; ++r) m[r] += BINOM(n, i) * c[r];
      }
      for (int r = 0; r < 3; ++r) {
        Y[r] = y[r];
        Y[3 + r] = m[r];
      }
    }
  }

  // tdrift_n += sum_{j=1..n} C(n, j) J^(j)T y^(n-j) = d^n (J^T y) - J^T y^(n), n >= 1, from the world axes: with
  // J_e^T y = S^T Y (wrench_level, levels 0..n-1 done),
  //   = sum_{j=1..n} C(n, j) S^(j)T Y^(n-j) + S^T [0; sum_{i=1..n} C(n, i) p_e^(i) x f^(n-i)]   (joints moving e).
  void wrench_drift(int n, double* out) {
    for (int e = 0; e < 2; ++e) {
      double Y0[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
      for (int i = 1; i <= n; ++i) {
        double c[3];
        cross3(p_e(e, i), ys.data() + 12 * (n - i) + 6 * e, c);
        for (int r = 0; r < 3; ++r) Y0[3 + r] += BINOM(n, i) * c[r];
      }
      double Yj[4][6];
      for (int c = 0; c < 6; ++c) Yj[0][c] = Y0[c];
      for (int j = 1; j <= n; ++j)
        for (int c = 0; c < 6; ++c) Yj[j][c] = BINOM(n, j) * Ys[6 * (4 * e + n - j) + c];
      for (int i = 1; i < nj; ++i) {
        if (!flags[e * nj + i]) continue;
        double acc = 0.0;
        for (int j = 0; j <= n; ++j) {
          const double* sj = s(i, j);
          acc += sj[0] * Yj[j][0] + sj[1] * Yj[j][1] + sj[2] * Yj[j][2] + sj[3] * Yj[j][3] + sj[4] * Yj[j][4] +
                 sj[5] * Yj[j][5];
        }
        out[mdl.vidx(i)] += acc;
      }
    }
  }

  // A = J J^T for J = Js[n] (12, nv)
  void gram(int n) {
    const double* Jn = J(n);
    for (int r = 0; r < 12; ++r)
      for (int c = 0; c <= r; ++c) {
        const int k0 = std::max(lo[r / 6], lo[c / 6]), k1 = std::min(hi[r / 6], hi[c / 6]);
        double acc = 0.0;
        for (int k = k0; k < k1; ++k) acc += Jn[nv * r + k] * Jn[nv * c + k];
        A[12 * r + c] = acc;
        A[12 * c + r] = acc;
      }
  }

  // sigma_min of each hand's Jacobian: sqrt(lambda_min(J_k J_k^T)) from A = J J^T
  void hand_sigmas(double* sig) {
    for (int e = 0; e < 2; ++e) {
      double B[36];
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) B[6 * r + c] = A[12 * (6 * e + r) + 6 * e + c];
      sig[e] = std::sqrt(std::max(min_eigenvalue(B, 6), 0.0));
    }
  }

  // The potential's gradient g(q) = h sg u^5 of joint k and its derivatives d^j g / dq^j (j = 0..3) into d:
  // with the limits lo < hi, h = (hi - lo) / 2, x = (q - (hi + lo) / 2) / h, u = (|x| - m)_+ / (1 - m) and
  // sg = sign(x), zero in the middle band |x| <= m, h at a limit; g = dphi/dq, phi = h^2 (1 - m) u^6 / 6, C^5
  // in q (q'''' needs C^4: z''' holds d^3 g / dq^3; one more keeps q'''' smooth where a joint leaves the band)
  static void limit_gradient(double q, double lo, double hi, double margin, double* d) {
    d[0] = d[1] = d[2] = d[3] = 0.0;
    const double h = 0.5 * (hi - lo), x = (q - 0.5 * (hi + lo)) / h, ax = std::abs(x);
    if (ax <= margin) return;
    const double w = 1.0 / ((1.0 - margin) * h), u = (ax - margin) / (1.0 - margin), sg = x < 0.0 ? -1.0 : 1.0;
    const double u2 = u * u, u3 = u2 * u;  // d^j/dq^j [sg u^5] = 5!/(5-j)! u^(5-j) sg^(j+1) w^j (du/dq = sg w)
    d[0] = h * sg * u3 * u2;
    d[1] = h * 5.0 * u2 * u2 * w;
    d[2] = h * sg * 20.0 * u3 * w * w;
    d[3] = h * 60.0 * u2 * w * w * w;
  }

  // The null-space term z_k = f_k(q_k) = -gain (g_k(q_k) - g_k(q0_k)) and its derivatives in q_k,
  // fz[j * nv + k] = d^j f_k / dq_k^j (j = 0..3), at q: the gradient of a separable potential that pushes each
  // joint back from its limits, less its value at q0 (z(q0) = 0: a task that starts at rest starts at rest;
  // a joint that starts off the middle band is held from moving further out).
  void nullspace_terms(const double* q, double gain, double margin) {
    std::fill(fz.begin(), fz.end(), 0.0);
    for (int k = 0; k < nv; ++k) {
      const double lo = qlim[k], hi = qlim[nv + k];
      if (!(std::isfinite(lo) && std::isfinite(hi) && hi > lo)) continue;
      double d[4], d0[4];
      limit_gradient(q[k], lo, hi, margin, d);
      limit_gradient(qlim[2 * nv + k], lo, hi, margin, d0);
      fz[k] = -gain * (d[0] - d0[0]);
      for (int j = 1; j < 4; ++j) fz[j * nv + k] = -gain * d[j];
    }
  }

  // z^(n) (nv) along q(t) from fz and qs[1..n] (Faa di Bruno): z' = f1 q', z'' = f2 q'^2 + f1 q'',
  // z''' = f3 q'^3 + 3 f2 q' q'' + f1 q'''
  void nullspace_level(int n, const double* qs) {
    for (int k = 0; k < nv; ++k) {
      const double f0 = fz[k], f1 = fz[nv + k], f2 = fz[2 * nv + k], f3 = fz[3 * nv + k];
      const double q1 = qs[nv + k];
      if (n == 0) zn[k] = f0;
      else if (n == 1) zn[k] = f1 * q1;
      else if (n == 2) zn[k] = f2 * q1 * q1 + f1 * qs[2 * nv + k];
      else zn[k] = f3 * q1 * q1 * q1 + 3.0 * f2 * q1 * qs[2 * nv + k] + f1 * qs[3 * nv + k];
    }
  }

  // Levels 0..3 into qs (5, nv) (qs[0] = q on entry; Js[0], S[:, 0], pe[:, 0] set; L = chol(J J^T)); with
  // gain > 0 and bounds, the exact levels carry the null-space term z (nullspace_terms)
  void series(bool exact, double* qs, double gain = 0.0, double margin = 0.5) {
    const bool null_term = exact && gain > 0.0 && qlim != nullptr;
    if (null_term) nullspace_terms(qs, gain, margin);
    for (int n = 0; n < 4; ++n) {
      std::fill(drift.begin(), drift.end(), 0.0);
      std::fill(tdrift.begin(), tdrift.end(), 0.0);
      if (n > 0) {
        advance(qs, n);
        velocity_drift(qs, n, drift.data());        // drift_n = d^n(J q')/dt^n - J q^(n+1)
        if (exact) wrench_drift(n, tdrift.data());  // d^n(J^T y) - J^T y^(n)
      }
      const double* J0 = J(0);
      if (null_term) {  // z^(n) joins the transposed drift: J (tdrift + z^(n)) leaves the rhs, both join q^(n+1)
        nullspace_level(n, qs);
        for (int k = 0; k < nv; ++k) tdrift[k] += zn[k];
      }
      for (int r = 0; r < 12; ++r) rhs[r] = b[12 * n + r] - drift[r] - row_dot(J0, r, tdrift.data());
      cholesky_solve(L.data(), 12, rhs.data(), ys.data() + 12 * n);
      if (exact && n < 3) wrench_level(n);
      double* next = qs + (n + 1) * nv;
      for (int k = 0; k < nv; ++k) next[k] = tdrift[k];
      add_transposed(J0, ys.data() + 12 * n, 1.0, next);
    }
  }

  // Hand pose errors log6(oMk^-1 oMk_des) (2, 6) and the worst norm; -1 if an angle is near pi.
  double closure(const double* Md, double* err) {
    double worst = 0.0;
    for (int e = 0; e < 2; ++e) {
      const double* R = Rf.data() + 9 * e;
      const double* p = pf.data() + 3 * e;
      const double* M = Md + 16 * e;
      double Rt[9], pt[3];
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) Rt[3 * r + c] = R[r] * M[c] + R[3 + r] * M[4 + c] + R[6 + r] * M[8 + c];
        pt[r] = R[r] * (M[3] - p[0]) + R[3 + r] * (M[7] - p[1]) + R[6 + r] * (M[11] - p[2]);
      }
      if (!log6(Rt, pt, err + 6 * e)) return -1.0;
      const double* v = err + 6 * e;
      worst = std::max({worst, std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]),
                        std::sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5])});
    }
    return worst;
  }
};

// b[n] = [V_a^(n); V_b^(n)] (K+1, 12) (eqs 9-13): V_k^(n) = V_c^(n) + [sum_j C(n, j) r_k^(j) x omega^(n-j); 0]
inline void hand_velocities(const double* oMc, const double* hands, const double* Vs, int K1, double* b) {
  const int K = K1 - 1;
  const double R[9] = {oMc[0], oMc[1], oMc[2], oMc[4], oMc[5], oMc[6], oMc[8], oMc[9], oMc[10]};
  double r_obj[6];
  for (int e = 0; e < 2; ++e)
    for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = hands[H_N * e + H_R + c];
  double* omegas = scratch<14>(3 * std::max(K, 1));
  double* r = scratch<15>(6 * (K + 1));
  for (int n = 0; n < K; ++n)
    for (int i = 0; i < 3; ++i) omegas[3 * n + i] = Vs[6 * n + 3 + i];
  lever_arm_series(R, r_obj, omegas, K, r);
  for (int e = 0; e < 2; ++e)
    for (int n = 0; n <= K; ++n) {
      double l[3] = {Vs[6 * n], Vs[6 * n + 1], Vs[6 * n + 2]};
      for (int j = 0; j <= n; ++j) {  // + sum_j C(n, j) S(r^(j)) omega^(n-j)
        double c[3];
        cross3(r + (e * (K + 1) + j) * 3, Vs + 6 * (n - j) + 3, c);
        for (int k = 0; k < 3; ++k) l[k] += BINOM(n, j) * c[k];
      }
      double* bn = b + 12 * n + 6 * e;
      for (int k = 0; k < 3; ++k) {
        bn[k] = l[k];
        bn[3 + k] = Vs[6 * n + 3 + k];
      }
    }
}

// The parameters of one IK sample (bound to Python as daejnea._kernels.IkParams)
struct IkParams {
  double h = 0.0;             // Taylor step from qs_prev [s] (0: none)
  bool project = true;        // Newton projection onto the closure
  bool levels = true;         // compute the derivative levels
  double target = 1e-11;      // Newton target [m, rad]
  double tol = 1e-10;         // required residual [m, rad]
  int max_newton = 12;        // Newton steps at most
  double threshold = 1e-3;    // sigma_min threshold
  bool paper = false;         // also the paper's levels into qp
  bool want_sigma = true;     // compute sigma_min (else only the threshold test)
  double limit_gain = 0.0;    // gain of the joint-limit null-space term [1/s] (0: the minimum-norm law)
  double limit_margin = 0.5;  // half-width of its flat middle band, a fraction of each joint's half range
};

// One sample: q (nv) in/out; qs, qp (5, nv); out = [sigma_min (2), closure error (2 x 6), residual, status, steps]
// (status: a Status as a float: OK, UNCONVERGED, SINGULAR or FALLBACK)
inline void ik_step(ClosedChain& cc, const double* oMc, const double* Vs, double* q, const double* qs_prev,
                    const IkParams& prm, double* qs, double* qp, double* out) {
  const int nv = cc.nv;
  double* sig = out;
  double* err = out + 2;
  double* info = out + 14;
  if (prm.h > 0.0)  // 4th-order Taylor step from the previous sample
    for (int k = 0; k < nv; ++k) {
      double acc = 0.0, hk = 1.0;
      for (int d = 0; d < 5; ++d) {
        acc += hk * qs_prev[d * nv + k];
        hk *= prm.h / (d + 1);
      }
      q[k] = acc;
    }
  double Md[32];  // desired hand poses oMk = oMc kMc^-1
  for (int e = 0; e < 2; ++e) {
    const double* C = cc.hands + H_N * e + H_CMK;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        Md[16 * e + 4 * r + c] = oMc[4 * r] * C[c] + oMc[4 * r + 1] * C[4 + c] + oMc[4 * r + 2] * C[8 + c] +
                                 oMc[4 * r + 3] * C[12 + c];
    Md[16 * e + 12] = Md[16 * e + 13] = Md[16 * e + 14] = 0.0;
    Md[16 * e + 15] = 1.0;
  }
  info[0] = 0.0;
  info[2] = 0.0;
  cc.kinematics(q);
  for (int c = 0; c < 24; ++c) cc.pe[c] = 0.0;
  if (prm.project) {
    int it = 0;
    while (true) {
      const double worst = cc.closure(Md, err);
      info[0] = worst;
      if (worst < 0.0) {
        info[1] = status_value(Status::FALLBACK);
        return;
      }
      if (worst <= prm.target || it == prm.max_newton) break;
      // Newton step with the LOCAL Jacobians (the errors are in the hand frames), into Js[1]
      for (int e = 0; e < 2; ++e)
        for (int r = 0; r < 3; ++r) cc.p_e(e, 0)[r] = cc.pf[3 * e + r];
      cc.jacobian_level(0);
      double* J0 = cc.J(0);
      double* J1 = cc.J(1);
      for (int e = 0; e < 2; ++e) {  // J_local = diag(R^T, R^T) J_lwa
        const double* R = cc.Rf.data() + 9 * e;
        for (int k = 0; k < nv; ++k)
          for (int h3 = 0; h3 < 2; ++h3) {
            const int o = 6 * e + 3 * h3;
            const double g0 = J0[nv * o + k], g1 = J0[nv * (o + 1) + k], g2 = J0[nv * (o + 2) + k];
            for (int r = 0; r < 3; ++r) J1[nv * (o + r) + k] = R[r] * g0 + R[3 + r] * g1 + R[6 + r] * g2;
          }
      }
      cc.gram(1);
      if (!cholesky(cc.A.data(), 12, cc.L.data())) {
        info[1] = status_value(Status::FALLBACK);
        return;
      }
      double y[12];
      cholesky_solve(cc.L.data(), 12, err, y);
      for (int k = 0; k < nv; ++k) {  // q <- q + J^T (J J^T)^-1 err
        double acc = 0.0;
        for (int r = 0; r < 12; ++r) acc += J1[nv * r + k] * y[r];
        q[k] += acc;
      }
      ++it;
      info[2] = it;
      cc.kinematics(q);
    }
    if (info[0] > prm.tol) {
      info[1] = status_value(Status::UNCONVERGED);
      return;
    }
  }
  if (!prm.levels) {
    info[1] = status_value(Status::OK);
    return;
  }
  for (int e = 0; e < 2; ++e)
    for (int r = 0; r < 3; ++r) cc.p_e(e, 0)[r] = cc.pf[3 * e + r];
  cc.jacobian_level(0);
  cc.gram(0);
  bool singular = false;
  const double thr = prm.threshold;
  if (prm.want_sigma) {
    cc.hand_sigmas(sig);
    singular = sig[0] < thr || sig[1] < thr;
  } else {  // only the threshold test: J_k J_k^T - thr^2 I positive definite
    sig[0] = sig[1] = std::nan("");
    for (int e = 0; e < 2 && !singular; ++e) {
      double B[36], LB[36];
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) B[6 * r + c] = cc.A[12 * (6 * e + r) + 6 * e + c] - (r == c ? thr * thr : 0.0);
      if (!cholesky(B, 6, LB)) singular = true;
    }
  }
  if (singular || !cholesky(cc.A.data(), 12, cc.L.data())) {
    if (!prm.want_sigma) cc.hand_sigmas(sig);  // the error names them
    info[1] = status_value(Status::SINGULAR);
    return;
  }
  hand_velocities(oMc, cc.hands, Vs, 4, cc.b.data());  // (4, 12): V_k .. V_k''' (eqs 9-13)
  for (int k = 0; k < nv; ++k) qs[k] = q[k];
  cc.series(true, qs, prm.limit_gain, prm.limit_margin);
  if (prm.paper) {
    for (int k = 0; k < nv; ++k) qp[k] = q[k];
    cc.series(false, qp);
  }
  info[1] = status_value(Status::OK);
}

}  // namespace dk
