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

// The world inertia of each body (RBDA 6.2): Iw[10 i ..] = [m, h (3) first moment, I (6) xx xy xz yy yz zz], about
// the world origin in world axes, from the placements oR, op (forward_kinematics).
inline void world_inertias(const Model& mdl, const double* oR, const double* op, double* Iw) {
  for (int i = 1; i < mdl.nj; ++i) {
    const double* r = mdl.row(i);
    const double* R = oR + 9 * i;
    const double* p = op + 3 * i;
    const double m = r[MASS];
    const double* mc = r + MC;
    const double* io = r + IO;
    double* c = Iw + 10 * i;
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
}

// f = I u for a world inertia c = [m, h, I] (world_inertias): [m u_l - h x u_a; h x u_l + I u_a]
inline void world_inertia_times(const double* c, const double* u, double* out) {
  double hs[3], hl[3];
  cross3(c + 1, u + 3, hs);
  cross3(c + 1, u, hl);
  const double* I = c + 4;
  const double o0 = c[0] * u[0] - hs[0], o1 = c[0] * u[1] - hs[1], o2 = c[0] * u[2] - hs[2];
  const double o3 = hl[0] + I[0] * u[3] + I[1] * u[4] + I[2] * u[5];
  const double o4 = hl[1] + I[1] * u[3] + I[3] * u[4] + I[4] * u[5];
  const double o5 = hl[2] + I[2] * u[3] + I[4] * u[4] + I[5] * u[5];
  out[0] = o0; out[1] = o1; out[2] = o2; out[3] = o3; out[4] = o4; out[5] = o5;
}

// The joint-space inertia matrix M (nv x nv, row-major, with the armature) by the composite rigid body
// algorithm in world coordinates (RBDA 6.2): the composite inertia I^c_i of the bodies joint i supports,
// about the world origin in world axes, is the sum of their world inertias (world_inertias), so it needs no
// transform up the tree; then M[i, j] = S_j^T I^c_i S_i for j = i and every joint supporting it, with S the
// world joint axes (spatial_axes, level 0 every `levels` rows). Iw (nj, 10) is summed into the composite
// inertias in place.
inline void crba_world(const Model& mdl, double* Iw, const double* S, int levels, double* M) {
  const int nj = mdl.nj, nv = mdl.nv;
  double* Ic = Iw;
  for (int c = 0; c < nv * nv; ++c) M[c] = 0.0;
  for (int i = nj - 1; i > 0; --i) {
    const int lam = mdl.parent(i);
    if (lam > 0)
      for (int e = 0; e < 10; ++e) Ic[10 * lam + e] += Ic[10 * i + e];
  }
  for (int i = 1; i < nj; ++i) {
    const double* s = S + static_cast<std::size_t>(i) * levels * 6;
    double F[6];  // F = I^c_i S_i = [m s_l - h x s_a; h x s_l + I s_a]
    world_inertia_times(Ic + 10 * i, s, F);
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

// M by crba_world from the placements oR, op and the world axes S (see there)
inline void crba(const Model& mdl, const double* oR, const double* op, const double* S, int levels, double* M) {
  thread_local std::vector<double> work;
  work.resize(10 * static_cast<std::size_t>(mdl.nj));
  world_inertias(mdl, oR, op, work.data());
  crba_world(mdl, work.data(), S, levels, M);
}

// The bias h = n(q, q') + g(q) (nv) of the rigid dynamics, RNEA(q, q', 0), in world coordinates (RBDA 5.3 in
// the world frame): a_i = a_p + S_i' q_i' (a_0 = -g), f_i = I_i a_i + v_i x* (I_i v_i), summed down the tree,
// h_i = S_i^T f_i. From the world inertias Iw (world_inertias), the world axes S (level 0 and its rate
// S_i' = v_p x S_i at level 1, stride s_stride per joint), the world spatial velocities V (level 0, stride
// v_stride per joint: v_i = v_p + S_i q_i') and q' (nv). work: 12 nj.
inline void world_bias(const Model& mdl, const double* Iw, const double* S, int s_stride, const double* V, int v_stride,
                       const double* dq, double* h, double* work) {
  const int nj = mdl.nj;
  double* acc = work;       // (nj, 6) a_i
  double* f = work + 6 * nj;  // (nj, 6) f_i, then the subtree's sum
  for (int c = 0; c < 6; ++c) acc[c] = mdl.row(0)[c];  // a_0 = -g
  for (int i = 1; i < nj; ++i) {
    const int lam = mdl.parent(i);
    const double* s1 = S + static_cast<std::size_t>(i) * s_stride + 6;
    const double* v = V + static_cast<std::size_t>(i) * v_stride;
    const double w = dq[mdl.vidx(i)];
    double* a = acc + 6 * i;
    for (int c = 0; c < 6; ++c) a[c] = acc[6 * lam + c] + s1[c] * w;
    double Ia[6], Iv[6], vf[6];
    world_inertia_times(Iw + 10 * i, a, Ia);
    world_inertia_times(Iw + 10 * i, v, Iv);
    fcross(v, Iv, vf);
    for (int c = 0; c < 6; ++c) f[6 * i + c] = Ia[c] + vf[c];
  }
  for (int i = nj - 1; i > 0; --i) {
    const double* s = S + static_cast<std::size_t>(i) * s_stride;
    const double* fi = f + 6 * i;
    h[mdl.vidx(i)] = s[0] * fi[0] + s[1] * fi[1] + s[2] * fi[2] + s[3] * fi[3] + s[4] * fi[4] + s[5] * fi[5];
    const int lam = mdl.parent(i);
    if (lam > 0)
      for (int c = 0; c < 6; ++c) f[6 * lam + c] += fi[c];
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
    follows_tree = tree;
  }
  bool follows_tree = true;  // lam is the tree's (else the chain k - 1)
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
  void solve_lt(double* x) const { solve_lt(x, 0, nv); }
  // x = L^-T x for an x that is zero outside the velocity indices [lo, hi), which hold every ancestor of its
  // nonzero entries in the tree (the joints moving one hand): the entries outside stay zero and are skipped
  // (all of them are solved where lam is the chain)
  void solve_lt(double* x, int lo, int hi) const {
    if (!follows_tree) lo = 0, hi = nv;
    for (int k = hi - 1; k >= lo; --k) {
      const double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      const double xk = x[k] / Lk[k];
      x[k] = xk;
      for (int i = lam[k]; i >= 0; i = lam[i]) x[i] -= Lk[i] * xk;
    }
  }
  // X = L^-T X for X (nv, C) row-major: C right-hand sides at once
  template <int C>
  void solve_lt(double* X) const {
    for (int k = nv - 1; k >= 0; --k) {
      const double* Lk = L.data() + static_cast<std::size_t>(nv) * k;
      double* xk = X + C * k;
      const double d = Lk[k];
      for (int c = 0; c < C; ++c) xk[c] /= d;
      for (int i = lam[k]; i >= 0; i = lam[i]) {
        const double l = Lk[i];
        double* xi = X + C * i;
        for (int c = 0; c < C; ++c) xi[c] -= l * xk[c];
      }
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
