// World-frame kinematics on the packed model: placements of every joint, spatial joint axes, the hand
// Jacobians and their time derivatives level by level, and the joint-space inertia matrix (CRBA).
//
// The spatial axis of joint i in world coordinates, S_i = [o_i x z_i; z_i] (revolute) or [z_i; 0]
// (prismatic), is fixed in the parent body p, so
//   S_i^(m+1) = sum_k C(m, k) v_p^(k) x S_i^(m-k),   v_i = v_p + S_i q_i'   (spatial velocities),
//   p_e' = v_j,lin + omega_j x p_e   (a hand origin, fixed in body j),
//   J_e column i = [S_i,lin + S_i,ang x p_e; S_i,ang]   (LOCAL_WORLD_ALIGNED, eq. 10).
#pragma once

#include <cmath>
#include <vector>

#include "spatial.hpp"

namespace dk {

// World placements oMi of every joint: rotations oR (nj, 9) row-major, origins op (nj, 3); X (nj, 12)
inline void forward_kinematics(const Model& mdl, const double* q, double* X, double* oR, double* op) {
  for (int c = 0; c < 9; ++c) oR[c] = (c % 4 == 0) ? 1.0 : 0.0;
  op[0] = op[1] = op[2] = 0.0;
  for (int i = 1; i < mdl.nj; ++i) {
    joint_transform(mdl, i, q[mdl.vidx(i)], X);
    const int lam = mdl.parent(i);
    const double* Rl = oR + 9 * lam;
    const double* Xi = X + 12 * i;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        oR[9 * i + 3 * r + c] = Rl[3 * r] * Xi[c] + Rl[3 * r + 1] * Xi[3 + c] + Rl[3 * r + 2] * Xi[6 + c];
      op[3 * i + r] = op[3 * lam + r] + (Rl[3 * r] * Xi[9] + Rl[3 * r + 1] * Xi[10] + Rl[3 * r + 2] * Xi[11]);
    }
  }
}

// A frame fixed in joint j: its placement ff (12: rotation row-major, translation) in the joint ->
// world rotation Rf (9) and origin pf (3)
inline void frame_placement(const double* oR, const double* op, int j, const double* ff, double* Rf, double* pf) {
  const double* Rj = oR + 9 * j;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) Rf[3 * r + c] = Rj[3 * r] * ff[c] + Rj[3 * r + 1] * ff[3 + c] + Rj[3 * r + 2] * ff[6 + c];
    pf[r] = op[3 * j + r] + (Rj[3 * r] * ff[9] + Rj[3 * r + 1] * ff[10] + Rj[3 * r + 2] * ff[11]);
  }
}

// S[i, 0] (stride 6 * levels per joint): joint i's spatial axis in world coordinates (moment about the base origin)
inline void spatial_axes(const Model& mdl, const double* oR, const double* op, int levels, double* S) {
  for (int i = 1; i < mdl.nj; ++i) {
    const double* a = mdl.row(i) + AX;
    const double* Ri = oR + 9 * i;
    const double z[3] = {Ri[0] * a[0] + Ri[1] * a[1] + Ri[2] * a[2], Ri[3] * a[0] + Ri[4] * a[1] + Ri[5] * a[2],
                         Ri[6] * a[0] + Ri[7] * a[1] + Ri[8] * a[2]};
    double* s = S + static_cast<std::size_t>(i) * levels * 6;
    if (mdl.revolute(i)) {
      cross3(op + 3 * i, z, s);
      s[3] = z[0];
      s[4] = z[1];
      s[5] = z[2];
    } else {
      s[0] = z[0];
      s[1] = z[1];
      s[2] = z[2];
      s[3] = s[4] = s[5] = 0.0;
    }
  }
}

// The joints supporting each of several frames: flags[e * nj + i] = 1 if joint i moves frame e.
// J (6 x nv, row-major) of a frame at origin pe (3), from the world axes S (level 0), LOCAL_WORLD_ALIGNED.
inline void frame_jacobian(const Model& mdl, const double* S, int levels, const unsigned char* flags,
                           const double* pe, double* J) {
  const int nv = mdl.nv;
  for (int i = 1; i < mdl.nj; ++i) {
    const int k = mdl.vidx(i);
    if (!flags[i]) {
      for (int r = 0; r < 6; ++r) J[nv * r + k] = 0.0;
      continue;
    }
    const double* s = S + static_cast<std::size_t>(i) * levels * 6;
    double c[3];
    cross3(s + 3, pe, c);
    for (int r = 0; r < 3; ++r) {
      J[nv * r + k] = s[r] + c[r];
      J[nv * (3 + r) + k] = s[3 + r];
    }
  }
}

// The joint-space inertia matrix M (nv x nv, row-major, with the armature) by the composite rigid body
// algorithm in world coordinates (RBDA 6.2): the composite inertia I^c_i of the bodies joint i supports,
// about the world origin in world axes, is the sum of their world inertias, so it needs no transform up
// the tree; then M[i, j] = S_j^T I^c_i S_i for j = i and every joint supporting it, with S the world
// joint axes (spatial_axes, level 0 every `levels` rows) from the placements oR, op (forward_kinematics).
inline void crba(const Model& mdl, const double* oR, const double* op, const double* S, int levels, double* M) {
  const int nj = mdl.nj, nv = mdl.nv;
  thread_local std::vector<double> work;
  work.resize(10 * static_cast<std::size_t>(nj));
  double* Ic = work.data();  // per joint [m, h (3) first moment, I (6) xx xy xz yy yz zz] about the origin
  for (int i = 1; i < nj; ++i) {
    const double* r = mdl.row(i);
    const double* R = oR + 9 * i;
    const double* p = op + 3 * i;
    const double m = r[MASS];
    const double* mc = r + MC;
    const double* io = r + IO;
    double* c = Ic + 10 * i;
    double Rh[3];  // R (m c): the first moment about the joint origin, world axes
    for (int a = 0; a < 3; ++a) Rh[a] = R[3 * a] * mc[0] + R[3 * a + 1] * mc[1] + R[3 * a + 2] * mc[2];
    const double Io[9] = {io[0], io[1], io[2], io[1], io[3], io[4], io[2], io[4], io[5]};
    double T[9];  // R I_o
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) T[3 * a + b] = R[3 * a] * Io[b] + R[3 * a + 1] * Io[3 + b] + R[3 * a + 2] * Io[6 + b];
    // I = R I_o R^T - [p]x [R h]x - [R h]x [p]x - m [p]x^2 (parallel axes from the joint origin p)
    // with [a]x [b]x + [b]x [a]x = a b^T + b a^T - 2 (a . b) 1 and [p]x^2 = p p^T - |p|^2 1
    const double pRh = p[0] * Rh[0] + p[1] * Rh[1] + p[2] * Rh[2], pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
    static constexpr int A[6] = {0, 0, 0, 1, 1, 2}, B[6] = {0, 1, 2, 1, 2, 2};
    for (int e = 0; e < 6; ++e) {
      const int a = A[e], b = B[e];
      const double rir = T[3 * a] * R[3 * b] + T[3 * a + 1] * R[3 * b + 1] + T[3 * a + 2] * R[3 * b + 2];
      const double eye = a == b ? 1.0 : 0.0;
      c[4 + e] = rir - (p[a] * Rh[b] + Rh[a] * p[b] - 2.0 * pRh * eye) - m * (p[a] * p[b] - pp * eye);
    }
    c[0] = m;
    for (int a = 0; a < 3; ++a) c[1 + a] = Rh[a] + m * p[a];
  }
  for (int c = 0; c < nv * nv; ++c) M[c] = 0.0;
  for (int i = nj - 1; i > 0; --i) {
    const int lam = mdl.parent(i);
    if (lam > 0)
      for (int e = 0; e < 10; ++e) Ic[10 * lam + e] += Ic[10 * i + e];
  }
  for (int i = 1; i < nj; ++i) {
    const double* s = S + static_cast<std::size_t>(i) * levels * 6;
    const double* c = Ic + 10 * i;
    double F[6];  // F = I^c_i S_i = [m s_l - h x s_a; h x s_l + I s_a]
    double hs[3], hl[3];
    cross3(c + 1, s + 3, hs);
    cross3(c + 1, s, hl);
    const double* I = c + 4;
    for (int a = 0; a < 3; ++a) F[a] = c[0] * s[a] - hs[a];
    F[3] = hl[0] + I[0] * s[3] + I[1] * s[4] + I[2] * s[5];
    F[4] = hl[1] + I[1] * s[3] + I[3] * s[4] + I[4] * s[5];
    F[5] = hl[2] + I[2] * s[3] + I[4] * s[4] + I[5] * s[5];
    const int ki = mdl.vidx(i);
    M[nv * ki + ki] = s[0] * F[0] + s[1] * F[1] + s[2] * F[2] + s[3] * F[3] + s[4] * F[4] + s[5] * F[5] + mdl.row(i)[ARM];
    for (int j = mdl.parent(i); j > 0; j = mdl.parent(j)) {
      const double* sj = S + static_cast<std::size_t>(j) * levels * 6;
      const int kj = mdl.vidx(j);
      const double mij = sj[0] * F[0] + sj[1] * F[1] + sj[2] * F[2] + sj[3] * F[3] + sj[4] * F[4] + sj[5] * F[5];
      M[nv * ki + kj] = mij;
      M[nv * kj + ki] = mij;
    }
  }
}

}  // namespace dk

namespace dk {

// The joint-space inertia matrix factored along the tree (RBDA 6.5, the LTL factorization): M = L^T L with L
// lower triangular and nonzero only at (i, j) for j = i or j an ancestor of i, so that the factor has no
// fill-in: two arms on a common base (a block-diagonal M) cost two small factors, a chain one dense factor.
// lam[k] is the velocity index of the parent of the joint of velocity index k (-1 at a root); where the
// velocity indices do not follow the tree (a parent after its child) lam is the chain k - 1 (a dense factor).
struct TreeFactor {
  int nv = 0;
  std::vector<int> lam;
  std::vector<double> L;  // (nv, nv) row-major; only the tree's entries are read
  explicit TreeFactor(const Model& m) : nv(m.nv), lam(m.nv, -1), L(static_cast<std::size_t>(m.nv) * m.nv, 0.0) {
    std::vector<int> seen(nv, 0);
    bool tree = true;
    for (int i = 1; i < m.nj; ++i) {
      const int k = m.vidx(i), p = m.parent(i);
      if (k < 0 || k >= nv || seen[k]++) { tree = false; break; }
      lam[k] = p > 0 ? m.vidx(p) : -1;
      if (lam[k] >= k) tree = false;
    }
    if (!tree)
      for (int k = 0; k < nv; ++k) lam[k] = k - 1;
  }
  // L from M (its lower triangle, row-major); false if M is not positive definite (or not finite)
  bool factor(const double* M) {
    for (int k = 0; k < nv; ++k) {
      double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      Lk[k] = M[nv * k + k];
      for (int i = lam[k]; i >= 0; i = lam[i]) Lk[i] = M[nv * k + i];
    }
    for (int k = nv - 1; k >= 0; --k) {
      double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      if (!(Lk[k] > 0.0) || !std::isfinite(Lk[k])) return false;
      const double a = std::sqrt(Lk[k]);
      Lk[k] = a;
      for (int i = lam[k]; i >= 0; i = lam[i]) Lk[i] /= a;
      for (int i = lam[k]; i >= 0; i = lam[i]) {
        double* Li = L.data() + static_cast<std::size_t>(nv) * i;
        const double lki = Lk[i];
        for (int j = i; j >= 0; j = lam[j]) Li[j] -= lki * Lk[j];
      }
    }
    return true;
  }
  // x = L^-T x (from the tips to the roots)
  void solve_lt(double* x) const {
    for (int k = nv - 1; k >= 0; --k) {
      const double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      const double xk = x[k] / Lk[k];
      x[k] = xk;
      for (int i = lam[k]; i >= 0; i = lam[i]) x[i] -= Lk[i] * xk;
    }
  }
  // x = L^-1 x (from the roots to the tips)
  void solve_l(double* x) const {
    for (int k = 0; k < nv; ++k) {
      const double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      double acc = x[k];
      for (int i = lam[k]; i >= 0; i = lam[i]) acc -= Lk[i] * x[i];
      x[k] = acc / Lk[k];
    }
  }
  // x = M^-1 x = L^-1 L^-T x
  void solve(double* x) const {
    solve_lt(x);
    solve_l(x);
  }
};

}  // namespace dk
