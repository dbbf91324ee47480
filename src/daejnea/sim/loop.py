"""The loop: the digital control loop and the integration step every engine of daejnea shares, and the
plant's simulation through them.

* :func:`zero_order_hold`: at each control instant ``t_k = k dt`` read the state, ask the controller for
  the motor torque and hold it over ``[t_k, t_k+1)`` while the engine advances (a digital controller's
  zero-order hold). The plant (:mod:`daejnea.sim.plant`), the MuJoCo twin and the Pinocchio reference
  (:mod:`daejnea.sim.twins`) run their periods through it.
* :func:`simulate`: the plant (:class:`~daejnea.sim.plant.ElasticPlant`) from an initial state under a
  controller or an open-loop torque, sampled into a :class:`SimulationResult`.
* the compiled closed loop: with a controller that exports its law (``controller.compiled()``, a
  ``daejnea._kernels.Law``), behind a :class:`~daejnea.sim.sensing.SensedController` (its observer
  included) or none, on a plant with a compiled kernel (:class:`~daejnea.sim.plant.ElasticPlant`), :func:`simulate` runs
  the whole run in one C++ call (loop.hpp: sensing, law, limits, recording and plant, the interpreter lock
  released), with the noise drawn before it in the Python chain's order: the same numbers as the Python loop
  (to round-off), which stays the reference (``loop="python"``, or the environment variable
  ``DAEJNEA_LOOP=python``).
* :func:`rk4_step`: one classical Runge-Kutta 4 step, on a vector space or, with ``add``, on a manifold
  (the Pinocchio reference's free-flyer configuration). The plant's compiled period (``plant.hpp``) is
  the same scheme.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from daejnea.core.checks import check_array
from daejnea.core.errors import DaejneaError, ParameterError, SingularConfiguration

__all__ = ["LOOPS", "Push", "Simulated", "SimulationResult", "compiled_parts", "rk4_step", "simulate",
           "zero_order_hold"]

log = logging.getLogger(__name__)

#: How :func:`simulate` closes a controller's loop: ``"auto"`` (compiled whenever every part of the run is,
#: unless the environment variable ``DAEJNEA_LOOP`` is ``python``), ``"compiled"`` (an error if a part is not)
#: or ``"python"`` (the reference loop).
LOOPS = ("auto", "compiled", "python")
#: The environment variable that forces the Python loop (``DAEJNEA_LOOP=python``) where ``loop="auto"``.
LOOP_ENV = "DAEJNEA_LOOP"


class Simulated(Protocol):
    """What :func:`simulate` needs of a plant (:class:`~daejnea.sim.plant.ElasticPlant` is one): its size and
    modes, its closure error, its RK4 sub-step choice, its state derivative, the modes and the step of its
    stick-slip friction over a substep, one compiled control period and the per-sample diagnostics."""

    nv: int
    model: Any
    rigid: bool
    closed: bool

    def closure_error(self, q, dq) -> tuple[np.ndarray, np.ndarray]: ...

    def default_substeps(self, q, dt: float = 1e-3) -> int: ...

    def derivative(self, x, tau, modes=None) -> np.ndarray: ...

    def friction_modes(self, x, tau) -> np.ndarray: ...

    def friction_step(self, x0, x, h: float, tau, modes) -> None: ...

    def advance(self, x, tau, dt: float, substeps: int) -> bool: ...

    def sample(self, x, tau, with_d3q: bool) -> dict: ...


@dataclass(frozen=True)
class Push:
    """An external wrench on the held object over an interval (a push): ``force`` (3,) [N] and ``torque``
    (3,) [N m] about the object's origin, base axes, from ``t`` [s] for ``duration`` [s]. The loop applies
    it over every control period that starts within ``[t, t + duration)``, held over the period."""

    t: float
    duration: float
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("t", "duration"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0) or (name == "duration" and v == 0.0):
                raise ParameterError(f"push {name}: must be a finite number {'> 0' if name == 'duration' else '>= 0'}"
                                     f" [s], got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        for name in ("force", "torque"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ParameterError(f"push {name}: expected 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)

    @property
    def wrench(self) -> np.ndarray:
        """(6,) ``[force; torque]`` [N, N m], base axes, about the object's origin."""
        return np.array(self.force + self.torque)

    def active(self, t: float, dt: float) -> bool:
        """Whether the control period starting at ``t`` [s] (of ``dt``) is pushed."""
        return self.t - 1e-9 * dt <= t < self.t + self.duration - 1e-9 * dt

    def describe(self) -> dict:
        return {"t": self.t, "duration": self.duration, "force": list(self.force), "torque": list(self.torque)}


def rk4_step(f: Callable, t: float, x, h: float, *, add: Callable | None = None):
    """``x`` advanced from ``t`` by one classical RK4 step of ``x' = f(t, x)`` over ``h`` [s].

    ``x`` is an array, or any state ``add(x, dx)`` moves along a tangent ``dx`` (then ``f`` returns a
    tangent and the stages use ``add``); ``add`` defaults to ``x + dx``.
    """
    add = (lambda y, d: y + d) if add is None else add
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, add(x, 0.5 * h * k1))
    k3 = f(t + 0.5 * h, add(x, 0.5 * h * k2))
    k4 = f(t + h, add(x, h * k3))
    return add(x, (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4))


def zero_order_hold(n_steps: int, dt: float, *, state: Callable[[], Sequence[np.ndarray]], controller: Callable,
                    advance: Callable[[np.ndarray, float], bool], record: Callable, nv: int,
                    stop_on_divergence: bool = False, bar=None) -> tuple[int, float | None]:
    """Run ``n_steps`` control periods of ``dt`` [s]; return ``(samples recorded, divergence time or None)``.

    At ``t_k = k dt``: ``x = state()`` (``q, q', theta, theta'``), ``tau = controller(t_k, *copies of x)``
    (k < n_steps; the last sample repeats the previous torque), ``record(k, t_k, x, tau)``, then
    ``advance(tau, t_k)`` moves the engine to ``t_k+1`` with ``tau`` held and returns False if its state
    blew up. A non-finite torque or state ends the loop: with ``stop_on_divergence`` the samples before it
    are kept and its time returned (an unstable controller is a result), otherwise
    :class:`~daejnea.core.errors.DaejneaError` is raised. ``bar``: a tqdm bar updated per period.
    """
    tau = None
    for k in range(n_steps + 1):
        t = k * dt
        x = state()
        if k < n_steps:
            tau = controller(t, *(np.array(a) for a in x))
            if not np.all(np.isfinite(tau)):
                if stop_on_divergence:
                    return k, t
                raise DaejneaError(f"the controller returned a non-finite torque at t = {t:.4f} s")
            tau = check_array("controller output", tau, (nv,))
        record(k, t, x, tau)
        if k == n_steps:
            break
        assert tau is not None  # set at k = 0 < n_steps
        if not advance(tau, t):
            if stop_on_divergence:
                return k + 1, (k + 1) * dt
            raise DaejneaError(f"the simulation diverged at t = {(k + 1) * dt:.4f} s (a non-finite state, or one "
                               f"beyond the divergence limit); a shorter step (more substeps) may help")
        if bar is not None:
            bar.update(1)
    return n_steps + 1, None


@dataclass(frozen=True)
class SimulationResult:
    """Samples of a simulation at the control instants ``t[k] = k dt``, ``k = 0..N``.

    Arrays (``T = N + 1`` rows, ``nv`` joints):

    * ``t`` (T,) [s]; ``q, dq, theta, dtheta`` (T, nv) the state [rad, rad/s];
      in rigid mode ``theta = q``.
    * ``tau`` (T, nv) [N m]: the motor torque applied from ``t[k]`` on (held over
      ``[t[k], t[k+1])`` with a controller; ``tau_of_t(t[k])`` otherwise). The last
      row repeats the previous one under a controller (no period follows it).
    * ``ddq`` (T, nv): the exact link acceleration at the sample (the dynamics
      evaluated at the sampled state and ``tau[k]``).
    * ``d3q`` (T, nv) or None: link jerk, elastic mode and ``jerk=True`` only. Open chain: exact,
      ``d/dt aba(q, q', K(theta - q))`` from Pinocchio's ABA derivatives.
      Closed chain: central difference of the acceleration map along the exact
      state derivative, step 1e-6 s (relative error ~1e-9).
    * closed chain only (else None): ``F`` (T, 12) = ``[F_a; F_b]`` the wrenches
      the hands apply ON the object (base axes, at each hand's origin) [N, N m];
      ``object_pose`` (T, 4, 4) the homogeneous pose of the object frame in the
      base; ``object_V`` (T, 6) its velocity ``[p_o'; omega]`` (base axes) [m/s, rad/s];
      ``closure_position`` (T, 6) the loop-closure error
      ``[p_b - p_b*; log3(R_b*^T R_b) in base axes]`` [m, rad] (``*``: where the grasp
      puts hand b); ``closure_velocity`` (T, 6) its rate ``J_c q'`` [m/s, rad/s].
    * ``substeps`` RK4 steps per period, ``wall_time`` [s] of the integration.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray
    ddq: np.ndarray
    d3q: np.ndarray | None
    F: np.ndarray | None
    object_pose: np.ndarray | None
    object_V: np.ndarray | None
    closure_position: np.ndarray | None
    closure_velocity: np.ndarray | None
    substeps: int
    wall_time: float
    diverged_at: float | None = None

    @property
    def max_closure_error(self) -> tuple[float, float]:
        """``(max |position error| [m or rad], max |velocity error| [m/s or rad/s])`` over the run."""
        if self.closure_position is None:
            return 0.0, 0.0
        assert self.closure_velocity is not None  # logged with closure_position
        return float(np.abs(self.closure_position).max()), float(np.abs(self.closure_velocity).max())


def simulate(
    plant: Simulated,
    q0,
    dq0=None,
    theta0=None,
    dtheta0=None,
    *,
    duration: float,
    dt: float = 1e-3,
    substeps: int | None = None,
    controller: Callable | None = None,
    tau_of_t: Callable | None = None,
    diagnostics: bool = True,
    jerk: bool = False,
    closure_tol: float = 1e-6,
    progress: bool | str = False,
    stop_on_divergence: bool = False,
    divergence_limit: float = 1e4,
    push: Push | None = None,
    loop: str = "auto",
) -> SimulationResult:
    """Integrate from ``(q0, dq0, theta0, dtheta0)`` for ``duration`` [s], sampling every ``dt``.

    Exactly one of ``controller(t, q, dq, theta, dtheta) -> tau`` (sampled at
    each ``t[k]``, held over the period: :func:`zero_order_hold`) and
    ``tau_of_t(t) -> tau`` (evaluated at every RK4 stage) gives the motor torque [N m]. Defaults:
    ``dq0 = 0``, ``theta0 = q0`` (springs unloaded), ``dtheta0 = dq0``; theta is ignored in
    rigid mode. ``substeps`` defaults to the plant's
    :meth:`~daejnea.sim.plant.ElasticPlant.default_substeps` at ``q0``.
    A closed-chain initial state must close the loop within ``closure_tol``
    (use :meth:`~daejnea.sim.plant.ElasticPlant.project_configuration` /
    :meth:`~daejnea.sim.plant.ElasticPlant.project_velocity`).
    ``diagnostics=False`` skips the per-sample ddq, F, pose and closure logs
    (ddq is then NaN, the others None) to save time; ``jerk=True`` adds d3q
    (elastic mode). With a controller, each period is one compiled call (plant.hpp: RK4 with the
    torque held). ``progress``: a progress bar on stderr when it is a terminal (a string is its
    label; False: none).
    ``stop_on_divergence``: instead of raising when the state blows up (non-finite,
    or a component beyond ``divergence_limit``), return the samples before it, with
    ``diverged_at`` set to the time [s] (an unstable controller is a result, not an error).
    ``push``: a :class:`Push` on the held object (closed chain, with a controller).
    ``loop``: one of :data:`LOOPS`; the compiled loop runs a controller's whole run in one call
    (:func:`compiled_parts` says when it can; it shows no progress bar and leaves the controller object where
    it was, but for a :class:`~daejnea.sim.sensing.SensedController`'s counts and log).
    """
    from tqdm import tqdm


    nv, nq = plant.nv, plant.model.nq
    if (controller is None) == (tau_of_t is None):
        raise ParameterError("give exactly one of controller= and tau_of_t=")
    if not (dt > 0.0 and duration >= 0.0):
        raise ParameterError(f"need dt > 0 and duration >= 0, got dt={dt}, duration={duration}")
    n_steps = int(round(duration / dt))
    if abs(n_steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise ParameterError(f"duration {duration} s is not a multiple of dt {dt} s")
    q0 = check_array("q0", q0, (nq,))
    dq0 = np.zeros(nv) if dq0 is None else check_array("dq0", dq0, (nv,))
    if plant.rigid:
        theta0, dtheta0 = q0, dq0
    else:
        theta0 = q0.copy() if theta0 is None else check_array("theta0", theta0, (nv,))
        dtheta0 = dq0.copy() if dtheta0 is None else check_array("dtheta0", dtheta0, (nv,))
    if plant.closed:
        e, de = plant.closure_error(q0, dq0)
        if np.abs(e).max() > closure_tol or np.abs(de).max() > closure_tol:
            raise ParameterError(
                f"initial state violates the loop closure: |e| = {np.abs(e).max():.3g}, |e'| = "
                f"{np.abs(de).max():.3g} > {closure_tol}; use project_configuration / project_velocity"
            )
    if substeps is None:
        substeps = plant.default_substeps(q0, dt)
    substeps = int(substeps)
    if substeps < 1:
        raise ParameterError(f"substeps must be >= 1, got {substeps}")
    h = dt / substeps
    with_d3q = diagnostics and jerk and not plant.rigid

    T = n_steps + 1
    t: np.ndarray = dt * np.arange(T)
    samples: list[np.ndarray] = [np.empty((T, nv)) for _ in range(5)]  # cut short below on a divergence
    Q, DQ, TH, DTH, TAU = samples
    DDQ: np.ndarray = np.full((T, nv), np.nan)
    D3Q = np.empty((T, nv)) if with_d3q else None
    logs_closed = plant.closed and diagnostics
    F = np.empty((T, 12)) if logs_closed else None
    POSE = np.empty((T, 4, 4)) if logs_closed else None
    VEL = np.empty((T, 6)) if logs_closed else None
    E = np.empty((T, 6)) if logs_closed else None
    DE = np.empty((T, 6)) if logs_closed else None

    x = np.concatenate([q0, dq0]) if plant.rigid else np.concatenate([q0, dq0, theta0, dtheta0])
    if push is not None and (not plant.closed or controller is None or not hasattr(plant, "set_push")):
        raise ParameterError("push: needs the plant's closed chain (own engine) and a controller")
    pushed = [False]  # whether the plant's push is on

    def apply_push(tk):  # the push over the period starting at tk, set when its sample is recorded
        on = push is not None and push.active(tk, dt)
        if on or pushed[0]:
            plant.set_push(x[:nv], push.wrench if on else None)
            pushed[0] = on

    def state():
        q, v = x[:nv], x[nv:2 * nv]
        return (q, v, q, v) if plant.rigid else (q, v, x[2 * nv:3 * nv], x[3 * nv:])

    def record(k, tk, xs, tau):
        apply_push(tk)
        Q[k], DQ[k], TH[k], DTH[k] = xs
        TAU[k] = tau
        if diagnostics:
            s = plant.sample(x, tau, with_d3q)
            DDQ[k] = s["ddq"]
            if with_d3q:
                D3Q[k] = s["d3q"]
            if logs_closed:
                F[k], POSE[k], VEL[k], E[k], DE[k] = s["F"], s["pose"], s["V"], s["e"], s["de"]

    def bounded():
        return bool(np.all(np.isfinite(x)) and np.abs(x).max() < divergence_limit)

    if tau_of_t is not None:
        def torque(tk, *_):
            return check_array("tau_of_t(t)", tau_of_t(tk), (nv,))

        def advance(tau, tk):
            for i in range(substeps):  # classical RK4, the torque evaluated at every stage
                x0, t0 = x.copy(), tk + i * h
                modes = plant.friction_modes(x0, tau_of_t(t0))  # the motors' over the substep (stick-slip)
                x[:] = rk4_step(lambda ts, y, m=modes: plant.derivative(y, tau_of_t(ts), m), t0, x, h)
                plant.friction_step(x0, x, h, tau_of_t(t0 + h), modes)
            return bounded()
    else:
        assert controller is not None  # exactly one of controller and tau_of_t (checked above)
        torque = controller
        if getattr(controller, "wants_wrenches", False):  # wrist force sensors: the hands' wrenches of the sample
            if plant.rigid or not plant.closed:
                raise ParameterError("a controller that reads the hands' wrenches needs the elastic closed chain")

            def with_wrenches(tk, q, dq, theta, dtheta):
                # elastic joints: the links' accelerations, hence F, do not depend on the motor torque
                F = plant.sample(x, np.zeros(nv), False)["F"]
                return controller(tk, q, dq, theta, dtheta, F=F)

            torque = with_wrenches

        def advance(tau, tk):  # the push over the period was set when its start was recorded
            ok = plant.advance(x, tau, dt, substeps)  # plant.hpp
            return ok and bounded()

    if loop not in LOOPS:
        raise ParameterError(f"simulate: loop {loop!r} is not one of {', '.join(LOOPS)}")
    if controller is not None and loop != "python":
        forced = loop == "auto" and os.environ.get(LOOP_ENV, "").strip().lower() == "python"
        parts = f"{LOOP_ENV}=python" if forced else ("the jerk is logged" if with_d3q else
                                                     compiled_parts(plant, controller, n_steps, dt, q0))
        if not isinstance(parts, str):
            log.debug("simulate: the compiled loop")
            return _simulate_compiled(plant, parts, x, n_steps, dt, substeps, t, diagnostics, logs_closed,
                                      stop_on_divergence, divergence_limit, push)
        if loop == "compiled":
            raise ParameterError(f"simulate: loop = \"compiled\" but {parts}")
        log.debug("simulate: the Python loop (%s)", parts)

    label = progress if isinstance(progress, str) else "simulate"
    start = time.perf_counter()
    with tqdm(total=n_steps, desc=label, disable=True if progress is False else None, leave=False) as bar:
        n, diverged_at = zero_order_hold(n_steps, dt, state=state, controller=torque, advance=advance,
                                         record=record, nv=nv, stop_on_divergence=stop_on_divergence, bar=bar)
    wall = time.perf_counter() - start
    if pushed[0]:
        plant.set_push(x[:nv], None)  # type: ignore[attr-defined]
    if diverged_at is not None:  # keep the samples before the blow-up
        t, Q, DQ, TH, DTH, TAU, DDQ = (a[:n] for a in (t, Q, DQ, TH, DTH, TAU, DDQ))
        D3Q, F, POSE, VEL, E, DE = (None if a is None else a[:n] for a in (D3Q, F, POSE, VEL, E, DE))
    return SimulationResult(t=t, q=Q, dq=DQ, theta=TH, dtheta=DTH, tau=TAU, ddq=DDQ, d3q=D3Q, F=F,
                            object_pose=POSE, object_V=VEL, closure_position=E, closure_velocity=DE,
                            substeps=substeps, wall_time=wall, diverged_at=diverged_at)


def compiled_parts(plant, controller, n_steps: int, dt: float, q0=None) -> tuple | str:
    """``(plant kernel, law, sensor or None, observer or None, sensed controller or None)`` to run
    ``controller`` on ``plant`` for ``n_steps`` periods of ``dt`` [s] from the link positions ``q0`` in the
    compiled loop, or why not (a phrase): the plant has no compiled kernel, the controller exports no compiled
    law (its ``compiled()`` is missing or returns None), its plan is shorter than the run, or its sensing
    cannot be compiled (it has already run). Its sensor draws the run's noise (the sensed controller's
    generator advances as the Python loop's)."""
    from daejnea import _kernels as kn
    from daejnea.sim.sensing import SensedController

    kernel = getattr(plant, "kernel", None)
    if not isinstance(kernel, kn.Plant):
        return f"the plant ({type(plant).__name__}) has no compiled kernel"
    sensed = controller if isinstance(controller, SensedController) else None
    inner = sensed.controller if sensed is not None else controller
    export = getattr(inner, "compiled", None)
    if export is None:
        return f"the controller ({type(inner).__name__}) has no compiled law"
    if sensed is not None and (sensed.nv != plant.nv or sensed.dt != dt):
        return "the sensed controller's nv or dt are not the run's"
    if sensed is not None and sensed.observer is not None and not isinstance(getattr(sensed.observer.plant, "kernel",
                                                                                     None), kn.Plant):
        return "the observer's model plant has no compiled kernel"
    law = export()
    if law is None:
        return f"the controller ({type(inner).__name__}) has options or a plan its compiled law does not take"
    if law.samples < n_steps:
        return "the controller's plan is shorter than the run"
    sensor = observer = None
    if sensed is not None:
        chain = sensed.compiled(n_steps, q0)
        if chain is None:
            return "the sensed controller (or its observer) has already run"
        sensor, observer = chain
    return kernel, law, sensor, observer, sensed


def _simulate_compiled(plant, parts: tuple, x: np.ndarray, n_steps: int, dt: float, substeps: int, t: np.ndarray,
                       diagnostics: bool, logs_closed: bool, stop_on_divergence: bool, divergence_limit: float,
                       push: Push | None) -> SimulationResult:
    """:func:`simulate`'s run in the compiled loop (``parts`` from :func:`compiled_parts`)."""
    from daejnea import _kernels as kn

    kernel, law, sensor, observer, sensed = parts
    nv, T = plant.nv, n_steps + 1
    X = np.empty((T, x.size))
    TAU = np.empty((T, nv))
    DDQ = np.full((T, nv), np.nan)
    closed = [np.empty((T, 12)), np.empty((T, 4, 4)), np.empty((T, 6)), np.empty((T, 6)), np.empty((T, 6))] \
        if logs_closed else [None] * 5
    MEAS = np.empty((n_steps, 4 * nv)) if sensor is not None else None
    pushed = W = None
    if push is not None:
        pushed = np.array([float(push.active(k * dt, dt)) for k in range(T)])
        W = np.ascontiguousarray(push.wrench)
    start = time.perf_counter()
    n, diverged, status, where, at, calls = kn.closed_loop(
        kernel, law, sensor, observer, x, n_steps, dt, substeps, divergence_limit, pushed, W, X, TAU,
        DDQ if diagnostics else None, *closed, MEAS)
    wall = time.perf_counter() - start
    if sensed is not None:  # the sensed controller's counts and log, as the Python loop leaves them
        assert MEAS is not None and sensor is not None  # a sensed controller has its sensor
        sensed.saturated += int(sensor.saturated)
        sensed.rate_limited += int(sensor.rate_limited)
        M = MEAS[:calls].reshape(calls, 4, nv)
        sensed.record(np.arange(calls) * dt, M[:, 0], M[:, 1], M[:, 2], M[:, 3], TAU[:calls])
    if where == 1:
        kn.raise_for_status(status, f"at t = {at * dt:.4f} s the controller's compiled law")
    if where == 2:
        raise SingularConfiguration("the plant's dynamics are singular or not finite at a sampled state")
    if where == 3:
        raise DaejneaError("the compiled loop's noise ran out (an internal error)")
    diverged_at = None
    if diverged:
        diverged_at = at * dt
        if not stop_on_divergence:
            if where == 4:
                raise DaejneaError(f"the controller returned a non-finite torque at t = {at * dt:.4f} s")
            raise DaejneaError(f"the simulation diverged at t = {at * dt:.4f} s (a non-finite state, or one "
                               f"beyond the divergence limit); a shorter step (more substeps) may help")
    rigid = plant.rigid
    Q, DQ = X[:n, :nv], X[:n, nv:2 * nv]
    TH, DTH = (Q, DQ) if rigid else (X[:n, 2 * nv:3 * nv], X[:n, 3 * nv:])
    F, POSE, VEL, E, DE = (None if a is None else a[:n] for a in closed)
    return SimulationResult(t=t[:n], q=Q.copy(), dq=DQ.copy(), theta=TH.copy(), dtheta=DTH.copy(), tau=TAU[:n],
                            ddq=DDQ[:n], d3q=None, F=F, object_pose=POSE, object_V=VEL, closure_position=E,
                            closure_velocity=DE, substeps=substeps, wall_time=wall, diverged_at=diverged_at)
