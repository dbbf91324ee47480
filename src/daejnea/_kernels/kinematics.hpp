// World-frame kinematics on the packed model: placements of every joint, spatial joint axes, the hand
// Jacobians and their time derivatives level by level, and the joint-space inertia matrix (CRBA).
//
// The spatial axis of joint i in world coordinates, S_i = [o_i x z_i; z_i] (revolute) or [z_i; 0]
// (prismatic), is fixed in the parent body p, so
//   S_i^(m+1) = sum_k C(m, k) v_p^(k) x S_i^(m-k),   v_i = v_p + S_i q_i'   (spatial velocities),
//   p_e' = v_j,lin + omega_j x p_e   (a hand origin, fixed in body j),
//   J_e column i = [S_i,lin + S_i,ang x p_e; S_i,ang]   (LOCAL_WORLD_ALIGNED, eq. 10).
#pragma once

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
// algorithm in body coordinates: I^c_i = I_i + sum_children X^T I^c X; M[i, j] = S_i^T X_{j<-i}^T I^c_i S_i ...
inline void crba(const Model& mdl, const double* X, double* M) {
  const int nj = mdl.nj, nv = mdl.nv;
  // composite inertias as 6x6 matrices, body coordinates
  std::vector<double> Ic(36 * static_cast<std::size_t>(nj), 0.0);
  for (int i = 1; i < nj; ++i) {
    const double* r = mdl.row(i);
    double* I = Ic.data() + 36 * i;
    const double m = r[MASS];
    const double* mc = r + MC;
    const double* io = r + IO;
    // [[m 1, -[mc]x], [[mc]x, I_o]]
    I[0] = I[7] = I[14] = m;
    const double S[9] = {0, -mc[2], mc[1], mc[2], 0, -mc[0], -mc[1], mc[0], 0};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        I[6 * a + 3 + b] = -S[3 * a + b];
        I[6 * (3 + a) + b] = S[3 * a + b];
      }
    const double Io[9] = {io[0], io[1], io[2], io[1], io[3], io[4], io[2], io[4], io[5]};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) I[6 * (3 + a) + 3 + b] = Io[3 * a + b];
  }
  // Ic_lam += X_i^T Ic_i X_i with X_i the motion transform parent -> body i
  auto motion_matrix = [&](int i, double* Xm) {  // 6x6 of u -> X_i u (see to_child)
    const double* Xi = X + 12 * i;
    const double Rt[9] = {Xi[0], Xi[3], Xi[6], Xi[1], Xi[4], Xi[7], Xi[2], Xi[5], Xi[8]};  // R^T
    const double p[3] = {Xi[9], Xi[10], Xi[11]};
    const double P[9] = {0, -p[2], p[1], p[2], 0, -p[0], -p[1], p[0], 0};
    for (int c = 0; c < 36; ++c) Xm[c] = 0.0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        Xm[6 * a + b] = Rt[3 * a + b];
        Xm[6 * (3 + a) + 3 + b] = Rt[3 * a + b];
        double acc = 0.0;  // -R^T [p]x
        for (int c = 0; c < 3; ++c) acc -= Rt[3 * a + c] * P[3 * c + b];
        Xm[6 * a + 3 + b] = acc;
      }
  };
  std::vector<double> Xm(36 * static_cast<std::size_t>(nj));
  for (int i = 1; i < nj; ++i) motion_matrix(i, Xm.data() + 36 * i);
  for (int i = nj - 1; i > 0; --i) {
    const int lam = mdl.parent(i);
    if (lam == 0) continue;
    const double* A = Xm.data() + 36 * i;
    const double* I = Ic.data() + 36 * i;
    double T[36];
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 6; ++c) acc += I[6 * a + c] * A[6 * c + b];
        T[6 * a + b] = acc;
      }
    double* L = Ic.data() + 36 * lam;
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 6; ++c) acc += A[6 * c + a] * T[6 * c + b];
        L[6 * a + b] += acc;
      }
  }
  for (int c = 0; c < nv * nv; ++c) M[c] = 0.0;
  for (int i = 1; i < nj; ++i) {
    const double* s = mdl.row(i) + SB;
    const double* I = Ic.data() + 36 * i;
    double F[6];  // F = Ic_i S_i, carried up the tree
    for (int a = 0; a < 6; ++a) {
      double acc = 0.0;
      for (int b = 0; b < 6; ++b) acc += I[6 * a + b] * s[b];
      F[a] = acc;
    }
    const int ki = mdl.vidx(i);
    M[nv * ki + ki] = s[0] * F[0] + s[1] * F[1] + s[2] * F[2] + s[3] * F[3] + s[4] * F[4] + s[5] * F[5] + mdl.row(i)[ARM];
    int j = i;
    while (mdl.parent(j) > 0) {
      const double* A = Xm.data() + 36 * j;  // F <- X_j^T F (to the parent's coordinates)
      double G[6];
      for (int a = 0; a < 6; ++a) {
        double acc = 0.0;
        for (int b = 0; b < 6; ++b) acc += A[6 * b + a] * F[b];
        G[a] = acc;
      }
      for (int a = 0; a < 6; ++a) F[a] = G[a];
      j = mdl.parent(j);
      const double* sj = mdl.row(j) + SB;
      const int kj = mdl.vidx(j);
      const double mij = sj[0] * F[0] + sj[1] * F[1] + sj[2] * F[2] + sj[3] * F[3] + sj[4] * F[4] + sj[5] * F[5];
      M[nv * ki + kj] = mij;
      M[nv * kj + ki] = mij;
    }
  }
}

}  // namespace dk
