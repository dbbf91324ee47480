"""The load distribution of a grasp held by friction: each hand's wrench inside its linearized cone.

With ``[grasp] contact = "friction"`` (:class:`~daejnea.robots.contact.GraspContact`) the hands' wrenches
on the object ``F = [F_a; F_b]`` (base axes, at each hand origin, linear then angular) solve, at each
sample, the small QP

    minimise   1/2 F^T W F                      (the least squeeze, W-norm; W = I by default)
    subject to G F = w                          (eq. 49: the wrench the object needs, eq. 48)
               E_k L_k^T F_k = 0                (the components a contact model cannot carry)
               A_k L_k^T F_k <= -margin         (each linearized cone, with the margin [N])
               s(F) >= squeeze                  (the task's squeeze as a floor, if > 0)
               s(F) <= max_squeeze              (the grasp's squeeze limit, if finite)

with the squeeze ``s(F) = (f_a - f_b) . u / 2`` (``u`` from hand a's origin to hand b's; eq. (49)'s ``s``),
``L_k = diag(Phi_k, Phi_k)``, ``Phi_k = [t1 t2 n]`` (3, 3) the contact frame of hand k (base axes;
:mod:`daejnea.robots.contact` defines it), so ``L_k^T F_k = [f_t1, f_t2, f_n, m_t1, m_t2, m_n]``.
Every cone row is scaled so that its ``f_n`` coefficient is -1: ``-(A_k w)_i`` is how much normal force
[N] face ``i`` could lose, the tangential load unchanged, before the contact slips (or tips, or twists);
the **cone margin** of a hand is its smallest such value. The cones, with ``mu' = mu / sqrt(2)`` (the
square pyramid inscribed in the circular cone of ``mu``):

* point: ``|f_t1|, |f_t2| <= mu' f_n``, no moment at the contact;
* soft finger: the point's, and ``|m_n| <= torsion f_n``, no tangential moment;
* patch (a rectangle of half-edges X along t1, Y along t2): the wrench cone of the rectangle in closed
  form (Caron, Pham and Nakamura, RSS 2015, with its normal moment's sign for this frame, ``n`` into the
  object): the point's forces, ``|m_t1| <= Y f_n``, ``|m_t2| <= X f_n`` (the centre of pressure on the
  pad) and ``-mu'(X+Y) f_n + |Y f_t1 + mu' m_t1| + |X f_t2 + mu' m_t2| <= m_n``,
  ``m_n <= mu'(X+Y) f_n - |Y f_t1 - mu' m_t1| - |X f_t2 - mu' m_t2|``: 16 faces (the tests check them
  against the cone of the pyramid's edges at the pad's corners).

The QP is solved in the free internal wrench only (the equalities eliminated by least squares) by
DAQP (through ``qpsolvers``), a dual active-set solver: exact on these small dense problems (to rounding),
with the active faces it returns. On those faces the solution is a smooth function of the motion, and
its derivatives ``F', F''`` (the DA-EJNEA needs them, eqs 50-51) are the exact derivatives of the KKT
system ``[[W, C^T], [C, 0]] [F; lambda] = [0; d]`` with the rows ``C`` rotating with the object:
``M x' = b' - M' x``, ``M x'' = b'' - 2 M' x' - M'' x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daejnea.core.checks import optional_import
from daejnea.core.errors import GraspNotHeld, ParameterError
from daejnea.robots.contact import GraspContact, HandContact

__all__ = ["FrictionLoadDistribution", "HeldForces", "cone_faces", "cone_generators", "cone_margin_loss",
           "contact_frames"]

#: The solver of the QP (qpsolvers' name).
QP_SOLVER = "daqp"
#: Friction at which :meth:`FrictionLoadDistribution.diagnose` stops looking for one that holds.
MAX_FRICTION = 100.0
_SQRT2 = math.sqrt(2.0)


def contact_frames(a_M_obj, b_M_obj) -> np.ndarray:
    """``Phi_k^c`` (2, 3, 3): the contact frames ``[t1 t2 n]`` of hands a and b in object axes (see
    :mod:`daejnea.robots.contact`), from the grasp placements ``kMc`` (4, 4)."""
    placements = (np.asarray(a_M_obj, float), np.asarray(b_M_obj, float))
    c_R_k = [M[:3, :3].T for M in placements]
    p = [-R @ M[:3, 3] for R, M in zip(c_R_k, placements, strict=True)]  # hand origins, object frame
    d = p[1] - p[0]
    if np.linalg.norm(d) < 1e-9:
        raise ParameterError("the two hand origins coincide: a grasp held by friction has no contact normal")
    u = d / np.linalg.norm(d)
    out = np.empty((2, 3, 3))
    for k, (R, n) in enumerate(zip(c_R_k, (u, -u), strict=True)):
        x = R[:, 0] if abs(R[:, 0] @ n) < math.cos(math.radians(25.0)) else R[:, 1]
        t1 = x - (x @ n) * n
        t1 /= np.linalg.norm(t1)
        out[k] = np.column_stack((t1, np.cross(n, t1), n))
    return out


def cone_faces(hand: HandContact, friction: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, E)``: the linearized cone ``A w <= 0`` (rows with an ``f_n`` coefficient of -1) and the
    equalities ``E w = 0`` of a contact model, on the local wrench
    ``w = [f_t1, f_t2, f_n, m_t1, m_t2, m_n]`` (see the module docstring)."""
    mu = friction / _SQRT2
    rows = []
    for i in (0, 1):
        for s in (1.0, -1.0):
            a = np.zeros(6)
            a[i], a[2] = s / mu, -1.0
            rows.append(a)
    if hand.model == "point":
        return np.array(rows), np.eye(6)[3:]
    if hand.model == "soft-finger":
        assert hand.torsion is not None  # HandContact checks it
        for s in (1.0, -1.0):
            a = np.zeros(6)
            a[5], a[2] = s / hand.torsion, -1.0
            rows.append(a)
        return np.array(rows), np.eye(6)[3:5]
    assert hand.pad is not None  # HandContact checks it
    X, Y = 0.5 * hand.pad[0], 0.5 * hand.pad[1]
    for i, half in ((3, Y), (4, X)):  # the centre of pressure on the pad
        for s in (1.0, -1.0):
            a = np.zeros(6)
            a[i], a[2] = s / half, -1.0
            rows.append(a)
    scale = mu * (X + Y)
    for sz in (-1.0, 1.0):  # sz = +1: the lower bound on m_n; sz = -1: the upper bound
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                a = np.zeros(6)
                a[5] = -sz
                a[2] = -scale
                a[0], a[3] = s1 * Y, -sz * s1 * mu
                a[1], a[4] = s2 * X, -sz * s2 * mu
                rows.append(a / scale)
    return np.array(rows), np.zeros((0, 6))


def cone_margin_loss(contact: GraspContact, frames, object_poses, F_run, F_plan) -> np.ndarray:
    """``(2,)`` [N]: the largest loss of cone margin that the hands' wrenches of a run cause against the plan's,
    per hand: ``max_t max_i A_i (L^T F_run - L^T F_plan)`` over the faces ``A_i`` of the hand's linearized cone
    (:func:`cone_faces`, each scaled to an ``f_n`` coefficient of -1: a loss in newtons of normal force), the
    wrenches in its contact frame (``L = diag(Phi, Phi)``, ``Phi = R_o(t) Phi^c``). ``frames`` (2, 3, 3) the
    contact frames in object axes (:func:`contact_frames`), ``object_poses`` (T, 4, 4) the object's poses of
    the run, ``F_run``, ``F_plan`` (T, 12) the hands' wrenches ON the object (base axes, at the hand origins),
    of the run and of the plan. With ``margin`` the plan's, a run whose errors stayed the same would keep
    ``margin - loss`` (a calibration of the margin: the same motion with the object held by a weld, the wrist
    sensors reading ``F_run``, and the margin the loss plus what the contacts should keep)."""
    poses, Fr, Fp = (np.asarray(a, float) for a in (object_poses, F_run, F_plan))
    T = poses.shape[0]
    if Fr.shape != (T, 12) or Fp.shape != (T, 12) or poses.shape != (T, 4, 4):
        raise ParameterError(f"cone_margin_loss: expected object poses (T, 4, 4) and wrenches (T, 12), got "
                             f"{poses.shape}, {Fr.shape}, {Fp.shape}")
    if contact.friction is None:
        raise ParameterError("cone_margin_loss: the grasp is a weld (no friction cone)")
    loss = np.empty(2)
    for k, hand in enumerate(contact.hands):
        A, _ = cone_faces(hand, float(contact.friction))
        Phi = poses[:, :3, :3] @ np.asarray(frames[k], float)  # (T, 3, 3) contact frames, base axes
        dF = Fr[:, 6 * k:6 * k + 6] - Fp[:, 6 * k:6 * k + 6]
        local = np.concatenate([np.einsum("tji,tj->ti", Phi, dF[:, :3]), np.einsum("tji,tj->ti", Phi, dF[:, 3:])],
                               axis=1)
        loss[k] = float((local @ A.T).max())
    return loss


def cone_generators(hand: HandContact, friction: float) -> np.ndarray:
    """The rays (columns, local wrenches) whose non-negative combinations are the linearized cone of a
    contact model: the inscribed pyramid's 4 edges at the contact point, with ``+-torsion`` normal moment
    (soft finger), or at each corner of the pad (patch). An independent description of
    :func:`cone_faces` (the tests compare them)."""
    mu = friction / _SQRT2
    edges = [np.array([s1 * mu, s2 * mu, 1.0]) for s1 in (1, -1) for s2 in (1, -1)]
    if hand.model == "point":
        return np.array([np.r_[f, 0, 0, 0] for f in edges]).T
    if hand.model == "soft-finger":
        assert hand.torsion is not None
        return np.array([np.r_[f, 0, 0, s * hand.torsion] for f in edges for s in (1, -1)]).T
    assert hand.pad is not None
    X, Y = 0.5 * hand.pad[0], 0.5 * hand.pad[1]
    corners = [np.array([sx * X, sy * Y, 0.0]) for sx in (1, -1) for sy in (1, -1)]
    return np.array([np.r_[f, np.cross(c, f)] for c in corners for f in edges]).T


def _local(Phi: np.ndarray) -> np.ndarray:
    """``L = diag(Phi, Phi)`` (6, 6)."""
    L = np.zeros((6, 6))
    L[:3, :3] = L[3:, 3:] = Phi
    return L


@dataclass(frozen=True)
class HeldForces:
    """A sample of the friction grasp: ``F`` (K+1, 12) ``F .. F^(K)`` and ``margin`` (2,) [N], the cone
    margin of hand a and hand b (see the module docstring)."""

    F: np.ndarray
    margin: np.ndarray


class FrictionLoadDistribution:
    """The friction grasp's load distribution (see the module docstring).

    ``contact``: :class:`~daejnea.robots.contact.GraspContact` (``contact = "friction"``); ``frames``
    (2, 3, 3): the contact frames in object axes (:func:`contact_frames`); ``weight``: W (12, 12), or None
    (the identity); ``squeeze`` [N]: a floor on the squeeze ``s = (f_a - f_b) . u / 2`` (0: none).
    """

    def __init__(self, contact: GraspContact, frames, weight=None, squeeze: float = 0.0):
        if not contact.held_by_friction:
            raise ParameterError('FrictionLoadDistribution: the grasp is a weld; it needs contact = "friction"')
        self.qpsolvers = optional_import("qpsolvers", "the friction grasp",
                                         "the load distribution of a grasp held by friction")
        self.contact = contact
        self.frames = np.array(frames, float)
        self.W = np.eye(12) if weight is None else np.asarray(weight, float)
        self.squeeze = float(squeeze)
        self._faces = [cone_faces(h, self._mu) for h in contact.hands]

    @property
    def _mu(self) -> float:
        assert self.contact.friction is not None  # GraspContact checks it with "friction"
        return float(self.contact.friction)

    # ---- the rows at one sample (base axes)
    def _rows(self, Rs, faces=None):
        """``(A (K+1, m, 12), owner (m,), E (K+1, e, 12))``: the cone rows and the equalities in base axes and
        their time derivatives, from ``Rs`` (K+1, 3, 3) = ``R_c .. R_c^(K)``: the rows rotate with the object,
        ``Phi_k^(j) = R_c^(j) Phi_k^c`` (``A^(j)`` acts on ``F`` through ``diag(Phi_k^(j), Phi_k^(j))^T``)."""
        faces = self._faces if faces is None else faces
        Phis = np.einsum("jab,kbc->jkac", Rs, self.frames)  # (K+1, 2, 3, 3)
        out = []
        for rows in (0, 1):  # the cones, the equalities
            blocks = [f[rows] for f in faces]
            M = np.zeros((Rs.shape[0], sum(b.shape[0] for b in blocks), 12))
            i = 0
            for k, b in enumerate(blocks):
                for h in (0, 3):  # forces, moments: b[:, h:h+3] Phi^T
                    M[:, i:i + b.shape[0], 6 * k + h:6 * k + h + 3] = np.einsum("ra,jca->jrc", b[:, h:h + 3],
                                                                              Phis[:, k])
                i += b.shape[0]
            out.append(M)
        owner = np.concatenate([np.full(f[0].shape[0], k) for k, f in enumerate(faces)])
        return out[0], owner, out[1]

    def _squeeze_rows(self, r_series) -> list[np.ndarray]:
        """The squeeze row ``s(F) = [u; 0; -u; 0] . F / 2`` and its derivatives (K+1, 12)."""
        d = r_series[0] - r_series[1]
        u = d / np.linalg.norm(d[0])  # |r_a - r_b| is constant: fixed in the object
        rows = np.zeros((d.shape[0], 12))
        rows[:, :3], rows[:, 6:9] = 0.5 * u, -0.5 * u
        return list(rows)

    def _inequalities(self, A, s_row, cap: bool = True):
        """The inequality rows ``Aq F <= h`` at one order: the cones (``A``), then the squeeze floor and the
        squeeze limit where they apply (``s_row``: the squeeze row), with ``h`` (at order 0)."""
        rows, h = [A], [np.full(A.shape[0], -self.contact.margin)]
        if self.squeeze > 0.0:
            rows.append(-s_row[None])
            h.append(np.array([-self.squeeze]))
        if cap and math.isfinite(self.contact.max_squeeze):
            rows.append(s_row[None])
            h.append(np.array([self.contact.max_squeeze]))
        return np.vstack(rows), np.concatenate(h)

    def _solve(self, G, A, E, s_row, w, cap: bool = True):
        """The QP at one sample: ``(F, active inequality rows)``, or None if no F holds."""
        C = np.vstack((G, E))
        d = np.concatenate((w, np.zeros(E.shape[0])))
        U, sv, Vt = np.linalg.svd(C)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        F0 = Vt[:rank].T @ ((U[:, :rank].T @ d) / sv[:rank])  # the least-squares solution
        scale = max(1.0, float(np.abs(d).max()))
        if np.abs(C @ F0 - d).max() > 1e-9 * scale:
            return None  # the contacts cannot carry this wrench (e.g. point contacts and a moment)
        N = Vt[rank:].T  # the free internal wrench: F = F0 + N xi
        Aq, h = self._inequalities(A, s_row, cap)
        if N.shape[1] == 0:
            ok = np.all(Aq @ F0 <= h + 1e-9 * scale)
            return (F0, np.flatnonzero(np.abs(Aq @ F0 - h) <= 1e-9 * scale)) if ok else None
        problem = self.qpsolvers.Problem(N.T @ self.W @ N, N.T @ self.W @ F0, Aq @ N, h - Aq @ F0)
        solution = self.qpsolvers.solve_problem(problem, solver=QP_SOLVER)
        if not solution.found or solution.x is None:
            return None
        F = F0 + N @ solution.x
        if np.any(Aq @ F > h + 1e-7 * scale):
            return None
        z = np.asarray(solution.z, float)
        return F, np.flatnonzero(z > 1e-10 * max(1.0, float(np.abs(z).max())))

    def forces(self, Rs, r_series, w_series, G_series, *, time: float = float("nan")) -> HeldForces:
        """``F .. F^(K)`` (K+1, 12) and the margins at one sample, from ``Rs`` = ``R_c .. R_c^(K)``
        (K+1, 3, 3), the lever arms ``r_series`` (2, K+1, 3), ``w^(n)`` (K+1, 6) (eq. 48) and ``G^(j)``
        (K+1, 6, 12). Raises :class:`~daejnea.core.errors.GraspNotHeld` (with ``time`` [s]) if no wrench
        holds the object."""
        K = w_series.shape[0] - 1
        A, owner, E = self._rows(Rs)
        s_rows = self._squeeze_rows(r_series)
        out = self._solve(G_series[0], A[0], E[0], s_rows[0], w_series[0])
        if out is None:
            raise self.diagnose(Rs[0], r_series[:, :1], w_series[0], G_series[0], time)
        F, active = out
        margin = np.array([np.min(-(A[0] @ F)[owner == k]) for k in (0, 1)])
        # the KKT system on the active rows, and its derivatives (the module docstring); the active rows'
        # right-hand sides (-margin, -squeeze, max_squeeze) are constant in time
        ineq = [self._inequalities(A[j], s_rows[j]) for j in range(K + 1)]
        C = [np.vstack((G_series[j], E[j], ineq[j][0][active])) for j in range(K + 1)]
        ne = E[0].shape[0]
        nc = C[0].shape[0]
        b = np.zeros((K + 1, 12 + nc))  # b^(j) = [0; w^(j); 0; active right-hand sides at j = 0]
        b[:, 12:18] = w_series
        b[0, 18 + ne:] = ineq[0][1][active]
        M = np.zeros((K + 1, 12 + nc, 12 + nc))
        M[0, :12, :12] = self.W
        for j in range(K + 1):
            M[j, 12:, :12], M[j, :12, 12:] = C[j], C[j].T
        Minv = np.linalg.pinv(M[0])  # (rank deficient when the active rows are dependent)
        x0 = Minv @ b[0]
        x0[:12] = F  # the QP's own solution (the same, to rounding)
        xs = [x0]
        for n in range(1, K + 1):  # M x^(n) = b^(n) - sum_{j>=1} C(n, j) M^(j) x^(n-j)
            rhs = b[n].copy()
            for j in range(1, n + 1):
                rhs = rhs - math.comb(n, j) * M[j] @ xs[n - j]
            xs.append(Minv @ rhs)
        return HeldForces(np.array([x[:12] for x in xs]), margin)

    def _attempt(self, R, s_row, w, G, mu: float, cap: bool):
        """``(F or None, A, owner)``: the QP at one sample with friction ``mu``, with or without the limit."""
        faces = [cone_faces(h, mu) for h in self.contact.hands]
        A, owner, E = self._rows(R[None], faces)
        out = self._solve(G, A[0], E[0], s_row, w, cap)
        return (None if out is None else out[0]), A[0], owner

    def _tight(self, F, A, owner) -> str:
        """The hand(s) whose cone is at its margin in ``F``."""
        m = self.contact.margin
        tight = [k for k in (0, 1) if np.min(-(A @ F)[owner == k]) <= m + 1e-6 * max(1.0, m)]
        return f"hand {'ab'[tight[0]]}" if len(tight) == 1 else "hands a and b"

    def diagnose(self, R, r_series, w, G, time: float) -> GraspNotHeld:
        """The one-line error of a sample no wrench holds: when, which hand, and what squeeze or what
        friction would hold it."""
        c = self.contact
        mu = self._mu
        s_row = self._squeeze_rows(r_series)[0]
        at = f"t = {time:.4g} s: " if math.isfinite(time) else ""
        hands = f"hand a {c.hands[0].text()}, hand b {c.hands[1].text()}, margin {c.margin:g} N"
        free, A, owner = self._attempt(R, s_row, w, G, mu, cap=False)  # at this friction, any squeeze
        squeeze = None if free is None else float(s_row @ free)
        mu_hi = mu  # the least friction that holds within the squeeze limit (bisection)
        while mu_hi < MAX_FRICTION and self._attempt(R, s_row, w, G, mu_hi, True)[0] is None:
            mu_hi = min(MAX_FRICTION, 2.0 * mu_hi)
        friction = None
        if self._attempt(R, s_row, w, G, mu_hi, True)[0] is not None:
            lo = mu
            while mu_hi - lo > 1e-4 * mu_hi:
                mid = 0.5 * (lo + mu_hi)
                lo, mu_hi = (lo, mid) if self._attempt(R, s_row, w, G, mid, True)[0] is not None else (mid, mu_hi)
            friction = math.ceil(mu_hi * 1000) / 1000
        if squeeze is not None:
            which = self._tight(free, A, owner)
        elif friction is not None:
            F, A, owner = self._attempt(R, s_row, w, G, mu_hi, True)
            which = self._tight(F, A, owner)
        else:
            exc = GraspNotHeld(
                f"{at}the grasp cannot hold the object at any squeeze or friction up to {MAX_FRICTION:g} "
                f"({hands}): the load needs a wrench these contacts cannot carry (a point contact carries no "
                f"moment, a soft finger only one about its normal); use soft-finger or patch contacts, or "
                f"contact = \"weld\"")
            exc.time = time
            return exc
        limit = f" within the squeeze limit {c.max_squeeze:g} N" if math.isfinite(c.max_squeeze) else ""
        ways = ([f"a squeeze of {squeeze:.3g} N"] if squeeze is not None else []) + \
            ([f"friction {friction:g}"] if friction is not None else [])
        exc = GraspNotHeld(f"{at}{which} cannot hold the object with friction {mu:g}{limit} ({hands}); "
                           f"{' or '.join(ways)} would hold it")
        exc.time, exc.hand, exc.friction_needed, exc.squeeze_needed = time, which, friction, squeeze
        return exc
