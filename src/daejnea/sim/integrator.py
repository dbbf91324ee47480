"""The digital control loop and the integration step that every engine of daejnea shares.

* :func:`zero_order_hold`: at each control instant ``t_k = k dt`` read the state, ask the controller for
  the motor torque and hold it over ``[t_k, t_k+1)`` while the engine advances (a digital controller's
  zero-order hold). The plant (:mod:`daejnea.sim.plant`), the MuJoCo twin and the Pinocchio reference
  (:mod:`daejnea.sim.twins`) run their periods through it.
* :func:`rk4_step`: one classical Runge-Kutta 4 step, on a vector space or, with ``add``, on a manifold
  (the Pinocchio reference's free-flyer configuration). The plant's compiled period (``plant.hpp``) is
  the same scheme.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from daejnea.checks import check_array
from daejnea.errors import DaejneaError

__all__ = ["rk4_step", "zero_order_hold"]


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
    :class:`~daejnea.errors.DaejneaError` is raised. ``bar``: a tqdm bar updated per period.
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
        if not advance(tau, t):
            if stop_on_divergence:
                return k + 1, (k + 1) * dt
            raise DaejneaError(f"the simulation diverged at t = {(k + 1) * dt:.4f} s (a non-finite state, or one "
                               f"beyond the divergence limit); a shorter step (more substeps) may help")
        if bar is not None:
            bar.update(1)
    return n_steps + 1, None
