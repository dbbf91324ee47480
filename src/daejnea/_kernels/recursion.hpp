// The arbitrary-order recursive Newton-Euler algorithm (the paper's eqs (15)-(22), (28)-(41)), once.
//
// Body coordinates, 6-vectors linear then angular. X_i is the motion transform from parent to body i,
// S_i the joint axis in the body and Sp_i = X_i^-1 S_i in the parent (constant). The derivatives come
// from X_i' = -(S_i q_i') x X_i:
//   (X u)' = X (u' - q' Sp x u)       (parent to child, a motion series)
//   (X^T f)' = X^T (f' + q' S x* f)   (child to parent, a force series)
// and the Leibniz rule for the products (v x* I v, q' Sp x v). See daejnea/dynamics/recursion.py.
#pragma once

#include <vector>

#include "spatial.hpp"

namespace dk {

// out[i, n] (row stride 6) = X_i T[m]: a motion in parent coordinates to body coordinates
inline void to_child(const double* X, int i, const double* Tm, double* out) {
  const double* Xi = X + 12 * i;
  const double w0 = Tm[3], w1 = Tm[4], w2 = Tm[5];
  double c[3];
  const double w[3] = {w0, w1, w2};
  cross3(Xi + 9, w, c);
  const double l0 = Tm[0] - c[0], l1 = Tm[1] - c[1], l2 = Tm[2] - c[2];
  for (int r = 0; r < 3; ++r) {
    out[r] = Xi[r] * l0 + Xi[3 + r] * l1 + Xi[6 + r] * l2;
    out[3 + r] = Xi[r] * w0 + Xi[3 + r] * w1 + Xi[6 + r] * w2;
  }
}

// fl += X_i^T fi: a force in body coordinates to parent coordinates (accumulated)
inline void to_parent_force(const double* X, int i, const double* fi, double* fl) {
  const double* Xi = X + 12 * i;
  const double g0 = fi[0], g1 = fi[1], g2 = fi[2], h0 = fi[3], h1 = fi[4], h2 = fi[5];
  const double l[3] = {Xi[0] * g0 + Xi[1] * g1 + Xi[2] * g2, Xi[3] * g0 + Xi[4] * g1 + Xi[5] * g2,
                       Xi[6] * g0 + Xi[7] * g1 + Xi[8] * g2};
  double c[3];
  cross3(Xi + 9, l, c);
  fl[0] += l[0];
  fl[1] += l[1];
  fl[2] += l[2];
  fl[3] += Xi[0] * h0 + Xi[1] * h1 + Xi[2] * h2 + c[0];
  fl[4] += Xi[3] * h0 + Xi[4] * h1 + Xi[5] * h2 + c[1];
  fl[5] += Xi[6] * h0 + Xi[7] * h1 + Xi[8] * h2 + c[2];
}

// The workspace of one recursion: v, a, f (nj, nr, 6), X (nj, 12), Rw (nj, 9), T, W (nr, 6), Z (2, nr, nr, 3),
// in one per-thread buffer (a recursion never runs inside another on the same thread). Nothing is
// initialised: every entry is written before it is read.
struct Recursion {
  const Model& mdl;
  int nr;  // rows of the series: K + 1
  double *v, *a, *f, *X, *Rw, *T, *W, *Z;
  Recursion(const Model& m, int rows) : mdl(m), nr(rows) {
    const std::size_t n3 = static_cast<std::size_t>(m.nj) * rows * 6;
    thread_local std::vector<double> buf;
    const std::size_t need = 3 * n3 + 21 * static_cast<std::size_t>(m.nj) + 12 * rows + 6 * rows * rows;
    if (buf.size() < need) buf.resize(need);
    v = buf.data();
    a = v + n3;
    f = a + n3;
    X = f + n3;
    Rw = X + 12 * m.nj;
    T = Rw + 9 * m.nj;
    W = T + 6 * rows;
    Z = W + 6 * rows;
  }
  double* V(int i, int n) { return v + (static_cast<std::size_t>(i) * nr + n) * 6; }
  double* A(int i, int n) { return a + (static_cast<std::size_t>(i) * nr + n) * 6; }
  double* F(int i, int n) { return f + (static_cast<std::size_t>(i) * nr + n) * 6; }

  // out[i, n] = X_i (D^n T)(t0), D u = u' - q' Sp x u (eqs 15-18, 28-33); T (>= K+1 rows) is overwritten;
  // qd[j] = q_k^(1+j) (stride nv); out is the series of body i (rows of 6)
  template <int KC>
  void transport_in(int i, const double* qd, int nv, int Krt, double* out) {
    const int K = KC >= 0 ? KC : Krt;
    const double* sp = mdl.row(i) + SPA;
    double* Tm = T;
    double* Wm = W;
    to_child(X, i, Tm, out);
    for (int n = 1; n <= K; ++n) {
      const int m_max = K - n;
      for (int j = 0; j <= m_max; ++j) mcross(sp, Tm + 6 * j, Wm + 6 * j);
      for (int m = 0; m <= m_max; ++m) {  // ascending m: T[m] is read only by rows >= m, via W
        double cq[MAXB];
        for (int j = 0; j <= m; ++j) cq[j] = BINOM(m, j) * qd[j * nv];
        for (int c = 0; c < 6; ++c) {
          double acc = Tm[6 * (m + 1) + c];
          for (int j = 0; j <= m; ++j) acc -= cq[j] * Wm[6 * (m - j) + c];
          Tm[6 * m + c] = acc;
        }
      }
      to_child(X, i, Tm, out + 6 * n);
    }
  }

  // F(lam, n) += X_i^T (D^n f_i)(t0), D f = f' + q' S x* f (eqs 21-22, 38-41); f_i is overwritten
  template <int KC>
  void transport_out(int i, int lam, const double* qd, int nv, int Krt) {
    const int K = KC >= 0 ? KC : Krt;
    const double* s = mdl.row(i) + SB;
    double* Wm = W;
    double* fi = F(i, 0);
    to_parent_force(X, i, fi, F(lam, 0));
    for (int n = 1; n <= K; ++n) {
      const int m_max = K - n;
      for (int j = 0; j <= m_max; ++j) fcross(s, fi + 6 * j, Wm + 6 * j);
      for (int m = 0; m <= m_max; ++m) {
        double cq[MAXB];
        for (int j = 0; j <= m; ++j) cq[j] = BINOM(m, j) * qd[j * nv];
        for (int c = 0; c < 6; ++c) {
          double acc = fi[6 * (m + 1) + c];
          for (int j = 0; j <= m; ++j) acc += cq[j] * Wm[6 * (m - j) + c];
          fi[6 * m + c] = acc;
        }
      }
      to_parent_force(X, i, fi, F(lam, n));
    }
  }

  // Forward pass over `joints` (topological order; every joint if joints is null): X, v^(0..K), a^(0..K) if
  // with_acc (a_0 = -g), base rotations Rw if with_rw. qs (rows, nv): q, q', ... Xq: the joint transforms at
  // q[0] if the caller has them (forward_kinematics), else null. Rq: the joints' world
  // rotations at q[0] (forward_kinematics' oR, the same products), else null.
  template <int KC>
  void forward(const int64_t* joints, int njoints, const double* qs, int Krt, bool with_acc, bool with_rw,
               const double* Xq = nullptr, const double* Rq = nullptr) {
    const int K = KC >= 0 ? KC : Krt;
    const int nv = mdl.nv;
    for (int c = 0; c < 9; ++c) Rw[c] = (c % 4 == 0) ? 1.0 : 0.0;
    for (int c = 0; c < 12; ++c) X[c] = 0.0;  // the universe's row, never a transform
    for (int m = 0; m <= K; ++m)
      for (int c = 0; c < 6; ++c) {
        V(0, m)[c] = 0.0;
        A(0, m)[c] = 0.0;
      }
    if (with_acc && K >= 0)
      for (int c = 0; c < 6; ++c) A(0, 0)[c] = mdl.row(0)[c];  // a_0 = -g
    const bool every = joints == nullptr;
    const int stop = every ? mdl.nj : njoints;
    for (int idx = every ? 1 : 0; idx < stop; ++idx) {
      const int i = every ? idx : static_cast<int>(joints[idx]);
      const int lam = mdl.parent(i);
      const int k = mdl.vidx(i);
      if (Xq)
        std::copy(Xq + 12 * i, Xq + 12 * i + 12, X + 12 * i);
      else
        joint_transform(mdl, i, qs[k], X);
      if (with_rw && Rq) {
        std::copy(Rq + 9 * i, Rq + 9 * i + 9, Rw + 9 * i);
      } else if (with_rw) {
        const double* Rl = Rw + 9 * lam;
        const double* Xi = X + 12 * i;
        double* Ri = Rw + 9 * i;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c)
            Ri[3 * r + c] = Rl[3 * r] * Xi[c] + Rl[3 * r + 1] * Xi[3 + c] + Rl[3 * r + 2] * Xi[6 + c];
      }
      if (K < 0) continue;
      const double* sp = mdl.row(i) + SPA;
      double* Tm = T;
      for (int m = 0; m <= K; ++m) {  // u = v_p + Sp q'  (eq. 15)
        const double dq = qs[(1 + m) * nv + k];
        const double* vp = V(lam, m);
        for (int c = 0; c < 6; ++c) Tm[6 * m + c] = vp[c] + sp[c] * dq;
      }
      if (K == 0)
        to_child(X, i, Tm, V(i, 0));
      else
        transport_in<KC>(i, qs + nv + k, nv, K, V(i, 0));
      if (with_acc) {  // w = a_p + Sp q'' - q' Sp x v_p  (eqs 16-17)
        double* Wm = W;
        for (int m = 0; m <= K; ++m) mcross(sp, V(lam, m), Wm + 6 * m);
        for (int m = 0; m <= K; ++m) {
          const double ddq = qs[(m + 2) * nv + k];
          const double* ap = A(lam, m);
          double u[6];
          for (int c = 0; c < 6; ++c) u[c] = ap[c] + sp[c] * ddq;
          for (int j = 0; j <= m; ++j) {  // Leibniz: (q' Sp x v_p)^(m)
            const double w = BINOM(m, j) * qs[(1 + j) * nv + k];
            for (int c = 0; c < 6; ++c) u[c] -= w * Wm[6 * (m - j) + c];
          }
          for (int c = 0; c < 6; ++c) Tm[6 * m + c] = u[c];
        }
        if (K == 0)
          to_child(X, i, Tm, A(i, 0));
        else
          transport_in<KC>(i, qs + nv + k, nv, K, A(i, 0));
      }
    }
  }
};

// The RNEA and its derivatives (see rnea below). KC >= 0: K known at compile time (the loops over derivative orders unroll); KC = -1: any K.
template <int KC>
inline bool rnea_k(const Model& mdl, const double* qs, int rows, const double* wf, int nw, int Krt, double* tau,
                   const double* Xq, const double* Rq) {
  const int K = KC >= 0 ? KC : Krt;
  const int nv = mdl.nv, nj = mdl.nj, nr = K + 1;
  const bool massless = rows == nr;
  if (!all_finite(qs, static_cast<std::size_t>(rows) * nv) ||
      !all_finite(wf, static_cast<std::size_t>(nw) * (K + 2) * 6))
    return false;
  Recursion rc(mdl, nr);
  if (massless)  // the massless recursion needs omega up to order K-1 only
    rc.forward<-1>(nullptr, 0, qs, K - 1, false, nw > 0, Xq, Rq);
  else
    rc.forward<KC>(nullptr, 0, qs, K, true, nw > 0, Xq, Rq);
  if (massless) {
    std::fill(rc.f, rc.f + static_cast<std::size_t>(nj) * nr * 6, 0.0);
  } else {
    for (int m = 0; m < nr; ++m)
      for (int c = 0; c < 6; ++c) rc.F(0, m)[c] = 0.0;  // the universe collects nothing
    double* Tm = rc.T;
    for (int i = 1; i < nj; ++i) {  // body forces, eqs (19)-(20) and (34)-(37)
      const double* r = mdl.row(i);
      for (int m = 0; m < nr; ++m) {  // f = I a, T = h = I v
        inertia_times(r, rc.A(i, m), rc.F(i, m));
        inertia_times(r, rc.V(i, m), Tm + 6 * m);
      }
      for (int n = 0; n < nr; ++n) {  // + sum_j C(n, j) v^(j) x* h^(n-j)
        double* fn = rc.F(i, n);
        for (int j = 0; j <= n; ++j) {
          const double w = BINOM(n, j);
          double c[6];
          fcross(rc.V(i, j), Tm + 6 * (n - j), c);
          for (int e = 0; e < 6; ++e) fn[e] += w * c[e];
        }
      }
    }
  }
  if (nw > 0) {
    // external wrenches: base-axes wrench at a frame origin -> body coordinates.
    // (R^T y)' = R^T y' - omega x (R^T y), omega in body axes: with Z[m, n] = d^n (R^T y^(m)),
    // Z[m, n+1] = Z[m+1, n] - sum_j C(n, j) omega^(j) x Z[m, n-j].
    double* Z = rc.Z;
    auto z = [&](int m, int n) { return Z + 3 * (m * nr + n); };
    for (int e = 0; e < nw; ++e) {
      const double* we = wf + static_cast<std::size_t>(e) * (K + 2) * 6;
      const int i = static_cast<int>(we[3]);
      const double p[3] = {we[0], we[1], we[2]};
      const double* Ri = rc.Rw + 9 * i;
      for (int half = 0; half < 2; ++half) {  // force, then moment
        const int o = 3 * half;
        for (int m = 0; m < nr; ++m) {
          const double* y = we + 6 * (1 + m) + o;
          for (int r = 0; r < 3; ++r) z(m, 0)[r] = Ri[r] * y[0] + Ri[3 + r] * y[1] + Ri[6 + r] * y[2];
        }
        for (int n = 0; n < K; ++n)
          for (int m = 0; m < K - n; ++m) {
            double acc[3] = {z(m + 1, n)[0], z(m + 1, n)[1], z(m + 1, n)[2]};
            for (int j = 0; j <= n; ++j) {
              const double w = BINOM(n, j);
              double c[3];
              cross3(rc.V(i, j) + 3, z(m, n - j), c);
              for (int r = 0; r < 3; ++r) acc[r] -= w * c[r];
            }
            for (int r = 0; r < 3; ++r) z(m, n + 1)[r] = acc[r];
          }
        for (int n = 0; n < nr; ++n) {  // f_i -= [lin; ang + p x lin]
          const double* zz = z(0, n);
          double* fn = rc.F(i, n);
          if (half == 0) {
            double c[3];
            cross3(p, zz, c);
            for (int r = 0; r < 3; ++r) {
              fn[r] -= zz[r];
              fn[3 + r] -= c[r];
            }
          } else {
            for (int r = 0; r < 3; ++r) fn[3 + r] -= zz[r];
          }
        }
      }
    }
  }
  const double sign = massless ? -1.0 : 1.0;
  for (int i = nj - 1; i > 0; --i) {  // backward, eqs (21)-(23)
    const int k = mdl.vidx(i);
    const double arm = massless ? 0.0 : mdl.row(i)[ARM];
    const double* s = mdl.row(i) + SB;
    for (int n = 0; n < nr; ++n) {
      const double* fn = rc.F(i, n);
      double acc = s[0] * fn[0] + s[1] * fn[1] + s[2] * fn[2] + s[3] * fn[3] + s[4] * fn[4] + s[5] * fn[5];
      if (!massless) acc += arm * qs[(n + 2) * nv + k];
      tau[n * nv + k] = sign * acc;
    }
    const int lam = mdl.parent(i);
    if (lam > 0) {
      if (K == 0)
        to_parent_force(rc.X, i, rc.F(i, 0), rc.F(lam, 0));
      else
        rc.transport_out<KC>(i, lam, qs + nv + k, nv, K);
    }
  }
  return true;
}

// tau^(0..K) (K+1, nv) of the RNEA along qs; false (tau untouched) if qs or wf holds NaN/inf.
// Rigid-body mode: qs (K+3, nv). Massless mode, selected by qs (K+1, nv): J^T W (no inertia, gravity or
// armature, result negated). wf (nw, K+2, 6): row 0 = [frame origin in its body (3), body index, 0, 0],
// rows 1.. = the base-axes wrench and its derivatives. Xq: optional joint transforms at q (nj, 12), as
// forward_kinematics leaves them, to skip their recomputation.
inline bool rnea(const Model& mdl, const double* qs, int rows, const double* wf, int nw, int K, double* tau,
                 const double* Xq = nullptr, const double* Rq = nullptr) {
  switch (K) {
    case 0: return rnea_k<0>(mdl, qs, rows, wf, nw, K, tau, Xq, Rq);
    case 1: return rnea_k<1>(mdl, qs, rows, wf, nw, K, tau, Xq, Rq);
    case 2: return rnea_k<2>(mdl, qs, rows, wf, nw, K, tau, Xq, Rq);
    case 3: return rnea_k<3>(mdl, qs, rows, wf, nw, K, tau, Xq, Rq);
    default: return rnea_k<-1>(mdl, qs, rows, wf, nw, K, tau, Xq, Rq);
  }
}

// The (K+1, 6) velocity of a frame and its derivatives, base axes, from qs (K+2, nv); false on NaN/inf.
// chain: [joint, supporting joints base to tip]; ff (12): the frame in its joint (rotation row-major,
// translation).
inline bool frame_motion(const Model& mdl, const int64_t* chain, int nchain, const double* ff, const double* qs,
                         int rows, double* out) {
  const int nv = mdl.nv;
  if (!all_finite(qs, static_cast<std::size_t>(rows) * nv)) return false;
  const int K = rows - 2, nr = K + 1;
  Recursion rc(mdl, nr);
  rc.forward<-1>(chain + 1, nchain - 1, qs, K, false, true);
  const int fj = static_cast<int>(chain[0]);
  double* Z = rc.Z;
  auto z = [&](int h, int n, int m) { return Z + 3 * ((h * nr + n) * nr + m); };
  // body velocity -> frame velocity in frame axes (constant transform): Z[h, 0, m] = (lin, ang)^(m)
  for (int m = 0; m < nr; ++m) {
    const double* vm = rc.V(fj, m);
    double c[3];
    cross3(ff + 9, vm + 3, c);
    const double l0 = vm[0] - c[0], l1 = vm[1] - c[1], l2 = vm[2] - c[2];
    for (int r = 0; r < 3; ++r) {
      z(0, 0, m)[r] = ff[r] * l0 + ff[3 + r] * l1 + ff[6 + r] * l2;
      z(1, 0, m)[r] = ff[r] * vm[3] + ff[3 + r] * vm[4] + ff[6 + r] * vm[5];
    }
  }
  // to base axes: d^n (oRf y) = oRf D^n y with D y = y' + omega x y, omega = Z[1, 0] in frame axes;
  // Z[h, n, m] = (D^n y)^(m): Z[h, n+1, m] = Z[h, n, m+1] + sum_j C(m, j) omega^(j) x Z[h, n, m-j]
  for (int h = 0; h < 2; ++h)
    for (int n = 0; n < K; ++n)
      for (int m = 0; m < K - n; ++m) {
        double acc[3] = {z(h, n, m + 1)[0], z(h, n, m + 1)[1], z(h, n, m + 1)[2]};
        for (int j = 0; j <= m; ++j) {
          const double w = BINOM(m, j);
          double c[3];
          cross3(z(1, 0, j), z(h, n, m - j), c);
          for (int r = 0; r < 3; ++r) acc[r] += w * c[r];
        }
        for (int r = 0; r < 3; ++r) z(h, n + 1, m)[r] = acc[r];
      }
  double Rf[9];  // oRf = oRi iRf
  const double* Ri = rc.Rw + 9 * fj;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Rf[3 * r + c] = Ri[3 * r] * ff[c] + Ri[3 * r + 1] * ff[3 + c] + Ri[3 * r + 2] * ff[6 + c];
  for (int h = 0; h < 2; ++h)
    for (int n = 0; n < nr; ++n) {
      const double* zz = z(h, n, 0);
      for (int r = 0; r < 3; ++r) out[6 * n + 3 * h + r] = Rf[3 * r] * zz[0] + Rf[3 * r + 1] * zz[1] + Rf[3 * r + 2] * zz[2];
    }
  return true;
}

}  // namespace dk
