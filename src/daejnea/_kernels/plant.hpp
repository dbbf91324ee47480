// The elastic (or rigid) closed-chain plant (eq. 26; see daejnea/sim/plant.py): the link acceleration from the
// joint-space dynamics and, in closed chain, the loop closure at the acceleration level (a KKT system with
// Baumgarte stabilisation), and the fixed-step RK4 integration of one control period with the torque held.
#pragma once

#include <cmath>
#include <vector>

#include "ik.hpp"
#include "kinematics.hpp"
#include "linalg.hpp"
#include "payload.hpp"
#include "recursion.hpp"

namespace dk {

struct PlantModel {
  const Model& mdl;      // the plant's model: the object in hand a's body, the armature B in rigid mode
  ClosedChain chain;     // "hands": frame b_ee and its target on the object (closed chain only)
  bool closed, rigid;
  double omega;          // Baumgarte natural frequency [rad/s]
  const double* K;       // (nv) stiffness (elastic)
  const double* B;       // (nv) motor inertia (elastic)
  int nv;
  std::vector<double> qs, h, M, kkt, rhs, L;
  PlantModel(const Model& m, const double* frames, const int64_t* ii, bool closed_, bool rigid_, double w,
             const double* K_, const double* B_)
      : mdl(m), chain(m, frames, ii), closed(closed_), rigid(rigid_), omega(w), K(K_), B(B_), nv(m.nv),
        qs(3 * m.nv), h(m.nv), M(static_cast<std::size_t>(m.nv) * m.nv), kkt((m.nv + 6) * (m.nv + 6)),
        rhs(m.nv + 6), L(static_cast<std::size_t>(m.nv) * m.nv) {}

  // q'' (nv) under the link torque tau_link; closed chain: also F_b (6), the closure error e (6) and its
  // rate de (6). False if a matrix is singular or a value is not finite.
  bool link_acceleration(const double* q, const double* v, const double* tau_link, double* ddq, double* Fb,
                         double* e, double* de) {
    for (int k = 0; k < nv; ++k) {
      qs[k] = q[k];
      qs[nv + k] = v[k];
      qs[2 * nv + k] = 0.0;
    }
    chain.kinematics(q);
    if (!rnea(mdl, qs.data(), 3, nullptr, 0, 0, h.data(), chain.X.data())) return false;  // n(q, q'), gravity
    crba(mdl, chain.oR.data(), chain.op.data(), chain.S.data(), 4, M.data());  // with the armature (rigid mode)
    if (!closed) {
      if (!cholesky(M.data(), nv, L.data())) return false;
      for (int k = 0; k < nv; ++k) ddq[k] = tau_link[k] - h[k];
      cholesky_solve(L.data(), nv, ddq, ddq);
      return all_finite(ddq, nv);
    }
    for (int eh = 0; eh < 2; ++eh)
      for (int r = 0; r < 3; ++r) chain.p_e(eh, 0)[r] = chain.pf[3 * eh + r];
    chain.jacobian_level(0);
    chain.advance(qs.data(), 1);
    chain.jacobian_level(1);
    const double* J0 = chain.J(0);
    const double* J1 = chain.J(1);
    const int n = nv + 6;
    double drift[6];
    for (int r = 0; r < 6; ++r) {  // J_c = J_b - J_target; drift = (J_b' - J_target') q'; de = J_c q'
      double d = 0.0, c = 0.0;
      for (int k = 0; k < nv; ++k) {
        const double jc = J0[nv * r + k] - J0[nv * (6 + r) + k];
        d += (J1[nv * r + k] - J1[nv * (6 + r) + k]) * v[k];
        c += jc * v[k];
        kkt[n * (nv + r) + k] = jc;
        kkt[n * k + nv + r] = jc;
      }
      drift[r] = d;
      de[r] = c;
    }
    if (!closure_error(e)) return false;
    for (int r = 0; r < nv; ++r)
      for (int c = 0; c < nv; ++c) kkt[n * r + c] = M[nv * r + c];
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) kkt[n * (nv + r) + nv + c] = 0.0;
    for (int k = 0; k < nv; ++k) rhs[k] = tau_link[k] - h[k];
    const double w = omega;
    for (int r = 0; r < 6; ++r) rhs[nv + r] = -drift[r] - 2.0 * w * de[r] - w * w * e[r];
    if (!lu_solve(kkt.data(), n, rhs.data())) return false;
    for (int k = 0; k < nv; ++k) ddq[k] = rhs[k];
    for (int r = 0; r < 6; ++r) Fb[r] = rhs[nv + r];
    return all_finite(rhs.data(), n);
  }

  // The closure error e (6) = [p_b - p_t; R_t log3(R_t^T R_b)] (base axes; t: where hand b must be, fixed on
  // the object carried by hand a) from the chain's kinematics (chain.kinematics(q) done). False if not finite.
  bool closure_error(double* e) const {
    const double* Rb = chain.Rf.data();
    const double* Rt = chain.Rf.data() + 9;
    double Rrel[9], zero[3] = {0.0, 0.0, 0.0}, lg[6];
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Rrel[3 * r + c] = Rt[r] * Rb[c] + Rt[3 + r] * Rb[3 + c] + Rt[6 + r] * Rb[6 + c];
    if (!log6(Rrel, zero, lg)) return false;
    for (int r = 0; r < 3; ++r) {
      e[r] = chain.pf[r] - chain.pf[3 + r];
      e[3 + r] = Rt[3 * r] * lg[3] + Rt[3 * r + 1] * lg[4] + Rt[3 * r + 2] * lg[5];
    }
    return all_finite(e, 6);
  }

  // The closure at q (closed chain): its error e (6) (closure_error) and its Jacobian Jc (6, nv) row-major,
  // J_c = J_b - J_t (base axes, each at its frame's origin; the rows of link_acceleration's KKT system).
  // False if not finite.
  bool closure(const double* q, double* e, double* Jc) {
    if (!all_finite(q, nv)) return false;
    chain.kinematics(q);
    for (int eh = 0; eh < 2; ++eh)
      for (int r = 0; r < 3; ++r) chain.p_e(eh, 0)[r] = chain.pf[3 * eh + r];
    chain.jacobian_level(0);
    const double* J0 = chain.J(0);
    for (int r = 0; r < 6; ++r)
      for (int k = 0; k < nv; ++k) Jc[nv * r + k] = J0[nv * r + k] - J0[nv * (6 + r) + k];
    return closure_error(e) && all_finite(Jc, static_cast<std::size_t>(6) * nv);
  }

  // The held object (closed chain): its frame and hand a's frame in their joints, and its inertia.
  const int64_t* obj_chain = nullptr;  // [joint, supporting joints base to tip]
  int obj_n = 0;
  const double* obj_ff = nullptr;      // (12) the object frame in its joint
  int a_joint = 0;
  const double* a_ff = nullptr;        // (12) hand a's frame in its joint
  PayloadModel payload{0.0, nullptr, nullptr, nullptr};

  // pose (16, row-major) = [R p; 0 1] from R (9, row-major) and p (3)
  static void homogeneous(const double* R, const double* p, double* pose) {
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) pose[4 * r + k] = R[3 * r + k];
      pose[4 * r + 3] = p[r];
    }
    pose[12] = pose[13] = pose[14] = 0.0;
    pose[15] = 1.0;
  }

  // The hand wrenches ON the object F = [F_a; F_b] (12, base axes, at each hand's origin) and the object's
  // pose (16) at (q, q', q''), with F_b from link_acceleration at the same state (which left the chain's
  // kinematics at q). F_a from the object's Newton-Euler equation (eq. 48) about its origin:
  // f_a = f - f_b, m_a = n - (m_b + (p_t - p_o) x f_b) + (p_o - p_a) x f_a.
  // V (6): the object frame's velocity [p_o'; omega] (base axes).
  bool object_state(const double* q, const double* v, const double* ddq, const double* Fb, double* F, double* pose,
                    double* V) {
    std::vector<double> qs3(3 * nv);
    for (int k = 0; k < nv; ++k) {
      qs3[k] = q[k];
      qs3[nv + k] = v[k];
      qs3[2 * nv + k] = ddq[k];
    }
    double Vs[12], w[6], R[9], po[3], Ra[9], pa[3];
    if (!frame_motion(mdl, obj_chain, obj_n, obj_ff, qs3.data(), 3, Vs)) return false;
    frame_placement(chain.oR.data(), chain.op.data(), static_cast<int>(obj_chain[0]), obj_ff, R, po);
    frame_placement(chain.oR.data(), chain.op.data(), a_joint, a_ff, Ra, pa);
    wrench(payload, R, Vs, 0, w);
    const double* pt = chain.pf.data() + 3;  // where b_ee must be on the object
    double d[3] = {pt[0] - po[0], pt[1] - po[1], pt[2] - po[2]}, c[3], fa[3];
    cross3(d, Fb, c);
    for (int r = 0; r < 3; ++r) fa[r] = w[r] - Fb[r];
    const double e[3] = {po[0] - pa[0], po[1] - pa[1], po[2] - pa[2]};
    double ca[3];
    cross3(e, fa, ca);
    for (int r = 0; r < 3; ++r) {
      F[r] = fa[r];
      F[3 + r] = w[3 + r] - (Fb[3 + r] + c[r]) + ca[r];
      F[6 + r] = Fb[r];
      F[9 + r] = Fb[3 + r];
    }
    homogeneous(R, po, pose);
    for (int r = 0; r < 6; ++r) V[r] = Vs[r];
    return all_finite(F, 12);
  }

  // The object frame's pose (16, row-major) and velocity V (6) = [p_o'; omega] (base axes) at (q, q'), the
  // object attached (obj_chain). False if not finite.
  bool object_velocity(const double* q, const double* v, double* pose, double* V) {
    std::vector<double> qs2(2 * nv);
    for (int k = 0; k < nv; ++k) {
      qs2[k] = q[k];
      qs2[nv + k] = v[k];
    }
    if (!frame_motion(mdl, obj_chain, obj_n, obj_ff, qs2.data(), 2, V)) return false;
    chain.kinematics(q);
    double R[9], po[3];
    frame_placement(chain.oR.data(), chain.op.data(), static_cast<int>(obj_chain[0]), obj_ff, R, po);
    homogeneous(R, po, pose);
    return all_finite(V, 6);
  }

  int state_size() const { return rigid ? 2 * nv : 4 * nv; }

  // Dissipation the controllers do not model (all zero by default): spring damping D between motor and
  // link, viscous friction bv and Coulomb friction fc on the driven coordinate (theta elastic, q rigid),
  // the Coulomb force smoothed as fc tanh(velocity / vs).
  const double* D = nullptr;
  const double* bv = nullptr;
  const double* fc = nullptr;
  double vs = 1.0;

  double friction(int k, double w) const {
    return (bv ? bv[k] * w : 0.0) + (fc ? fc[k] * std::tanh(w / vs) : 0.0);
  }

  // The torque reaching the links at x under motor torque tau: elastic K (theta - q) + D (theta' - q')
  // (eq. 14 with spring damping), rigid tau - friction(q').
  void link_torque(const double* x, const double* tau, double* tl) const {
    const double* q = x;
    const double* v = x + nv;
    if (rigid) {
      for (int k = 0; k < nv; ++k) tl[k] = tau[k] - friction(k, v[k]);
      return;
    }
    const double* th = x + 2 * nv;
    const double* dth = x + 3 * nv;
    for (int k = 0; k < nv; ++k) tl[k] = K[k] * (th[k] - q[k]) + (D ? D[k] * (dth[k] - v[k]) : 0.0);
  }

  // dx = f(x, tau): x = [q, q', theta, theta'] (rigid: [q, q'])
  bool derivative(const double* x, const double* tau, double* dx, std::vector<double>& tl) {
    double Fb[6], e[6], de[6];
    const double* q = x;
    const double* v = x + nv;
    for (int k = 0; k < nv; ++k) dx[k] = v[k];
    tl.resize(nv);
    link_torque(x, tau, tl.data());
    if (rigid) return link_acceleration(q, v, tl.data(), dx + nv, Fb, e, de);
    const double* dth = x + 3 * nv;
    if (!link_acceleration(q, v, tl.data(), dx + nv, Fb, e, de)) return false;  // link side of eq. (26)
    for (int k = 0; k < nv; ++k) {
      dx[2 * nv + k] = dth[k];
      dx[3 * nv + k] = (tau[k] - tl[k] - friction(k, dth[k])) / B[k];  // motor side of eq. (26)
    }
    return true;
  }

  // One control period: `substeps` classical RK4 steps of h = dt / substeps with tau held; x in place.
  bool period(double* x, const double* tau, double dt, int substeps) {
    const int n = state_size();
    const double h = dt / substeps;
    std::vector<double> k1(n), k2(n), k3(n), k4(n), y(n), tl;
    for (int s = 0; s < substeps; ++s) {
      if (!derivative(x, tau, k1.data(), tl)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + 0.5 * h * k1[c];
      if (!derivative(y.data(), tau, k2.data(), tl)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + 0.5 * h * k2[c];
      if (!derivative(y.data(), tau, k3.data(), tl)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + h * k3[c];
      if (!derivative(y.data(), tau, k4.data(), tl)) return false;
      for (int c = 0; c < n; ++c) x[c] = x[c] + (h / 6.0) * (k1[c] + 2.0 * (k2[c] + k3[c]) + k4[c]);
    }
    return all_finite(x, n);
  }
};

}  // namespace dk
