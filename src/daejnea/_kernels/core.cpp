// Python bindings of the kernel layer (nanobind): daejnea._kernels._core (and _core_avx2), with a type stub
// (_core.pyi, nanobind's stub generator; CMakeLists.txt).
//
// Arrays are NumPy arrays of float64 (int64 for index rows), C-contiguous (pyarray.hpp); outputs are written
// into arrays the caller allocates (no conversion: a wrong array is a TypeError, never a silent copy). The
// packed model (Model) is laid out here from each joint's named parts (spatial.hpp: pack_joint), as are the
// frame and hand rows (frame_row, hand_row); the IK's parameters are a struct (IkParams) and a plan's fixed
// part an object (PlanProblem). The controller, the IK and the plan report a Status (status.hpp), the other
// kernels `false`; daejnea._kernels.raise_for_status and the Python layer above turn them into the library's
// exceptions, and check most shapes. The loops over samples (rnea_batch, PlanProblem.samples, Plant.period,
// the series and motion_forces) run without the interpreter lock, their arguments converted first.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>

#include <algorithm>
#include <mutex>
#include <stdexcept>
#include <string>

#include "control.hpp"
#include "elastic.hpp"
#include "ik.hpp"
#include "kinematics.hpp"
#include "loop.hpp"
#include "payload.hpp"
#include "plan.hpp"
#include "plant.hpp"
#include "pyarray.hpp"
#include "recursion.hpp"
#include "status.hpp"

namespace nb = nanobind;
using namespace nb::literals;

using In = dk_py::Array<const double, false>;
using Out = dk_py::Array<double, true>;
using Ints = dk_py::Array<const int64_t, false>;

namespace {

// The highest derivative order of the recursion (binomials up to C(15, k): spatial.hpp's MAXB)
constexpr int MAX_ORDER = 13;

// The packed model (daejnea._kernels.packed) as one object: its rows laid out here from the joints' named
// parts (spatial.hpp: pack_joint) and owned, viewed once, so that a call passes one argument.
struct PackedCore {
  std::vector<int64_t> ip;
  std::vector<double> fp;
  dk::Model mdl;
  mutable nb::object shape_nv, shape_3nv;  // the tuples (nv,) and (3, nv), made at the first ejnea_result
  PackedCore(Ints parents, Ints vidx, Ints revolute, In axis, In R, In p, In mass, In mc, In Io, In armature,
             In gravity) {
    const std::size_t nj = parents.size();
    if (nj < 1 || parents.ndim() != 1 || vidx.size() != nj || revolute.size() != nj || axis.size() != 3 * nj ||
        R.size() != 9 * nj || p.size() != 3 * nj || mass.size() != nj || mc.size() != 3 * nj ||
        Io.size() != 9 * nj || armature.size() != nj || gravity.size() != 6)
      throw std::invalid_argument("Model: expected parents, vidx, revolute, mass, armature (nj), axis, p, mc "
                                  "(nj, 3), R, Io (nj, 3, 3) and gravity (6)");
    ip.assign(3 * nj, 0);
    fp.assign(dk::NF * nj, 0.0);
    for (int c = 0; c < 6; ++c) fp[c] = -gravity.data()[c];  // row 0: a0 = -g
    int nv = 0;
    for (std::size_t i = 1; i < nj; ++i) {
      const int parent = static_cast<int>(parents.data()[i]), k = static_cast<int>(vidx.data()[i]);
      if (parent < 0 || static_cast<std::size_t>(parent) >= i || k < 0)
        throw std::invalid_argument("Model: a joint's parent must come before it and its velocity index be >= 0");
      dk::pack_joint(parent, k, revolute.data()[i] != 0, axis.data() + 3 * i, R.data() + 9 * i, p.data() + 3 * i,
                     mass.data()[i], mc.data() + 3 * i, Io.data() + 9 * i, armature.data()[i], ip.data() + 3 * i,
                     fp.data() + dk::NF * i);
      nv = std::max(nv, k + 1);
    }
    mdl.nj = static_cast<int>(nj);
    mdl.nv = nv;
    mdl.ip = ip.data();
    mdl.fp = fp.data();
  }
};

dk::PayloadModel payload_of(double mass, const In& Ic, const In& com, const In& g) {
  return dk::PayloadModel{mass, Ic.data(), com.data(), g.data()};
}

const double* optional(const nb::object& a) {
  if (a.is_none()) return nullptr;
  return nb::cast<In>(a).data();
}

// The rows (3, nv) of the IK's null-space term (ik.hpp, ClosedChain::qlim), or null for None (the array must be float64 and
// C-contiguous, so that no converted copy is freed under the pointer)
const double* joint_bounds(const nb::object& a, std::size_t nv, const char* who) {
  if (a.is_none()) return nullptr;
  In arr = nb::cast<In>(a, false);
  if (arr.size() != 3 * nv)
    throw std::invalid_argument(std::string(who) + ": limits must be (3, nv): the lower limits, the upper limits, "
                                "q0");
  return arr.data();
}

// The feedback-linearization controller of one closed chain (model, hands, payload and gains fixed).
struct Controller {
  Ints ii;
  In hands, heads, aMo, Ic, com, g, K, B;
  double mass;
  dk::Model mdl;
  dk::ChainController ctl;
  std::vector<double> M;
  Controller(const PackedCore& pm, In hands_, Ints ii_, In heads_, In aMo_, double mass_, In Ic_, In com_, In g_, In K_,
             In B_)
      : ii(ii_), hands(hands_), heads(heads_), aMo(aMo_), Ic(Ic_), com(com_), g(g_), K(K_), B(B_), mass(mass_),
        mdl(pm.mdl),
        ctl(mdl, hands.data(), ii.data(), heads.data(), aMo.data(), payload_of(mass, Ic, com, g), K.data()) {}

  // the estimate (eqs 57-58) into est_*. Returns the status (OK, NON_FINITE or SINGULAR).
  void check_state(const In& q, const In& dq, const In& theta, const In& dtheta, const Out& est_qs, const Out& est_F,
                   const Out& est_Vc, const Out& est_oMc, const Out& est_tau_e) const {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    for (const auto* a : {&q, &dq, &theta, &dtheta})
      if (a->size() != nv) throw std::invalid_argument("Controller: a state vector is not of size nv");
    if (est_qs.size() != 4 * nv || est_F.size() != 24 || est_Vc.size() != 18 || est_oMc.size() != 16 ||
        est_tau_e.size() != 2 * nv)
      throw std::invalid_argument("Controller: an estimate array has the wrong size");
  }

  dk::Status estimate(In q, In dq, In theta, In dtheta, Out est_qs, Out est_F, Out est_Vc, Out est_oMc, Out est_tau_e) {
    check_state(q, dq, theta, dtheta, est_qs, est_F, est_Vc, est_oMc, est_tau_e);
    dk::Estimate est{est_qs.data(), est_F.data(), est_Vc.data(), est_oMc.data(), est_tau_e.data()};
    dk::Status status = dk::Status::OK;
    ctl.estimate(q.data(), dq.data(), theta.data(), dtheta.data(), est, M, status);
    return status;
  }

  // the estimate, then the law (eq. 56 with gains (4, nv) and kforce (2)): tau, d4q, theta''. The status.
  // held = tau + w (tau - prev): with w = 1/2 the law extrapolated to the middle of the hold period.
  dk::Status law(In q, In dq, In theta, In dtheta, Out est_qs, Out est_F, Out est_Vc, Out est_oMc, Out est_tau_e, In qd,
          In Fd, In gains, In kforce, Out tau, Out d4q, Out theta_dd, In prev, double w, Out held) {
    check_state(q, dq, theta, dtheta, est_qs, est_F, est_Vc, est_oMc, est_tau_e);
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (prev.size() != nv || tau.size() != nv || d4q.size() != nv || theta_dd.size() != nv || held.size() != nv ||
        qd.size() != 5 * nv || Fd.size() != 36 || gains.size() != 4 * nv || kforce.size() != 2)
      throw std::invalid_argument("Controller.law: an output, plan or gain array has the wrong size");
    dk::Estimate est{est_qs.data(), est_F.data(), est_Vc.data(), est_oMc.data(), est_tau_e.data()};
    dk::Status status = dk::Status::OK;
    if (!ctl.estimate(q.data(), dq.data(), theta.data(), dtheta.data(), est, M, status)) return status;
    if (!ctl.law(est, qd.data(), Fd.data(), gains.data(), kforce.data(), B.data(), tau.data(), d4q.data(),
                 theta_dd.data(), status))
      return status;
    const double* p = prev.data();
    const double* t = tau.data();
    double* h = held.data();
    for (std::size_t k = 0; k < nv; ++k) h[k] = t[k] + w * (t[k] - p[k]);
    return status;
  }
};

// The plant's dynamics (model, closure frames and parameters fixed).
struct Plant {
  Ints ii;
  In frames, K, B;
  dk::Model mdl;
  dk::PlantModel plant;
  Plant(const PackedCore& pm, In frames_, Ints ii_, bool closed, bool rigid, double omega, In K_, In B_)
      : ii(ii_), frames(frames_), K(K_), B(B_), mdl(pm.mdl),
        plant(mdl, frames.data(), ii.data(), closed, rigid, omega, K.data(), B.data()) {}
  // The workspace of `plant` is one per Plant: every call that uses it holds `busy` (period runs without
  // the interpreter lock, so two threads may call one Plant at once).
  std::mutex busy;
  bool link_acceleration(In q, In v, In tau_link, Out ddq, Out Fb, Out e, Out de) {
    std::lock_guard<std::mutex> hold(busy);
    return plant.link_acceleration(q.data(), v.data(), tau_link.data(), ddq.data(), Fb.data(), e.data(), de.data());
  }
  bool period(Out x, In tau, double dt, int substeps) {
    const std::size_t n = static_cast<std::size_t>(plant.state_size());
    if (x.size() != n || tau.size() != static_cast<std::size_t>(mdl.nv) || !(substeps > 0))
      throw std::invalid_argument("Plant.period: x must have the state's size, tau nv entries, substeps > 0");
    nb::gil_scoped_release unlocked;  // the RK4 steps run without the interpreter lock
    std::lock_guard<std::mutex> hold(busy);
    return plant.period(x.data(), tau.data(), dt, substeps);
  }
  // an external wrench on the held object: its generalized force ext (nv) and the wrench W (6), or clear it
  void set_push(In ext, In W) {
    if (ext.size() != static_cast<std::size_t>(mdl.nv) || W.size() != 6)
      throw std::invalid_argument("Plant.set_push: ext must have nv entries and W 6");
    std::lock_guard<std::mutex> hold(busy);
    plant.ext.assign(ext.data(), ext.data() + ext.size());
    for (int r = 0; r < 6; ++r) plant.push[r] = W.data()[r];
  }
  // the push W (6) with its generalized force J_obj(q)^T W at q (loop.hpp: push_force), the object attached
  bool push_at(In q, In W) {
    if (q.size() != static_cast<std::size_t>(mdl.nv) || W.size() != 6)
      throw std::invalid_argument("Plant.push_at: q must have nv entries and W 6");
    std::lock_guard<std::mutex> hold(busy);
    if (!plant.closed || plant.obj_chain == nullptr || !dk::all_finite(q.data(), q.size())) return false;
    dk::push_force(plant, q.data(), W.data(), plant.ext);
    for (int r = 0; r < 6; ++r) plant.push[r] = W.data()[r];
    return true;
  }
  void clear_push() {
    std::lock_guard<std::mutex> hold(busy);
    plant.ext.clear();
    for (int r = 0; r < 6; ++r) plant.push[r] = 0.0;
  }
  // the losses (nv each): spring damping D, viscous bv, Coulomb fc, static fs, Stribeck velocity vst, load
  // coefficient mu; the model: stick-slip (resolved per substep) or tanh with the velocity vs
  In D, bv, fc, fs, vst, mu;
  void set_losses(In D_, In bv_, In fc_, In fs_, In vst_, In mu_, bool stick_slip, double vs) {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    for (const In* a : {&D_, &bv_, &fc_, &fs_, &vst_, &mu_})
      if (a->size() != nv) throw std::invalid_argument("set_losses: D, bv, fc, fs, vst, mu must have nv entries");
    if (!(vs > 0.0)) throw std::invalid_argument("set_losses: vs must be > 0");
    std::lock_guard<std::mutex> hold(busy);
    D = D_;
    bv = bv_;
    fc = fc_;
    fs = fs_;
    vst = vst_;
    mu = mu_;
    plant.D = D.data();
    plant.bv = bv.data();
    plant.fc = fc.data();
    plant.fs = fs.data();
    plant.vst = vst.data();
    plant.mu = mu.data();
    plant.stick_slip = stick_slip;
    plant.vs = vs;
  }
  // stick-slip friction: the motors' modes over a substep from x under tau, and the step after it
  void friction_modes(In x, In tau, Out modes) {
    check_friction(x.size(), tau.size(), modes.size());
    std::lock_guard<std::mutex> hold(busy);
    for (std::size_t k = 0; k < modes.size(); ++k) modes.data()[k] = 1.0;
    if (plant.resolves_dry_friction()) plant.friction_modes(x.data(), tau.data(), modes.data());
  }
  void dry_friction(In x0, Out x, double h, In tau, In modes) {
    check_friction(x0.size(), tau.size(), modes.size());
    if (x.size() != x0.size() || !(h > 0.0)) throw std::invalid_argument("Plant.dry_friction: x0 and x differ, h <= 0");
    std::lock_guard<std::mutex> hold(busy);
    if (plant.resolves_dry_friction()) plant.dry_friction(x0.data(), x.data(), h, tau.data(), modes.data());
  }
  void check_friction(std::size_t nx, std::size_t ntau, std::size_t nmodes) const {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (nx != static_cast<std::size_t>(plant.state_size()) || ntau != nv || nmodes != nv)
      throw std::invalid_argument("Plant: x must have the state's size, tau and modes nv entries");
  }
  // the held object for diagnostics: its frame's chain and placement, hand a's joint and placement, inertia
  Ints obj_chain;
  In obj_ff, a_ff, Ic, com, g;
  void attach_object(Ints chain, In ff, int a_joint, In a_ff_, double mass, In Ic_, In com_, In g_) {
    obj_chain = chain;
    obj_ff = ff;
    a_ff = a_ff_;
    Ic = Ic_;
    com = com_;
    g = g_;
    plant.obj_chain = obj_chain.data();
    plant.obj_n = static_cast<int>(obj_chain.shape(0));
    plant.obj_ff = obj_ff.data();
    plant.a_joint = a_joint;
    plant.a_ff = a_ff.data();
    plant.payload = payload_of(mass, Ic, com, g);
  }
  // At a sampled state x (and torque tau): q'' and, closed chain, F_b, the closure errors and (with an
  // attached object) the hand wrenches F (12), the object's pose (16) and velocity V (6). False if singular or
  // not finite.
  bool diagnostics(In x, In tau, Out ddq, Out Fb, Out e, Out de, Out F, Out pose, Out V) {
    std::lock_guard<std::mutex> hold(busy);
    const int nv = mdl.nv;
    const double* xs = x.data();
    std::vector<double> tl(nv);
    plant.link_torque(xs, tau.data(), tl.data());
    if (!plant.link_acceleration(xs, xs + nv, tl.data(), ddq.data(), Fb.data(), e.data(), de.data())) return false;
    if (!plant.closed || plant.obj_chain == nullptr) return true;
    return plant.object_state(xs, xs + nv, ddq.data(), Fb.data(), F.data(), pose.data(), V.data());
  }
  bool closure(In q, Out e, Out Jc) {
    if (q.size() != static_cast<std::size_t>(mdl.nv) || e.size() != 6 || Jc.size() != 6 * q.size())
      throw std::invalid_argument("Plant.closure: q must have nv entries, e 6, Jc (6, nv)");
    std::lock_guard<std::mutex> hold(busy);
    return plant.closed && plant.closure(q.data(), e.data(), Jc.data());
  }
  bool object_velocity(In q, In v, Out pose, Out V) {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (q.size() != nv || v.size() != nv || pose.size() != 16 || V.size() != 6)
      throw std::invalid_argument("Plant.object_velocity: q and v must have nv entries, pose (4, 4), V 6");
    std::lock_guard<std::mutex> hold(busy);
    return plant.closed && plant.obj_chain != nullptr && plant.object_velocity(q.data(), v.data(), pose.data(), V.data());
  }
  bool derivative(In x, In tau, Out dx, const nb::object& modes) {
    const double* sg = optional(modes);
    if (sg != nullptr && nb::cast<In>(modes).size() != static_cast<std::size_t>(mdl.nv))
      throw std::invalid_argument("Plant.derivative: modes must have nv entries");
    std::lock_guard<std::mutex> hold(busy);
    std::vector<double> tl;
    return plant.derivative(x.data(), tau.data(), dx.data(), tl, sg);
  }
};

// A plan's fixed part (dk::PlanProblem) with its arrays kept alive and one IK workspace; samples() runs a
// chunk of samples. One call at a time uses the workspace (the lock is released while it runs).
struct Plan {
  Ints ii;
  In hands, heads, Ic, com, g, K, B;
  nb::object Winv;
  dk::Model mdl;
  dk::ClosedChain cc;
  dk::PlanProblem problem;
  std::mutex busy;
  nb::object limits;
  Plan(const PackedCore& pm, In hands_, Ints ii_, In heads_, double mass, In Ic_, In com_, In g_, nb::object Winv_,
       double squeeze, In K_, In B_, const dk::IkParams& ik, bool paper, nb::object limits_)
      : ii(ii_), hands(hands_), heads(heads_), Ic(Ic_), com(com_), g(g_), K(K_), B(B_), Winv(Winv_), mdl(pm.mdl),
        cc(mdl, hands.data(), ii.data()),
        problem{cc, heads.data(), payload_of(mass, Ic, com, g), optional(Winv), squeeze, K.data(), B.data(), ik,
                paper},
        limits(limits_) {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (K.size() != nv || B.size() != nv || heads.size() != 12 || Ic.size() != 9 || com.size() != 3 || g.size() != 3)
      throw std::invalid_argument("PlanProblem: expected heads (2, 6), Ic (3, 3), com, g (3), K, B (nv)");
    cc.qlim = joint_bounds(limits, nv, "PlanProblem");
  }
  std::pair<int, dk::Status> samples(In times, Ints subs, In poses, In Vss, int start, int stop, Out q, Out qs_prev,
                                     Out Q, Out F, Out TAU, Out TAU_E, Out THETA, Out RES, Out SIG, Out ik_out) {
    dk::Status status = dk::Status::OK;
    nb::gil_scoped_release unlocked;  // the samples run without the interpreter lock
    std::lock_guard<std::mutex> hold(busy);
    const int reached = dk::plan_samples(problem, times.data(), subs.data(), poses.data(), Vss.data(), start, stop,
                                         q.data(), qs_prev.data(), Q.data(), F.data(), TAU.data(), TAU_E.data(),
                                         THETA.data(), RES.data(), SIG.data(), status, ik_out.data());
    return std::make_pair(reached, status);
  }
  // The DA-EJNEA (da_ejnea, plan.hpp) at samples [start, stop) on given IK levels Q (T, 5, nv), the object's
  // pose and motion at each sample (T, 4, 4), (T, 4, 6): the rows F, TAU, TAU_E, THETA; the first sample not
  // written (stop when all are, else one whose DA-EJNEA failed)
  int dynamics(In Q, In poses, In Vs, int start, int stop, Out F, Out TAU, Out TAU_E, Out THETA) {
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    const std::size_t T = Q.ndim() == 3 ? Q.shape(0) : 0;
    if (T == 0 || Q.shape(1) != 5 || Q.shape(2) != nv || poses.size() != 16 * T || Vs.size() != 24 * T ||
        F.size() != 36 * T || TAU.size() != nv * T || TAU_E.size() != 3 * nv * T || THETA.size() != 3 * nv * T ||
        start < 0 || stop < start || static_cast<std::size_t>(stop) > T)
      throw std::invalid_argument("PlanProblem.dynamics: expected Q (T, 5, nv), poses (T, 4, 4), Vs (T, 4, 6), "
                                  "F (T, 3, 12), TAU (T, nv), TAU_E, THETA (T, 3, nv), 0 <= start <= stop <= T");
    nb::gil_scoped_release unlocked;
    std::lock_guard<std::mutex> hold(busy);
    const dk::PlanProblem& pb = problem;
    double r_obj[6];  // hand k origin -> object origin, object axes (as plan_samples reads it)
    for (int e = 0; e < 2; ++e)
      for (int c = 0; c < 3; ++c) r_obj[3 * e + c] = pb.cc.hands[dk::H_N * e + dk::H_R + c];
    for (int i = start; i < stop; ++i)
      if (!dk::da_ejnea(pb.cc.mdl, pb.heads, pb.payload, r_obj, pb.Winv, pb.squeeze, pb.K, pb.B, poses.data() + 16 * i,
                        Vs.data() + 24 * i, Q.data() + 5 * nv * i, F.data() + 36 * i, TAU.data() + nv * i,
                        TAU_E.data() + 3 * nv * i, THETA.data() + 3 * nv * i))
        return i;
    return stop;
  }
};

}  // namespace

// One source, two modules where the compiler can: _core (the baseline instruction set) and, on x86-64,
// _core_avx2 (x86-64-v3: AVX2 and FMA); daejnea/_kernels/__init__.py imports the one the CPU runs.
#ifndef DAEJNEA_MODULE
#define DAEJNEA_MODULE _core
#endif
// Feedback linearization's law of the compiled loop, on a Controller's estimator (loop.hpp)
struct FLLawPy : dk::FLLaw {
  using dk::FLLaw::FLLaw;
};

// The compiled loop's observer on its model Plant (whose lock a run holds with the plant's)
struct ObserverPy : dk::Observer {
  Plant* owner;
  ObserverPy(Plant& m, double dt, double alpha, double beta_dt, int substeps, int delay, int n_steps)
      : dk::Observer(m.plant, dt, alpha, beta_dt, substeps, delay, n_steps), owner(&m) {}
};

#define DAEJNEA_NB_MODULE(name, m) NB_MODULE(name, m)

DAEJNEA_NB_MODULE(DAEJNEA_MODULE, m) {
  m.doc() = "daejnea's compiled kernels (C++): the recursion, the closed chain, the object, planning, control "
            "and the plant";
  nb::enum_<dk::Status>(m, "Status", nb::is_arithmetic(), "What a kernel reports (status.hpp)")
      .value("OK", dk::Status::OK, "success")
      .value("NON_FINITE", dk::Status::NON_FINITE, "a NaN or an infinity in an input, an intermediate or a result")
      .value("SINGULAR", dk::Status::SINGULAR, "a matrix the kernel must factor is singular (not positive definite)")
      .value("UNCONVERGED", dk::Status::UNCONVERGED, "the IK's Newton projection stopped above its tolerance")
      .value("FALLBACK", dk::Status::FALLBACK,
             "the IK cannot take this sample (a hand error angle near pi, a singular Newton step)");
  nb::class_<dk::IkParams>(m, "IkParams", "The parameters of one closed-chain IK sample (ik.hpp)")
      .def(nb::init<>())
      .def("__init__",
           [](dk::IkParams* p, double h, bool project, bool levels, double target, double tol, int max_newton,
              double threshold, bool paper, bool want_sigma, double limit_gain, double limit_margin) {
             new (p) dk::IkParams{h, project, levels, target, tol, max_newton, threshold, paper, want_sigma,
                                  limit_gain, limit_margin};
           },
           nb::kw_only(), "h"_a, "project"_a, "levels"_a, "target"_a, "tol"_a, "max_newton"_a, "threshold"_a,
           "paper"_a, "want_sigma"_a, "limit_gain"_a = 0.0, "limit_margin"_a = 0.5)
      .def_rw("h", &dk::IkParams::h, "Taylor step from the previous sample's levels [s] (0: none)")
      .def_rw("project", &dk::IkParams::project, "run the Newton projection onto the closure")
      .def_rw("levels", &dk::IkParams::levels, "compute the derivative levels q' .. q^(4)")
      .def_rw("target", &dk::IkParams::target, "the Newton projection's target residual [m, rad]")
      .def_rw("tol", &dk::IkParams::tol, "the residual the projection must reach [m, rad]")
      .def_rw("max_newton", &dk::IkParams::max_newton, "Newton steps at most")
      .def_rw("threshold", &dk::IkParams::threshold, "the smallest singular value a hand Jacobian may have")
      .def_rw("paper", &dk::IkParams::paper, "also the paper's levels (no transposed drift) into qp")
      .def_rw("want_sigma", &dk::IkParams::want_sigma,
              "compute both hands' smallest singular values (else only the threshold test)")
      .def_rw("limit_gain", &dk::IkParams::limit_gain,
              "gain of the joint-limit null-space term [1/s] (0: the minimum-norm law)")
      .def_rw("limit_margin", &dk::IkParams::limit_margin,
              "half-width of the null-space term's flat middle band, a fraction of each joint's half range");
  m.attr("NF") = static_cast<int>(dk::NF);
  m.attr("H_N") = static_cast<int>(dk::H_N);
#if defined(__clang__)
  m.attr("COMPILER") = "clang " __clang_version__;
#elif defined(__GNUC__)
  m.attr("COMPILER") = "GCC " __VERSION__;
#else
  m.attr("COMPILER") = "unknown compiler";
#endif

  nb::class_<PackedCore>(m, "Model", "A packed model: its int rows (nj, 3) and float rows (nj, NF), laid out here")
      .def(nb::init<Ints, Ints, Ints, In, In, In, In, In, In, In, In>(), "parents"_a, "vidx"_a, "revolute"_a,
           "axis"_a, "R"_a, "p"_a, "mass"_a, "mc"_a, "Io"_a, "armature"_a, "gravity"_a,
           "From per joint (row 0 the universe): parent, velocity index, revolute (1) or prismatic (0) (nj, "
           "int64), axis in the joint frame (nj, 3), placement in the parent R (nj, 3, 3) and p (nj, 3), mass "
           "(nj), first moment m c (nj, 3, body axes), rotational inertia about the joint origin (nj, 3, 3), "
           "armature (nj); and the gravity (6) [linear, angular]")
      .def_prop_ro("nv", [](const PackedCore& pm) { return pm.mdl.nv; })
      .def_prop_ro("nj", [](const PackedCore& pm) { return pm.mdl.nj; })
      .def_prop_ro("ip", [](nb::handle self) {
        const PackedCore& pm = nb::cast<const PackedCore&>(self);
        const std::size_t shape[2] = {static_cast<std::size_t>(pm.mdl.nj), 3};
        return nb::ndarray<nb::numpy, const int64_t, nb::ndim<2>>(pm.ip.data(), 2, shape, self);
      }, "the int rows (nj, 3): [parent, velocity index, revolute] (read-only)")
      .def_prop_ro("fp", [](nb::handle self) {
        const PackedCore& pm = nb::cast<const PackedCore&>(self);
        const std::size_t shape[2] = {static_cast<std::size_t>(pm.mdl.nj), static_cast<std::size_t>(dk::NF)};
        return nb::ndarray<nb::numpy, const double, nb::ndim<2>>(pm.fp.data(), 2, shape, self);
      }, "the float rows (nj, NF) (spatial.hpp's layout; read-only)");

  m.def("frame_row", [](In R, In p, int joint, Out ff, Out head) {
    if (R.size() != 9 || p.size() != 3 || ff.size() != 12 || head.size() != 6)
      throw std::invalid_argument("frame_row: expected R (3, 3), p (3), ff (12), head (6)");
    dk::frame_row(R.data(), p.data(), joint, ff.data(), head.data());
  }, "R"_a, "p"_a, "joint"_a, "ff"_a.noconvert(), "head"_a.noconvert(),
     "A frame's placement row ff (12) and the head (6) of its packed wrench rows, from its placement (R, p) in "
     "its joint");

  m.def("hand_row", [](In ff, nb::object kMo, Out row) {
    if (ff.size() != 12 || row.size() != dk::H_N) throw std::invalid_argument("hand_row: expected ff (12), row (H_N)");
    In M;  // null without kMo
    if (!kMo.is_none()) {
      M = nb::cast<In>(kMo);
      if (M.size() != 16) throw std::invalid_argument("hand_row: expected kMo (4, 4)");
    }
    dk::hand_row(ff.data(), M.data(), row.data());
  }, "ff"_a, "kMo"_a.none(), "row"_a.noconvert(),
     "A hand's row (H_N, ik.hpp) from its frame's ff (12) and the object's placement kMo (4, 4) in it, or None");

  m.def("rnea", [](const PackedCore& pm, In qs, In wf, Out tau) {
    const dk::Model& mdl = pm.mdl;
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    const int K = tau.ndim() == 2 ? static_cast<int>(tau.shape(0)) - 1 : -1;
    const int rows = qs.ndim() == 2 ? static_cast<int>(qs.shape(0)) : -1;
    if (K < 0 || K > MAX_ORDER || tau.shape(1) != nv || (rows != K + 3 && rows != K + 1) || qs.shape(1) != nv ||
        (wf.size() && (wf.ndim() != 3 || wf.shape(1) != static_cast<std::size_t>(K) + 2 || wf.shape(2) != 6)))
      throw std::invalid_argument("rnea: expected tau (K+1, nv) with K <= 13, qs (K+3 or K+1, nv), wf (n, K+2, 6)");
    return dk::rnea(mdl, qs.data(), rows, wf.data(), static_cast<int>(wf.shape(0)), K, tau.data());
  }, "model"_a, "qs"_a, "wf"_a, "tau"_a.noconvert(),
     "tau^(0..K) (K+1, nv) of the RNEA along qs (K+3, nv), or of J^T W (massless) for qs (K+1, nv); false on "
     "NaN/inf (ValueError on a shape that does not fit)");

  m.def("ejnea", [](const PackedCore& pm, In qs, In wf, In K, In B, Out tau_e, Out theta, Out tau) {
    const dk::Model& mdl = pm.mdl;
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (qs.ndim() != 2 || qs.shape(0) != 5 || qs.shape(1) != nv || K.size() != nv || B.size() != nv ||
        tau_e.size() != 3 * nv || theta.size() != 3 * nv || tau.size() != nv ||
        (wf.size() && (wf.ndim() != 3 || wf.shape(1) != 4 || wf.shape(2) != 6)))
      throw std::invalid_argument("ejnea: expected qs (5, nv), wf (n, 4, 6), K, B, tau (nv), tau_e, theta (3, nv)");
    if (!dk::rnea(mdl, qs.data(), 5, wf.data(), static_cast<int>(wf.shape(0)), 2, tau_e.data())) return false;
    dk::motor_side(qs.data(), tau_e.data(), K.data(), B.data(), mdl.nv, theta.data(), tau.data());
    return dk::all_finite(tau.data(), nv);
  }, "model"_a, "qs"_a, "wf"_a, "K"_a, "B"_a, "tau_e"_a.noconvert(), "theta"_a.noconvert(), "tau"_a.noconvert(),
     "The EJNEA (eqs 14-47): tau_e .. tau_e'' (3, nv), theta .. theta'' (3, nv) and the motor torque (nv) along "
     "qs (5, nv) = q .. q''''; false on NaN/inf");

  // The same EJNEA, its three outputs allocated here (numpy.empty, C-contiguous float64) and returned as an
  // instance of `result` (a tuple type: daejnea.dynamics.elastic.EJNEAResult) holding (tau, tau_e, theta); None
  // on NaN/inf. One call from Python instead of three allocations, a call and a tuple built there.
  m.def("ejnea_result", [](const PackedCore& pm, In qs, In wf, In K, In B, nb::handle result) -> nb::object {
    const dk::Model& mdl = pm.mdl;
    const std::size_t nv = static_cast<std::size_t>(mdl.nv);
    if (qs.ndim() != 2 || qs.shape(0) != 5 || qs.shape(1) != nv || K.size() != nv || B.size() != nv ||
        (wf.size() && (wf.ndim() != 3 || wf.shape(1) != 4 || wf.shape(2) != 6)))
      throw std::invalid_argument("ejnea: expected qs (5, nv), wf (n, 4, 6), K, B (nv)");
    PyTypeObject* type = reinterpret_cast<PyTypeObject*>(result.ptr());
    if (!PyType_Check(result.ptr()) || !PyType_IsSubtype(type, &PyTuple_Type))
      throw nb::type_error("ejnea_result: result must be a tuple type");
    static PyObject* empty = nb::object(nb::module_::import_("numpy").attr("empty")).release().ptr();  // kept
    if (!pm.shape_nv.is_valid()) {
      pm.shape_nv = nb::make_tuple(nv);
      pm.shape_3nv = nb::make_tuple(3, nv);
    }
    nb::object out = nb::steal(type->tp_alloc(type, 3));  // as tuple.__new__(result, (tau, tau_e, theta))
    if (!out.is_valid()) throw nb::python_error();
    double* d[3];
    for (int i = 0; i < 3; ++i) {  // tau (nv), tau_e (3, nv), theta (3, nv)
      PyObject* args[] = {nullptr, (i == 0 ? pm.shape_nv : pm.shape_3nv).ptr()};
      PyObject* a = PyObject_Vectorcall(empty, args + 1, 1 | PY_VECTORCALL_ARGUMENTS_OFFSET, nullptr);
      if (!a) throw nb::python_error();
      PyTuple_SET_ITEM(out.ptr(), i, a);  // the tuple owns the array
      Py_buffer view;
      if (PyObject_GetBuffer(a, &view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) != 0) throw nb::python_error();
      d[i] = static_cast<double*>(view.buf);
      PyBuffer_Release(&view);  // the array owns the memory
    }
    if (!dk::rnea(mdl, qs.data(), 5, wf.data(), static_cast<int>(wf.shape(0)), 2, d[1])) return nb::none();
    dk::motor_side(qs.data(), d[1], K.data(), B.data(), mdl.nv, d[2], d[0]);
    if (!dk::all_finite(d[0], nv)) return nb::none();
    return out;
  }, "model"_a, "qs"_a, "wf"_a, "K"_a, "B"_a, "result"_a,
     "The EJNEA as `ejnea`, its outputs allocated: result(tau (nv), tau_e (3, nv), theta (3, nv)), or None on "
     "NaN/inf (ValueError on a shape that does not fit)");

  m.def("rnea_batch", [](const PackedCore& pm, In qs, In wf, Out tau) {
    const dk::Model& mdl = pm.mdl;
    if (qs.ndim() != 3 || tau.ndim() != 3 || wf.ndim() != 4 || qs.shape(2) != static_cast<std::size_t>(mdl.nv) ||
        tau.shape(0) != qs.shape(0) || tau.shape(1) < 1 || tau.shape(2) != qs.shape(2) ||
        wf.shape(0) != qs.shape(0) || wf.shape(2) != tau.shape(1) + 1 || wf.shape(3) != 6)
      throw std::invalid_argument("rnea_batch: expected qs (T, rows, nv), wf (T, n, K+2, 6), tau (T, K+1, nv)");
    const std::size_t T = qs.shape(0), rows = qs.shape(1), nv = qs.shape(2), nw = wf.shape(1);
    const int K = static_cast<int>(tau.shape(1)) - 1;
    nb::gil_scoped_release unlocked;  // the samples run without the interpreter lock
    for (std::size_t t = 0; t < T; ++t)
      if (!dk::rnea(mdl, qs.data() + t * rows * nv, static_cast<int>(rows), wf.data() + t * nw * (K + 2) * 6,
                    static_cast<int>(nw), K, tau.data() + t * (K + 1) * nv))
        return false;
    return true;
  }, "model"_a, "qs"_a, "wf"_a, "tau"_a.noconvert(),
     "rnea at T samples: tau (T, K+1, nv) from qs (T, K+3, nv) and wf (T, n, K+2, 6); false on NaN/inf (the "
     "interpreter lock released)");

  m.def("frame_motion", [](const PackedCore& pm, Ints chain, In ff, In qs, Out out) {
    const dk::Model& mdl = pm.mdl;
    const std::size_t rows = qs.ndim() == 2 ? qs.shape(0) : 0;
    if (rows < 2 || rows > MAX_ORDER + 2 || qs.shape(1) != static_cast<std::size_t>(mdl.nv) || out.ndim() != 2 ||
        out.shape(0) != rows - 1 || out.shape(1) != 6 || ff.size() != 12 || chain.ndim() != 1 || chain.size() < 1)
      throw std::invalid_argument("frame_motion: expected qs (K+2, nv) with K <= 13, out (K+1, 6), ff (12), chain");
    return dk::frame_motion(mdl, chain.data(), static_cast<int>(chain.shape(0)), ff.data(), qs.data(),
                            static_cast<int>(qs.shape(0)), out.data());
  }, "model"_a, "chain"_a, "ff"_a, "qs"_a, "out"_a.noconvert(),
     "The frame's spatial velocity and its derivatives out (K+1, 6) [linear, angular] along qs (K+2, nv), from its "
     "chain and placement ff (12); false on NaN/inf");

  m.def("crba", [](const PackedCore& pm, In q, Out M) {
    const dk::Model& mdl = pm.mdl;
    std::vector<double> X(12 * mdl.nj), oR(9 * mdl.nj), op(3 * mdl.nj), S(6 * mdl.nj);
    dk::forward_kinematics(mdl, q.data(), X.data(), oR.data(), op.data());
    dk::spatial_axes(mdl, oR.data(), op.data(), 1, S.data());
    dk::crba(mdl, oR.data(), op.data(), S.data(), 1, M.data());
  }, "model"_a, "q"_a, "M"_a.noconvert(), "The joint-space inertia matrix (with the armature) at q");

  m.def("rotation_series", [](In R, In omegas, Out Rs) {
    nb::gil_scoped_release unlocked;
    dk::rotation_series(R.data(), omegas.data(), static_cast<int>(omegas.shape(0)), Rs.data());
  }, "R"_a, "omegas"_a, "Rs"_a.noconvert(), "R .. R^(K) (K+1, 3, 3) from R (3, 3) and omega .. omega^(K-1) (K, 3)");

  m.def("grasp_series", [](In r, Out G) {
    nb::gil_scoped_release unlocked;
    dk::grasp_series(r.data(), static_cast<int>(r.shape(1)), G.data());
  },
        "r"_a, "G"_a.noconvert(), "The grasp matrix and its derivatives G^(j) (K1, 6, 12) from the lever arms (2, K1, 3)");

  m.def("wrench", [](double mass, In Ic, In com, In g, In R, In Vs, Out w) {
    dk::wrench(payload_of(mass, Ic, com, g), R.data(), Vs.data(), static_cast<int>(w.shape(0)) - 1, w.data());
  }, "mass"_a, "Ic"_a, "com"_a, "g"_a, "R"_a, "Vs"_a, "w"_a.noconvert(),
     "Eq. (48) about the object frame's origin and its derivatives w (order+1, 6) from R (3, 3) and Vs (>= order+2, 6)");

  m.def("forces", [](In r, In w, nb::object Winv, double squeeze, Out F) {
    return dk::forces(r.data(), w.data(), static_cast<int>(w.shape(0)) - 1, optional(Winv), squeeze, F.data());
  }, "r"_a, "w"_a, "Winv"_a.none(), "squeeze"_a, "F"_a.noconvert(),
     "F .. F^(K) (K+1, 12) of eq. (49) from the lever arms r (2, K+1, 3) and w (K+1, 6); false (F not written) "
     "if G W^-1 G^T is not positive definite");

  m.def("motion_forces", [](double mass, In Ic, In com, In g, In oMc, In Vs, In r_obj, nb::object Winv,
                            double squeeze, Out F) {
    const double* W = optional(Winv);
    nb::gil_scoped_release unlocked;
    return dk::motion_forces(payload_of(mass, Ic, com, g), oMc.data(), Vs.data(), r_obj.data(), W, squeeze,
                             static_cast<int>(F.shape(0)) - 1, F.data());
  }, "mass"_a, "Ic"_a, "com"_a, "g"_a, "oMc"_a, "Vs"_a, "r_obj"_a, "Winv"_a.none(), "squeeze"_a, "F"_a.noconvert(),
     "F .. F^(order) (order+1, 12) from the object's motion (eqs 48-49); false (F not written) if G W^-1 G^T "
     "is not positive definite");

  m.def("log6", [](In R, In p, Out out) { return dk::log6(R.data(), p.data(), out.data()); },
        "R"_a, "p"_a, "out"_a.noconvert(), "log6 of (R, p) [linear, angular]; false if the angle is near pi");

  m.def("hand_velocities", [](In oMc, In hands, In Vs, Out b) {
    dk::hand_velocities(oMc.data(), hands.data(), Vs.data(), static_cast<int>(Vs.shape(0)), b.data());
  }, "oMc"_a, "hands"_a, "Vs"_a, "b"_a.noconvert(),
     "The hands' velocities and derivatives b (K+1, 12) (eqs 9-13) from the object's pose oMc and Vs (K+1, 6)");

  m.def("ik_step", [](const PackedCore& pm, In hands, Ints ii, In oMc, In Vs, Out q, In qs_prev,
                      const dk::IkParams& prm, Out qs, Out qp, Out out, nb::object limits) {
    const dk::Model& mdl = pm.mdl;
    dk::ClosedChain cc(mdl, hands.data(), ii.data());
    cc.qlim = joint_bounds(limits, static_cast<std::size_t>(mdl.nv), "ik_step");
    dk::ik_step(cc, oMc.data(), Vs.data(), q.data(), qs_prev.data(), prm, qs.data(), qp.data(), out.data());
  }, "model"_a, "hands"_a, "ii"_a, "oMc"_a, "Vs"_a, "q"_a.noconvert(), "qs_prev"_a, "prm"_a,
     "qs"_a.noconvert(), "qp"_a.noconvert(), "out"_a.noconvert(), "limits"_a.none() = nb::none(),
     "One closed-chain IK sample (eqs 8-13): q (nv) in/out, levels qs (5, nv), the paper's levels qp (5, nv); out "
     "(17) = [sigma_min (2), closure errors (12), residual, status (a Status as a float), Newton steps]; limits "
     "(3, nv) the rows of the null-space term (prm.limit_gain > 0: lower limits, upper limits, q0), or None");

  nb::class_<Plan>(m, "PlanProblem")
      .def(nb::init<const PackedCore&, In, Ints, In, double, In, In, In, nb::object, double, In, In, dk::IkParams,
                    bool, nb::object>(), nb::keep_alive<1, 2>(),
           "model"_a, "hands"_a, "ii"_a, "heads"_a, "mass"_a, "Ic"_a, "com"_a, "g"_a, "Winv"_a.none(), "squeeze"_a,
           "K"_a, "B"_a, "ik"_a, "paper"_a, "limits"_a.none() = nb::none(),
           "The fixed part of a DA-EJNEA plan (plan.hpp): the closed chain, the object, the load distribution, "
           "K and B (nv), the IK's parameters and the rows (3, nv) of its null-space term (or None)")
      .def("samples", &Plan::samples, "times"_a, "subs"_a, "poses"_a, "Vss"_a, "start"_a, "stop"_a,
           "q"_a.noconvert(), "qs_prev"_a.noconvert(), "Q"_a.noconvert(), "F"_a.noconvert(), "TAU"_a.noconvert(),
           "TAU_E"_a.noconvert(), "THETA"_a.noconvert(), "RES"_a.noconvert(), "SIG"_a.noconvert(),
           "ik_out"_a.noconvert(),
           "Samples [start, stop) of the plan into its rows (the interpreter lock released): (the first sample "
           "not written, Status)")
      .def("dynamics", &Plan::dynamics, "Q"_a, "poses"_a, "Vs"_a, "start"_a, "stop"_a, "F"_a.noconvert(),
           "TAU"_a.noconvert(), "TAU_E"_a.noconvert(), "THETA"_a.noconvert(),
           "The DA-EJNEA alone at samples [start, stop) on given IK levels Q (T, 5, nv) and the object's poses "
           "(T, 4, 4) and motion (T, 4, 6) at the samples: F, TAU, TAU_E, THETA (the interpreter lock released); "
           "the first sample not written (stop, or one whose DA-EJNEA failed)");

  nb::class_<Controller>(m, "Controller",
                         "The feedback-linearization controller of one closed chain (control.hpp): model, hands, "
                         "payload and gains fixed")
      .def(nb::init<const PackedCore&, In, Ints, In, In, double, In, In, In, In, In>(), nb::keep_alive<1, 2>(),
           "model"_a, "hands"_a, "ii"_a, "heads"_a, "aMo"_a, "mass"_a, "Ic"_a, "com"_a, "g"_a, "K"_a, "B"_a)
      .def("estimate", &Controller::estimate, "q"_a, "dq"_a, "theta"_a, "dtheta"_a, "est_qs"_a.noconvert(),
           "est_F"_a.noconvert(), "est_Vc"_a.noconvert(), "est_oMc"_a.noconvert(), "est_tau_e"_a.noconvert(),
           "The estimate (eqs 57-58) from the measured state into est_*: the Status")
      .def("law", &Controller::law, "q"_a, "dq"_a, "theta"_a, "dtheta"_a, "est_qs"_a.noconvert(),
           "est_F"_a.noconvert(), "est_Vc"_a.noconvert(), "est_oMc"_a.noconvert(), "est_tau_e"_a.noconvert(),
           "qd"_a, "Fd"_a, "gains"_a, "kforce"_a, "tau"_a.noconvert(), "d4q"_a.noconvert(),
           "theta_dd"_a.noconvert(), "prev"_a, "w"_a, "held"_a.noconvert(),
           "The estimate, then the law (eq. 56): tau, d4q, theta'' and held = tau + w (tau - prev): the Status")
      .def_prop_rw("force_lu", [](Controller& c) { return c.ctl.kkt.force_lu; },
                   [](Controller& c, bool v) { c.ctl.kkt.force_lu = v; },
                   "solve the estimator's full matrix by LU instead of its Schur complement (for tests)");

  nb::class_<Plant>(m, "Plant", "The elastic (or rigid) closed-chain plant's dynamics (plant.hpp)")
      .def(nb::init<const PackedCore&, In, Ints, bool, bool, double, In, In>(), nb::keep_alive<1, 2>(),
           "model"_a, "frames"_a, "ii"_a, "closed"_a, "rigid"_a, "omega"_a, "K"_a, "B"_a)
      .def("link_acceleration", &Plant::link_acceleration, "q"_a, "v"_a, "tau_link"_a, "ddq"_a.noconvert(),
           "Fb"_a.noconvert(), "e"_a.noconvert(), "de"_a.noconvert(),
           "q'' under the link torque; closed chain also F_b and the closure error and rate; false if singular "
           "or not finite")
      .def("closure", &Plant::closure, "q"_a, "e"_a.noconvert(), "Jc"_a.noconvert(),
           "Closed chain: the closure error e (6) [p_b - p_t; R_t log3(R_t^T R_b)] and its Jacobian Jc (6, nv) "
           "J_b - J_t at q (base axes); false if open or not finite")
      .def("object_velocity", &Plant::object_velocity, "q"_a, "v"_a, "pose"_a.noconvert(), "V"_a.noconvert(),
           "Closed chain with the object attached: the object frame's pose (4, 4) and velocity V (6) [p_o'; omega] "
           "(base axes) at (q, q'); false if not finite")
      .def("derivative", &Plant::derivative, "x"_a, "tau"_a, "dx"_a.noconvert(), "modes"_a.none() = nb::none(),
           "dx = f(x, tau), x = [q, q', theta, theta'] (rigid [q, q']); stick-slip friction: the motors in the "
           "modes given (default: sliding with their velocities' signs); false if singular or not finite")
      .def("period", &Plant::period, "x"_a.noconvert(), "tau"_a, "dt"_a, "substeps"_a,
           "One control period of `substeps` RK4 steps with tau held, x in place (the interpreter lock "
           "released); false if singular or not finite")
      .def("set_push", &Plant::set_push, "ext"_a, "W"_a,
           "An external wrench W (6: force, moment about the object's origin, base axes) on the held object, "
           "with its generalized force ext = J_obj^T W (nv) on the links, held until changed or cleared")
      .def("push_at", &Plant::push_at, "q"_a, "W"_a,
           "The external wrench W (6) on the held object with its generalized force J_obj(q)^T W on the links at q "
           "(the object frame's Jacobian, base axes at its origin), held until changed or cleared; false if the "
           "chain is open, has no object attached or q is not finite")
      .def("clear_push", &Plant::clear_push, "No external wrench on the object")
      .def("set_losses", &Plant::set_losses, "D"_a, "bv"_a, "fc"_a, "fs"_a, "vst"_a, "mu"_a, "stick_slip"_a, "vs"_a,
           "The losses (nv each): spring damping D, viscous bv, Coulomb fc, static fs, Stribeck velocity vst, "
           "load coefficient mu; stick-slip (resolved after each substep) or tanh(w / vs)")
      .def("friction_modes", &Plant::friction_modes, "x"_a, "tau"_a, "modes"_a.noconvert(),
           "Stick-slip friction: the motors' modes over a substep from x under tau (-1, 1 sliding, 0 free, "
           "2 held; all 1 without stick-slip friction)")
      .def("dry_friction", &Plant::dry_friction, "x0"_a, "x"_a.noconvert(), "h"_a, "tau"_a, "modes"_a,
           "The stick-slip step of the dry friction after a substep of h from x0 to x (in place) in the modes "
           "given under tau; nothing without stick-slip friction")
      .def("attach_object", &Plant::attach_object, "chain"_a, "ff"_a, "a_joint"_a, "a_ff"_a, "mass"_a, "Ic"_a,
           "com"_a, "g"_a, "The held object, for diagnostics: its frame's chain and placement, hand a's joint "
           "and placement, its inertia")
      .def("diagnostics", &Plant::diagnostics, "x"_a, "tau"_a, "ddq"_a.noconvert(), "Fb"_a.noconvert(),
           "e"_a.noconvert(), "de"_a.noconvert(), "F"_a.noconvert(), "pose"_a.noconvert(), "V"_a.noconvert(),
           "At a state: q'', and closed chain F_b, the closure errors, the hand wrenches, the object's pose and "
           "velocity; false if singular or not finite");

  // The compiled closed loop (loop.hpp): its laws, its sensing chain and the run.
  nb::class_<dk::Law>(m, "Law", "A control law of the compiled closed loop (loop.hpp)")
      .def_prop_ro("samples", &dk::Law::samples, "the plan samples it can be called at");
  nb::class_<dk::RobustLaw, dk::Law>(m, "RobustLaw",
                                     "The robust controller's law (loop.hpp): tau = ff_k - H e - H_w w - H_f z_f")
      .def("__init__", [](dk::RobustLaw* self, In ff, In desired, In H, In Hw, const nb::object& CK, In Hf, In w,
                          In zf, int last, double dt) {
        const std::size_t T = ff.ndim() == 2 ? ff.shape(0) : 0, nv = ff.ndim() == 2 ? ff.shape(1) : 0;
        const std::size_t nz = zf.size();
        const double* ck = optional(CK);
        if (T < 1 || desired.size() != 4 * nv * T || H.size() != 4 * nv * nv || Hw.size() != nv * nv ||
            Hf.size() != nv * nz || w.size() != nv || (nz != 0 && nz != 6) || (ck == nullptr) != (nz == 0) ||
            (ck != nullptr && nb::cast<In>(CK).size() != 6 * nv) || !(dt > 0.0))
          throw std::invalid_argument("RobustLaw: expected ff (T, nv), desired (T, 4 nv), H (nv, 4 nv), Hw (nv, nv), "
                                      "CK (6, nv) or None, Hf (nv, nz), w (nv), zf (nz: 6 with CK, else 0), dt > 0");
        new (self) dk::RobustLaw(static_cast<int>(nv), static_cast<int>(T), static_cast<int>(nz), dt, ff.data(),
                                 desired.data(), H.data(), Hw.data(), ck, Hf.data(), w.data(), zf.data(), last);
      }, "ff"_a, "desired"_a, "H"_a, "Hw"_a, "CK"_a.none(), "Hf"_a, "w"_a, "zf"_a, "last"_a, "dt"_a,
         "The law from the controller's arrays (copied): feedforward ff (T, nv), desired (T, 4 nv), gains H, Hw, "
         "CK (or None), Hf, the integrals w, zf and the last sample integrated")
      .def("set_observer", [](dk::RobustLaw& self, double L, In B, In K, In D, const nb::object& friction,
                              const nb::object& p0, In sum, In r, const nb::object& tau_e0, const nb::object& held) {
        const std::size_t nv = static_cast<std::size_t>(self.nv), T = static_cast<std::size_t>(self.T);
        const double *fr = optional(friction), *p = optional(p0), *te = optional(tau_e0), *h = optional(held);
        if (!(L > 0.0) || B.size() != nv || K.size() != nv || D.size() != nv || sum.size() != nv || r.size() != nv ||
            (fr && nb::cast<In>(friction).size() != T * nv) || (p && nb::cast<In>(p0).size() != nv) ||
            (te && nb::cast<In>(tau_e0).size() != nv) || (h && nb::cast<In>(held).size() != nv))
          throw std::invalid_argument("RobustLaw.set_observer: expected L > 0, B, K, D, sum, r (nv), friction (T, nv) "
                                      "or None, p0, tau_e0, held (nv) or None");
        self.set_observer(L, B.data(), K.data(), D.data(), fr, p, sum.data(), r.data(), te, h);
      }, "L"_a, "B"_a, "K"_a, "D"_a, "friction"_a.none(), "p0"_a.none(), "sum"_a, "r"_a, "tau_e0"_a.none(),
         "held"_a.none(),
         "The motor-side disturbance observer (friction.py): its bandwidth L [rad/s], the model's B, K, spring "
         "damping D, the friction fed forward (T, nv) or None, and its state (p0 None: not started)")
      .def("set_bumpless", [](dk::RobustLaw& self, In pinv, In held) {
        const std::size_t nv = static_cast<std::size_t>(self.nv);
        if (pinv.size() != nv * nv || held.size() != nv)
          throw std::invalid_argument("RobustLaw.set_bumpless: expected pinv(Hw) (nv, nv) and the torque held (nv)");
        self.set_bumpless(pinv.data(), held.data());
      }, "Hw_pinv"_a, "held"_a, "The bumpless start: pinv(Hw) and the torque held before the first sample")
      .def("set_wrenches", [](dk::RobustLaw& self, In Fd, In U, const nb::object& KiJtU, double bias_gain,
                              const nb::object& bias) {
        const std::size_t T = static_cast<std::size_t>(self.T), nv = static_cast<std::size_t>(self.nv);
        const double *b = optional(bias), *kj = optional(KiJtU);
        if (Fd.size() != T * 12 || U.size() != T * 72 || (kj && nb::cast<In>(KiJtU).size() != nv * 6) ||
            self.nz != 6 || !(bias_gain > 0.0 && bias_gain <= 1.0) || (b && nb::cast<In>(bias).size() != 6))
          throw std::invalid_argument("RobustLaw.set_wrenches: expected Fd (T, 12), U (T, 12, 6), K^-1 J^T U "
                                      "(nv, 6) or None, a gain in (0, 1] and the bias (6) or None, the law with the "
                                      "internal-force integral");
        self.set_wrenches(Fd.data(), U.data(), kj, bias_gain, b);
      }, "Fd"_a, "U"_a, "KiJtU"_a.none(), "bias_gain"_a, "bias"_a.none(),
         "The wrist sensors: the plan's hand wrenches Fd (T, 12), the internal bases U (T, 12, 6), the motor errors "
         "that shift the internal wrench alone, K^-1 J^T U (nv, 6; None: the state not corrected), and the low-pass of the sensors' internal wrench "
         "less the deflections' (its gain per sample, its state: None before the first sample)")
      .def_prop_ro("wants_wrenches", [](const dk::RobustLaw& self) { return self.wants_wrenches(); },
                   "whether the loop passes the hands' wrenches");
  nb::class_<FLLawPy, dk::Law>(m, "FLLaw", "Feedback linearization's law (loop.hpp) on a Controller")
      .def("__init__", [](FLLawPy* self, Controller& c, In qd, In Fd, In gains, In kforce,
                          const nb::object& friction, bool hold, int prev_k, In prev) {
        const std::size_t nv = static_cast<std::size_t>(c.mdl.nv);
        const std::size_t T = qd.ndim() == 3 ? qd.shape(0) : 0;
        const double* fr = optional(friction);
        if (T < 1 || qd.size() != 5 * nv * T || Fd.size() != 36 * T || gains.size() != 4 * nv || kforce.size() != 2 ||
            prev.size() != nv || (fr != nullptr && nb::cast<In>(friction).size() != nv * T))
          throw std::invalid_argument("FLLaw: expected qd (T, 5, nv), Fd (T, 3, 12), gains (4, nv), kforce (2), "
                                      "friction (T, nv) or None, prev (nv)");
        new (self) FLLawPy(c.ctl, c.M, static_cast<int>(nv), static_cast<int>(T), qd.data(), Fd.data(), gains.data(),
                           kforce.data(), c.B.data(), fr, hold, prev_k, prev.data());
      }, nb::keep_alive<1, 2>(), "controller"_a, "qd"_a, "Fd"_a, "gains"_a, "kforce"_a, "friction"_a.none(),
         "hold"_a, "prev_k"_a, "prev"_a,
         "The law on the controller's estimator: the plan's qd, Fd, the gains, the friction along the plan (or None), "
         "the hold extrapolation and its last sample and output")
      .def("command", [](FLLawPy& self, int k, In q, In dq, In theta, In dtheta, Out held) {
        const std::size_t nv = static_cast<std::size_t>(self.nv);
        if (k < 0 || k >= self.T || q.size() != nv || dq.size() != nv || theta.size() != nv || dtheta.size() != nv ||
            held.size() != nv)
          throw std::invalid_argument("FLLaw.command: expected a sample k in [0, samples) and q, dq, theta, dtheta, "
                                      "held (nv each)");
        return self.command(k, q.data(), dq.data(), theta.data(), dtheta.data(), held.data());
      }, "k"_a, "q"_a, "dq"_a, "theta"_a, "dtheta"_a, "held"_a.noconvert(),
         "One control step at plan sample k from the measurements: the torque to hold into held (nv); the status. "
         "The estimate, the law's output and the hold state are kept (last_estimate, prev_k, prev)")
      .def("last_estimate", [](const FLLawPy& self, Out qs, Out F, Out Vc, Out oMc, Out tau_e) {
        const std::size_t nv = static_cast<std::size_t>(self.nv);
        if (qs.size() != 4 * nv || F.size() != 24 || Vc.size() != 18 || oMc.size() != 16 || tau_e.size() != 2 * nv)
          throw std::invalid_argument("FLLaw.last_estimate: expected qs (4, nv), F (2, 12), Vc (3, 6), oMc (4, 4), "
                                      "tau_e (2, nv)");
        std::copy(self.qs.begin(), self.qs.end(), qs.data());
        std::copy(self.F.begin(), self.F.end(), F.data());
        std::copy(self.Vc.begin(), self.Vc.end(), Vc.data());
        std::copy(self.oMc.begin(), self.oMc.end(), oMc.data());
        std::copy(self.te.begin(), self.te.end(), tau_e.data());
      }, "qs"_a.noconvert(), "F"_a.noconvert(), "Vc"_a.noconvert(), "oMc"_a.noconvert(), "tau_e"_a.noconvert(),
         "The estimate of the latest command (copied): qs (4, nv), F (2, 12), Vc (3, 6), oMc (4, 4), tau_e (2, nv)")
      .def("hold_state", [](const FLLawPy& self, Out prev) {
        if (prev.size() != static_cast<std::size_t>(self.nv))
          throw std::invalid_argument("FLLaw.hold_state: expected prev (nv)");
        std::copy(self.prev.begin(), self.prev.end(), prev.data());
        return self.prev_k;
      }, "prev"_a.noconvert(), "The hold's state: its last sample (-1: none), and the law's output there into prev")
      .def_rw("hold", &FLLawPy::hold, "the law extrapolated to the middle of the hold period");
  nb::class_<dk::CTLaw, dk::Law>(m, "CTLaw", "Computed torque's law (loop.hpp) on the rigid model")
      .def("__init__", [](dk::CTLaw* self, const PackedCore& pm, In qd, In Fd, In Kp, In Kd, In heads,
                          const nb::object& friction) {
        const std::size_t nv = static_cast<std::size_t>(pm.mdl.nv);
        const std::size_t T = qd.ndim() == 3 ? qd.shape(0) : 0;
        const double* fr = optional(friction);
        if (T < 1 || qd.size() != 3 * nv * T || Fd.size() != 12 * T || Kp.size() != nv || Kd.size() != nv ||
            heads.size() != 12 || (fr != nullptr && nb::cast<In>(friction).size() != nv * T))
          throw std::invalid_argument("CTLaw: expected qd (T, 3, nv), Fd (T, 12), Kp, Kd (nv), heads (2, 6), "
                                      "friction (T, nv) or None");
        new (self) dk::CTLaw(pm.mdl, static_cast<int>(T), qd.data(), Fd.data(), Kp.data(), Kd.data(), heads.data(), fr);
      }, nb::keep_alive<1, 2>(), "model"_a, "qd"_a, "Fd"_a, "Kp"_a, "Kd"_a, "heads"_a, "friction"_a.none(),
         "The law on the rigid model (packed, the armature B): the plan's q_d .. q_d'' (T, 3, nv) and F_d (T, 12), "
         "the gains, the hands' packed-wrench heads (2, 6) and the friction along the plan (or None)");
  nb::class_<dk::PassivityLaw, dk::Law>(m, "PassivityLaw",
                                        "The passivity controller's law (loop.hpp): motor-side impedance and the "
                                        "integrals' corrections tau_c")
      .def("__init__", [](dk::PassivityLaw* self, In ff, In qd, In thd, In moving, In tau_ed, In K, In Kinv, In Kt,
                          In D, In NKy, In Nt, In CK, In JtU, In z, In zf, In tc, int last, double dt, double KT) {
        const std::size_t T = ff.ndim() == 2 ? ff.shape(0) : 0, nv = ff.ndim() == 2 ? ff.shape(1) : 0;
        const std::size_t r = z.size();
        if (T < 1 || r < 1 || qd.size() != 2 * nv * T || thd.size() != 2 * nv * T || moving.size() != T ||
            tau_ed.size() != nv * T || K.size() != nv || Kinv.size() != nv || Kt.size() != nv * nv ||
            D.size() != nv * nv || NKy.size() != nv * r || Nt.size() != r * nv || CK.size() != 6 * nv ||
            JtU.size() != 6 * nv || zf.size() != 6 || tc.size() != nv || !(dt > 0.0) || !(KT >= 0.0))
          throw std::invalid_argument("PassivityLaw: expected ff (T, nv), qd, thd (T, 2, nv), moving (T), tau_ed (T, nv), "
                                      "K, Kinv (nv), Kt, D (nv, nv), NKy (nv, r), Nt (r, nv), CK (6, nv), JtU (nv, 6), "
                                      "z (r), zf (6), tc (nv), dt > 0, KT >= 0");
        new (self) dk::PassivityLaw(static_cast<int>(nv), static_cast<int>(T), static_cast<int>(r), dt, KT, ff.data(),
                                    qd.data(), thd.data(), moving.data(), tau_ed.data(), K.data(), Kinv.data(),
                                    Kt.data(), D.data(), NKy.data(), Nt.data(), CK.data(), JtU.data(), z.data(),
                                    zf.data(), tc.data(), last);
      }, "ff"_a, "qd"_a, "thd"_a, "moving"_a, "tau_ed"_a, "K"_a, "Kinv"_a, "Kt"_a, "D"_a, "NKy"_a, "Nt"_a, "CK"_a,
         "JtU"_a, "z"_a, "zf"_a, "tc"_a, "last"_a, "dt"_a, "KT"_a,
         "The law from the controller's arrays (copied): feedforward ff, the plan's q_d, q_d' and theta_d, theta_d', "
         "where it moves, the elastic torques tau_e_d, the joints' K and K^-1, the gains K_theta, D_theta, the "
         "integrals' maps, their state z, z_f, tau_c and the last sample integrated, the torque feedback K_T");
  nb::class_<dk::Sensor>(m, "Sensor", "The compiled loop's sensing chain (loop.hpp)")
      .def("__init__", [](dk::Sensor* self, int nv, double dt, double link_step, double motor_step,
                          const nb::object& noise, In sigma, bool difference, double alpha, int delay,
                          const nb::object& bounds, const nb::object& steps, const nb::object& command) {
        const double* nz = optional(noise);
        const std::size_t rows = nz ? nb::cast<In>(noise).shape(0) : 0;
        const std::size_t n = static_cast<std::size_t>(nv);
        if (nv < 1 || sigma.size() != 4 || !(dt > 0.0) || delay < 0 || (nz && nb::cast<In>(noise).size() != rows * 4 * n) ||
            (optional(bounds) && nb::cast<In>(bounds).size() != n) || (optional(steps) && nb::cast<In>(steps).size() != n) ||
            (optional(command) && nb::cast<In>(command).size() != n))
          throw std::invalid_argument("Sensor: expected noise (n, 4, nv) or None, sigma (4), bounds, steps, command (nv) "
                                      "or None, dt > 0, delay >= 0");
        new (self) dk::Sensor(nv, dt, link_step, motor_step, nz, static_cast<int>(rows), sigma.data(), difference, alpha,
                              delay, optional(bounds), optional(steps), optional(command));
      }, "nv"_a, "dt"_a, "link_step"_a, "motor_step"_a, "noise"_a.none(), "sigma"_a, "difference"_a, "alpha"_a,
         "delay"_a, "bounds"_a.none(), "steps"_a.none(), "command"_a.none(),
         "The chain (copied): quantization steps [rad] (0: exact), the noise drawn up front (n, 4, nv: q, theta, q', "
         "theta') and its sigmas (4), differencing, the filter's alpha (< 0: none), the delay [samples], the "
         "saturation (nv), the rate steps rate dt (nv) and the command before the first (nv), each or None")
      .def("set_wrist", [](dk::Sensor& self, double sigma, const nb::object& noise) {
        const double* nz = optional(noise);
        const std::size_t rows = nz ? nb::cast<In>(noise).shape(0) : 0;
        if (!(sigma >= 0.0) || (nz && nb::cast<In>(noise).size() != rows * 12))
          throw std::invalid_argument("Sensor.set_wrist: expected sigma >= 0 and the noise (n, 12) or None");
        self.set_wrist(sigma, nz, static_cast<int>(rows));
      }, "sigma"_a, "noise"_a.none(), "The wrist force/torque sensors: their sigma [N, N m] and noise drawn up front (n, 12)")
      .def_prop_ro("saturated", [](const dk::Sensor& s) { return s.saturated; }, "(sample, joint) torques saturated")
      .def_prop_ro("rate_limited", [](const dk::Sensor& s) { return s.rate_limited; },
                   "(sample, joint) torques the rate limit changed");

  nb::class_<ObserverPy>(m, "Observer", "The compiled loop's model observer (loop.hpp)")
      .def("__init__", [](ObserverPy* self, Plant& model, double dt, double alpha, double beta_dt, int substeps,
                          int delay, int n_steps) {
        if (model.plant.rigid || !(dt > 0.0) || substeps < 1 || delay < 0 || n_steps < 0)
          throw std::invalid_argument("Observer: expected an elastic model plant, dt > 0, substeps >= 1, delay >= 0, "
                                      "n_steps >= 0");
        new (self) ObserverPy(model, dt, alpha, beta_dt, substeps, delay, n_steps);
      }, nb::keep_alive<1, 2>(), "model"_a, "dt"_a, "alpha"_a, "beta_dt"_a, "substeps"_a, "delay"_a, "n_steps"_a,
         "The observer on the controllers' model plant: its gains alpha and beta / dt, its RK4 substeps per period, "
         "the measurement delay [samples] and the run's periods");
  m.def("closed_loop", [](Plant& p, dk::Law& law, const nb::object& sensor, const nb::object& observer, Out x, int n_steps, double dt,
                          int substeps, double limit, const nb::object& pushed, const nb::object& W, Out X, Out TAU,
                          const nb::object& DDQ, const nb::object& F, const nb::object& POSE, const nb::object& V,
                          const nb::object& E, const nb::object& DE, const nb::object& MEAS) {
    const std::size_t nv = static_cast<std::size_t>(p.mdl.nv), nx = static_cast<std::size_t>(p.plant.state_size());
    const std::size_t T = static_cast<std::size_t>(n_steps) + 1;
    dk::Sensor* s = sensor.is_none() ? nullptr : nb::cast<dk::Sensor*>(sensor);
    ObserverPy* ob = observer.is_none() ? nullptr : nb::cast<ObserverPy*>(observer);
    if (ob && (!s || ob->nv != static_cast<int>(nv) || &ob->model == &p.plant ||
               ob->held.size() < nv * static_cast<std::size_t>(std::max(n_steps, 1))))
      throw std::invalid_argument("closed_loop: an observer needs a sensor, nv joints, a model plant of its own and "
                                  "n_steps periods");
    auto out = [](const nb::object& a, std::size_t size) -> double* {
      if (a.is_none()) return nullptr;
      Out arr = nb::cast<Out>(a, false);
      if (arr.size() != size) throw std::invalid_argument("closed_loop: a record array has the wrong size");
      return arr.data();
    };
    if (n_steps < 0 || x.size() != nx || X.size() != T * nx || TAU.size() != T * nv || !(substeps > 0) || !(dt > 0.0) ||
        law.samples() < n_steps || (s && static_cast<std::size_t>(s->nv) != nv) ||
        (!pushed.is_none() && (nb::cast<In>(pushed).size() != T || W.is_none() || nb::cast<In>(W).size() != 6)) ||
        (!pushed.is_none() && (!p.plant.closed || p.plant.obj_chain == nullptr)))
      throw std::invalid_argument("closed_loop: expected x (nx), X (n_steps + 1, nx), TAU (n_steps + 1, nv), "
                                  "substeps > 0, dt > 0, a law with n_steps samples, a sensor of nv joints, pushed "
                                  "(n_steps + 1) with W (6) on a closed chain with its object");
    const bool closed = p.plant.closed && p.plant.obj_chain != nullptr;
    dk::LoopRecords rec{X.data(), TAU.data(), out(DDQ, T * nv), closed ? out(F, T * 12) : nullptr,
                        closed ? out(POSE, T * 16) : nullptr, closed ? out(V, T * 6) : nullptr,
                        closed ? out(E, T * 6) : nullptr, closed ? out(DE, T * 6) : nullptr,
                        s ? out(MEAS, static_cast<std::size_t>(n_steps) * 4 * nv) : nullptr};
    if (rec.F && !(rec.POSE && rec.V && rec.E && rec.DE && rec.DDQ))
      throw std::invalid_argument("closed_loop: F, POSE, V, E, DE and DDQ are recorded together");
    const double* pu = optional(pushed);
    const double* w = pu ? optional(W) : nullptr;
    dk::LoopOutcome o;
    {
      nb::gil_scoped_release unlocked;  // the whole run without the interpreter lock
      std::unique_lock<std::mutex> hold(p.busy, std::defer_lock), model(ob ? ob->owner->busy : p.busy, std::defer_lock);
      if (ob) std::lock(hold, model); else hold.lock();  // the plant's and the observer's model plant's
      o = dk::run_loop(p.plant, law, s, ob, x.data(), n_steps, dt, substeps, limit, pu, w, rec);
    }
    return nb::make_tuple(o.samples, o.diverged, static_cast<int>(o.status), o.where, o.at_step, o.calls);
  }, "plant"_a, "law"_a, "sensor"_a.none(), "observer"_a.none(), "x"_a.noconvert(), "n_steps"_a, "dt"_a, "substeps"_a, "limit"_a,
     "pushed"_a.none(), "W"_a.none(), "X"_a.noconvert(), "TAU"_a.noconvert(), "DDQ"_a.none(), "F"_a.none(),
     "POSE"_a.none(), "V"_a.none(), "E"_a.none(), "DE"_a.none(), "MEAS"_a.none(),
     "A whole closed-loop run (loop.hpp, the interpreter lock released): n_steps periods of dt from x (in place) "
     "under the law behind the sensor and its observer (each or None), the push W over the periods with "
     "pushed[k] != 0 (or None), "
     "recorded per sample into X, TAU and the diagnostics (each or None). Returns (samples, diverged, status, "
     "where (0 none, 1 the law failed, 2 the diagnostics, 3 the noise ran out, 4 a non-finite torque), at_step, "
     "calls)");
}
