// The closed loop compiled end to end (daejnea/sim/loop.py is its Python reference): at each control instant
// t_k = k dt the sensing chain measures the plant's true state (Sensor), a control law (Law) gives the motor
// torque, the torque is saturated and rate limited, the sample is recorded with the plant's diagnostics, and
// the plant (plant.hpp) advances one period with the torque held (zero-order hold). The noise is drawn before
// the loop (by NumPy, in the Python chain's order), so that a run is the same as the Python loop's.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "control.hpp"
#include "kinematics.hpp"
#include "plant.hpp"
#include "status.hpp"

// The product a b rounded on its own, as NumPy's elementwise operations round it: never fused with the sum it
// goes into (a compiler may contract x + a b into one fused multiply-add, which rounds once), so that the
// sensing chain and the laws give the Python chain's numbers to the bit where NumPy's are elementwise.
inline double product(double a, double b) {
  volatile double p = a * b;
  return p;
}

namespace dk {

// A control law of the compiled loop: the torque at sample k from the measurement (q, q', theta, theta').
// A controller "slots in" by deriving from it (its arrays exported by the Python controller's compiled()).
struct Law {
  virtual ~Law() = default;
  // tau (nv) at sample k (t_k = k dt) from the measured q, dq, theta, dtheta (nv each); the status.
  virtual Status command(int k, const double* q, const double* dq, const double* th, const double* dth,
                         double* tau) = 0;
  // the number of plan samples the law can be called at (k in [0, samples))
  virtual int samples() const = 0;
  // the torque applied over the period of sample k when the limits changed the command (default: unused)
  virtual void applied(int, const double*) {}
  // whether the law reads the hands' wrenches (wrist sensors); the loop then gives them before each command
  virtual bool wants_wrenches() const { return false; }
  virtual void wrenches(const double*) {}
};

// The robust controller (daejnea/control/robust.py): tau = ff_k - H e - H_w w - H_f z_f (+ r) with
// e = desired_k - [q, q', theta, theta'], w += dt e_q and z_f += dt e_f once per sample, e_f = C K (e_theta - e_q)
// from the deflections or U_k^T (F_d,k - F) from the wrist sensors' wrenches F (set by the loop before the call);
// with the sensors and K^-1 J^T U given (sensed_state), e_theta += K^-1 J^T U b first, b = e_f - C K (e_theta - e_q)
// low-passed (gain a per sample, from its first sample's value): the state's internal wrench the sensors'.
// Options: the motor-side disturbance observer r (friction.py, MotorDisturbanceObserver: bandwidth L > 0) fed
// with the torque applied less the friction fed forward; the bumpless start (pinv(H_w) and the torque held: at
// the first sample w = pinv(H_w) (ff_0 - H e_0 - H_f z_f - tau_held), the first command the torque held).
struct RobustLaw : Law {
  int nv, T, nz;
  double dt;
  std::vector<double> ff, desired, H, Hw, CK, Hf, w, zf, e, u;
  int last;
  // the options (empty: off)
  std::vector<double> friction;                  // (T, nv): fed forward (in ff), taken off the observer's input
  double L = 0.0;                                // the observer's bandwidth [rad/s] (0: none)
  std::vector<double> B, K, D;                   // the observer's model (nv each)
  std::vector<double> p0, sum, r, tau_e, tau_e0, held;  // its state
  bool obs_started = false, obs_last = false;
  std::vector<double> Hw_pinv, tau_held, rest;   // the bumpless start
  std::vector<double> Fd, U, Fm, dF;             // the wrist sensors: F_d (T, 12), U (T, 12, 6), F measured (12)
  std::vector<double> KiJtU, ef, efd, bias;      // K^-1 J^T U (nv, 6), e_f, e_f less the deflections', b (6)
  double bias_gain = 0.0;                        // the low-pass's gain per sample
  bool bias_started = false;
  RobustLaw(int nv_, int T_, int nz_, double dt_, const double* ff_, const double* desired_, const double* H_,
            const double* Hw_, const double* CK_, const double* Hf_, const double* w0, const double* zf0, int last_)
      : nv(nv_), T(T_), nz(nz_), dt(dt_), ff(ff_, ff_ + static_cast<std::size_t>(T_) * nv_),
        desired(desired_, desired_ + static_cast<std::size_t>(T_) * 4 * nv_), H(H_, H_ + 4 * nv_ * nv_),
        Hw(Hw_, Hw_ + nv_ * nv_), CK(CK_ ? CK_ : Hw_, CK_ ? CK_ + 6 * nv_ : Hw_), Hf(Hf_, Hf_ + nv_ * nz_),
        w(w0, w0 + nv_), zf(zf0, zf0 + nz_), e(4 * nv_), u(nv_), last(last_) {}
  int samples() const override { return T; }
  bool wants_wrenches() const override { return !Fd.empty(); }
  void wrenches(const double* F) override { std::copy(F, F + 12, Fm.begin()); }

  // the observer (bandwidth L, the model's B, K, spring damping D) from its state (p0, sum, r: nv each, or
  // null: not started; tau_e0 and the input held: the last sample's, null: none)
  void set_observer(double L_, const double* B_, const double* K_, const double* D_, const double* friction_,
                    const double* p0_, const double* sum_, const double* r_, const double* tau_e0_,
                    const double* held_) {
    L = L_;
    B.assign(B_, B_ + nv);
    K.assign(K_, K_ + nv);
    D.assign(D_, D_ + nv);
    if (friction_) friction.assign(friction_, friction_ + static_cast<std::size_t>(T) * nv);
    p0.assign(nv, 0.0);
    sum.assign(sum_, sum_ + nv);
    r.assign(r_, r_ + nv);
    tau_e.assign(nv, 0.0);
    tau_e0.assign(nv, 0.0);
    held.assign(nv, 0.0);
    obs_started = p0_ != nullptr;
    if (p0_) std::copy(p0_, p0_ + nv, p0.begin());
    obs_last = tau_e0_ != nullptr;
    if (tau_e0_) std::copy(tau_e0_, tau_e0_ + nv, tau_e0.begin());
    if (held_) std::copy(held_, held_ + nv, held.begin());
  }
  void set_bumpless(const double* pinv, const double* tau_held_) {
    Hw_pinv.assign(pinv, pinv + static_cast<std::size_t>(nv) * nv);
    tau_held.assign(tau_held_, tau_held_ + nv);
    rest.assign(nv, 0.0);
  }
  void set_wrenches(const double* Fd_, const double* U_, const double* KiJtU_, double bias_gain_,
                    const double* bias_) {
    Fd.assign(Fd_, Fd_ + static_cast<std::size_t>(T) * 12);
    U.assign(U_, U_ + static_cast<std::size_t>(T) * 72);
    if (KiJtU_) KiJtU.assign(KiJtU_, KiJtU_ + static_cast<std::size_t>(nv) * 6);
    ef.assign(6, 0.0);
    efd.assign(6, 0.0);
    bias_gain = bias_gain_;
    bias_started = bias_ != nullptr;
    bias.assign(6, 0.0);
    if (bias_) std::copy(bias_, bias_ + 6, bias.begin());
    Fm.assign(12, 0.0);
    dF.assign(12, 0.0);
  }

  // the observer's update at a new sample (MotorDisturbanceObserver.update), r in place
  void observe(const double* q, const double* dq, const double* th, const double* dth) {
    for (int i = 0; i < nv; ++i) tau_e[i] = product(K[i], th[i] - q[i]) + product(D[i], dth[i] - dq[i]);
    if (!obs_started) {
      for (int i = 0; i < nv; ++i) p0[i] = product(B[i], dth[i]);
      obs_started = true;
    } else if (obs_last) {
      for (int i = 0; i < nv; ++i) {
        const double a = held[i] - product(0.5, tau_e0[i] + tau_e[i]);
        sum[i] = sum[i] + product(dt, a - r[i]);
        r[i] = product(L, sum[i] - (product(B[i], dth[i]) - p0[i]));
      }
    }
    tau_e0 = tau_e;
    std::fill(held.begin(), held.end(), 0.0);
    obs_last = true;
  }

  void applied(int k, const double* tau) override {
    if (L == 0.0) return;
    const double* f = friction.empty() ? nullptr : friction.data() + static_cast<std::size_t>(k) * nv;
    for (int i = 0; i < nv; ++i) held[i] = f ? tau[i] - f[i] : tau[i];
  }

  Status command(int k, const double* q, const double* dq, const double* th, const double* dth,
                 double* tau) override {
    const double* d = desired.data() + static_cast<std::size_t>(k) * 4 * nv;
    const double* m[4] = {q, dq, th, dth};
    for (int b = 0; b < 4; ++b)
      for (int i = 0; i < nv; ++i) {
        if (!std::isfinite(m[b][i])) return Status::NON_FINITE;
        e[b * nv + i] = d[b * nv + i] - m[b][i];  // e_q, e_q', e_theta, e_theta'
      }
    if (wants_wrenches()) {
      if (!all_finite(Fm.data(), 12)) return Status::NON_FINITE;
      // e_f = U_k^T (F_d,k - F), and (sensed_state) less the deflections' C K (e_theta - e_q)
      const double* fd = Fd.data() + static_cast<std::size_t>(k) * 12;
      const double* Uk = U.data() + static_cast<std::size_t>(k) * 72;  // (12, 6)
      for (int c = 0; c < 12; ++c) dF[c] = fd[c] - Fm[c];
      for (int r_ = 0; r_ < 6; ++r_) {
        double s = 0.0, sd = 0.0;
        for (int c = 0; c < 12; ++c) s += Uk[6 * c + r_] * dF[c];
        ef[r_] = s;
        if (KiJtU.empty()) continue;
        for (int i = 0; i < nv; ++i) sd += CK[nv * r_ + i] * (e[2 * nv + i] - e[i]);
        efd[r_] = s - sd;
      }
    }
    if (wants_wrenches() && !KiJtU.empty()) {
      if (k != last) {  // the bias's low-pass, once per sample
        for (int r_ = 0; r_ < 6; ++r_)
          bias[r_] = bias_started ? bias[r_] + product(bias_gain, efd[r_] - bias[r_]) : efd[r_];
        bias_started = true;
      }
      for (int i = 0; i < nv; ++i) {
        double s = 0.0;
        for (int r_ = 0; r_ < 6; ++r_) s += KiJtU[6 * i + r_] * bias[r_];
        e[2 * nv + i] += s;
      }
    }
    const bool fresh = k != last, first = last < 0;
    if (fresh) {  // the integrals of the link error and of the internal wrench's, once per sample
      for (int i = 0; i < nv; ++i) w[i] += product(dt, e[i]);
      if (!CK.empty() && nz > 0) {
        if (wants_wrenches()) {  // e_f = U_k^T (F_d,k - F)
          for (int r_ = 0; r_ < nz; ++r_) zf[r_] += product(dt, ef[r_]);
        } else {
          for (int r_ = 0; r_ < nz; ++r_) {
            double s = 0.0;
            for (int i = 0; i < nv; ++i) s += CK[nv * r_ + i] * (e[2 * nv + i] - e[i]);
            zf[r_] += product(dt, s);
          }
        }
      }
      last = k;
    }
    const double* f = ff.data() + static_cast<std::size_t>(k) * nv;
    if (fresh && first && !Hw_pinv.empty()) {  // bumpless: H_w w = ff - H e - H_f z_f - tau_held (least squares)
      for (int r_ = 0; r_ < nv; ++r_) {
        double he = 0.0, hf = 0.0;
        for (int c = 0; c < 4 * nv; ++c) he += H[4 * nv * r_ + c] * e[c];
        for (int c = 0; c < nz; ++c) hf += Hf[nz * r_ + c] * zf[c];
        rest[r_] = (nz > 0 ? (f[r_] - he) - hf : f[r_] - he) - tau_held[r_];
      }
      for (int r_ = 0; r_ < nv; ++r_) {
        double s = 0.0;
        for (int c = 0; c < nv; ++c) s += Hw_pinv[nv * r_ + c] * rest[c];
        w[r_] = s;
      }
    }
    for (int r_ = 0; r_ < nv; ++r_) {
      double he = 0.0, hw = 0.0, hf = 0.0;
      for (int c = 0; c < 4 * nv; ++c) he += H[4 * nv * r_ + c] * e[c];
      for (int c = 0; c < nv; ++c) hw += Hw[nv * r_ + c] * w[c];
      for (int c = 0; c < nz; ++c) hf += Hf[nz * r_ + c] * zf[c];
      tau[r_] = nz > 0 ? (f[r_] - he - hw) - hf : f[r_] - he - hw;
    }
    if (L > 0.0) {  // the disturbance observer's estimate, added; its input the torque returned (or applied)
      if (fresh) observe(q, dq, th, dth);
      for (int i = 0; i < nv; ++i) tau[i] = tau[i] + r[i];
      applied(k, tau);
    }
    return Status::OK;
  }
};

// Feedback linearization (daejnea/control/fl.py, eqs 56-58) on the compiled estimator and law (control.hpp):
// held = tau_k + w (tau_k - tau_{k-1}), w = 1/2 when the hold is extrapolated and the previous call was at
// k - 1 (else 0), plus the model's friction along the plan.
struct FLLaw : Law {
  ChainController& ctl;
  std::vector<double>& M;
  int nv, T;
  std::vector<double> qd, Fd, gains, kforce, B, friction, tau, prev, d4q, thdd, qs, F, Vc, oMc, te;
  bool hold;
  int prev_k;
  FLLaw(ChainController& c, std::vector<double>& M_, int nv_, int T_, const double* qd_, const double* Fd_,
        const double* gains_, const double* kforce_, const double* B_, const double* friction_, bool hold_,
        int prev_k_, const double* prev_)
      : ctl(c), M(M_), nv(nv_), T(T_), qd(qd_, qd_ + static_cast<std::size_t>(T_) * 5 * nv_),
        Fd(Fd_, Fd_ + static_cast<std::size_t>(T_) * 36), gains(gains_, gains_ + 4 * nv_), kforce(kforce_, kforce_ + 2),
        B(B_, B_ + nv_), friction(friction_ ? friction_ : B_, friction_ ? friction_ + static_cast<std::size_t>(T_) * nv_ : B_),
        tau(nv_), prev(prev_, prev_ + nv_), d4q(nv_), thdd(nv_), qs(4 * nv_), F(24), Vc(18), oMc(16), te(2 * nv_),
        hold(hold_), prev_k(prev_k_) {}
  int samples() const override { return T; }
  Status command(int k, const double* q, const double* dq, const double* th, const double* dth,
                 double* held) override {
    Estimate est{qs.data(), F.data(), Vc.data(), oMc.data(), te.data()};
    Status status = Status::OK;
    if (!ctl.estimate(q, dq, th, dth, est, M, status)) return status;
    if (!ctl.law(est, qd.data() + static_cast<std::size_t>(k) * 5 * nv, Fd.data() + static_cast<std::size_t>(k) * 36,
                 gains.data(), kforce.data(), B.data(), tau.data(), d4q.data(), thdd.data(), status))
      return status;
    const bool extrapolate = hold && prev_k >= 0 && prev_k == k - 1;
    const double wgt = extrapolate ? 0.5 : 0.0;
    const double* before = extrapolate ? prev.data() : tau.data();
    for (int i = 0; i < nv; ++i) held[i] = tau[i] + wgt * (tau[i] - before[i]);
    if (!friction.empty()) {
      const double* f = friction.data() + static_cast<std::size_t>(k) * nv;
      for (int i = 0; i < nv; ++i) held[i] = held[i] + f[i];
    }
    prev = tau;
    prev_k = k;
    return Status::OK;
  }
};

// Computed torque (daejnea/control/ct.py) on the rigid model (the motor inertia as armature):
// tau = RNEA_B(q, q', q_d'' + Kd (q_d' - q') + Kp (q_d - q), -F_d) + the model's friction along the plan.
struct CTLaw : Law {
  const Model& mdl;
  int nv, T;
  std::vector<double> qd, Fd, Kp, Kd, heads, friction, qs, wf, out;
  CTLaw(const Model& m, int T_, const double* qd_, const double* Fd_, const double* Kp_, const double* Kd_,
        const double* heads_, const double* friction_)
      : mdl(m), nv(m.nv), T(T_), qd(qd_, qd_ + static_cast<std::size_t>(T_) * 3 * m.nv),
        Fd(Fd_, Fd_ + static_cast<std::size_t>(T_) * 12), Kp(Kp_, Kp_ + m.nv), Kd(Kd_, Kd_ + m.nv),
        heads(heads_, heads_ + 12), friction(friction_ ? friction_ : Kp_, friction_ ? friction_ + static_cast<std::size_t>(T_) * m.nv : Kp_),
        qs(3 * m.nv), wf(24), out(m.nv) {}
  int samples() const override { return T; }
  Status command(int k, const double* q, const double* dq, const double* th, const double* dth,
                 double* tau) override {
    const double* m[4] = {q, dq, th, dth};
    for (int b = 0; b < 4; ++b)
      if (!all_finite(m[b], nv)) return Status::NON_FINITE;
    const double* d = qd.data() + static_cast<std::size_t>(k) * 3 * nv;  // q_d, q_d', q_d''
    for (int i = 0; i < nv; ++i) {
      const double ev = d[nv + i] - dq[i], ep = d[i] - q[i];
      const double kv = product(Kd[i], ev), kp = product(Kp[i], ep);
      const double a = d[2 * nv + i] + kv;
      qs[i] = q[i];
      qs[nv + i] = dq[i];
      qs[2 * nv + i] = a + kp;
    }
    const double* f = Fd.data() + static_cast<std::size_t>(k) * 12;
    for (int e = 0; e < 2; ++e) {  // per hand: its head, then the wrench the arm receives, -F_d
      for (int c = 0; c < 6; ++c) {
        wf[12 * e + c] = heads[6 * e + c];
        wf[12 * e + 6 + c] = -f[6 * e + c];
      }
    }
    if (!rnea(mdl, qs.data(), 3, wf.data(), 2, 0, out.data())) return Status::NON_FINITE;
    if (friction.empty()) {
      std::copy(out.begin(), out.end(), tau);
    } else {
      const double* fr = friction.data() + static_cast<std::size_t>(k) * nv;
      for (int i = 0; i < nv; ++i) tau[i] = out[i] + fr[i];
    }
    return Status::OK;
  }
};

// The passivity-based impedance controller (daejnea/control/passivity.py) on the motor side, with the plan's
// tau_d,k (mid-period), theta_d,k, theta_d,k' and the corrections tau_c:
//   u = tau_c + K_theta (theta_d + K^-1 tau_c - theta) + D_theta (theta_d' - theta'),
//   tau = tau_d,k + u, or with the torque feedback K_T > 0: tau = tau_d,k + K_T (tau_e_d,k - K (theta - q)) + (1 + K_T) u;
// tau_c = (integral N K_y) z + (force_integral J^T U) z_f with z += dt N^T e_q and z_f += dt C K (e_theta - e_q),
// once per sample while the plan moves (moving_k != 0), e = desired - measured.
struct PassivityLaw : Law {
  int nv, T, r;  // joints, plan samples, the closure's tangent dimension
  double dt, KT;
  std::vector<double> ff, qd, thd, moving, tau_ed, K, Kinv, Kt, D, NKy, Nt, CK, JtU, z, zf, tc, eq, ef, a, b;
  int last;  // the last sample integrated (-1: none)
  PassivityLaw(int nv_, int T_, int r_, double dt_, double KT_, const double* ff_, const double* qd_,
               const double* thd_, const double* moving_, const double* tau_ed_, const double* K_,
               const double* Kinv_, const double* Kt_, const double* D_, const double* NKy_, const double* Nt_,
               const double* CK_, const double* JtU_, const double* z0, const double* zf0, const double* tc0,
               int last_)
      : nv(nv_), T(T_), r(r_), dt(dt_), KT(KT_), ff(ff_, ff_ + static_cast<std::size_t>(T_) * nv_),
        qd(qd_, qd_ + static_cast<std::size_t>(T_) * 2 * nv_), thd(thd_, thd_ + static_cast<std::size_t>(T_) * 2 * nv_),
        moving(moving_, moving_ + T_), tau_ed(tau_ed_, tau_ed_ + static_cast<std::size_t>(T_) * nv_), K(K_, K_ + nv_),
        Kinv(Kinv_, Kinv_ + nv_), Kt(Kt_, Kt_ + nv_ * nv_), D(D_, D_ + nv_ * nv_), NKy(NKy_, NKy_ + nv_ * r_),
        Nt(Nt_, Nt_ + r_ * nv_), CK(CK_, CK_ + 6 * nv_), JtU(JtU_, JtU_ + nv_ * 6), z(z0, z0 + r_), zf(zf0, zf0 + 6),
        tc(tc0, tc0 + nv_), eq(nv_), ef(nv_), a(nv_), b(nv_), last(last_) {}
  int samples() const override { return T; }
  Status command(int k, const double* q, const double* dq, const double* th, const double* dth,
                 double* tau) override {
    const double* m[4] = {q, dq, th, dth};
    for (int c = 0; c < 4; ++c)
      if (!all_finite(m[c], nv)) return Status::NON_FINITE;
    const double* qk = qd.data() + static_cast<std::size_t>(k) * 2 * nv;   // q_d, q_d'
    const double* tk = thd.data() + static_cast<std::size_t>(k) * 2 * nv;  // theta_d, theta_d'
    if (k != last) {  // the integrals, once per sample, while the plan moves
      if (moving[k] != 0.0) {
        for (int i = 0; i < nv; ++i) {
          eq[i] = qk[i] - q[i];
          ef[i] = (tk[i] - th[i]) - eq[i];
        }
        for (int c = 0; c < r; ++c) {
          double s = 0.0;
          for (int i = 0; i < nv; ++i) s += Nt[nv * c + i] * eq[i];
          z[c] += product(dt, s);
        }
        for (int c = 0; c < 6; ++c) {
          double s = 0.0;
          for (int i = 0; i < nv; ++i) s += CK[nv * c + i] * ef[i];
          zf[c] += product(dt, s);
        }
        for (int i = 0; i < nv; ++i) {
          double s = 0.0, f = 0.0;
          for (int c = 0; c < r; ++c) s += NKy[r * i + c] * z[c];
          for (int c = 0; c < 6; ++c) f += JtU[6 * i + c] * zf[c];
          tc[i] = s + f;
        }
      }
      last = k;
    }
    for (int i = 0; i < nv; ++i) {
      a[i] = (tk[i] + product(Kinv[i], tc[i])) - th[i];  // theta_r - theta
      b[i] = tk[nv + i] - dth[i];
    }
    const double* f = ff.data() + static_cast<std::size_t>(k) * nv;
    const double* te = tau_ed.data() + static_cast<std::size_t>(k) * nv;
    for (int i = 0; i < nv; ++i) {
      double ka = 0.0, db = 0.0;
      for (int c = 0; c < nv; ++c) ka += Kt[nv * i + c] * a[c];
      for (int c = 0; c < nv; ++c) db += D[nv * i + c] * b[c];
      const double u = (tc[i] + ka) + db;
      tau[i] = KT == 0.0 ? f[i] + u
                         : (f[i] + product(KT, te[i] - product(K[i], th[i] - q[i]))) + product(1.0 + KT, u);
    }
    return Status::OK;
  }
};

// The measurement and actuation chain (daejnea/sim/sensing.py, SensedController without an observer):
// noise (drawn up front, (n, 4, nv): q, theta, q', theta'), encoders, differencing, low-pass filter, delay;
// then the torque saturated and rate limited.
struct Sensor {
  int nv, n_noise;
  double dt, link_step, motor_step;  // quantization steps [rad] (0: exact)
  std::vector<double> noise;         // (n_noise, 4, nv), empty: no noise
  double sigma[4];                   // q, theta, q', theta'
  bool difference;
  double alpha;                      // the filter's (< 0: none)
  int delay;
  std::vector<double> bounds, steps, command;  // saturation (nv), rate steps (nv), the last command (nv)
  bool has_command;
  std::vector<double> previous, filtered, queue, cur;
  bool has_previous = false, has_filtered = false;
  int64_t saturated = 0, rate_limited = 0;
  int k = 0;  // the samples measured so far

  Sensor(int nv_, double dt_, double link_step_, double motor_step_, const double* noise_, int n_noise_,
         const double* sigma_, bool difference_, double alpha_, int delay_, const double* bounds_,
         const double* steps_, const double* command_)
      : nv(nv_), n_noise(noise_ ? n_noise_ : 0), dt(dt_), link_step(link_step_), motor_step(motor_step_),
        noise(noise_ ? noise_ : sigma_, noise_ ? noise_ + static_cast<std::size_t>(n_noise_) * 4 * nv_ : sigma_),
        difference(difference_), alpha(alpha_), delay(delay_), bounds(bounds_ ? bounds_ : sigma_, bounds_ ? bounds_ + nv_ : sigma_),
        steps(steps_ ? steps_ : sigma_, steps_ ? steps_ + nv_ : sigma_),
        command(command_ ? command_ : sigma_, command_ ? command_ + nv_ : sigma_), has_command(command_ != nullptr),
        previous(2 * nv_), filtered(2 * nv_), queue(static_cast<std::size_t>(delay_ + 1) * 4 * nv_), cur(4 * nv_) {
    for (int i = 0; i < 4; ++i) sigma[i] = sigma_[i];
    if (!steps_) command.clear();
  }

  // The wrist force/torque sensors (set_wrist): their noise drawn up front (n, 12) and sigma [N, N m], delayed
  // like the encoders.
  std::vector<double> wnoise, wqueue;
  double wsigma = 0.0;
  int n_wnoise = 0, wk = 0;
  void set_wrist(double sigma_, const double* noise_, int n_) {
    wsigma = sigma_;
    n_wnoise = noise_ ? n_ : 0;
    if (noise_) wnoise.assign(noise_, noise_ + static_cast<std::size_t>(n_) * 12);
    wqueue.assign(static_cast<std::size_t>(delay + 1) * 12, 0.0);
  }
  // The wrenches (12) the controller reads at this sample from the hands' true wrenches F (12); false when the
  // noise drawn does not reach this sample.
  bool wrench(const double* F, double* out) {
    if (wqueue.empty()) wqueue.assign(static_cast<std::size_t>(delay + 1) * 12, 0.0);
    const int slots = delay + 1;
    double* c = wqueue.data() + static_cast<std::size_t>(wk % slots) * 12;
    if (!wnoise.empty()) {
      if (wk >= n_wnoise) return false;
      const double* n = wnoise.data() + static_cast<std::size_t>(wk) * 12;
      for (int i = 0; i < 12; ++i) c[i] = F[i] + product(wsigma, n[i]);
    } else {
      std::copy(F, F + 12, c);
    }
    const int j = std::max(0, wk - delay);
    const double* m = wqueue.data() + static_cast<std::size_t>(j % slots) * 12;
    std::copy(m, m + 12, out);
    ++wk;
    return true;
  }

  static double quantize(double x, double step) { return step > 0.0 ? product(step, std::nearbyint(x / step)) : x; }

  // The measurement (4 nv: q, q', theta, theta') the controller gets at this sample from the true state.
  // False when the noise drawn does not reach this sample.
  bool measure(const double* q, const double* dq, const double* th, const double* dth, double* out) {
    double* c = cur.data();
    const double* src[4] = {q, dq, th, dth};
    for (int b = 0; b < 4; ++b) std::copy(src[b], src[b] + nv, c + b * nv);
    if (!noise.empty()) {
      if (k >= n_noise) return false;
      const double* n = noise.data() + static_cast<std::size_t>(k) * 4 * nv;  // rows q, theta, q', theta'
      for (int i = 0; i < nv; ++i) {
        const double a = product(sigma[0], n[i]), b = product(sigma[1], n[nv + i]),
                     d = product(sigma[2], n[2 * nv + i]), f = product(sigma[3], n[3 * nv + i]);
        c[i] = c[i] + a;
        c[2 * nv + i] = c[2 * nv + i] + b;
        c[nv + i] = c[nv + i] + d;
        c[3 * nv + i] = c[3 * nv + i] + f;
      }
    }
    for (int i = 0; i < nv; ++i) {
      c[i] = quantize(c[i], link_step);
      c[2 * nv + i] = quantize(c[2 * nv + i], motor_step);
    }
    if (difference) {
      if (!has_previous) {
        for (int i = 0; i < nv; ++i) {
          previous[i] = c[i];
          previous[nv + i] = c[2 * nv + i];
        }
      }
      for (int i = 0; i < nv; ++i) {
        const double dqk = (c[i] - previous[i]) / dt, dthk = (c[2 * nv + i] - previous[nv + i]) / dt;
        previous[i] = c[i];
        previous[nv + i] = c[2 * nv + i];
        c[nv + i] = dqk;
        c[3 * nv + i] = dthk;
      }
      has_previous = true;
    }
    if (alpha >= 0.0) {
      if (!has_filtered) {
        for (int i = 0; i < nv; ++i) {
          filtered[i] = c[nv + i];
          filtered[nv + i] = c[3 * nv + i];
        }
        has_filtered = true;
      }
      for (int i = 0; i < nv; ++i) {
        const double uq = c[nv + i] - filtered[i], ut = c[3 * nv + i] - filtered[nv + i];
        const double sq = product(alpha, uq), st = product(alpha, ut);
        filtered[i] = filtered[i] + sq;
        filtered[nv + i] = filtered[nv + i] + st;
        c[nv + i] = filtered[i];
        c[3 * nv + i] = filtered[nv + i];
      }
    }
    const int slots = delay + 1;
    std::copy(c, c + 4 * nv, queue.data() + static_cast<std::size_t>(k % slots) * 4 * nv);
    const int j = std::max(0, k - delay);  // the sample the controller gets now
    const double* m = queue.data() + static_cast<std::size_t>(j % slots) * 4 * nv;
    std::copy(m, m + 4 * nv, out);
    ++k;
    return true;
  }

  // np.clip(x, lo, hi) (a NaN stays, and counts as changed)
  static double clip(double x, double lo, double hi, int64_t& changed) {
    if (std::isnan(x)) {
      ++changed;
      return x;
    }
    const double y = std::min(std::max(x, lo), hi);
    if (y != x) ++changed;
    return y;
  }

  // The torque the motors get: saturated, then rate limited from the last command.
  void limit(double* tau) {
    if (!bounds.empty())
      for (int i = 0; i < nv; ++i) tau[i] = clip(tau[i], -bounds[i], bounds[i], saturated);
    if (steps.empty()) return;
    if (has_command)
      for (int i = 0; i < nv; ++i) {
        const double lo = command[i] - steps[i], hi = command[i] + steps[i];
        tau[i] = clip(tau[i], lo, hi, rate_limited);
      }
    command.assign(tau, tau + nv);
    has_command = true;
  }
};

// The model observer (daejnea/sim/sensing.py, ModelObserver, behind SensedController's delay of d samples): the
// controllers' model plant predicts its state over each period under the torque held, and the measured
// positions correct it, x += alpha e, x' += (beta / dt) e (e = x_measured - x_predicted, x = q and theta). At call
// k the measurement is of sample j = max(0, k - d): it is new when k = 0 or j > 0 (the state then follows it),
// and the estimate is the state predicted through the torques held over periods j .. k - 1.
struct Observer {
  PlantModel& model;
  int nv, substeps, delay;
  double dt, alpha, beta_dt;
  std::vector<double> x, y, held;  // the state at the last measured sample, a prediction, every torque held
  bool started = false;
  int calls = 0;
  Observer(PlantModel& m, double dt_, double alpha_, double beta_dt_, int substeps_, int delay_, int n_steps)
      : model(m), nv(m.nv), substeps(substeps_), delay(delay_), dt(dt_), alpha(alpha_), beta_dt(beta_dt_),
        x(4 * m.nv), y(4 * m.nv), held(static_cast<std::size_t>(std::max(n_steps, 1)) * m.nv) {}

  // The estimate (4 nv) at call k from the measurement m (4 nv); false if a prediction is not finite.
  bool observe(int k, const double* m, double* out) {
    const int j = std::max(0, k - delay);
    if (k == 0 || j > 0) {  // the measurement of sample j is new
      if (!started) {
        std::copy(m, m + 4 * nv, x.begin());
        started = true;
      } else {
        if (!model.period(x.data(), held.data() + static_cast<std::size_t>(j - 1) * nv, dt, substeps)) return false;
        for (int b = 0; b < 4; b += 2)  // q (its rate q'), then theta (theta')
          for (int i = 0; i < nv; ++i) {
            const double e = m[b * nv + i] - x[b * nv + i];
            x[b * nv + i] = x[b * nv + i] + product(alpha, e);
            x[(b + 1) * nv + i] = x[(b + 1) * nv + i] + product(beta_dt, e);
          }
      }
      if (k == j) {
        std::copy(x.begin(), x.end(), out);
        return true;
      }
    }
    y = x;  // k > j: predicted from the measured sample to now
    for (int p = j; p < k; ++p)
      if (!model.period(y.data(), held.data() + static_cast<std::size_t>(p) * nv, dt, substeps)) return false;
    std::copy(y.begin(), y.end(), out);
    return true;
  }

  // the torque held from this call on
  void hold(const double* tau) {
    if (static_cast<std::size_t>(calls + 1) * nv <= held.size())
      std::copy(tau, tau + nv, held.data() + static_cast<std::size_t>(calls) * nv);
    ++calls;
  }
};

// The records of a run (caller-allocated, rows per sample k = 0..n_steps): the state X (T, nx), the torque
// TAU (T, nv), the link acceleration DDQ (T, nv), closed chain F (T, 12), POSE (T, 16), V (T, 6), E, DE (T, 6)
// (null: not recorded), what the controller measured MEAS (n_steps, 4 nv) (null: no sensing).
struct LoopRecords {
  double *X, *TAU, *DDQ, *F, *POSE, *V, *E, *DE, *MEAS;
};

// How a run ended: the samples recorded, whether (and when, t = at_step dt) it diverged, the status of a
// failure (the law's, or the diagnostics' SINGULAR) at sample `at_step`, the controller's calls.
struct LoopOutcome {
  int samples = 0;
  bool diverged = false;
  Status status = Status::OK;
  int where = 0;  // 0: none, 1: the law failed, 2: the diagnostics, 3: the noise ran out, 4: a non-finite torque
  int at_step = 0;
  int calls = 0;
};

// The push's generalized force on the links ext = J_obj(q)^T W (the object frame's Jacobian, base axes at its
// origin), from the plant's attached object (obj_chain: [joint, supporting joints base to tip]).
inline void push_force(PlantModel& p, const double* q, const double* W, std::vector<double>& ext) {
  const Model& mdl = p.mdl;
  std::vector<double> X(12 * mdl.nj), oR(9 * mdl.nj), op(3 * mdl.nj), S(6 * mdl.nj);
  forward_kinematics(mdl, q, X.data(), oR.data(), op.data());
  spatial_axes(mdl, oR.data(), op.data(), 1, S.data());
  double R[9], po[3];
  frame_placement(oR.data(), op.data(), static_cast<int>(p.obj_chain[0]), p.obj_ff, R, po);
  ext.assign(mdl.nv, 0.0);
  for (int c = 1; c < p.obj_n; ++c) {
    const int i = static_cast<int>(p.obj_chain[c]);
    if (i <= 0) continue;
    const double* s = S.data() + 6 * i;
    double w[3];
    cross3(s + 3, po, w);
    ext[mdl.vidx(i)] = W[0] * (s[0] + w[0]) + W[1] * (s[1] + w[1]) + W[2] * (s[2] + w[2]) + W[3] * s[3] +
                       W[4] * s[4] + W[5] * s[5];
  }
}

// The run: n_steps control periods of dt from the state x (in place), `substeps` RK4 steps each, the push
// W (6) over the periods k with pushed[k] != 0 (T entries; null: none), the divergence limit on |x|.
inline LoopOutcome run_loop(PlantModel& plant, Law& law, Sensor* sensor, Observer* observer, double* x, int n_steps,
                            double dt, int substeps, double limit, const double* pushed, const double* W,
                            const LoopRecords& rec) {
  const int nv = plant.nv, nx = plant.state_size();
  std::vector<double> tau(nv), m(4 * nv), mo(4 * nv), tl(nv), ddq(nv), Fb(6), e(6), de(6), F(12), pose(16), V(6);
  std::vector<double> Fw(12), zero(nv, 0.0);  // the wrenches a law reads, a zero torque
  LoopOutcome out;
  bool on = false;
  for (int k = 0; k <= n_steps; ++k) {
    const double* q = x;
    const double* v = x + nv;
    const double* th = plant.rigid ? x : x + 2 * nv;
    const double* dth = plant.rigid ? x + nv : x + 3 * nv;
    if (k < n_steps) {
      const double* mq = q;
      const double* mv = v;
      const double* mt = th;
      const double* md = dth;
      if (sensor) {
        if (!sensor->measure(q, v, th, dth, m.data())) {
          out.where = 3;
          out.status = Status::NON_FINITE;
          out.at_step = k;
          out.samples = k;
          return out;
        }
        const double* est = m.data();
        if (observer) {
          if (!observer->observe(k, m.data(), mo.data())) {  // the loop has left the model: a divergence
            out.diverged = true;
            out.where = 4;
            out.at_step = k;
            out.samples = k;
            out.calls = k;
            return out;
          }
          est = mo.data();
        }
        mq = est;
        mv = est + nv;
        mt = est + 2 * nv;
        md = est + 3 * nv;
      }
      if (law.wants_wrenches()) {  // the hands' wrenches of the sample (elastic joints: independent of the torque)
        plant.link_torque(x, zero.data(), tl.data());
        bool ok = plant.link_acceleration(q, v, tl.data(), ddq.data(), Fb.data(), e.data(), de.data());
        if (ok) ok = plant.object_state(q, v, ddq.data(), Fb.data(), F.data(), pose.data(), V.data());
        if (ok && sensor) ok = sensor->wrench(F.data(), Fw.data());
        else if (ok) std::copy(F.begin(), F.end(), Fw.begin());
        if (!ok) {
          out.status = Status::SINGULAR;
          out.where = 2;
          out.at_step = k;
          out.samples = k;
          return out;
        }
        law.wrenches(Fw.data());
      }
      const Status s = law.command(k, mq, mv, mt, md, tau.data());
      if (s != Status::OK) {
        out.status = s;
        out.where = 1;
        out.at_step = k;
        out.samples = k;
        return out;
      }
      if (sensor) {
        sensor->limit(tau.data());
        law.applied(k, tau.data());
        if (observer) observer->hold(tau.data());
        if (rec.MEAS) std::copy(m.begin(), m.end(), rec.MEAS + static_cast<std::size_t>(k) * 4 * nv);
      }
      out.calls = k + 1;
      if (!all_finite(tau.data(), nv)) {  // an unstable controller: the samples before it are the result
        std::copy(tau.begin(), tau.end(), rec.TAU + static_cast<std::size_t>(k) * nv);  // what it commanded
        out.diverged = true;
        out.where = 4;
        out.at_step = k;
        out.samples = k;
        return out;
      }
    }
    // the record of sample k, with the push over the period it starts
    const bool now = pushed != nullptr && pushed[k] != 0.0;
    if (now) {
      push_force(plant, q, W, plant.ext);
      for (int r = 0; r < 6; ++r) plant.push[r] = W[r];
    } else if (on) {
      plant.ext.clear();
      for (int r = 0; r < 6; ++r) plant.push[r] = 0.0;
    }
    on = now;
    std::copy(x, x + nx, rec.X + static_cast<std::size_t>(k) * nx);
    std::copy(tau.begin(), tau.end(), rec.TAU + static_cast<std::size_t>(k) * nv);
    if (rec.DDQ) {
      plant.link_torque(x, tau.data(), tl.data());
      bool ok = plant.link_acceleration(q, v, tl.data(), ddq.data(), Fb.data(), e.data(), de.data());
      if (ok && rec.F && plant.closed && plant.obj_chain != nullptr)
        ok = plant.object_state(q, v, ddq.data(), Fb.data(), F.data(), pose.data(), V.data());
      if (!ok) {
        out.status = Status::SINGULAR;
        out.where = 2;
        out.at_step = k;
        out.samples = k;
        break;
      }
      std::copy(ddq.begin(), ddq.end(), rec.DDQ + static_cast<std::size_t>(k) * nv);
      if (rec.F) {
        const std::size_t kk = static_cast<std::size_t>(k);
        std::copy(F.begin(), F.end(), rec.F + kk * 12);
        std::copy(pose.begin(), pose.end(), rec.POSE + kk * 16);
        std::copy(V.begin(), V.end(), rec.V + kk * 6);
        std::copy(e.begin(), e.end(), rec.E + kk * 6);
        std::copy(de.begin(), de.end(), rec.DE + kk * 6);
      }
    }
    if (k == n_steps) {
      out.samples = n_steps + 1;
      break;
    }
    // the period's first stage is the dynamics just recorded (the same state, torque and push): taken from
    // the record, not evaluated again
    bool ok = plant.period(x, tau.data(), dt, substeps, rec.DDQ ? ddq.data() : nullptr);
    if (ok)
      for (int c = 0; c < nx; ++c)
        if (!(std::fabs(x[c]) < limit)) {
          ok = false;
          break;
        }
    if (!ok) {
      out.diverged = true;
      out.at_step = k + 1;
      out.samples = k + 1;
      break;
    }
  }
  if (on) {  // the push ends with the run
    plant.ext.clear();
    for (int r = 0; r < 6; ++r) plant.push[r] = 0.0;
  }
  return out;
}

}  // namespace dk
