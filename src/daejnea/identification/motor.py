"""The motor side of each elastic joint from a log: K, B, the spring damping D and the motor friction.

Spong's motor equation (eq. 26, with the drive's losses, :class:`~daejnea.robots.losses.JointLosses`) is,
while the motor slides, linear in its parameters for a given Stribeck velocity ``v_s``, one joint at a
time, whatever the rest of the chain does:

    B theta'' + D (theta' - q') + K (theta - q) + f_v theta' + f_c s(theta') + (f_s - f_c) s(theta') e(theta') = tau

with ``s(w) = sign(w)`` (``tanh(w / w_c)`` for a plant that smooths it so, ``coulomb_velocity``) and
``e(w) = exp(-(w / v_s)^2)``: each joint is one regression of the commanded torque on six columns, for
each Stribeck velocity of a grid; the one of the smallest residual is kept. Samples near a velocity
reversal (``|theta'| < slide_velocity``, widened by the filter's reach) are left out: there the motor may
stick, and its friction is whatever holds it. The Stribeck excess ``f_s - f_c`` is kept only where the
log determines it (else the static level is the Coulomb level).

Derivatives. Every signal passes through one zero-phase low-pass (a Butterworth filter of ``order``
and ``cutoff`` run forwards and backwards, :func:`scipy.signal.filtfilt`), and the derivatives are the
central differences of the filtered positions (never raw differences of quantized positions). A
linear filter commutes with the differences, so the regression holds for the filtered signals exactly
where the equation is linear (the spring, the motor's inertia and damping; the Coulomb column is
filtered after its tanh). The torque held over each period enters as the average of the two periods
around each sample, the average the second difference of the positions sees.

Noise. Measurement noise on the positions is noise in the regressors, which biases least squares
towards zero (most for a joint that the motion barely loads). The fit is therefore an instrumental
variables one: the instruments are the same columns ``lag`` seconds earlier (default ``1 / cutoff``,
where the filtered noise no longer correlates), which the motion correlates with and the current
noise does not.

Sampling. The log is cut into segments at its gaps (a step longer than ``gap`` times the median step);
each segment is resampled onto a uniform grid of its median step by linear interpolation (an even log
is used as it is); segments shorter than 18 / ``cutoff`` plus the instruments' lag are dropped, and the
3 / ``cutoff`` seconds at each end of a segment, where the filter starts up, are not fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daejnea.identification.log import LogError, RobotLog

__all__ = ["MOTOR_PARAMETERS", "RELATIVE_ERROR", "STRIBECK_VELOCITIES", "DerivativeFilter", "JointFit",
           "fit_motor_side", "resample_uniform", "segments"]

#: The motor side's parameters, in the regression's column order, and their units.
MOTOR_PARAMETERS = {"motor_inertia": "kg m^2", "spring_damping": "N m s/rad", "stiffness": "N m/rad",
                    "viscous": "N m s/rad", "coulomb": "N m", "stribeck": "N m"}

#: The Stribeck velocities [rad/s] the fit tries (the one of the smallest residual is kept).
STRIBECK_VELOCITIES = (0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3)


#: The standard error, relative to the value, above which K, B or the Stribeck excess counts as not determined by
#: the log (each must also be positive).
RELATIVE_ERROR = {"stiffness": 0.005, "motor_inertia": 0.01, "stribeck": 0.25}


@dataclass(frozen=True)
class DerivativeFilter:
    """The derivative filter: a zero-phase Butterworth low-pass of ``order`` at ``cutoff`` [Hz], then central
    differences; ``gap``: a step longer than this many median steps cuts the log; ``coulomb_velocity``
    [rad/s]: None for the friction law of :class:`~daejnea.robots.losses.JointLosses` (``sign(w)``), or the
    ``w_c`` of a plant that smooths it as ``tanh(w / w_c)``; ``slide_velocity`` [rad/s]: samples slower than
    this (and within ``1 / cutoff`` of one) are not fitted (see the module doc); ``lag`` [s]: the
    instruments' delay."""

    cutoff: float = 20.0
    order: int = 4
    gap: float = 3.0
    coulomb_velocity: float | None = None
    slide_velocity: float = 0.05
    lag: float | None = None

    def slip(self, w: np.ndarray) -> np.ndarray:
        """``s(w)``: the sign of the motor velocity ``w`` (its tanh with ``coulomb_velocity``)."""
        return np.sign(w) if self.coulomb_velocity is None else np.tanh(w / self.coulomb_velocity)

    def sliding(self, w: np.ndarray, step: float) -> np.ndarray:
        """Whether each sample of ``w`` (T, n) [rad/s] is fitted: it and the samples within ``1 / cutoff``
        of it slide at ``|w| >= slide_velocity``."""
        slow = np.abs(w) < self.slide_velocity
        reach = int(math.ceil(1.0 / (self.cutoff * step)))
        if reach and slow.any():  # widened by the filter's reach: a running maximum over 2 reach + 1 samples
            padded = np.pad(slow, ((reach, reach), (0, 0)))
            c = np.cumsum(padded, axis=0, dtype=np.int64)
            c = np.vstack([np.zeros((1, c.shape[1]), np.int64), c])
            slow = (c[2 * reach + 1:] - c[:-2 * reach - 1]) > 0
        return ~slow

    def instrument_lag(self, step: float) -> int:
        """The instruments' delay in samples: ``lag`` [s], default ``1 / cutoff`` (0: least squares)."""
        lag = 1.0 / self.cutoff if self.lag is None else self.lag
        return int(round(lag / step))

    def edge(self, step: float) -> int:
        """Samples at each end of a segment left out of the fit (the filter's start-up, ~3 / cutoff)."""
        return int(math.ceil(3.0 / (self.cutoff * step)))

    def smooth(self, x: np.ndarray, step: float) -> np.ndarray:
        from scipy.signal import butter, filtfilt

        nyquist = 0.5 / step
        if not 0 < self.cutoff < nyquist:
            raise LogError(f"derivative filter: the cutoff {self.cutoff:g} Hz is not below the log's Nyquist "
                           f"frequency {nyquist:g} Hz")
        b, a = butter(self.order, self.cutoff / nyquist)
        return filtfilt(b, a, x, axis=0)

    @staticmethod
    def derivatives(x: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Central first and second differences of ``x`` (its ends repeat their neighbours')."""
        d1, d2 = np.empty_like(x), np.empty_like(x)
        d1[1:-1] = (x[2:] - x[:-2]) / (2.0 * step)
        d2[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / step**2
        for d in (d1, d2):
            d[0], d[-1] = d[1], d[-2]
        return d1, d2


def segments(t: np.ndarray, gap: float = 3.0) -> list[slice]:
    """The runs of ``t`` between gaps: a step longer than ``gap`` times the median step cuts it."""
    step = np.diff(t)
    cut = np.flatnonzero(step > gap * np.median(step)) + 1
    bounds = [0, *cut.tolist(), t.size]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b - a > 1]


@dataclass(frozen=True)
class JointFit:
    """One joint's regression: ``values`` and ``std_errors`` per parameter (:data:`MOTOR_PARAMETERS`), (the
    covariance counts one independent sample per half period of the filter's cutoff, since the filter correlates the
    residuals over it), ``residual_rms`` [N m], ``torque_rms`` [N m] of the fitted torque, ``condition`` (of the
    regressor with its columns scaled to unit norm), ``samples`` fitted, and ``excited`` per parameter: whether the
    log determines it (its uncertainty moves the torque by less than ``excitation`` of its RMS, and K and B are
    positive, with a standard error below :data:`RELATIVE_ERROR` of their value)."""

    joint: str
    values: dict
    std_errors: dict
    residual_rms: float
    torque_rms: float
    condition: float
    samples: int
    excited: dict


def resample_uniform(log: RobotLog, seg: slice, arrays):
    """The segment's samples on a uniform grid of its median step (linear interpolation if uneven)."""
    t = log.t[seg]
    step = float(np.median(np.diff(t)))
    if np.max(np.abs(np.diff(t) - step)) <= 1e-6 * step:
        return step, [a[seg] for a in arrays]
    grid = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    return step, [np.stack([np.interp(grid, t, a[seg][:, k]) for k in range(a.shape[1])], axis=1) for a in arrays]


def _columns(log: RobotLog, flt: DerivativeFilter, stribeck: float):
    """Per segment, the filtered regressors (n, joints, 6) (:data:`MOTOR_PARAMETERS`' order, the Stribeck
    column at velocity ``stribeck``), torques (n, joints), instruments (the regressors ``lag`` earlier) and
    which samples slide (n, joints)."""
    A, y, Z, keep_rows = [], [], [], []
    for seg in segments(log.t, flt.gap):
        step, (q, th, tau) = resample_uniform(log, seg, (log.q, log.theta, log.tau))
        edge, lag = flt.edge(step), flt.instrument_lag(step)
        if q.shape[0] < 6 * edge + lag:  # the filter's start-up at both ends, the instruments' delay, 4 edges fitted
            continue
        qf, thf = flt.smooth(q, step), flt.smooth(th, step)
        dq, _ = flt.derivatives(qf, step)
        dth, ddth = flt.derivatives(thf, step)
        held = tau.copy()
        held[1:] = 0.5 * (tau[1:] + tau[:-1])  # the torque held over [t_k-1, t_k+1], as the 2nd difference sees it
        slip = flt.slip(dth)
        cols = np.stack([ddth, dth - dq, thf - qf, dth, flt.smooth(slip, step),
                         flt.smooth(slip * np.exp(-(dth / stribeck) ** 2), step)], axis=2)
        keep = slice(edge + lag, q.shape[0] - edge)
        A.append(cols[keep])
        y.append(flt.smooth(held, step)[keep])
        Z.append(cols[edge:q.shape[0] - edge - lag])
        keep_rows.append(flt.sliding(dth, step)[keep])
    return A, y, Z, keep_rows


def _regression(Ak, yk, Zk, correlated: float):
    """The instrumental-variables fit ``Z^T (A p - y) = 0`` (columns scaled to unit norm): ``(p, se, r, cond)``."""
    norms = np.linalg.norm(Ak, axis=0)
    norms[norms == 0] = 1.0
    As, Zs = Ak / norms, Zk / norms
    ZA = Zs.T @ As
    p_s = np.linalg.lstsq(ZA, Zs.T @ yk, rcond=None)[0]
    r = yk - As @ p_s
    dof = max(1, Ak.shape[0] - Ak.shape[1])
    sigma2 = float(r @ r) / dof * correlated
    ZAi = np.linalg.pinv(ZA)
    cov = sigma2 * ZAi @ (Zs.T @ Zs) @ ZAi.T
    s = np.linalg.svd(As, compute_uv=False)
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf
    return p_s / norms, np.sqrt(np.maximum(np.diag(cov), 0.0)) / norms, r, cond


def _determined(value: float, se: float, column: np.ndarray, rms_y: float, name: str, excitation: float) -> bool:
    """Whether the log determines a parameter: its uncertainty moves the torque by at most ``excitation`` of
    its RMS; K, B and a Stribeck excess positive and known to :data:`RELATIVE_ERROR` of themselves."""
    ok = math.isfinite(se) and se * float(np.sqrt(np.mean(column**2))) <= excitation * rms_y
    if name in RELATIVE_ERROR:  # (a static level below the Coulomb level is no Stribeck effect)
        ok = ok and value > 0 and se <= RELATIVE_ERROR[name] * value
    return bool(ok)


def fit_motor_side(log: RobotLog, flt: DerivativeFilter | None = None, *, excitation: float = 0.01,
                   fit: tuple[str, ...] = tuple(MOTOR_PARAMETERS)) -> list[JointFit]:
    """The motor side of every joint of ``log`` (see the module doc). ``fit``: the parameters to fit
    (the others are held at 0, e.g. a robot without friction). With ``"stribeck"`` (the excess ``f_s - f_c``
    [N m] of the static level over the Coulomb level), ``values["stribeck_velocity"]`` is the grid's
    velocity of the smallest residual (:data:`STRIBECK_VELOCITIES`); without friction in ``fit`` every sample
    is fitted."""
    flt = DerivativeFilter() if flt is None else flt
    names = list(MOTOR_PARAMETERS)
    unknown = [p for p in fit if p not in names]
    if unknown:
        raise ValueError(f"fit_motor_side: unknown parameter(s) {unknown}; valid: {', '.join(names)}")
    friction = "coulomb" in fit
    grid = STRIBECK_VELOCITIES if "stribeck" in fit else STRIBECK_VELOCITIES[2:3]
    # the filter correlates the residuals: about one independent sample per 1 / (2 cutoff)
    correlated = max(1.0, 0.5 / (flt.cutoff * float(np.median(np.diff(log.t)))))
    stacks = []
    for vs in grid:
        A_segs, y_segs, Z_segs, rows = _columns(log, flt, vs)
        if not A_segs:
            lag = 1.0 / flt.cutoff if flt.lag is None else flt.lag
            raise LogError(f"log {log.source}: no segment between its gaps lasts {18 / flt.cutoff + lag:.3g} s (18 / "
                           f"the derivative filter's cutoff + the instruments' lag): nothing to fit")
        stacks.append((vs, np.concatenate(A_segs), np.concatenate(y_segs), np.concatenate(Z_segs),
                       np.concatenate(rows)))
    out = []
    for k, joint in enumerate(log.joints):
        _, A0, y0, _, rows0 = stacks[0]
        sliding = rows0[:, k]
        # friction is fitted on the samples that slide; too few of them (a robot at rest): not at all
        rows = sliding if friction and sliding.sum() >= 50 * len(fit) else np.ones_like(sliding)
        used = [p for p in fit if rows is sliding or p not in ("viscous", "coulomb", "stribeck")]
        best = None
        for vs, A, y, Z, _ in stacks:
            cols = [names.index(p) for p in used]
            Ak, yk, Zk = A[rows][:, k, cols], y[rows][:, k], Z[rows][:, k, cols]
            p, se, r, cond = _regression(Ak, yk, Zk, correlated)
            if best is None or r @ r < best[3] @ best[3]:
                best = (vs, p, se, r, cond, Ak, yk, Zk)
        assert best is not None  # the grid has one velocity at least
        vs, p, se, r, cond, Ak, yk, Zk = best
        rms_y = float(np.sqrt(np.mean(yk**2))) or 1.0

        if "stribeck" in used and not _determined(p[used.index("stribeck")], se[used.index("stribeck")],
                                                  Ak[:, used.index("stribeck")], rms_y, "stribeck", excitation):
            # the log does not determine the Stribeck excess: the static level is the Coulomb level
            i = used.index("stribeck")
            keep = [j for j in range(len(used)) if j != i]
            p2, se2, r, cond = _regression(Ak[:, keep], yk, Zk[:, keep], correlated)
            p, se = np.insert(p2, i, 0.0), np.insert(se2, i, math.inf)
            Ak = Ak.copy()
            Ak[:, i] = 0.0
        values, errors, excited = {}, {}, {}
        for name in fit:
            if name in used:
                j = used.index(name)
                values[name], errors[name] = float(p[j]), float(se[j])
                excited[name] = _determined(p[j], se[j], Ak[:, j], rms_y, name, excitation)
            else:  # friction on a log that hardly slides
                values[name], errors[name], excited[name] = 0.0, math.inf, False
        if "stribeck" in fit:
            values["stribeck_velocity"] = float(vs)
            if not excited["stribeck"]:
                values["stribeck"] = 0.0
        out.append(JointFit(joint, values, errors, float(np.sqrt(np.mean(r**2))), rms_y, cond, Ak.shape[0], excited))
    return out
