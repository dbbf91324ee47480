// Feedback linearization on the DA-EJNEA (eqs 56-58; see daejnea/control.py): the closed-chain estimator
// of q'', q''' and the hand wrenches, and the law (the snap of eq. 56 projected on the closed chain,
// F'' from eq. 48 twice differentiated, the DA-EJNEA at the measured state, eqs 44-45).
#pragma once

#include <cmath>
#include <vector>

#include "ik.hpp"
#include "linalg.hpp"
#include "payload.hpp"
#include "recursion.hpp"

namespace dk {

// The state the estimator reconstructs: qs (4, nv) q .. q'''; F (2, 12) F, F'; Vc (3, 6); oMc (16); tau_e (2, nv)
struct Estimate {
  double* qs;
  double* F;
  double* Vc;
  double* oMc;
  double* tau_e;
};

struct ChainController {
  ClosedChain cc;        // the hands of the closed chain (their joints, placements, grasp rows)
  const double* heads;   // (2, 6) packed-wrench heads of the hands
  const double* aMo;     // (16) the object frame in hand a's frame
  PayloadModel payload;
  const double* Kst;     // (nv) stiffness
  ChainController(const Model& m, const double* hands, const int64_t* ii, const double* heads_, const double* aMo_,
                  const PayloadModel& p, const double* K)
      : cc(m, hands, ii), heads(heads_), aMo(aMo_), payload(p), Kst(K) {}

  // drift_n = d^n (J q')/dt^n - J q^(n+1) from the levels J^(1..n) and qs (q .. q^(n)); J^(n) built first
  void drift(const double* qs, int n, double* out) {
    cc.advance(qs, n);
    cc.jacobian_level(n);
    for (int r = 0; r < 12; ++r) out[r] = 0.0;
    const int nv = cc.nv;
    for (int j = 1; j <= n; ++j) {
      const double* Jj = cc.J(j);
      for (int r = 0; r < 12; ++r) {
        double acc = 0.0;
        for (int k = 0; k < nv; ++k) acc += Jj[nv * r + k] * qs[(n + 1 - j) * nv + k];
        out[r] += BINOM(n, j) * acc;
      }
    }
  }

  // the KKT matrix of the estimator (n = nv + 18): [[M, 0, J^T], [J, -G^T, 0], [0, M_o, -G]]
  void estimator_matrix(const double* M, const double* G, const double* R, double* A) {
    const int nv = cc.nv, n = nv + 18;
    const double* J0 = cc.J(0);
    for (int c = 0; c < n * n; ++c) A[c] = 0.0;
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
    for (int i = 0; i < 3; ++i) {  // M_o = [[m I, -m S(rho)], [m S(rho), I_B - m S(rho)^2]] (eq. 48 about p_o)
      A[n * (nv + 12 + i) + nv + i] = m;
      for (int j = 0; j < 3; ++j) {
        double ss = 0.0;
        for (int c = 0; c < 3; ++c) ss += S[3 * i + c] * S[3 * c + j];
        A[n * (nv + 12 + i) + nv + 3 + j] = -m * S[3 * i + j];
        A[n * (nv + 15 + i) + nv + j] = m * S[3 * i + j];
        A[n * (nv + 15 + i) + nv + 3 + j] = IB[3 * i + j] - m * ss;
      }
    }
  }

  // Eqs (57)-(58) from the measurements; false (status set) on a singular matrix or a non-finite value.
  // status: 0 ok, 1 non-finite, 2 singular.
  bool estimate(const double* q, const double* dq, const double* theta, const double* dtheta, Estimate& est,
                std::vector<double>& M, int& status) {
    const Model& mdl = cc.mdl;
    const int nv = cc.nv, n = nv + 18;
    status = 1;
    if (!all_finite(q, nv) || !all_finite(dq, nv) || !all_finite(theta, nv) || !all_finite(dtheta, nv)) return false;
    for (int k = 0; k < nv; ++k) {
      est.tau_e[k] = Kst[k] * (theta[k] - q[k]);
      est.tau_e[nv + k] = Kst[k] * (dtheta[k] - dq[k]);
    }
    cc.kinematics(q);
    for (int e = 0; e < 2; ++e)
      for (int r = 0; r < 3; ++r) cc.p_e(e, 0)[r] = cc.pf[3 * e + r];
    cc.jacobian_level(0);
    M.resize(static_cast<std::size_t>(nv) * nv);
    crba(mdl, cc.X.data(), M.data());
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
    for (int r = 0; r < 6; ++r) {
      double acc = 0.0;
      for (int k = 0; k < nv; ++k) acc += J0[nv * r + k] * dq[k];
      Va[r] = acc;
    }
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
    std::vector<double> r(18), Gs(72 * 3), A(static_cast<std::size_t>(n) * n), rhs(n), dr(12);
    lever_arm_series(R, r_obj, Vc + 3, 1, r.data());  // r_k, r_k'
    grasp_series(r.data(), 2, Gs.data());  // G, G' with G = J_o^T, so J_o^(j) V = V G^(j)
    estimator_matrix(M.data(), Gs.data(), R, A.data());
    std::vector<double> Afac(A);
    // level 0 (eq. 57): M q'' + h + J^T F = tau_e,  J q'' - J_o V_c' = J_o' V_c - J' q',  M_o V_c' - G F = -rest
    double* qs = est.qs;
    for (int k = 0; k < nv; ++k) {
      qs[k] = q[k];
      qs[nv + k] = dq[k];
      qs[2 * nv + k] = 0.0;
      qs[3 * nv + k] = 0.0;
    }
    std::vector<double> h(nv);
    if (!rnea(mdl, qs, 3, nullptr, 0, 0, h.data())) return false;
    drift(qs, 1, dr.data());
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
    if (!all_finite(rhs.data(), n)) return false;
    status = 2;
    if (!lu_solve(Afac.data(), n, rhs.data())) return false;
    for (int k = 0; k < nv; ++k) qs[2 * nv + k] = rhs[k];
    for (int c = 0; c < 6; ++c) Vc[6 + c] = rhs[nv + c];
    for (int c = 0; c < 12; ++c) est.F[c] = rhs[nv + 6 + c];
    // level 1 (eq. 58): the time derivative of the three equations, the same matrix
    status = 1;
    std::vector<double> t1(2 * nv), wf(2 * 3 * 6);
    double F01[24];
    for (int c = 0; c < 12; ++c) {
      F01[c] = est.F[c];
      F01[12 + c] = 0.0;
    }
    packed_wrenches(heads, F01, 2, wf.data());
    if (!rnea(mdl, qs, 4, wf.data(), 2, 1, t1.data())) return false;
    drift(qs, 2, dr.data());
    const double om[6] = {Vc[3], Vc[4], Vc[5], Vc[9], Vc[10], Vc[11]};  // omega, omega'
    lever_arm_series(R, r_obj, om, 2, r.data());  // r_k, r_k', r_k''
    grasp_series(r.data(), 3, Gs.data());  // G, G', G''
    double Vz1[18] = {Vc[0], Vc[1], Vc[2], Vc[3], Vc[4], Vc[5], Vc[6], Vc[7], Vc[8], Vc[9], Vc[10], Vc[11], 0, 0, 0, 0, 0, 0};
    wrench(payload, R, Vz1, 1, rest);
    for (int k = 0; k < nv; ++k) rhs[k] = est.tau_e[nv + k] - t1[nv + k];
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
    if (!all_finite(rhs.data(), n)) return false;
    status = 2;
    Afac = A;
    if (!lu_solve(Afac.data(), n, rhs.data())) return false;
    for (int k = 0; k < nv; ++k) qs[3 * nv + k] = rhs[k];
    for (int c = 0; c < 6; ++c) Vc[12 + c] = rhs[nv + c];
    for (int c = 0; c < 12; ++c) est.F[12 + c] = rhs[nv + 6 + c];
    status = 0;
    return true;
  }

  // The law: tau (nv), d4q (nv), theta'' (nv) from the estimate, the plan's qd (5, nv) and Fd (3, 12),
  // gains (4, nv), kforce (2), B (nv). Call it right after estimate() on the same controller (it reuses
  // the configuration's kinematics). Status as estimate's.
  bool law(const Estimate& est, const double* qd, const double* Fd, const double* gains, const double* kforce,
           const double* B, double* tau, double* d4q, double* theta_dd, int& status) {
    const Model& mdl = cc.mdl;
    const int nv = cc.nv, n = nv + 18;
    status = 1;
    if (!all_finite(qd, 5 * nv) || !all_finite(Fd, 36)) return false;
    const double* qs = est.qs;
    const double* Vc = est.Vc;
    const double* oMc = est.oMc;
    const double R[9] = {oMc[0], oMc[1], oMc[2], oMc[4], oMc[5], oMc[6], oMc[8], oMc[9], oMc[10]};
    std::vector<double> v(nv);
    for (int k = 0; k < nv; ++k) {  // eq. (56)
      double acc = qd[4 * nv + k];
      for (int d = 0; d < 4; ++d) acc += gains[d * nv + k] * (qd[d * nv + k] - qs[d * nv + k]);
      v[k] = acc;
    }
    double r_obj[6];
    for (int e = 0; e < 2; ++e)
      for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = cc.hands[H_N * e + H_R + c];
    const double om[9] = {Vc[3], Vc[4], Vc[5], Vc[9], Vc[10], Vc[11], Vc[15], Vc[16], Vc[17]};
    std::vector<double> r(24), Gs(72 * 4);
    lever_arm_series(R, r_obj, om, 3, r.data());  // r_k .. r_k^(3)
    grasp_series(r.data(), 4, Gs.data());          // G .. G^(3)
    std::vector<double> q5(5 * nv, 0.0);
    for (int c = 0; c < 4 * nv; ++c) q5[c] = qs[c];
    for (int lv = 1; lv <= 2; ++lv) {  // J', J'' at the estimated q'', q''' (estimate() built J'' before q''')
      cc.advance(q5.data(), lv);
      cc.jacobian_level(lv);
    }
    double c3[12];
    drift(q5.data(), 3, c3);
    // J q'''' - J_o V_c^(3) = 3 J_o' V_c'' + 3 J_o'' V_c' + J_o^(3) V_c - drift_3 (eq. 13)
    for (int i = 0; i < 12; ++i) {
      double acc = 0.0;
      for (int c = 0; c < 6; ++c)
        acc += 3.0 * Vc[12 + c] * Gs[72 + 12 * c + i] + 3.0 * Vc[6 + c] * Gs[144 + 12 * c + i] +
               Vc[c] * Gs[216 + 12 * c + i];
      c3[i] = acc - c3[i];
    }
    // the nearest snap the chain can have: min |x_q - v|^2 s.t. J x_q - J_o x_V = c3 (x_V free)
    std::vector<double> A(static_cast<std::size_t>(n) * n, 0.0), rhs(n, 0.0);
    const double* J0 = cc.J(0);
    const double* G = Gs.data();
    for (int k = 0; k < nv; ++k) {
      A[n * k + k] = 1.0;
      rhs[k] = v[k];
    }
    for (int i = 0; i < 12; ++i) {
      for (int j = 0; j < nv; ++j) {
        A[n * (nv + 6 + i) + j] = J0[nv * i + j];
        A[n * j + nv + 6 + i] = J0[nv * i + j];
      }
      rhs[nv + 6 + i] = c3[i];
    }
    if (!all_finite(rhs.data(), n)) return false;
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < 6; ++j) {
        A[n * (nv + 6 + i) + nv + j] = -G[12 * j + i];
        A[n * (nv + j) + nv + 6 + i] = -G[12 * j + i];
      }
    status = 2;
    if (!lu_solve(A.data(), n, rhs.data())) return false;
    status = 1;
    for (int k = 0; k < nv; ++k) d4q[k] = rhs[k];
    double V4[24];
    for (int c = 0; c < 18; ++c) V4[c] = Vc[c];
    for (int c = 0; c < 6; ++c) V4[18 + c] = rhs[nv + c];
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
    status = 2;
    if (!cholesky(GG, 6, LG)) return false;
    status = 1;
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
    std::vector<double> q6(5 * nv), te(3 * nv), wf(2 * 4 * 6);  // the DA-EJNEA at the measured state (44-45, 52-55)
    for (int c = 0; c < 4 * nv; ++c) q6[c] = qs[c];
    for (int k = 0; k < nv; ++k) q6[4 * nv + k] = d4q[k];
    double F3[36];
    for (int c = 0; c < 24; ++c) F3[c] = est.F[c];
    for (int c = 0; c < 12; ++c) F3[24 + c] = ddF[c];
    packed_wrenches(heads, F3, 3, wf.data());
    if (!rnea(mdl, q6.data(), 5, wf.data(), 2, 2, te.data())) return false;
    for (int k = 0; k < nv; ++k) {
      theta_dd[k] = qs[2 * nv + k] + te[2 * nv + k] / Kst[k];  // eq. (44)
      tau[k] = B[k] * theta_dd[k] + est.tau_e[k];              // eq. (45)
    }
    if (!all_finite(tau, nv)) return false;
    status = 0;
    return true;
  }
};

}  // namespace dk
