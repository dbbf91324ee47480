"""The motor side of each elastic joint from a log: K, B, the spring damping D and the motor friction.

Spong's motor equation (eq. 26, with the drive's losses, :class:`~daejnea.robots.losses.JointLosses`) is,
while the motor slides, linear in its parameters for a given Stribeck velocity ``v_s``, one joint at a
time, whatever the rest of the chain does:

    B theta'' + D (theta' - q') + K (theta - q) + f_v theta' + f_c s(theta') + (f_s - f_c) s(theta') e(theta') = tau

with ``s(w) = sign(w)`` (``tanh(w / w_c)`` for a plant that smooths it so, ``coulomb_velocity``) and
``e(w) = exp(-(w / v_s)^2)``: each joint is one regression of the commanded torque on six columns.

Stick and slip. While a motor sticks its friction is whatever holds it at rest (up to the breakaway
torque): no equation holds there that the parameters enter. So the fit uses only the samples whose
derivative filter sees the motor slide over its whole reach: a sample is left out if a sample within the
filter's reach (:meth:`DerivativeFilter.reach`) is slower than ``slide_velocity`` (0.1 rad/s). The filter has
a finite reach for that reason (a windowed sinc, not a recursive filter, whose tails carry a stick phase's
holding torque into every sample around it; on the stick-slip plant those tails biased B by up to 9% on
light wrists). Slower than ~2 ``v_s`` the friction changes fastest with the velocity, and a light motor
there alternates between sticking and sliding within the filter's reach: the faster samples give
K, B, D, f_v and f_c (with a Stribeck column for the grid's velocities from ``stribeck_slide_velocity`` to
``slide_velocity / 2``); where they do not show the Stribeck excess ``f_s - f_c``, it and its velocity come
from the samples above ``stribeck_slide_velocity`` (0.05 rad/s) with the others held, for each velocity of the
grid from 0.05 rad/s up (a smaller one's term has all but vanished there); the one of the smallest residual
is kept,
and the excess only where the log shows it (at least 2 standard errors) and determines it (to 25%); else the
static level is the Coulomb level.

Derivatives. Every signal passes through one zero-phase low-pass (:class:`DerivativeFilter`, 50% at
``cutoff``), and the derivatives are the central differences of the filtered positions (never raw
differences of quantized positions). A linear filter commutes with the differences, so the regression
holds for the filtered signals exactly where the equation is linear (the spring, the motor's inertia and
damping; the Coulomb column is filtered after its sign, which is constant over a fitted sample's reach).
The torque is held over each period, so the second difference of the positions is the triangle average of
the acceleration over the two periods around each sample, and the torque enters as the average of those
two periods; the other columns are brought to the same triangle average (to O(h^4), :func:`_triangle_average`).
On the plant's exact states the fit then recovers every parameter to about 1e-6 (relative).

Noise. Measurement noise on the positions is noise in the regressors, which biases least squares towards
zero by its variance over the column's; after the filter that is below 1e-6 for 1e-5 rad of encoder
noise on any joint the motion determines. So the fit is least squares (``lag = 0``); ``lag`` > 0 [s] makes
it an instrumental variables one (the instruments: the same columns ``lag`` earlier), which removes that
bias at the price of a larger variance (measured on one 20 s pass of Baxter's, TALOS's, the PR2's and the
paper's robot: K's worst joint 0.08-0.67% with ``lag = 1 / cutoff``, 0.01-0.04% without).

Sampling. The log is cut into segments at its gaps (a step longer than ``gap`` times the median step);
each segment is resampled onto a uniform grid of its median step by linear interpolation (an even log
is used as it is); segments shorter than 6 filter start-ups plus the instruments' lag
(:meth:`DerivativeFilter.shortest`) are dropped, and a start-up (:meth:`DerivativeFilter.edge`) at each end
of a segment is not fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from daejnea.identification.log import LogError, RobotLog

__all__ = ["KERNELS", "MOTOR_PARAMETERS", "RELATIVE_ERROR", "STRIBECK_VELOCITIES", "DerivativeFilter", "JointFit",
           "fit_motor_side", "resample_uniform", "segments"]

#: The motor side's parameters, in the regression's column order, and their units.
MOTOR_PARAMETERS = {"motor_inertia": "kg m^2", "spring_damping": "N m s/rad", "stiffness": "N m/rad",
                    "viscous": "N m s/rad", "coulomb": "N m", "stribeck": "N m"}

#: The Stribeck velocities [rad/s] the fit tries (the one of the smallest residual is kept).
STRIBECK_VELOCITIES = (0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3)


#: A Stribeck excess smaller than this many standard errors is no Stribeck effect: the fit leaves it out.
SIGNIFICANT = 2.0

#: The band of the velocity in the Stribeck column, relative to the derivative filter's cutoff.
STRIBECK_BAND = 5.0

#: The standard error, relative to the value, above which K, B or the Stribeck excess counts as not determined by
#: the log (each must also be positive).
RELATIVE_ERROR = {"stiffness": 0.005, "motor_inertia": 0.01, "stribeck": 0.25}


#: The derivative filters :class:`DerivativeFilter` offers (its ``kernel``).
KERNELS = ("windowed-sinc", "butterworth")


@dataclass(frozen=True)
class DerivativeFilter:
    """The derivative filter: a zero-phase low-pass at ``cutoff`` [Hz], then central differences.

    ``kernel``: ``"windowed-sinc"`` (default), a symmetric FIR, the ideal low-pass ``sinc`` at ``cutoff``
    under a Hann window of half-width ``1 / cutoff`` (its reach: a sample depends on the log within
    ``1 / cutoff`` of it and on nothing further, so that a motor's stick phase, where the friction is
    whatever holds it, reaches no sample beyond it); or ``"butterworth"``, a Butterworth filter of
    ``order`` run forwards and backwards (:func:`scipy.signal.filtfilt`; its tails reach about ``3 / cutoff``).
    Both pass 50% at ``cutoff`` and amplify the encoder noise in the second difference alike.
    ``gap``: a step longer than this many median steps cuts the log; ``coulomb_velocity``
    [rad/s]: None for the friction law of :class:`~daejnea.robots.losses.JointLosses` (``sign(w)``), or the
    ``w_c`` of a plant that smooths it as ``tanh(w / w_c)``; ``slide_velocity`` [rad/s]: samples slower than
    this (and within the filter's reach of one) are not fitted (see the module doc); ``lag`` [s]: the
    instruments' delay."""

    cutoff: float = 20.0
    order: int = 4
    gap: float = 3.0
    coulomb_velocity: float | None = None
    slide_velocity: float = 0.1
    lag: float | None = 0.0
    stribeck_slide_velocity: float = 0.05
    kernel: str = "windowed-sinc"

    def __post_init__(self):
        if self.kernel not in KERNELS:
            raise LogError(f"derivative filter: kernel {self.kernel!r} is not one of {', '.join(KERNELS)}")
        if not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise LogError(f"derivative filter: the cutoff must be > 0 Hz, got {self.cutoff!r}")

    def describe(self) -> str:
        """The filter in words (the identified robot file's header)."""
        if self.kernel == "windowed-sinc":
            return (f"zero-phase low-pass, a Hann-windowed sinc at {self.cutoff:g} Hz of half-width "
                    f"{1e3 / self.cutoff:.3g} ms")
        return f"zero-phase Butterworth low-pass, order {self.order}, cutoff {self.cutoff:g} Hz"

    def slip(self, w: np.ndarray) -> np.ndarray:
        """``s(w)``: the sign of the motor velocity ``w`` (its tanh with ``coulomb_velocity``)."""
        return np.sign(w) if self.coulomb_velocity is None else np.tanh(w / self.coulomb_velocity)

    def half_width(self, step: float) -> int:
        """The windowed sinc's half-width in samples, ``1 / cutoff`` [s] (at least 2)."""
        return max(2, int(math.ceil(1.0 / (self.cutoff * step) - 1e-9)))

    def reach(self, step: float) -> int:
        """Samples within which a sample's filtered derivatives depend on the log: the windowed sinc's
        half-width and the central difference's one sample; ``1 / cutoff`` for the Butterworth filter (whose
        tails reach further, about ``3 / cutoff``)."""
        if self.kernel == "windowed-sinc":
            return self.half_width(step) + 1
        return int(math.ceil(1.0 / (self.cutoff * step)))

    def sliding(self, w: np.ndarray, step: float, velocity: float | None = None) -> np.ndarray:
        """Whether each sample of ``w`` (T, n) [rad/s] is fitted: it and the samples within the filter's
        :meth:`reach` of it slide at ``|w| >= velocity`` (default ``slide_velocity``)."""
        slow = np.abs(w) < (self.slide_velocity if velocity is None else velocity)
        reach = self.reach(step)
        if reach and slow.any():  # widened by the filter's reach: a running maximum over 2 reach + 1 samples
            padded = np.pad(slow, ((reach, reach), (0, 0)))
            c = np.cumsum(padded, axis=0, dtype=np.int64)
            c = np.vstack([np.zeros((1, c.shape[1]), np.int64), c])
            slow = (c[2 * reach + 1:] - c[:-2 * reach - 1]) > 0
        return ~slow

    def instrument_lag(self, step: float) -> int:
        """The instruments' delay in samples: ``lag`` [s] (0, the default: least squares; None: ``1 / cutoff``)."""
        lag = 1.0 / self.cutoff if self.lag is None else self.lag
        return int(round(lag / step))

    def edge(self, step: float) -> int:
        """Samples at each end of a segment left out of the fit: the filter's start-up (the windowed
        sinc's reach; ~3 / cutoff for the Butterworth filter)."""
        if self.kernel == "windowed-sinc":
            return self.reach(step)
        return int(math.ceil(3.0 / (self.cutoff * step)))

    def shortest(self, step: float) -> int:
        """The fewest samples a segment is fitted with: the filter's start-up at both ends, the instruments'
        delay and 4 start-ups fitted."""
        return 6 * self.edge(step) + self.instrument_lag(step)

    def taps(self, step: float) -> np.ndarray:
        """The windowed sinc's taps (2 m + 1, ``m`` the :meth:`half_width`), summing to 1."""
        m = self.half_width(step)
        n = np.arange(-m, m + 1)
        h = np.sinc(2.0 * self.cutoff * step * n) * (0.5 + 0.5 * np.cos(np.pi * n / (m + 1)))
        return h / h.sum()

    def smooth(self, x: np.ndarray, step: float) -> np.ndarray:
        """``x`` (T, ...) low-passed along its first axis (the ends: the first and last sample repeated)."""
        nyquist = 0.5 / step
        if not 0 < self.cutoff < nyquist:
            raise LogError(f"derivative filter: the cutoff {self.cutoff:g} Hz is not below the log's Nyquist "
                           f"frequency {nyquist:g} Hz")
        if self.kernel == "windowed-sinc":
            from scipy.ndimage import convolve1d

            return convolve1d(np.asarray(x, float), self.taps(step), axis=0, mode="nearest")
        from scipy.signal import butter, filtfilt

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
        if q.shape[0] < flt.shortest(step):
            continue
        qf, thf = flt.smooth(q, step), flt.smooth(th, step)
        dq, _ = flt.derivatives(qf, step)
        dth, ddth = flt.derivatives(thf, step)
        held = tau.copy()
        held[1:] = 0.5 * (tau[1:] + tau[:-1])  # the torque held over [t_k-1, t_k+1], as the 2nd difference sees it
        slip = flt.slip(dth)
        # the Stribeck term's velocity, a nonlinear function's argument: the motor's own velocity over the
        # filter's reach, not its filtered value (a 5x wider band)
        fast = DerivativeFilter(cutoff=min(STRIBECK_BAND * flt.cutoff, 0.4 / step))
        w_s, _ = fast.derivatives(fast.smooth(th, step), step)
        cols = np.stack([ddth, dth - dq, thf - qf, dth, flt.smooth(slip, step),
                         flt.smooth(slip * np.exp(-(w_s / stribeck) ** 2), step)], axis=2)
        cols = _triangle_average(cols)
        keep = slice(edge + lag, q.shape[0] - edge)
        A.append(cols[keep])
        y.append(flt.smooth(held, step)[keep])
        Z.append(cols[edge:q.shape[0] - edge - lag])
        keep_rows.append(np.stack([flt.sliding(dth, step, flt.slide_velocity)[keep],
                                   flt.sliding(dth, step, flt.stribeck_slide_velocity)[keep]], axis=2))
    return A, y, Z, keep_rows


def _triangle_average(cols: np.ndarray) -> np.ndarray:
    """The columns (T, joints, 6) as the triangle average over ``[t_k-1, t_k+1]`` that the second difference
    of the positions is of the motor's acceleration (and the held torque's average is of the torque), to
    O(h^4): a sampled column ``f`` (the deflection, the Coulomb and Stribeck columns) is ``f + h^2 f'' / 12``,
    ``(f_k-1 + 10 f_k + f_k+1) / 12``; a central difference ``d`` of the positions (the velocity columns), the
    box average of the velocity, is ``d - h^2 d'' / 12``, ``(-d_k-1 + 14 d_k - d_k+1) / 12``. The second
    difference itself (the inertia's column) is the triangle average already. Without it, the light motors
    (natural frequencies ``sqrt(K / B)`` of 20-30 Hz) fit K off by ~0.1%."""
    out = cols.copy()
    for i, (a, b) in {1: (-1.0, 14.0), 2: (1.0, 10.0), 3: (-1.0, 14.0), 4: (1.0, 10.0), 5: (1.0, 10.0)}.items():
        out[1:-1, :, i] = (a * cols[:-2, :, i] + b * cols[1:-1, :, i] + a * cols[2:, :, i]) / 12.0
    return out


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
    # the main fit's Stribeck velocities: those up to slide_velocity / 2 (a larger one is collinear with the
    # viscous and Coulomb columns on a joint that slides slowly) and from stribeck_slide_velocity up (a smaller
    # one's term has all but vanished above slide_velocity: a column of a few spikes that a large excess fits
    # to what a stick phase leaves); the grid from stribeck_slide_velocity up for the excess from the slower
    # samples
    grid = [v for v in STRIBECK_VELOCITIES if flt.stribeck_slide_velocity <= v <= 0.5 * flt.slide_velocity
            ] if "stribeck" in fit else []
    grid = grid or [min(STRIBECK_VELOCITIES)]
    # the filter correlates the residuals: about one independent sample per 1 / (2 cutoff)
    correlated = max(1.0, 0.5 / (flt.cutoff * float(np.median(np.diff(log.t)))))
    stacks = []
    for vs in STRIBECK_VELOCITIES if "stribeck" in fit else grid:
        A_segs, y_segs, Z_segs, rows = _columns(log, flt, vs)
        if not A_segs:
            step = float(np.median(np.diff(log.t)))
            raise LogError(f"log {log.source}: no segment between its gaps lasts {flt.shortest(step) * step:.3g} s (6 "
                           f"times the derivative filter's start-up + the instruments' lag): nothing to fit")
        stacks.append((vs, np.concatenate(A_segs), np.concatenate(y_segs), np.concatenate(Z_segs),
                       np.concatenate(rows)))
    out = []
    for k, joint in enumerate(log.joints):
        _, A0, y0, _, rows0 = stacks[0]
        sliding, wide = rows0[:, k, 0], rows0[:, k, 1]
        # friction is fitted on the samples that slide; too few of them (a robot at rest): not at all
        rows = sliding if friction and sliding.sum() >= 50 * len(fit) else np.ones_like(sliding)
        used = [p for p in fit if rows is sliding or p not in ("viscous", "coulomb", "stribeck")]
        best = None
        for vs, A, y, Z, _ in stacks:
            if vs not in grid:
                continue
            cols = [names.index(p) for p in used]
            Ak, yk, Zk = A[rows][:, k, cols], y[rows][:, k], Z[rows][:, k, cols]
            p, se, r, cond = _regression(Ak, yk, Zk, correlated)
            if best is None or r @ r < best[3] @ best[3]:
                best = (vs, p, se, r, cond, Ak, yk, Zk)
        assert best is not None  # the grid has one velocity at least
        vs, p, se, r, cond, Ak, yk, Zk = best
        rms_y = float(np.sqrt(np.mean(yk**2))) or 1.0

        if "stribeck" in used and not abs(p[used.index("stribeck")]) >= SIGNIFICANT * se[used.index("stribeck")]:
            # the log shows no Stribeck excess: the static level is the Coulomb level (one that it shows
            # but does not determine to RELATIVE_ERROR stays in the fit, and is reported not determined)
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
            if not excited["stribeck"] and rows is sliding and wide.sum() > sliding.sum():
                # the Stribeck excess from the slower samples too (above stribeck_slide_velocity), the other
                # parameters held at the values the faster ones give (where the motor's stick and slip make
                # the Stribeck range the least exact part of the model)
                others = [names.index(q) for q in used if q != "stribeck"]
                fixed = np.array([values[q] for q in used if q != "stribeck"])
                second = None
                for vs2, A, y, Z, _ in stacks:
                    if vs2 < flt.stribeck_slide_velocity:  # (as above)
                        continue
                    Aw = A[wide][:, k]
                    rw = y[wide][:, k] - Aw[:, others] @ fixed
                    col = Aw[:, [names.index("stribeck")]]
                    p1, se1, r1, _ = _regression(col, rw, Z[wide][:, k][:, [names.index("stribeck")]], correlated)
                    if second is None or r1 @ r1 < second[3] @ second[3]:
                        second = (vs2, p1, se1, r1, col, rw)
                if second is not None:
                    vs2, p1, se1, r1, col, rw = second
                    rms_w = float(np.sqrt(np.mean(rw**2))) or 1.0
                    if abs(p1[0]) >= SIGNIFICANT * se1[0] and _determined(p1[0], se1[0], col[:, 0],
                                                                          max(rms_w, rms_y), "stribeck", excitation):
                        values["stribeck"], errors["stribeck"], excited["stribeck"] = float(p1[0]), float(se1[0]), True
                        values["stribeck_velocity"] = float(vs2)
            if not excited["stribeck"]:
                values["stribeck"] = 0.0
        out.append(JointFit(joint, values, errors, float(np.sqrt(np.mean(r**2))), rms_y, cond, Ak.shape[0], excited))
    return out
