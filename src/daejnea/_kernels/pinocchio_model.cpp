// A pinocchio.Model read in place (daejnea._kernels._pinocchio): the C++ pinocchio::Model behind the Python
// object, found through boost::python's converter registry (the registry Pinocchio's own module fills), and
// read with Pinocchio's headers. Two uses, both in daejnea/_kernels/__init__.py:
//   - same(model, snapshot): are the parts of the model that the packed model and its frames are read from
//     (joints with their kinds, axes and velocity indices, parents and supports, placements, inertias,
//     armature, gravity, frames) exactly equal to those of the snapshot packed before? No tolerance: bitwise
//     where the parts are doubles. About half a microsecond on a 14-joint model with 38 frames, where
//     Model::operator== on the whole model (names, limits, reference configurations, ...) costs several;
//   - parts(model, ...): each joint's named parts for the packed model (spatial.hpp: pack_joint), read in
//     one call instead of a Python loop over the joints.
// This module reads Pinocchio's memory layout, so it is used only when the Pinocchio it was compiled
// against is the one running (PINOCCHIO_VERSION, checked at import); it is built with the baseline
// instruction set, as the Pinocchio wheel is (Eigen's alignment of fixed-size members must match).
#include <boost/python/converter/from_python.hpp>
#include <boost/python/converter/registered.hpp>
#include <pinocchio/multibody.hpp>

#include <nanobind/nanobind.h>

#include <cstring>
#include <stdexcept>
#include <string>

#include "pyarray.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Model = pinocchio::Model;
using Out = dk_py::Array<double, true>;
using IntsOut = dk_py::Array<int64_t, true>;

// The pinocchio::Model behind a pinocchio.Model, else a TypeError naming the argument.
const Model& model_of(nb::handle o, const char* what) {
  void* p = boost::python::converter::get_lvalue_from_python(
      o.ptr(), boost::python::converter::registered<Model>::converters);
  if (p == nullptr) throw nb::type_error((std::string(what) + ": expected a pinocchio.Model").c_str());
  return *static_cast<const Model*>(p);
}

// The axis of a 1-DoF revolute or prismatic joint and whether it is revolute; false for another joint.
struct AxisOf {
  using result_type = bool;
  double* axis;
  bool* revolute;
  AxisOf(double* a, bool* r) : axis(a), revolute(r) {}
  template <class J>
  bool operator()(const J&) const { return false; }
  template <int A>
  bool set(bool rev) const {
    axis[0] = A == 0;
    axis[1] = A == 1;
    axis[2] = A == 2;
    *revolute = rev;
    return true;
  }
  bool operator()(const pinocchio::JointModelRX&) const { return set<0>(true); }
  bool operator()(const pinocchio::JointModelRY&) const { return set<1>(true); }
  bool operator()(const pinocchio::JointModelRZ&) const { return set<2>(true); }
  bool operator()(const pinocchio::JointModelPX&) const { return set<0>(false); }
  bool operator()(const pinocchio::JointModelPY&) const { return set<1>(false); }
  bool operator()(const pinocchio::JointModelPZ&) const { return set<2>(false); }
  bool copy(const Eigen::Vector3d& a, bool rev) const {
    for (int c = 0; c < 3; ++c) axis[c] = a[c];
    *revolute = rev;
    return true;
  }
  bool operator()(const pinocchio::JointModelRevoluteUnaligned& j) const { return copy(j.axis, true); }
  bool operator()(const pinocchio::JointModelPrismaticUnaligned& j) const { return copy(j.axis, false); }
};

// What the packing reads of a joint: revolute or prismatic, its axis and velocity index (false: another
// joint type, which the packing refuses).
bool joint_parts(const pinocchio::JointModel& jm, double* axis, bool& revolute, int& idx_v) {
  idx_v = jm.idx_v();
  return boost::apply_visitor(AxisOf(axis, &revolute), jm.toVariant());
}

template <class T, class A>
bool same_bytes(const std::vector<T, A>& a, const std::vector<T, A>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(T) * a.size()) == 0;
}

// Is every part of `a` the packed model and its frames are read from bitwise equal to `b`'s? Bitwise (memcmp)
// where the parts are plain doubles (placements, inertias: stricter than ==, a -0.0 is a change), and for
// each joint what the packing reads of it (its kind, axis and velocity index); the frames by name, parent
// joint and placement. A false "changed" only costs a packing: it can never keep a stale one.
bool same(const Model& a, const Model& b) {
  if (&a == &b) return true;
  if (a.njoints != b.njoints || a.nv != b.nv || a.nframes != b.nframes || a.parents != b.parents ||
      !(a.gravity == b.gravity) || a.armature.size() != b.armature.size() || !(a.armature == b.armature) ||
      !same_bytes(a.jointPlacements, b.jointPlacements) || !same_bytes(a.inertias, b.inertias) ||
      a.supports != b.supports)
    return false;
  for (std::size_t k = 1; k < a.joints.size(); ++k) {
    double ax[3], bx[3];
    bool ar = false, br = false;
    int av = 0, bv = 0;
    if (!joint_parts(a.joints[k], ax, ar, av) || !joint_parts(b.joints[k], bx, br, bv) || ar != br || av != bv ||
        std::memcmp(ax, bx, sizeof ax) != 0)
      return false;
  }
  for (std::size_t k = 0; k < a.frames.size(); ++k) {
    const auto &fa = a.frames[k], &fb = b.frames[k];
    if (fa.parentJoint != fb.parentJoint || std::memcmp(&fa.placement, &fb.placement, sizeof fa.placement) != 0 ||
        fa.name != fb.name)
      return false;
  }
  return true;
}

// Per joint (row 0 the universe, left as the caller set it) the parts daejnea._kernels.packed lays out, as the
// Python loop would read them. Returns 0, or the index of the first joint that is not 1-DoF revolute or
// prismatic (nothing is read beyond it).
int parts(const Model& m, IntsOut parents, IntsOut vidx, IntsOut revolute, Out axis, Out R, Out p, Out mass, Out mc,
          Out Io, Out armature, Out gravity) {
  const std::size_t nj = static_cast<std::size_t>(m.njoints);
  if (parents.size() != nj || vidx.size() != nj || revolute.size() != nj || axis.size() != 3 * nj ||
      R.size() != 9 * nj || p.size() != 3 * nj || mass.size() != nj || mc.size() != 3 * nj || Io.size() != 9 * nj ||
      armature.size() != nj || gravity.size() != 6)
    throw std::invalid_argument("parts: expected arrays of the model's njoints rows");
  for (std::size_t i = 1; i < nj; ++i) {
    bool rev = false;
    int k = 0;
    if (!joint_parts(m.joints[i], axis.data() + 3 * i, rev, k)) return static_cast<int>(i);
    revolute.data()[i] = rev ? 1 : 0;
    parents.data()[i] = static_cast<int64_t>(m.parents[i]);
    vidx.data()[i] = k;
    const pinocchio::SE3& M = m.jointPlacements[i];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R.data()[9 * i + 3 * r + c] = M.rotation()(r, c);
      p.data()[3 * i + r] = M.translation()[r];
    }
    const pinocchio::Inertia::Matrix6 I6 = m.inertias[i].matrix();  // [[m 1, -m [c]x], [m [c]x, I_o]]
    mass.data()[i] = I6(0, 0);
    mc.data()[3 * i] = I6(5, 1);
    mc.data()[3 * i + 1] = I6(3, 2);
    mc.data()[3 * i + 2] = I6(4, 0);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Io.data()[9 * i + 3 * r + c] = I6(3 + r, 3 + c);
    armature.data()[i] = m.armature[k];
  }
  const auto g = m.gravity.toVector();
  for (int c = 0; c < 6; ++c) gravity.data()[c] = g[c];
  return 0;
}

}  // namespace

NB_MODULE(_pinocchio, m) {
  m.doc() = "A pinocchio.Model read in place (its C++ object): exact comparison with a snapshot, and its joints' "
            "parts for the packed model";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.def("same", [](nb::handle model, nb::handle snapshot) {
    return same(model_of(model, "same: model"), model_of(snapshot, "same: snapshot"));
  }, "model"_a, "snapshot"_a,
     "True if every part of model that a packed model is read from (joints with their types, axes and indices, "
     "parents, supports, placements, inertias, armature, gravity, frames) equals snapshot's exactly");
  m.def("parts", [](nb::handle model, IntsOut parents, IntsOut vidx, IntsOut revolute, Out axis, Out R, Out p,
                    Out mass, Out mc, Out Io, Out armature, Out gravity) {
    return parts(model_of(model, "parts: model"), parents, vidx, revolute, axis, R, p, mass, mc, Io, armature,
                 gravity);
  }, "model"_a, "parents"_a.noconvert(), "vidx"_a.noconvert(), "revolute"_a.noconvert(), "axis"_a.noconvert(),
     "R"_a.noconvert(), "p"_a.noconvert(), "mass"_a.noconvert(), "mc"_a.noconvert(), "Io"_a.noconvert(),
     "armature"_a.noconvert(), "gravity"_a.noconvert(),
     "Each joint's parts for the packed model (row 0 untouched): 0, or the index of the first joint that is not "
     "1-DoF revolute or prismatic");
}
