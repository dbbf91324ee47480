// The DA-EJNEA over a time grid (eq. 55; see daejnea/planning/planner.py): per sample the closed-chain IK (with its
// Taylor sub-steps), the object's wrench and the load distribution (eqs 48-51), the arms' RNEA and its two
// derivatives under -F (eqs 15-43, 52-54) and the motor side (eqs 14, 27, 44, 45).
#pragma once

#include <vector>

#include "elastic.hpp"
#include "ik.hpp"
#include "payload.hpp"
#include "recursion.hpp"

namespace dk {

// DA-EJNEA at one sample from qs (5, nv): F (3, 12), tau (nv), tau_e (3, nv), theta (3, nv); false on NaN/inf
// or a load distribution that cannot be solved. Xq, Rq: the joint transforms and world rotations at qs[0]
// (forward_kinematics), or null.
inline bool da_ejnea(const Model& mdl, const double* heads, const PayloadModel& p, const double* r_obj,
                     const double* Winv, double squeeze, const double* K, const double* B, const double* oMc,
                     const double* Vs, const double* qs, double* F, double* tau, double* tau_e, double* theta,
                     const double* Xq = nullptr, const double* Rq = nullptr) {
  const int nv = mdl.nv;
  if (!motion_forces(p, oMc, Vs, r_obj, Winv, squeeze, 2, F)) return false;  // F, F', F'' (eqs 48-51)
  double wf[2 * 4 * 6];
  packed_wrenches(heads, F, 3, wf);  // the arms feel -F_k (eqs 52-54)
  if (!rnea(mdl, qs, 5, wf, 2, 2, tau_e, Xq, Rq)) return false;  // tau_e .. tau_e'' (eqs 23, 42, 43)
  motor_side(qs, tau_e, K, B, nv, theta, tau);  // eqs (14), (27), (44), (45)
  return all_finite(F, 36) && all_finite(tau, nv);
}

// The fixed part of a plan: the closed chain, the hands' wrench heads (2, 6), the object, the load
// distribution (Winv (12, 12) or null, squeeze [N]), stiffness K and motor inertia B (nv), the IK's
// parameters and whether the paper's IK levels drive the DA-EJNEA.
struct PlanProblem {
  ClosedChain& cc;
  const double* heads;
  PayloadModel payload;
  const double* Winv;
  double squeeze;
  const double* K;
  const double* B;
  IkParams ik;
  bool paper;
};

// Samples [start, stop) of a plan. times (T,); subs (T,) Taylor sub-steps of the interval ending at each
// sample (subs[0] unused); poses (G, 4, 4) and Vs (G, 4, 6) of the object on the grid of every sample and
// sub-step. q (nv) and qs_prev (5, nv) carry the IK's state from sample to sample (in/out). Writes the
// plan's rows; returns the first sample not written (stop when all are) and sets status: OK, the failing IK
// step's (its out row in ik_out), or NON_FINITE where the DA-EJNEA of a sample failed. q and qs_prev are
// left as they were before a failing sample.
inline int plan_samples(const PlanProblem& pb, const double* times, const int64_t* subs, const double* poses,
                        const double* Vss, int start, int stop, double* q, double* qs_prev, double* Q, double* F,
                        double* TAU, double* TAU_E, double* THETA, double* RES, double* SIG, Status& status,
                        double* ik_out) {
  ClosedChain& cc = pb.cc;
  const PayloadModel& p = pb.payload;
  const double *heads = pb.heads, *Winv = pb.Winv, *K = pb.K, *B = pb.B;
  const double squeeze = pb.squeeze;
  const IkParams& base = pb.ik;
  const bool paper = pb.paper;
  const int nv = cc.nv;
  long g = 0;
  for (int i = 1; i < start; ++i) g += subs[i];  // the grid index of sample start - 1
  std::vector<double> q0(nv), prev0(5 * nv), qs(5 * nv), qp(5 * nv), step(5 * nv);
  double r_obj[6];  // hand k origin -> object origin, object axes
  for (int e = 0; e < 2; ++e)
    for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = cc.hands[H_N * e + H_R + c];
  status = Status::OK;
  for (int i = start; i < stop; ++i) {
    std::copy(q, q + nv, q0.begin());
    std::copy(qs_prev, qs_prev + 5 * nv, prev0.begin());
    IkParams prm = base;
    prm.h = 0.0;
    if (i > 0) {
      prm.h = (times[i] - times[i - 1]) / static_cast<double>(subs[i]);
      IkParams sub = prm;
      sub.paper = false;
      sub.want_sigma = false;
      for (int s = 1; s < subs[i]; ++s) {
        ++g;
        ik_step(cc, poses + 16 * g, Vss + 24 * g, q, qs_prev, sub, step.data(), step.data(), ik_out);
        if (status_of(ik_out[15]) != Status::OK) {
          status = status_of(ik_out[15]);
          std::copy(q0.begin(), q0.end(), q);
          std::copy(prev0.begin(), prev0.end(), qs_prev);
          return i;
        }
        std::copy(step.begin(), step.end(), qs_prev);
      }
      ++g;
    }
    prm.paper = paper;
    ik_step(cc, poses + 16 * g, Vss + 24 * g, q, qs_prev, prm, qs.data(), qp.data(), ik_out);
    if (status_of(ik_out[15]) != Status::OK) {
      status = status_of(ik_out[15]);
      std::copy(q0.begin(), q0.end(), q);
      std::copy(prev0.begin(), prev0.end(), qs_prev);
      return i;
    }
    const double* levels = paper ? qp.data() : qs.data();
    // the joint transforms and rotations at the sample's q from the IK's last kinematics (both levels start there)
    if (!da_ejnea(cc.mdl, heads, p, r_obj, Winv, squeeze, K, B, poses + 16 * g, Vss + 24 * g, levels, F + 36 * i,
                  TAU + nv * i, TAU_E + 3 * nv * i, THETA + 3 * nv * i, cc.X.data(), cc.oR.data())) {
      status = Status::NON_FINITE;
      std::copy(q0.begin(), q0.end(), q);
      std::copy(prev0.begin(), prev0.end(), qs_prev);
      return i;
    }
    std::copy(qs.begin(), qs.end(), qs_prev);
    std::copy(levels, levels + 5 * nv, Q + 5 * nv * i);
    RES[i] = ik_out[14];
    SIG[2 * i] = ik_out[0];
    SIG[2 * i + 1] = ik_out[1];
  }
  return stop;
}

}  // namespace dk
