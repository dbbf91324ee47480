// Feedback linearization on the DA-EJNEA (eqs 56-58; see daejnea/control/fl.py): the closed-chain estimator
// of q'', q''' and the hand wrenches, and the law (the snap of eq. 56 projected on the closed chain,
// F'' from eq. 48 twice differentiated, the DA-EJNEA at the measured state, eqs 44-45).
#pragma once

#include <cmath>
#include <vector>

#include "ik.hpp"
#include "linalg.hpp"
#include "payload.hpp"
#include "recursion.hpp"
#include "status.hpp"

namespace dk {

// The state the estimator reconstructs: qs (4, nv) q .. q'''; F (2, 12) F, F'; Vc (3, 6); oMc (16); tau_e (2, nv)
struct Estimate {
  double* qs;
  double* F;
  double* Vc;
  double* oMc;
  double* tau_e;
};

// The estimator's factored matrix (ChainController::factor)
struct Kkt {
  int nv = 0;
  bool schur = true;
  bool force_lu = false;  // always the full LU (the tests compare both)
  std::vector<double> Y, Lo, Z, LS, A, Afac, u;  // Y holds W = J L^-1 by rows (M = L^T L, fac)
  TreeFactor fac;
  explicit Kkt(const Model& m) : fac(m) {}
  double Mo[36], G[72];
};

struct ChainController {
  ClosedChain cc;        // the hands of the closed chain (their joints, placements, grasp rows)
  const double* heads;   // (2, 6) packed-wrench heads of the hands
  const double* aMo;     // (16) the object frame in hand a's frame
  PayloadModel payload;
  const double* Kst;     // (nv) stiffness
  Kkt kkt;               // the estimator's factored matrix
  double G4[72 * 4];     // the grasp series G .. G^(3)
  std::vector<double> rhs_, t_, v_, q5_, te_, Iw_, work_, Ib_, rate_;  // workspace
  ChainController(const Model& m, const double* hands, const int64_t* ii, const double* heads_, const double* aMo_,
                  const PayloadModel& p, const double* K)
      : cc(m, hands, ii), heads(heads_), aMo(aMo_), payload(p), Kst(K), kkt(m), rhs_(m.nv + 18), t_(3 * m.nv), v_(m.nv),
        q5_(5 * m.nv), te_(3 * m.nv) {}

  // drift_n = d^n (J q')/dt^n - J q^(n+1) from qs (q .. q^(n)) and the levels below n (ClosedChain::velocity_drift,
  // after the world velocities' level n - 1, the axes' and the hand origins' level n)
  void drift(const double* qs, int n, double* out) {
    cc.advance(qs, n);
    cc.velocity_drift(qs, n, out);
  }

  // t1 (nv) = d/dt [M q'' + h + J^T F] at q''' = 0, F' = 0 (the rest of eq. 58's link side), in world coordinates
  // (RBDA 5.3 in the world frame, differentiated once), from the bodies' world inertias Ib, the world axes' levels
  // 0..2 (after advance(qs, 2)), the world velocities (level 0) and the hands' origins and their rates. With
  // a_i = a_p + S_i' q_i' + S_i q_i'' (a_0 = -g), abar_i = a_i - a_0 = v_i', adot_i = adot_p + S_i'' q_i' + 2 S_i' q_i''
  // and the world inertia's rate I' u = v x* (I u) - I (v x u):
  //   f_i = I a + v x* (I v),   f_i' = v x* (I a) - I (v x a) + I adot + abar x* (I v) + v x* (v x* (I v) + I abar),
  //   t1_i = S_i' . F_i + S_i . F_i' (F, F' summed over the subtree), and each hand's (J^T F)' at F' = 0 is
  //   S'^T Y + S^T [0; p_e' x f] with Y = [f; tau + p_e x f] (J_e^T y = S^T Y) on the joints that move it.
  void bias_rate(const double* qs, const double* Fh, const double* Ib, double* t1) {
    const Model& mdl = cc.mdl;
    const int nj = mdl.nj, nv = cc.nv;
    rate_.resize(24 * static_cast<std::size_t>(nj));
    double* A = rate_.data();  // (nj, 6) a_i
    double* Ad = A + 6 * nj;   // adot_i
    double* f = Ad + 6 * nj;   // f_i, then summed over the subtree
    double* fd = f + 6 * nj;   // f_i', then summed
    const double* a0 = mdl.row(0);
    for (int c = 0; c < 6; ++c) {
      A[c] = a0[c];
      Ad[c] = 0.0;
    }
    for (int i = 1; i < nj; ++i) {
      const int lam = mdl.parent(i), k = mdl.vidx(i);
      const double *s0 = cc.s(i, 0), *s1 = cc.s(i, 1), *s2 = cc.s(i, 2), *v = cc.vel(i, 0);
      const double w1 = qs[nv + k], w2 = qs[2 * nv + k];
      double *a = A + 6 * i, *ad = Ad + 6 * i;
      double abar[6];
      for (int c = 0; c < 6; ++c) {
        a[c] = A[6 * lam + c] + s1[c] * w1 + s0[c] * w2;
        ad[c] = Ad[6 * lam + c] + s2[c] * w1 + 2.0 * s1[c] * w2;
        abar[c] = a[c] - a0[c];
      }
      const double* I = Ib + 10 * i;
      double h[6], Ia[6], Iab[6], Iad[6], u[6], Iu[6], vh[6], x[6], y[6], z[6];
      world_inertia_times(I, v, h);
      world_inertia_times(I, a, Ia);
      world_inertia_times(I, abar, Iab);
      world_inertia_times(I, ad, Iad);
      mcross(v, a, u);
      world_inertia_times(I, u, Iu);
      fcross(v, h, vh);
      fcross(v, Ia, x);
      fcross(abar, h, y);
      double wz[6];
      for (int c = 0; c < 6; ++c) wz[c] = vh[c] + Iab[c];
      fcross(v, wz, z);
      for (int c = 0; c < 6; ++c) {
        f[6 * i + c] = Ia[c] + vh[c];
        fd[6 * i + c] = x[c] - Iu[c] + Iad[c] + y[c] + z[c];
      }
    }
    for (int i = nj - 1; i > 0; --i) {
      const double *s0 = cc.s(i, 0), *s1 = cc.s(i, 1), *Fi = f + 6 * i, *Fdi = fd + 6 * i;
      double acc = 0.0;
      for (int c = 0; c < 6; ++c) acc += s1[c] * Fi[c] + s0[c] * Fdi[c];
      t1[mdl.vidx(i)] = acc;
      const int lam = mdl.parent(i);
      if (lam > 0)
        for (int c = 0; c < 6; ++c) {
          f[6 * lam + c] += Fi[c];
          fd[6 * lam + c] += Fdi[c];
        }
    }
    for (int e = 0; e < 2; ++e) {  // + (J^T F)' at F' = 0
      const double* fe = Fh + 6 * e;
      double Y[6], Yd[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
      cross3(cc.p_e(e, 0), fe, Y + 3);
      cross3(cc.p_e(e, 1), fe, Yd + 3);
      for (int r = 0; r < 3; ++r) {
        Y[r] = fe[r];
        Y[3 + r] += fe[3 + r];
      }
      for (int i = 1; i < nj; ++i) {
        if (!cc.flags[e * nj + i]) continue;
        const double *s0 = cc.s(i, 0), *s1 = cc.s(i, 1);
        double acc = 0.0;
        for (int c = 0; c < 6; ++c) acc += s1[c] * Y[c] + s0[c] * Yd[c];
        t1[mdl.vidx(i)] += acc;
      }
    }
  }

  // The object's spatial inertia about its origin, base axes (eq. 48): the 6x6
  // M_o = [[m I, -m S(rho)], [m S(rho), I_B - m S(rho)^2]], rho = R c, I_B = R I_c R^T.
  void object_inertia(const double* R, double* Mo) const {
    double IB[9], rho[3], tmp[9];
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 3; ++c) acc += R[3 * a + c] * payload.Ic[3 * c + b];
        tmp[3 * a + b] = acc;
      }
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 3; ++c) acc += tmp[3 * a + c] * R[3 * b + c];
        IB[3 * a + b] = acc;
      }
      rho[a] = R[3 * a] * payload.com[0] + R[3 * a + 1] * payload.com[1] + R[3 * a + 2] * payload.com[2];
    }
    const double S[9] = {0.0, -rho[2], rho[1], rho[2], 0.0, -rho[0], -rho[1], rho[0], 0.0};
    const double m = payload.mass;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double ss = 0.0;
        for (int c = 0; c < 3; ++c) ss += S[3 * i + c] * S[3 * c + j];
        Mo[6 * i + j] = i == j ? m : 0.0;
        Mo[6 * i + 3 + j] = -m * S[3 * i + j];
        Mo[6 * (3 + i) + j] = m * S[3 * i + j];
        Mo[6 * (3 + i) + 3 + j] = IB[3 * i + j] - m * ss;
      }
  }

  // The estimator's linear system, one matrix for both levels (eqs 57-58), unknowns (x_q, x_V, x_F):
  //   M x_q + J^T x_F = b1,   J x_q - G^T x_V = b2,   M_o x_V - G x_F = b3.
  // Factored by its Schur complement on x_F: with the tree factor M = L^T L (TreeFactor), W = J L^-1 and
  // Z = M_o^-1 G,
  //   (W W^T + G^T Z) x_F = J M^-1 b1 - G^T M_o^-1 b3 - b2,
  //   x_q = M^-1 b1 - L^-1 W^T x_F,   x_V = M_o^-1 b3 + Z x_F
  // (Cholesky factors of sizes nv (along the tree), 6 and 12 instead of an LU of size nv + 18). Where M, M_o or the
  // complement is not positive definite (a massless joint, no payload) the full matrix is solved by LU.
  bool factor(const double* M, const double* G, const double* R, Kkt& k) {
    const int nv = cc.nv;
    const double* J0 = cc.J(0);
    k.nv = nv;
    k.Y.resize(12 * static_cast<std::size_t>(nv));
    k.Lo.resize(36);
    k.Z.resize(72);
    k.LS.resize(144);
    k.u.resize(nv + 18);
    object_inertia(R, k.Mo);
    std::copy(G, G + 72, k.G);
    k.schur = !k.force_lu && k.fac.factor(M) && cholesky(k.Mo, 6, k.Lo.data());
    if (k.schur) {
      double S[144], g[6];
      double* W = k.Y.data();  // rows W[i] = L^-T J_i^T
      for (int i = 0; i < 12; ++i) {  // row i of J is zero outside the joints that move its hand (cc.lo, cc.hi)
        std::copy(J0 + nv * i, J0 + nv * (i + 1), W + nv * i);
        k.fac.solve_lt(W + nv * i, cc.lo[i / 6], cc.hi[i / 6]);
      }
      for (int i = 0; i < 12; ++i) {
        for (int c = 0; c < 6; ++c) g[c] = G[12 * c + i];
        cholesky_solve(k.Lo.data(), 6, g, k.Z.data() + 6 * i);
      }
      for (int i = 0; i < 12; ++i)  // row i of W is zero outside the joints that move its hand (cc.lo, cc.hi)
        for (int j = 0; j <= i; ++j) {
          double acc = 0.0;
          const int c0 = std::max(cc.lo[i / 6], cc.lo[j / 6]), c1 = std::min(cc.hi[i / 6], cc.hi[j / 6]);
          for (int c = c0; c < c1; ++c) acc += W[nv * i + c] * W[nv * j + c];
          for (int c = 0; c < 6; ++c) acc += G[12 * c + i] * k.Z[6 * j + c];
          S[12 * i + j] = S[12 * j + i] = acc;
        }
      k.schur = cholesky(S, 12, k.LS.data());
    }
    if (k.schur) return true;
    const int n = nv + 18;  // the full matrix [[M, 0, J^T], [J, -G^T, 0], [0, M_o, -G]]
    k.A.assign(static_cast<std::size_t>(n) * n, 0.0);
    double* A = k.A.data();
    for (int i = 0; i < nv; ++i)
      for (int j = 0; j < nv; ++j) A[n * i + j] = M[nv * i + j];
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < nv; ++j) {
        A[n * j + nv + 6 + i] = J0[nv * i + j];
        A[n * (nv + i) + j] = J0[nv * i + j];
      }
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < 6; ++j) {
        A[n * (nv + i) + nv + j] = -G[12 * j + i];
        A[n * (nv + 12 + j) + nv + 6 + i] = -G[12 * j + i];
      }
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) A[n * (nv + 12 + i) + nv + j] = k.Mo[6 * i + j];
    return true;
  }

  // b (nv + 18) = (b1, b2, b3) in, (x_q, x_V, x_F) out; false on a singular matrix
  bool solve(Kkt& k, double* b) {
    const int nv = k.nv;
    if (!k.schur) {
      k.Afac = k.A;
      return lu_solve(k.Afac.data(), nv + 18, b);
    }
    double* u = k.u.data();
    double w[6], xF[12];
    const double* W = k.Y.data();
    std::copy(b, b + nv, u);
    k.fac.solve_lt(u);                                  // L^-T b1
    cholesky_solve(k.Lo.data(), 6, b + nv + 12, w);     // M_o^-1 b3
    const double* G = k.G;
    for (int i = 0; i < 12; ++i) {  // J M^-1 b1 = W L^-1 b1
      double acc = -b[nv + i];
      for (int c = cc.lo[i / 6]; c < cc.hi[i / 6]; ++c) acc += W[nv * i + c] * u[c];
      for (int c = 0; c < 6; ++c) acc -= G[12 * c + i] * w[c];
      xF[i] = acc;
    }
    cholesky_solve(k.LS.data(), 12, xF, xF);
    for (int c = 0; c < nv; ++c) {
      double acc = u[c];
      for (int i = 0; i < 12; ++i) acc -= W[nv * i + c] * xF[i];
      b[c] = acc;
    }
    k.fac.solve_l(b);  // x_q = L^-1 (L^-T b1 - W^T x_F)
    for (int c = 0; c < 6; ++c) {
      double acc = w[c];
      for (int i = 0; i < 12; ++i) acc += k.Z[6 * i + c] * xF[i];
      b[nv + c] = acc;
    }
    for (int i = 0; i < 12; ++i) b[nv + 6 + i] = xF[i];
    return true;
  }

  // Eqs (57)-(58) from the measurements; false (status set) on a singular matrix or a non-finite value.
  // status: OK, NON_FINITE or SINGULAR.
  bool estimate(const double* q, const double* dq, const double* theta, const double* dtheta, Estimate& est,
                std::vector<double>& M, Status& status) {
    const Model& mdl = cc.mdl;
    const int nv = cc.nv, n = nv + 18;
    status = Status::NON_FINITE;
    if (!all_finite(q, nv) || !all_finite(dq, nv) || !all_finite(theta, nv) || !all_finite(dtheta, nv)) return false;
    for (int k = 0; k < nv; ++k) {
      est.tau_e[k] = Kst[k] * (theta[k] - q[k]);
      est.tau_e[nv + k] = Kst[k] * (dtheta[k] - dq[k]);
    }
    cc.kinematics(q);
    for (int e = 0; e < 2; ++e)
      for (int r = 0; r < 3; ++r) cc.p_e(e, 0)[r] = cc.pf[3 * e + r];
    cc.jacobian_level(0);
    double* qs = est.qs;
    for (int k = 0; k < nv; ++k) {
      qs[k] = q[k];
      qs[nv + k] = dq[k];
      qs[2 * nv + k] = 0.0;
      qs[3 * nv + k] = 0.0;
    }
    double dr[12];
    drift(qs, 1, dr);  // J' (and the world velocities, the axes' rates)
    // h = n(q, q') + g(q) and M from the bodies' world inertias
    M.resize(static_cast<std::size_t>(nv) * nv);
    Iw_.resize(10 * static_cast<std::size_t>(mdl.nj));
    work_.resize(12 * static_cast<std::size_t>(mdl.nj));
    double* h = t_.data();
    world_inertias(mdl, cc.oR.data(), cc.op.data(), Iw_.data());
    world_bias(mdl, Iw_.data(), cc.S.data(), 24, cc.V.data(), 18, dq, h, work_.data());
    Ib_.assign(Iw_.begin(), Iw_.end());  // the bodies' own (the CRBA sums them in place), for level 1
    crba_world(mdl, Iw_.data(), cc.S.data(), 4, M.data());
    // the object's pose from hand a (rigid grasp): oMc = oMa aMo
    const double* Ra = cc.Rf.data();
    const double* pa = cc.pf.data();
    double* oMc = est.oMc;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) oMc[4 * r + c] = Ra[3 * r] * aMo[c] + Ra[3 * r + 1] * aMo[4 + c] + Ra[3 * r + 2] * aMo[8 + c];
      oMc[4 * r + 3] = pa[r] + Ra[3 * r] * aMo[3] + Ra[3 * r + 1] * aMo[7] + Ra[3 * r + 2] * aMo[11];
    }
    oMc[12] = oMc[13] = oMc[14] = 0.0;
    oMc[15] = 1.0;
    const double R[9] = {oMc[0], oMc[1], oMc[2], oMc[4], oMc[5], oMc[6], oMc[8], oMc[9], oMc[10]};
    // hand a's velocity, then the object's (rigid grasp)
    const double* J0 = cc.J(0);
    double Va[6];
    for (int r = 0; r < 6; ++r) Va[r] = cc.row_dot(J0, r, dq);
    double* Vc = est.Vc;
    const double d[3] = {oMc[3] - pa[0], oMc[7] - pa[1], oMc[11] - pa[2]};
    double c3[3];
    cross3(Va + 3, d, c3);
    for (int r = 0; r < 3; ++r) {
      Vc[r] = Va[r] + c3[r];
      Vc[3 + r] = Va[3 + r];
    }
    double r_obj[6];
    for (int e = 0; e < 2; ++e)
      for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = cc.hands[H_N * e + H_R + c];
    double r[24];
    double* Gs = G4;  // G .. G^(3), row-major (6, 12) each
    double* rhs = rhs_.data();
    lever_arm_series(R, r_obj, Vc + 3, 1, r);  // r_k, r_k'
    grasp_series(r, 2, Gs);  // G, G' with G = J_o^T, so J_o^(j) V = V G^(j)
    status = Status::SINGULAR;
    if (!factor(M.data(), Gs, R, kkt)) return false;
    status = Status::NON_FINITE;
    // level 0 (eq. 57): M q'' + h + J^T F = tau_e,  J q'' - J_o V_c' = J_o' V_c - J' q',  M_o V_c' - G F = -rest
    double Vz[12] = {Vc[0], Vc[1], Vc[2], Vc[3], Vc[4], Vc[5], 0, 0, 0, 0, 0, 0};
    double rest[12];
    wrench(payload, R, Vz, 0, rest);
    for (int k = 0; k < nv; ++k) rhs[k] = est.tau_e[k] - h[k];
    for (int i = 0; i < 12; ++i) {
      double acc = 0.0;  // V_c G'[:, i]
      for (int c = 0; c < 6; ++c) acc += Vc[c] * Gs[72 + 12 * c + i];
      rhs[nv + i] = acc - dr[i];
    }
    for (int i = 0; i < 6; ++i) rhs[nv + 12 + i] = -rest[i];
    if (!all_finite(rhs, n)) return false;
    status = Status::SINGULAR;
    if (!solve(kkt, rhs)) return false;
    for (int k = 0; k < nv; ++k) qs[2 * nv + k] = rhs[k];
    for (int c = 0; c < 6; ++c) Vc[6 + c] = rhs[nv + c];
    for (int c = 0; c < 12; ++c) est.F[c] = rhs[nv + 6 + c];
    // level 1 (eq. 58): the time derivative of the three equations, the same matrix
    status = Status::NON_FINITE;
    double* t1 = t_.data();
    drift(qs, 2, dr);  // (the axes' second rates for the bias rate)
    bias_rate(qs, est.F, Ib_.data(), t1);  // d/dt [M q'' + h + J^T F] at q''' = 0, F' = 0
    const double om[6] = {Vc[3], Vc[4], Vc[5], Vc[9], Vc[10], Vc[11]};  // omega, omega'
    lever_arm_series(R, r_obj, om, 2, r);  // r_k, r_k', r_k''
    grasp_series(r, 3, Gs);  // G, G', G''
    double Vz1[18] = {Vc[0], Vc[1], Vc[2], Vc[3], Vc[4], Vc[5], Vc[6], Vc[7], Vc[8], Vc[9], Vc[10], Vc[11], 0, 0, 0, 0, 0, 0};
    wrench(payload, R, Vz1, 1, rest);
    for (int k = 0; k < nv; ++k) rhs[k] = est.tau_e[nv + k] - t1[k];
    for (int i = 0; i < 12; ++i) {
      double acc = 0.0;  // 2 V_c' G' + V_c G'' - drift
      for (int c = 0; c < 6; ++c) acc += 2.0 * Vc[6 + c] * Gs[72 + 12 * c + i] + Vc[c] * Gs[144 + 12 * c + i];
      rhs[nv + i] = acc - dr[i];
    }
    for (int i = 0; i < 6; ++i) {
      double acc = 0.0;  // G' F - rest
      for (int c = 0; c < 12; ++c) acc += Gs[72 + 12 * i + c] * est.F[c];
      rhs[nv + 12 + i] = acc - rest[6 + i];
    }
    if (!all_finite(rhs, n)) return false;
    status = Status::SINGULAR;
    if (!solve(kkt, rhs)) return false;
    for (int k = 0; k < nv; ++k) qs[3 * nv + k] = rhs[k];
    for (int c = 0; c < 6; ++c) Vc[12 + c] = rhs[nv + c];
    for (int c = 0; c < 12; ++c) est.F[12 + c] = rhs[nv + 6 + c];
    status = Status::OK;
    return true;
  }

  // The (12 + 6) system of the snap projection (law) by its Schur complement on x_V: with A = J J^T = L L^T
  // and Z = L^-1 G^T (12, 6),  (Z^T Z) x_V = Z^T L^-1 y1,  lam = L^-T (L^-1 y1 - Z x_V)  (Cholesky factors of
  // sizes 12 and 6 instead of an LU of size 18). y (18) = [y1; 0] in, [lam; x_V] out; false (y untouched) if
  // A or Z^T Z is not positive definite (a hand at a singularity: the caller solves the full matrix by LU).
  static bool snap_projection(const double* A, const double* G, double* y) {
    double LA[144], Z[72], u[12], S[36], LS[36], x[6];
    if (!cholesky(A, 12, LA)) return false;
    for (int j = 0; j < 6; ++j) {  // column j of Z = L^-1 (row j of G)
      double g[12], z[12];
      for (int i = 0; i < 12; ++i) g[i] = G[12 * j + i];
      forward_substitute(LA, 12, g, z);
      for (int i = 0; i < 12; ++i) Z[6 * i + j] = z[i];
    }
    forward_substitute(LA, 12, y, u);
    for (int a = 0; a < 6; ++a) {
      for (int b = 0; b <= a; ++b) {
        double acc = 0.0;
        for (int i = 0; i < 12; ++i) acc += Z[6 * i + a] * Z[6 * i + b];
        S[6 * a + b] = S[6 * b + a] = acc;
      }
      double acc = 0.0;
      for (int i = 0; i < 12; ++i) acc += Z[6 * i + a] * u[i];
      x[a] = acc;
    }
    if (!cholesky(S, 6, LS)) return false;
    cholesky_solve(LS, 6, x, x);
    for (int i = 0; i < 12; ++i) {
      double acc = u[i];
      for (int a = 0; a < 6; ++a) acc -= Z[6 * i + a] * x[a];
      u[i] = acc;
    }
    back_substitute_t(LA, 12, u, y);
    for (int a = 0; a < 6; ++a) y[12 + a] = x[a];
    return true;
  }

  // The law: tau (nv), d4q (nv), theta'' (nv) from the estimate, the plan's qd (5, nv) and Fd (3, 12),
  // gains (4, nv), kforce (2), B (nv). Call it right after estimate() on the same controller (it reuses
  // the configuration's kinematics). Status as estimate's.
  bool law(const Estimate& est, const double* qd, const double* Fd, const double* gains, const double* kforce,
           const double* B, double* tau, double* d4q, double* theta_dd, Status& status) {
    const Model& mdl = cc.mdl;
    const int nv = cc.nv;
    status = Status::NON_FINITE;
    if (!all_finite(qd, 5 * nv) || !all_finite(Fd, 36)) return false;
    const double* qs = est.qs;
    const double* Vc = est.Vc;
    const double* oMc = est.oMc;
    const double R[9] = {oMc[0], oMc[1], oMc[2], oMc[4], oMc[5], oMc[6], oMc[8], oMc[9], oMc[10]};
    double* v = v_.data();
    for (int k = 0; k < nv; ++k) {  // eq. (56)
      double acc = qd[4 * nv + k];
      for (int d = 0; d < 4; ++d) acc += gains[d * nv + k] * (qd[d * nv + k] - qs[d * nv + k]);
      v[k] = acc;
    }
    double r_obj[6];
    for (int e = 0; e < 2; ++e)
      for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = cc.hands[H_N * e + H_R + c];
    const double om[9] = {Vc[3], Vc[4], Vc[5], Vc[9], Vc[10], Vc[11], Vc[15], Vc[16], Vc[17]};
    double r[24];
    double* Gs = G4;
    lever_arm_series(R, r_obj, om, 3, r);  // r_k .. r_k^(3)
    grasp_series(r, 4, Gs);                // G .. G^(3)
    double* q5 = q5_.data();
    for (int c = 0; c < 4 * nv; ++c) q5[c] = qs[c];
    for (int c = 4 * nv; c < 5 * nv; ++c) q5[c] = 0.0;
    double c3[12];
    drift(q5, 3, c3);  // levels 1 and 2 (J', J'') are the estimate's, at the same q .. q''
    // J q'''' - J_o V_c^(3) = 3 J_o' V_c'' + 3 J_o'' V_c' + J_o^(3) V_c - drift_3 (eq. 13)
    for (int i = 0; i < 12; ++i) {
      double acc = 0.0;
      for (int c = 0; c < 6; ++c)
        acc += 3.0 * Vc[12 + c] * Gs[72 + 12 * c + i] + 3.0 * Vc[6 + c] * Gs[144 + 12 * c + i] +
               Vc[c] * Gs[216 + 12 * c + i];
      c3[i] = acc - c3[i];
    }
    // The nearest snap the chain can have: min |x_q - v|^2 s.t. J x_q - J_o x_V = c3 (x_V free). Its
    // optimality conditions x_q = v - J^T lam, G lam = 0 leave the (12 + 6) system
    //   [[J J^T, G^T], [G, 0]] [lam; x_V] = [J v - c3; 0].
    const double* J0 = cc.J(0);
    const double* G = Gs;
    double A[18 * 18], y[18];
    cc.gram(0);  // J J^T
    for (int i = 0; i < 12; ++i) {
      y[i] = cc.row_dot(J0, i, v) - c3[i];
      for (int j = 0; j < 12; ++j) A[18 * i + j] = cc.A[12 * i + j];
      for (int j = 0; j < 6; ++j) A[18 * i + 12 + j] = A[18 * (12 + j) + i] = G[12 * j + i];
    }
    for (int i = 12; i < 18; ++i) {
      y[i] = 0.0;
      for (int j = 12; j < 18; ++j) A[18 * i + j] = 0.0;
    }
    if (!all_finite(y, 18)) return false;
    status = Status::SINGULAR;
    if (!snap_projection(cc.A.data(), G, y) && !lu_solve(A, 18, y)) return false;
    status = Status::NON_FINITE;
    for (int k = 0; k < nv; ++k) d4q[k] = v[k];
    cc.add_transposed(J0, y, -1.0, d4q);  // x_q = v - J^T lam
    double V4[24];
    for (int c = 0; c < 18; ++c) V4[c] = Vc[c];
    for (int c = 0; c < 6; ++c) V4[18 + c] = y[12 + c];
    double w[18];
    wrench(payload, R, V4, 2, w);
    // F'' = G^+ (w'' - 2 G' F' - G'' F) + (z - G^+ G z), Moore-Penrose G^+ = G^T (G G^T)^-1
    const double* F = est.F;
    const double* dF = est.F + 12;
    double GG[36], LG[36];
    for (int a = 0; a < 6; ++a)
      for (int b = 0; b < 6; ++b) {
        double acc = 0.0;
        for (int c = 0; c < 12; ++c) acc += G[12 * a + c] * G[12 * b + c];
        GG[6 * a + b] = acc;
      }
    status = Status::SINGULAR;
    if (!cholesky(GG, 6, LG)) return false;
    status = Status::NON_FINITE;
    double zf[12], x6[6], y6[6], ddF[12];
    for (int c = 0; c < 12; ++c) zf[c] = Fd[24 + c] + kforce[1] * (Fd[12 + c] - dF[c]) + kforce[0] * (Fd[c] - F[c]);
    for (int a = 0; a < 6; ++a) {  // x6 = w'' - 2 G' F' - G'' F - G zf
      double acc = w[12 + a];
      for (int c = 0; c < 12; ++c)
        acc -= 2.0 * Gs[72 + 12 * a + c] * dF[c] + Gs[144 + 12 * a + c] * F[c] + G[12 * a + c] * zf[c];
      x6[a] = acc;
    }
    cholesky_solve(LG, 6, x6, y6);
    for (int c = 0; c < 12; ++c) {
      double acc = zf[c];
      for (int a = 0; a < 6; ++a) acc += G[12 * a + c] * y6[a];
      ddF[c] = acc;
    }
    // the DA-EJNEA at the measured state (44-45, 52-55)
    for (int k = 0; k < nv; ++k) q5[4 * nv + k] = d4q[k];
    double* te = te_.data();
    double wf[48];
    double F3[36];
    for (int c = 0; c < 24; ++c) F3[c] = est.F[c];
    for (int c = 0; c < 12; ++c) F3[24 + c] = ddF[c];
    packed_wrenches(heads, F3, 3, wf);
    if (!rnea(mdl, q5, 5, wf, 2, 2, te, cc.X.data(), cc.oR.data())) return false;
    for (int k = 0; k < nv; ++k) {
      theta_dd[k] = qs[2 * nv + k] + te[2 * nv + k] / Kst[k];  // eq. (44)
      tau[k] = B[k] * theta_dd[k] + est.tau_e[k];              // eq. (45)
    }
    if (!all_finite(tau, nv)) return false;
    status = Status::OK;
    return true;
  }
};

}  // namespace dk
