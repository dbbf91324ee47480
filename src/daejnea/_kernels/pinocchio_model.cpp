// A pinocchio.Model read in place (daejnea._kernels._pinocchio): the C++ pinocchio::Model behind the Python
// object, found through boost::python's converter registry (the registry Pinocchio's own module fills), and
// read with Pinocchio's headers. Two uses, both in daejnea/_kernels/__init__.py:
//   - same(model, snapshot): are the parts of the model that the packed model and its frames are read from
//     (joints with their kinds, axes and velocity indices, parents, placements, inertias, armature, gravity
//     and, for a call that reads frames, the frames and the joints' supports) exactly equal to those of the
//     snapshot packed before? No tolerance: bitwise where the parts are doubles. 0.15 us (0.34 us with the
//     frames) on a 14-joint model with 38 frames, where Model::operator== on the whole model (names, limits,
//     reference configurations, ...) costs 1.6 us;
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

// What the packing reads of a joint: its kind (revolute or prismatic, about x, y, z or an axis of its own)
// and that axis. The kind comes from the variant's index (which()), mapped once to the supported types: a
// visit of the variant costs tens of nanoseconds, which() one; only an unaligned joint's axis needs a visit.
enum Kind : int { RX, RY, RZ, PX, PY, PZ, RU, PU, UNSUPPORTED };

const std::vector<int>& kinds() {  // variant index -> Kind
  static const std::vector<int> table = [] {
    std::vector<int> t(64, UNSUPPORTED);
    auto put = [&t](const pinocchio::JointModel& j, int kind) {
      const int w = j.toVariant().which();
      if (w >= static_cast<int>(t.size())) t.resize(w + 1, UNSUPPORTED);
      t[w] = kind;
    };
    put(pinocchio::JointModelRX(), RX);
    put(pinocchio::JointModelRY(), RY);
    put(pinocchio::JointModelRZ(), RZ);
    put(pinocchio::JointModelPX(), PX);
    put(pinocchio::JointModelPY(), PY);
    put(pinocchio::JointModelPZ(), PZ);
    put(pinocchio::JointModelRevoluteUnaligned(), RU);
    put(pinocchio::JointModelPrismaticUnaligned(), PU);
    return t;
  }();
  return table;
}

int kind_of(const pinocchio::JointModel& jm) {
  const int w = jm.toVariant().which();
  const auto& t = kinds();
  return w >= 0 && w < static_cast<int>(t.size()) ? t[w] : UNSUPPORTED;
}

// The joint's axis (3) for its kind (RU, PU: its own).
void axis_of(const pinocchio::JointModel& jm, int kind, double* axis) {
  if (kind == RU || kind == PU) {
    const Eigen::Vector3d& a = kind == RU ? boost::get<pinocchio::JointModelRevoluteUnaligned>(jm.toVariant()).axis
                                          : boost::get<pinocchio::JointModelPrismaticUnaligned>(jm.toVariant()).axis;
    for (int c = 0; c < 3; ++c) axis[c] = a[c];
    return;
  }
  const int along = kind % 3;  // RX, RY, RZ, PX, PY, PZ
  for (int c = 0; c < 3; ++c) axis[c] = c == along ? 1.0 : 0.0;
}

template <class T, class A>
bool same_bytes(const std::vector<T, A>& a, const std::vector<T, A>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(T) * a.size()) == 0;
}

// Is every part of `a` the packed model and its frames are read from bitwise equal to `b`'s? Bitwise (memcmp)
// where the parts are plain doubles (placements, inertias: stricter than ==, a -0.0 is a change), and for
// each joint what the packing reads of it (its kind and axis; the velocity indices idx_vs); the frames by
// name, parent joint and placement (with_frames: else only their number). A false "changed" only costs a packing: it can
// never keep a stale one.
bool same(const Model& a, const Model& b, bool with_frames) {
  if (&a == &b) return true;
  if (a.njoints != b.njoints || a.nv != b.nv || a.nframes != b.nframes || a.parents != b.parents ||
      !(a.gravity == b.gravity) || a.armature.size() != b.armature.size() || !(a.armature == b.armature) ||
      !same_bytes(a.jointPlacements, b.jointPlacements) || !same_bytes(a.inertias, b.inertias))
    return false;
  if (a.idx_vs != b.idx_vs) return false;
  for (std::size_t k = 1; k < a.joints.size(); ++k) {
    const int kind = kind_of(a.joints[k]);
    if (kind == UNSUPPORTED || kind != kind_of(b.joints[k])) return false;
    if (kind == RU || kind == PU) {
      double ax[3], bx[3];
      axis_of(a.joints[k], kind, ax);
      axis_of(b.joints[k], kind, bx);
      if (std::memcmp(ax, bx, sizeof ax) != 0) return false;
    }
  }
  if (!with_frames) return true;
  if (a.supports != b.supports) return false;  // a frame's chain (daejnea._kernels.frame)
  for (std::size_t k = 0; k < a.frames.size(); ++k) {
    const auto &fa = a.frames[k], &fb = b.frames[k];
    if (fa.parentJoint != fb.parentJoint || std::memcmp(&fa.placement, &fb.placement, sizeof fa.placement) != 0 ||
        fa.name != fb.name)
      return false;
  }
  return true;
}

// Per joint (row 0 the universe, left as the caller set it) the parts daejnea._kernels.packed lays out, as the
// Python loop would read them (the velocity index from the model's idx_vs). Returns 0, or the index of the
// first joint that is not 1-DoF revolute or prismatic (nothing is read beyond it).
int parts(const Model& m, IntsOut parents, IntsOut vidx, IntsOut revolute, Out axis, Out R, Out p, Out mass, Out mc,
          Out Io, Out armature, Out gravity) {
  const std::size_t nj = static_cast<std::size_t>(m.njoints);
  if (parents.size() != nj || vidx.size() != nj || revolute.size() != nj || axis.size() != 3 * nj ||
      R.size() != 9 * nj || p.size() != 3 * nj || mass.size() != nj || mc.size() != 3 * nj || Io.size() != 9 * nj ||
      armature.size() != nj || gravity.size() != 6)
    throw std::invalid_argument("parts: expected arrays of the model's njoints rows");
  for (std::size_t i = 1; i < nj; ++i) {
    const int kind = kind_of(m.joints[i]);
    if (kind == UNSUPPORTED) return static_cast<int>(i);
    axis_of(m.joints[i], kind, axis.data() + 3 * i);
    revolute.data()[i] = kind == RX || kind == RY || kind == RZ || kind == RU ? 1 : 0;
    parents.data()[i] = static_cast<int64_t>(m.parents[i]);
    const int k = m.idx_vs[i];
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
  m.def("same", [](nb::handle model, nb::handle snapshot, bool frames) {
    return same(model_of(model, "same: model"), model_of(snapshot, "same: snapshot"), frames);
  }, "model"_a, "snapshot"_a, "frames"_a = true,
     "True if every part of model that a packed model is read from (joints with their kinds, axes and velocity "
     "indices, parents, placements, inertias, armature, gravity and, with frames, the frames' names, parent "
     "joints and placements and the joints' supports) equals snapshot's exactly");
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
