// The elastic (or rigid) closed-chain plant (eq. 26; see daejnea/sim/plant.py): the link acceleration from the
// joint-space dynamics and, in closed chain, the loop closure at the acceleration level (a KKT system with
// Baumgarte stabilisation), and the fixed-step RK4 integration of one control period with the torque held.
#pragma once

#include <algorithm>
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
  std::vector<double> qs, h, M, kkt, rhs, L, W, Iw, work;
  TreeFactor fac;  // M = L^T L along the tree
  // An external wrench on the held object (a push), held over a control period: its generalized force on
  // the links ext = J_obj^T W (nv; empty: none) and W itself (6: force, moment about the object's origin,
  // base axes) for the hand wrenches of object_state.
  std::vector<double> ext;
  double push[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  PlantModel(const Model& m, const double* frames, const int64_t* ii, bool closed_, bool rigid_, double w,
             const double* K_, const double* B_)
      : mdl(m), chain(m, frames, ii), closed(closed_), rigid(rigid_), omega(w), K(K_), B(B_), nv(m.nv),
        qs(3 * m.nv), h(m.nv), M(static_cast<std::size_t>(m.nv) * m.nv), kkt((m.nv + 6) * (m.nv + 6)),
        rhs(m.nv + 6), L(static_cast<std::size_t>(m.nv) * m.nv), W(7 * static_cast<std::size_t>(m.nv)), Iw(10 * m.nj),
        work(12 * m.nj), fac(m) {}

  // q'' (nv) under the link torque tau_link; closed chain: also F_b (6), the closure error e (6) and its
  // rate de (6). False if a matrix is singular or a value is not finite.
  //
  // Open chain: M q'' = r1 = tau_link - h (+ ext). Closed chain, the KKT system (Baumgarte)
  //   M q'' + J_c^T F_b = r1,   J_c q'' = r2 = -(J_b' - J_t') q' - 2 w e' - w^2 e,
  // solved by its Schur complement on F_b: with the tree factor M = L^T L (TreeFactor), W = L^-T J_c^T
  // (nv, 6) and u = L^-T r1,  (W^T W) F_b = W^T u - r2 (a 6 x 6 Cholesky),  q'' = L^-1 (u - W F_b).
  // Where M or W^T W is not positive definite the full (nv + 6) matrix is solved by LU.
  bool link_acceleration(const double* q, const double* v, const double* tau_link, double* ddq, double* Fb,
                         double* e, double* de) {
    for (int k = 0; k < nv; ++k) {
      qs[k] = q[k];
      qs[nv + k] = v[k];
      qs[2 * nv + k] = 0.0;
    }
    if (!all_finite(q, nv) || !all_finite(v, nv)) return false;
    chain.kinematics(q);
    for (int eh = 0; eh < 2; ++eh)
      for (int r = 0; r < 3; ++r) chain.p_e(eh, 0)[r] = chain.pf[3 * eh + r];
    chain.advance(qs.data(), 1);  // the world velocities and the axes' rates
    world_inertias(mdl, chain.oR.data(), chain.op.data(), Iw.data());
    world_bias(mdl, Iw.data(), chain.S.data(), 24, chain.V.data(), 18, v, h.data(), work.data());  // n(q, q'), gravity
    crba_world(mdl, Iw.data(), chain.S.data(), 4, M.data());  // with the armature (rigid mode)
    const bool tree = fac.factor(M.data());
    for (int k = 0; k < nv; ++k) rhs[k] = tau_link[k] - h[k] + (ext.empty() ? 0.0 : ext[k]);
    if (!closed) {
      for (int k = 0; k < nv; ++k) ddq[k] = rhs[k];
      if (tree) {
        fac.solve(ddq);
      } else {
        if (!cholesky(M.data(), nv, L.data())) return false;
        cholesky_solve(L.data(), nv, ddq, ddq);
      }
      return all_finite(ddq, nv);
    }
    chain.jacobian_level(0);
    chain.jacobian_level(1);
    const double* J0 = chain.J(0);
    const double* J1 = chain.J(1);
    double* Jc = W.data();  // (nv, 7): J_c^T in columns 0..5 (schur_solve)
    double drift[6];
    for (int r = 0; r < 6; ++r) {  // J_c = J_b - J_target; drift = (J_b' - J_target') q'; de = J_c q'
      double d = 0.0, c = 0.0;
      for (int k = 0; k < nv; ++k) {
        const double jc = J0[nv * r + k] - J0[nv * (6 + r) + k];
        d += (J1[nv * r + k] - J1[nv * (6 + r) + k]) * v[k];
        c += jc * v[k];
        Jc[7 * k + r] = jc;
      }
      drift[r] = d;
      de[r] = c;
    }
    if (!closure_error(e)) return false;
    const double w = omega;
    double r2[6];
    for (int r = 0; r < 6; ++r) r2[r] = -drift[r] - 2.0 * w * de[r] - w * w * e[r];
    if (tree && schur_solve(r2, ddq, Fb)) return all_finite(ddq, nv) && all_finite(Fb, 6);
    const int n = nv + 6;  // the full matrix [[M, J_c^T], [J_c, 0]] (schur_solve reads rhs and may have left W changed)
    for (int r = 0; r < 6; ++r)
      for (int k = 0; k < nv; ++k) kkt[n * (nv + r) + k] = kkt[n * k + nv + r] = J0[nv * r + k] - J0[nv * (6 + r) + k];
    for (int r = 0; r < nv; ++r)
      for (int c = 0; c < nv; ++c) kkt[n * r + c] = M[nv * r + c];
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) kkt[n * (nv + r) + nv + c] = 0.0;
    for (int r = 0; r < 6; ++r) rhs[nv + r] = r2[r];
    if (!lu_solve(kkt.data(), n, rhs.data())) return false;
    for (int k = 0; k < nv; ++k) ddq[k] = rhs[k];
    for (int r = 0; r < 6; ++r) Fb[r] = rhs[nv + r];
    return all_finite(rhs.data(), n);
  }

  // The Schur complement solve of link_acceleration: fac factored, r1 in rhs, J_c in W (nv, 7) by columns 0..5
  // (column 6 free). False (ddq and Fb not written; W and rhs changed) if W^T W is not positive definite.
  bool schur_solve(const double* r2, double* ddq, double* Fb) {
    for (int k = 0; k < nv; ++k) W[7 * k + 6] = rhs[k];
    fac.solve_lt<7>(W.data());  // [W, u] = L^-T [J_c^T, r1]
    double S[36], LS[36], y[6];
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c <= r; ++c) {
        double acc = 0.0;
        for (int k = 0; k < nv; ++k) acc += W[7 * k + r] * W[7 * k + c];
        S[6 * r + c] = S[6 * c + r] = acc;
      }
      double acc = -r2[r];
      for (int k = 0; k < nv; ++k) acc += W[7 * k + r] * W[7 * k + 6];
      y[r] = acc;
    }
    if (!cholesky(S, 6, LS)) return false;
    cholesky_solve(LS, 6, y, y);
    for (int k = 0; k < nv; ++k) {
      const double* wk = W.data() + 7 * k;
      double acc = wk[6];
      for (int r = 0; r < 6; ++r) acc -= wk[r] * y[r];
      ddq[k] = acc;
    }
    fac.solve_l(ddq);
    for (int r = 0; r < 6; ++r) Fb[r] = y[r];
    return true;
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

  std::vector<double> motion;  // object_state's (q, q', q'') (kept: no allocation per sample)

  // The hand wrenches ON the object F = [F_a; F_b] (12, base axes, at each hand's origin) and the object's
  // pose (16) at (q, q', q''), with F_b from link_acceleration at the same state (which left the chain's
  // kinematics at q). F_a from the object's Newton-Euler equation (eq. 48) about its origin:
  // f_a = f - f_b, m_a = n - (m_b + (p_t - p_o) x f_b) + (p_o - p_a) x f_a.
  // V (6): the object frame's velocity [p_o'; omega] (base axes).
  bool object_state(const double* q, const double* v, const double* ddq, const double* Fb, double* F, double* pose,
                    double* V) {
    std::vector<double>& qs3 = motion;
    qs3.resize(3 * nv);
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
    for (int r = 0; r < 6; ++r) w[r] -= push[r];  // the hands apply what the push does not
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

  // The losses (all null by default: none): spring damping D between motor and link and viscous friction bv
  // on the driven coordinate (theta elastic, q rigid); the dry friction of a drive, Coulomb fc, static
  // fs >= fc, Stribeck velocity vst > 0 and load coefficient mu (daejnea/robots/losses.py): its level on a
  // sliding coordinate is L(w) = fc + (fs - fc) exp(-(w / vst)^2) + mu |tau_e|. Two models: "tanh" puts
  // tanh(w / vs) L(w) into the dynamics (a stiff stand-in for sign(w) L(w)); "stick-slip" (elastic mode)
  // gives each motor a mode over each substep, from its state at the start (friction_modes): sliding with
  // the sign of its velocity (sigma L(w) in the dynamics), held (at rest with a holding torque within the
  // breakaway: theta fixed) or free (at rest, breaking away: no dry friction in the dynamics), and resolves
  // what the modes cannot, a stop, a reversal, a breakaway, after the substep (dry_friction).
  const double* D = nullptr;
  const double* bv = nullptr;
  const double* fc = nullptr;
  const double* fs = nullptr;
  const double* vst = nullptr;
  const double* mu = nullptr;
  bool stick_slip = false;
  double vs = 1.0;
  std::vector<double> modes;  // stick-slip: the motors' modes over the current substep
  static constexpr double HELD = 2.0;  // the mode of a motor held at rest (the others: -1, 1 sliding, 0 free)

  // The dry friction level L(w) [N m] of coordinate k under the load torque te (terms added only where they
  // are nonzero, so that the plain Coulomb level is fc exactly).
  double dry_level(int k, double w, double te) const {
    double level = fc[k];
    if (fs[k] != fc[k]) level += (fs[k] - fc[k]) * std::exp(-(w / vst[k]) * (w / vst[k]));
    if (mu[k] != 0.0) level += mu[k] * std::fabs(te);
    return level;
  }

  static double sign(double w) { return w > 0.0 ? 1.0 : (w < 0.0 ? -1.0 : 0.0); }

  // The friction on coordinate k at velocity w under the load te: viscous and the dry friction (tanh, or
  // stick-slip sliding in the mode md).
  double friction(int k, double w, double te, double md) const {
    if (!fc) return bv ? bv[k] * w : 0.0;
    const double dry = stick_slip ? (md == 1.0 || md == -1.0 ? md * dry_level(k, w, te) : 0.0)
                                  : std::tanh(w / vs) * dry_level(k, w, te);
    return (bv ? bv[k] * w : 0.0) + dry;
  }

  // Whether period() resolves a dry friction after each substep.
  bool resolves_dry_friction() const { return stick_slip && fc != nullptr && !rigid; }

  // Motor k's elastic torque tau_e at x, and by how much the torque that holds it at rest there under tau
  // exceeds its breakaway torque: |tau - tau_e| - (fs + mu |tau_e|) (the breakaway, > 0, in brk).
  double hold_excess(const double* x, const double* tau, int k, double& brk) const {
    const double te = K[k] * (x[2 * nv + k] - x[k]) + (D ? D[k] * (x[3 * nv + k] - x[nv + k]) : 0.0);
    brk = fs[k] + mu[k] * std::fabs(te);
    return std::fabs(tau[k] - te) - brk;
  }

  // The motors' modes over a substep from x under tau (stick-slip; see above).
  void friction_modes(const double* x, const double* tau, double* md) const {
    for (int k = 0; k < nv; ++k) {
      const double w = x[3 * nv + k];
      double brk;
      md[k] = w != 0.0 ? sign(w) : (hold_excess(x, tau, k, brk) <= 0.0 && brk > 0.0 ? HELD : 0.0);
    }
  }

  // The stick-slip step of the dry friction on the motors (elastic mode), after one substep of h from x0 to
  // x (in place) with the modes md (friction_modes at x0) under tau. A motor still sliding the same way keeps
  // its step, and so does a held motor whose holding torque at x is still within its breakaway. For the
  // others the end of the step is done again, over r: a free motor, the whole step (r = h); one that
  // stopped in it, from the instant t* = h w0 / (w0 - w) its velocity crossed zero (linear in the step), with
  // the dry friction of that part taken back (at the level of x: w_f = w + sigma r L / B); a held motor that
  // breaks away, from the instant its holding torque crossed the breakaway (linear in the step), starting
  // from rest with the mean net torque of that part (w_f = sign (r / B) (breakaway + excess / 2)). The
  // friction torque f over that part is fixed implicitly by the velocity it leaves, w = w_f - r f / B (held
  // over it, it also moves theta by r (w - w_f) / 2):
  //  * stick when |B w_f / r| (the torque that stops the motor within r) <= the breakaway torque
  //    fs + mu |te| (te the elastic torque at x): w = 0; a motor at rest in x0 stays exactly where it was;
  //  * slide otherwise: w = sign(w_f) u with u = |w_f| - (r / B) L(u) in (0, |w_f|), L at the new velocity
  //    (implicit), by a safeguarded Newton iteration.
  void dry_friction(const double* x0, double* x, double h, const double* tau, const double* md) const {
    for (int k = 0; k < nv; ++k) {
      double& th = x[2 * nv + k];
      double& w = x[3 * nv + k];
      const double w0 = x0[3 * nv + k], sg = md[k];
      if ((sg == 1.0 || sg == -1.0) && sign(w) == sg) continue;  // sliding on
      double brk;
      const double excess = hold_excess(x, tau, k, brk);
      if (!(brk > 0.0)) continue;  // no dry friction on this motor
      const double te = K[k] * (th - x[k]) + (D ? D[k] * (w - x[nv + k]) : 0.0);
      double r = h, wf = w, thf = th;  // what is done again, and the state without its dry friction
      if (sg == HELD) {
        if (excess <= 0.0) continue;  // still held
        double brk0;
        const double e0 = std::min(hold_excess(x0, tau, k, brk0), 0.0);
        r = h * excess / (excess - e0);
        wf = sign(tau[k] - te) * r / B[k] * (brk + 0.5 * excess);
        thf = th + 0.5 * r * wf;
      } else if (sg != 0.0) {
        if (w == 0.0) continue;  // stopped at the end of the step: the next step's mode decides
        r = h * (1.0 - w0 / (w0 - w));
        wf = w + r / B[k] * sg * dry_level(k, w, te);
        thf = th + 0.5 * r * (wf - w);
      }
      const double a = r / B[k], W = std::fabs(wf);
      const double c0 = fc[k] + mu[k] * std::fabs(te);  // the level without the Stribeck term
      const double ds = fs[k] - fc[k];
      if (W <= a * brk) {  // stick
        th = w0 == 0.0 ? x0[2 * nv + k] : thf - 0.5 * r * wf;
        w = 0.0;
        continue;
      }
      double u = W - a * c0;  // the root without a Stribeck term
      if (ds > 0.0) {  // g(u) = u + a L(u) - W: g(0) < 0 <= g(W)
        double lo = 0.0, hi = W;
        u = std::min(std::max(W - a * (c0 + ds * std::exp(-(W / vst[k]) * (W / vst[k]))), lo), hi);
        for (int it = 0; it < 60; ++it) {
          const double z = u / vst[k], e = std::exp(-z * z);
          const double g = u + a * (c0 + ds * e) - W;
          if (g > 0.0) hi = u; else lo = u;
          const double dg = 1.0 - a * ds * 2.0 * z / vst[k] * e;
          double un = u - g / dg;
          if (!(dg > 0.0) || !(un > lo && un < hi)) un = 0.5 * (lo + hi);
          if (std::fabs(un - u) <= 1e-15 * W) { u = un; break; }
          u = un;
        }
      }
      const double wn = std::copysign(u, wf);
      th = thf + 0.5 * r * (wn - wf);
      w = wn;
    }
  }

  // The torque reaching the links at x under motor torque tau: elastic K (theta - q) + D (theta' - q')
  // (eq. 14 with spring damping), rigid tau - friction(q').
  void link_torque(const double* x, const double* tau, double* tl) const {
    const double* q = x;
    const double* v = x + nv;
    if (rigid) {
      for (int k = 0; k < nv; ++k) tl[k] = tau[k] - friction(k, v[k], tau[k], sign(v[k]));  // load: the motor torque
      return;
    }
    const double* th = x + 2 * nv;
    const double* dth = x + 3 * nv;
    for (int k = 0; k < nv; ++k) tl[k] = K[k] * (th[k] - q[k]) + (D ? D[k] * (dth[k] - v[k]) : 0.0);
  }

  // dx = f(x, tau): x = [q, q', theta, theta'] (rigid: [q, q']); stick-slip: the motors in the modes md
  // (nullptr: sliding with the signs of their velocities in x). ddq: the link acceleration q'' at x under tau
  // already evaluated (link_acceleration of link_torque(x, tau), the same push; the modes do not enter it),
  // taken as it is (nullptr: evaluated here).
  bool derivative(const double* x, const double* tau, double* dx, std::vector<double>& tl,
                  const double* md = nullptr, const double* ddq = nullptr) {
    double Fb[6], e[6], de[6];
    const double* q = x;
    const double* v = x + nv;
    for (int k = 0; k < nv; ++k) dx[k] = v[k];
    tl.resize(nv);
    link_torque(x, tau, tl.data());
    if (ddq != nullptr)
      std::copy(ddq, ddq + nv, dx + nv);
    else if (!link_acceleration(q, v, tl.data(), dx + nv, Fb, e, de))  // link side of eq. (26)
      return false;
    if (rigid) return true;
    const double* dth = x + 3 * nv;
    for (int k = 0; k < nv; ++k) {
      dx[2 * nv + k] = dth[k];
      const double mk = md ? md[k] : sign(dth[k]);
      dx[3 * nv + k] = mk == HELD ? 0.0 : (tau[k] - tl[k] - friction(k, dth[k], tl[k], mk)) / B[k];  // eq. (26)
    }
    return true;
  }

  // One control period: `substeps` classical RK4 steps of h = dt / substeps with tau held; with stick-slip
  // friction, each with the motors' modes of its start (a split of the dynamics by mode) and followed by
  // dry_friction; x in place. ddq0: the link acceleration at x under tau already evaluated (link_acceleration
  // of link_torque(x, tau) with the same push, as a loop records it at the sample): the first stage takes it
  // instead of evaluating the same dynamics again, and the period's numbers are the same to the bit
  // (nullptr: evaluated).
  std::vector<double> k1, k2, k3, k4, y, tl, x0;  // period's stages (kept: no allocation per period)
  bool period(double* x, const double* tau, double dt, int substeps, const double* ddq0 = nullptr) {
    const int n = state_size();
    const double h = dt / substeps;
    const bool dry = resolves_dry_friction();
    k1.resize(n);
    k2.resize(n);
    k3.resize(n);
    k4.resize(n);
    y.resize(n);
    x0.resize(dry ? n : 0);
    if (dry) modes.resize(nv);
    const double* sg = dry ? modes.data() : nullptr;
    for (int s = 0; s < substeps; ++s) {
      if (dry) {
        std::copy(x, x + n, x0.begin());
        friction_modes(x, tau, modes.data());
      }
      if (!derivative(x, tau, k1.data(), tl, sg, s == 0 ? ddq0 : nullptr)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + 0.5 * h * k1[c];
      if (!derivative(y.data(), tau, k2.data(), tl, sg)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + 0.5 * h * k2[c];
      if (!derivative(y.data(), tau, k3.data(), tl, sg)) return false;
      for (int c = 0; c < n; ++c) y[c] = x[c] + h * k3[c];
      if (!derivative(y.data(), tau, k4.data(), tl, sg)) return false;
      for (int c = 0; c < n; ++c) x[c] = x[c] + (h / 6.0) * (k1[c] + 2.0 * (k2[c] + k3[c]) + k4[c]);
      if (dry) dry_friction(x0.data(), x, h, tau, modes.data());
    }
    return all_finite(x, n);
  }
};

}  // namespace dk
