// Spatial algebra of the kernels, written once: 3-vector cross products, motion and force cross
// products of 6-vectors (linear then angular, as Pinocchio), the spatial inertia product, binomial
// coefficients, and the packed model the recursion and its users share.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace dk {

// --------------------------------------------------------------------------- binomials
constexpr int MAXB = 16;  // C(n, k) for n < 16: derivative orders up to 13 in the recursion

struct Binomials {
  double c[MAXB][MAXB];
  constexpr Binomials() : c{} {
    for (int n = 0; n < MAXB; ++n) {
      c[n][0] = 1.0;
      for (int k = 1; k <= n; ++k) c[n][k] = c[n - 1][k - 1] + (k < n ? c[n - 1][k] : 0.0);
    }
  }
  double operator()(int n, int k) const { return c[n][k]; }
};
inline constexpr Binomials BINOM{};

// --------------------------------------------------------------------------- 3- and 6-vectors
inline void cross3(const double* a, const double* b, double* out) {
  const double x = a[1] * b[2] - a[2] * b[1], y = a[2] * b[0] - a[0] * b[2], z = a[0] * b[1] - a[1] * b[0];
  out[0] = x;
  out[1] = y;
  out[2] = z;
}

// m x u for motion vectors (linear, angular): [w x ul + ml x uw; w x uw]
inline void mcross(const double* m, const double* u, double* out) {
  double c[3], d[3], e[3];
  cross3(m + 3, u, c);
  cross3(m, u + 3, d);
  cross3(m + 3, u + 3, e);
  out[0] = c[0] + d[0];
  out[1] = c[1] + d[1];
  out[2] = c[2] + d[2];
  out[3] = e[0];
  out[4] = e[1];
  out[5] = e[2];
}

// m x* f for a motion m and a force f: [w x fl; w x fa + ml x fl]
inline void fcross(const double* m, const double* f, double* out) {
  double c[3], d[3], e[3];
  cross3(m + 3, f, c);
  cross3(m + 3, f + 3, d);
  cross3(m, f, e);
  out[0] = c[0];
  out[1] = c[1];
  out[2] = c[2];
  out[3] = d[0] + e[0];
  out[4] = d[1] + e[1];
  out[5] = d[2] + e[2];
}

// --------------------------------------------------------------------------- the packed model
// Int row per joint i (row 0 is the universe): [parent, velocity index, revolute (0/1)].
// Float row per joint i; row 0 holds a0 = -gravity in its first 6 entries.
enum : int {
  AX = 0,    // (3)  unit joint axis in the joint frame
  R0 = 3,    // (9)  joint placement rotation, row-major (parent -> joint frame at q = 0)
  P0 = 12,   // (3)  joint placement translation
  SB = 15,   // (6)  motion subspace in the body
  SPA = 21,  // (6)  motion subspace in the parent (constant)
  MASS = 27, // (1)  mass [kg]
  MC = 28,   // (3)  mass times centre of mass (body axes) [kg m]
  IO = 31,   // (6)  rotational inertia about the joint origin xx, xy, xz, yy, yz, zz [kg m^2]
  ARM = 37,  // (1)  armature of the joint's velocity index [kg m^2]
  NF = 38
};

struct Model {
  int nj = 0;
  int nv = 0;
  const int64_t* ip = nullptr;
  const double* fp = nullptr;
  int parent(int i) const { return static_cast<int>(ip[3 * i]); }
  int vidx(int i) const { return static_cast<int>(ip[3 * i + 1]); }
  bool revolute(int i) const { return ip[3 * i + 2] != 0; }
  const double* row(int i) const { return fp + NF * i; }
};

// Joint i's rows of the packed model from its named parts: parent, velocity index, revolute or prismatic,
// the axis (3, normalized here) in the joint frame, the placement in the parent (R (9, row-major), p (3)),
// mass, first moment m c (3, body axes), rotational inertia about the joint origin Io (9, row-major) and
// the armature. The motion subspace in the body is [0; a] (revolute) or [a; 0] (prismatic); in the
// parent [p x (R a); R a] or [R a; 0].
inline void pack_joint(int parent, int vidx, bool revolute, const double* axis, const double* R, const double* p,
                       double mass, const double* mc, const double* Io, double armature, int64_t* irow, double* row) {
  irow[0] = parent;
  irow[1] = vidx;
  irow[2] = revolute ? 1 : 0;
  for (int c = 0; c < NF; ++c) row[c] = 0.0;
  const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  const double a[3] = {axis[0] / n, axis[1] / n, axis[2] / n};
  double Ra[3], pRa[3];
  for (int r = 0; r < 3; ++r) Ra[r] = R[3 * r] * a[0] + R[3 * r + 1] * a[1] + R[3 * r + 2] * a[2];
  cross3(p, Ra, pRa);
  for (int c = 0; c < 3; ++c) {
    row[AX + c] = a[c];
    row[P0 + c] = p[c];
    row[MC + c] = mc[c];
    if (revolute) {
      row[SB + 3 + c] = a[c];
      row[SPA + 3 + c] = Ra[c];
      row[SPA + c] = pRa[c];
    } else {
      row[SB + c] = a[c];
      row[SPA + c] = Ra[c];
    }
  }
  for (int c = 0; c < 9; ++c) row[R0 + c] = R[c];
  row[MASS] = mass;
  const int upper[6] = {0, 1, 2, 4, 5, 8};  // xx, xy, xz, yy, yz, zz
  for (int c = 0; c < 6; ++c) row[IO + c] = Io[upper[c]];
  row[ARM] = armature;
}

// A frame's placement row ff (12) = [R (9, row-major), p (3)] in its joint, and the head (6) of its packed
// wrench rows [p, joint, 0, 0] (recursion.hpp)
inline void frame_row(const double* R, const double* p, int joint, double* ff, double* head) {
  for (int c = 0; c < 9; ++c) ff[c] = R[c];
  for (int c = 0; c < 3; ++c) ff[9 + c] = head[c] = p[c];
  head[3] = joint;
  head[4] = head[5] = 0.0;
}

// f = I u for the spatial inertia [[m 1, -[mc]x], [[mc]x, I_o]] at the joint origin (row i)
inline void inertia_times(const double* r, const double* u, double* out) {
  const double m = r[MASS];
  const double* mc = r + MC;
  const double* io = r + IO;
  double c[3], d[3];
  cross3(mc, u + 3, c);
  cross3(mc, u, d);
  const double o0 = m * u[0] - c[0], o1 = m * u[1] - c[1], o2 = m * u[2] - c[2];
  const double o3 = d[0] + io[0] * u[3] + io[1] * u[4] + io[2] * u[5];
  const double o4 = d[1] + io[1] * u[3] + io[3] * u[4] + io[4] * u[5];
  const double o5 = d[2] + io[2] * u[3] + io[4] * u[4] + io[5] * u[5];
  out[0] = o0; out[1] = o1; out[2] = o2; out[3] = o3; out[4] = o4; out[5] = o5;
}

// X[i] = liMi = jointPlacement * Xj(q): rotation (9, row-major) and translation (3)
inline void joint_transform(const Model& mdl, int i, double q, double* X) {
  const double* r = mdl.row(i);
  const double x = r[AX], y = r[AX + 1], z = r[AX + 2];
  double* Xi = X + 12 * i;
  if (mdl.revolute(i)) {
    const double s = std::sin(q);
    const double c = 1.0 - std::cos(q);
    const double j00 = 1.0 - c * (y * y + z * z), j01 = -s * z + c * x * y, j02 = s * y + c * x * z;
    const double j10 = s * z + c * x * y, j11 = 1.0 - c * (x * x + z * z), j12 = -s * x + c * y * z;
    const double j20 = -s * y + c * x * z, j21 = s * x + c * y * z, j22 = 1.0 - c * (x * x + y * y);
    for (int k = 0; k < 3; ++k) {
      const double a0 = r[R0 + 3 * k], a1 = r[R0 + 3 * k + 1], a2 = r[R0 + 3 * k + 2];
      Xi[3 * k] = a0 * j00 + a1 * j10 + a2 * j20;
      Xi[3 * k + 1] = a0 * j01 + a1 * j11 + a2 * j21;
      Xi[3 * k + 2] = a0 * j02 + a1 * j12 + a2 * j22;
      Xi[9 + k] = r[P0 + k];
    }
  } else {
    for (int k = 0; k < 3; ++k) {
      const double a0 = r[R0 + 3 * k], a1 = r[R0 + 3 * k + 1], a2 = r[R0 + 3 * k + 2];
      Xi[3 * k] = a0;
      Xi[3 * k + 1] = a1;
      Xi[3 * k + 2] = a2;
      Xi[9 + k] = r[P0 + k] + q * (a0 * x + a1 * y + a2 * z);
    }
  }
}

// A per-thread scratch buffer of at least n doubles, one per Slot (each call site its own, so that nested
// calls never share one): grown, never shrunk, so that a kernel called in a loop allocates nothing once warm.
// Its content is left from the last use (zero it where needed).
template <int Slot>
inline double* scratch(std::size_t n) {
  thread_local std::vector<double> buf;
  if (buf.size() < n) buf.resize(n);
  return buf.data();
}

inline bool all_finite(const double* x, std::size_t n) {
  for (std::size_t k = 0; k < n; ++k)
    if (!std::isfinite(x[k])) return false;
  return true;
}

}  // namespace dk
