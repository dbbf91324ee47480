"""The closed loop as a real robot sees it: what the controller measures, and what the motors can give.

A :class:`Sensing` describes the measurement and actuation chain; :class:`SensedController` puts it
between a controller and the plant (:func:`daejnea.sim.loop.zero_order_hold` calls it like any
controller). At each control instant ``t_k``, from the plant's true state:

1. positions ``q``, ``theta`` [rad] get white Gaussian noise (``sigma_q``, ``sigma_theta``), then the
   encoder's quantization: ``step round(x / step)`` with ``step = 2 pi / counts`` (``link_counts``,
   ``motor_counts`` per revolution; a prismatic joint's metre counts as one revolution);
2. velocities are either measured (the true ``q'``, ``theta'`` plus noise ``sigma_dq``, ``sigma_dtheta``)
   or the backward differences ``(x_k - x_{k-1}) / dt`` of the measured positions (``velocity =
   "difference"``; zero at the first sample, where the plant starts at rest);
3. optionally a first-order low-pass filter on the velocities (``velocity_filter`` [Hz]):
   ``y_k = y_{k-1} + a (u_k - y_{k-1})``, ``a = 1 - exp(-2 pi f dt)``, started at the first value;
4. a delay of ``delay`` whole samples: the controller at ``t_k`` gets the measurement of ``t_{k-delay}``
   (the first one until then), or a :class:`ModelObserver`'s estimate predicted from it to ``t_k``;
5. the controller's torque is saturated per joint at ``torque_limit`` (a value [N m], one per joint, or
   ``"effort"``: the robot's effort limits);
6. then its rate is limited (``torque_rate``: a value [N m/s], one per joint, or ``"robot"``: the robot file's
   ``torque_rate`` limits; None, the default: the robot file's where it declares any, as a drive's current loop
   limits it, and none otherwise; ``inf``, or ``"none"`` in a scenario file: none): each command moves at
   most ``rate dt`` from the previous one. The first command moves from the plant's initial holding torque
   when the loop is given one (``initial_torque``, as :func:`~daejnea.study.experiment.run_experiment`
   does: the torque the springs hold the robot with at ``t = 0``), and is not limited otherwise.
   The rate limit comes last, so that it holds exactly; a command stays within the saturation whenever the
   initial torque does.
7. optionally wrist force/torque sensors (``wrist_sensor``: their noise [N, N m], white Gaussian on each of
   the 12 components, from their own generator ``default_rng([seed, 1])``): the hands' wrenches on the object
   of the sample, delayed like the encoders, for a controller that asks for them (``wants_wrenches``; the
   loop then passes the plant's wrenches ``F``).

Every part is off by default (:class:`Sensing` () changes nothing), and the noise is drawn from
``numpy.random.default_rng(seed)``, four (nv,) normal vectors per sample in the order q, theta, q',
theta': a run is reproducible from its seed.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from daejnea.config.schema import describe, param
from daejnea.core.errors import NumericalError, ParameterError, ShapeError

log = logging.getLogger(__name__)

__all__ = ["VELOCITY_SOURCES", "ModelObserver", "Sensing", "SensedController"]

#: How the controller gets its velocities.
VELOCITY_SOURCES = ("measured", "difference")
_MAX_COUNTS = 1 << 40


def _counts(name: str, value) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 2 <= value <= _MAX_COUNTS:
        raise ParameterError(f"sensing {name}: encoder counts per revolution must be an integer in 2 .. 2^40, "
                             f"got {value!r}")
    return int(value)


def _sigma(name: str, value, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"sensing {name}: expected a number [{unit}], got {value!r}") from None
    if not (math.isfinite(x) and x >= 0.0):
        raise ParameterError(f"sensing {name}: a noise level must be finite and >= 0 [{unit}], got {value!r}")
    return x


def _velocity(name: str, value) -> str:
    if value not in VELOCITY_SOURCES:
        raise ParameterError(f"sensing velocity: {value!r} is not one of {', '.join(VELOCITY_SOURCES)}")
    return value


def _cutoff(name: str, value) -> float | None:
    if value is None:
        return None
    f = _sigma(name, value, "Hz")
    if f <= 0.0:
        raise ParameterError(f"sensing velocity_filter: the cut-off must be > 0 Hz, got {f}")
    return f


def _delay(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= 10_000:
        raise ParameterError(f"sensing delay: a whole number of samples in 0 .. 10000, got {value!r}")
    return int(value)


def _torque_limit(name: str, limit):
    if limit is None or (isinstance(limit, str) and limit == "effort"):
        return limit
    a = np.asarray(limit, float) if not isinstance(limit, str) else np.array(np.nan)
    if a.ndim > 1 or a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"sensing torque_limit: None, \"effort\", or positive torques [N m], "
                             f"got {limit!r}")
    return float(a) if a.ndim == 0 else tuple(a.tolist())


def _torque_rate(name: str, rate):
    if rate is None or (isinstance(rate, str) and rate == "robot"):
        return rate
    a = np.asarray(rate, float) if not isinstance(rate, str) else np.array(np.nan)
    if a.ndim > 1 or a.size == 0 or np.any(np.isnan(a)) or np.any(a <= 0):
        raise ParameterError(f"sensing torque_rate: None, \"robot\", or positive torque rates [N m/s] (inf: "
                             f"unlimited), got {rate!r}")
    return float(a) if a.ndim == 0 else tuple(a.tolist())


def _seed(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ParameterError(f"sensing seed: a non-negative integer, got {value!r}")
    return int(value)


def _read_torque_limit(table, key: str):
    """A scenario file's torque_limit: "effort" or a torque [N m]."""
    if isinstance(table.get(key), str):
        return table.string(key, choices=("effort",))
    return table.number(key, unit="N m", positive=True)


def _read_torque_rate(table, key: str):
    """A scenario file's torque_rate: "robot", "none" (no limit: inf) or a torque rate [N m/s]."""
    if isinstance(table.get(key), str):
        choice = table.string(key, choices=("robot", "none"))
        return math.inf if choice == "none" else choice
    return table.number(key, unit="N m/s", positive=True)


def _per_joint(name: str, value, robot_key: str, what: str, nv: int, robot_values) -> np.ndarray | None:
    """A per-joint limit of the chain as (nv,) values: None stays None, ``robot_key`` takes the robot's
    ``robot_values`` (its ``what`` limits), one value applies to every joint."""
    if value is None:
        return None
    if isinstance(value, str) and value == robot_key:
        if robot_values is None:
            raise ParameterError(f"sensing {name} = \"{robot_key}\" needs the robot's {what} limits")
        out = np.asarray(robot_values, float)
    else:
        out = np.broadcast_to(np.asarray(value, float), (nv,)).copy() if np.ndim(value) == 0 \
            else np.asarray(value, float)
    if out.shape != (nv,):
        raise ShapeError(f"sensing {name}: expected 1 or {nv} values, got {out.size}")
    return out


#: Each field's check and conversion, in the order of the fields.
_CHECKS = {"link_counts": _counts, "motor_counts": _counts,
           "sigma_q": lambda n, v: _sigma(n, v, "rad"), "sigma_theta": lambda n, v: _sigma(n, v, "rad"),
           "sigma_dq": lambda n, v: _sigma(n, v, "rad/s"), "sigma_dtheta": lambda n, v: _sigma(n, v, "rad/s"),
           "velocity": _velocity, "velocity_filter": _cutoff, "delay": _delay, "torque_limit": _torque_limit,
           "seed": _seed, "wrist_sensor": lambda n, v: None if v is None else _sigma(n, v, "N"),
           "torque_rate": _torque_rate}


@dataclass(frozen=True)
class Sensing:
    """The measurement and actuation chain (see the module docstring); every part off by default.

    ``link_counts``, ``motor_counts``: encoder counts per revolution (None: exact positions);
    ``sigma_q``, ``sigma_theta`` [rad], ``sigma_dq``, ``sigma_dtheta`` [rad/s]: noise standard
    deviations; ``velocity``: ``"measured"`` or ``"difference"``; ``velocity_filter``: low-pass cut-off
    [Hz] or None; ``delay``: whole samples; ``torque_limit``: None, ``"effort"``, a value or (nv,)
    values [N m]; ``seed``: of the noise; ``wrist_sensor``: the noise [N, N m] of wrist force/torque sensors
    (None: none); ``torque_rate``: None, ``"robot"`` (the robot file's ``torque_rate`` limits), a value or (nv,)
    values [N m/s] (inf: unlimited).
    """

    link_counts: int | None = param(None, kind="integer", minimum=0,
                                    help="encoder counts per revolution, link side")
    motor_counts: int | None = param(None, kind="integer", minimum=0,
                                     help="encoder counts per revolution, motor side")
    sigma_q: float = param(0.0, kind="number", unit="rad", minimum=">= 0", help="Gaussian noise on q")
    sigma_theta: float = param(0.0, kind="number", unit="rad", minimum=">= 0", help="Gaussian noise on theta")
    sigma_dq: float = param(0.0, kind="number", unit="rad/s", minimum=">= 0",
                            help="Gaussian noise on measured q'")
    sigma_dtheta: float = param(0.0, kind="number", unit="rad/s", minimum=">= 0",
                                help="Gaussian noise on measured theta'")
    velocity: str = param("measured", kind="string", choices=VELOCITY_SOURCES,
                          help="velocities measured (with the noise) or differenced from the measured "
                               "positions")
    velocity_filter: float | None = param(None, kind="number", unit="Hz", minimum="> 0",
                                          help="first-order low-pass on the velocities")
    delay: int = param(0, kind="integer", minimum=0, help="measurement delay [samples]")
    torque_limit: float | tuple[float, ...] | str | None = param(None, read=_read_torque_limit,
                                 help="saturate the motor torques at the robot's effort limits or at a value "
                                      "[N m]")
    seed: int = param(0, kind="integer", minimum=0, help="seed of the noise")
    wrist_sensor: float | None = param(None, kind="number", unit="N", minimum=">= 0",
                                       help="wrist force/torque sensors for the controllers that read them: their "
                                            "noise on each wrench component (N m for the moments)")
    torque_rate: float | tuple[float, ...] | str | None = param(None, read=_read_torque_rate,
                                 help="limit the motor torques' rate at the robot file's torque_rate limits or "
                                      "at a value [N m/s] (default: the robot file's, where it declares any; "
                                      "inf: none)")

    def __post_init__(self):
        for name, check in _CHECKS.items():
            object.__setattr__(self, name, check(name, getattr(self, name)))

    @property
    def active(self) -> bool:
        """True if any part differs from perfect sensing and unlimited torque."""
        return self.with_seed(0) != Sensing()

    def with_seed(self, seed: int) -> Sensing:
        from dataclasses import replace

        return replace(self, seed=seed)

    def torque_bounds(self, nv: int, effort=None) -> np.ndarray | None:
        """The (nv,) saturation [N m] (``effort``: the robot's effort limits, inf where none), or None."""
        return _per_joint("torque_limit", self.torque_limit, "effort", "effort", nv, effort)

    def torque_rates(self, nv: int, robot_rate=None) -> np.ndarray | None:
        """The (nv,) torque-rate limit [N m/s] (``robot_rate``: the robot file's ``torque_rate`` limits, inf
        where none), or None (no limit). The default (``torque_rate`` None) takes the robot file's limits when it
        declares one."""
        if self.torque_rate is None:  # the robot file's limits where it declares any (a drive's own limit)
            declared = robot_rate is not None and bool(np.isfinite(np.asarray(robot_rate, float)).any())
            return np.asarray(robot_rate, float).copy() if declared else None
        return _per_joint("torque_rate", self.torque_rate, "robot", "torque_rate", nv, robot_rate)

    def describe(self) -> dict:
        return describe(self)


class SensedController:
    """``controller`` behind the :class:`Sensing` chain, for a plant sampled every ``dt`` [s] with nv joints;
    ``effort``: the robot's effort limits (for ``torque_limit = "effort"``). Call it as the controller.
    ``saturated``: how many (sample, joint) torques the limit has clipped so far; ``measured``: per call,
    ``(t, q, dq, theta, dtheta, tau)``, what the encoders gave (quantized, noisy, delayed; before the
    observer) and the torque commanded (after the limits): what the robot logs. ``torque_rate``: the
    robot's torque-rate limits [N m/s] (for ``Sensing.torque_rate = "robot"``); ``initial_torque`` (nv,)
    [N m]: the torque held before the first command (the plant's initial holding torque), from which the
    first command's rate is limited (None: the first command is not limited); ``rate_limited``: how many
    (sample, joint) torques the rate limit has changed so far."""

    def __init__(self, controller: Callable, sensing: Sensing, *, nv: int, dt: float, effort=None,
                 observer: ModelObserver | None = None, torque_rate=None, initial_torque=None):
        if not isinstance(sensing, Sensing):
            raise ParameterError(f"sensing: expected a Sensing, got {type(sensing).__name__}")
        self.controller, self.sensing, self.nv, self.dt = controller, sensing, int(nv), float(dt)
        f = sensing.velocity_filter
        if f is not None and f >= 0.5 / self.dt:
            raise ParameterError(f"sensing velocity_filter: {f} Hz is not below the Nyquist frequency "
                                 f"{0.5 / self.dt:g} Hz of the {self.dt:g} s sampling")
        self._alpha = None if f is None else 1.0 - math.exp(-2.0 * math.pi * f * self.dt)
        self._bounds = sensing.torque_bounds(self.nv, effort)
        rates = sensing.torque_rates(self.nv, torque_rate)
        #: the largest change of a command over one period [N m] (None: no rate limit)
        self._steps = None if rates is None else rates * self.dt
        self._command = None if initial_torque is None or rates is None else np.array(
            initial_torque, float).reshape(self.nv)  # the last command (the rate limit's start)
        self.rate_limited = 0
        self._rng = np.random.default_rng(sensing.seed)
        self._noisy = any(getattr(sensing, s) > 0.0 for s in ("sigma_q", "sigma_theta", "sigma_dq", "sigma_dtheta"))
        # measured positions of the last sample (velocity = "difference")
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._filtered: tuple[np.ndarray, ...] | None = None
        self._queue: deque = deque(maxlen=sensing.delay + 1)
        self.observer = observer
        self._torques: deque = deque(maxlen=sensing.delay + 1)  # held over the last delay + 1 periods
        self._k = 0  # the number of samples so far
        self.saturated = 0
        self._measured: list = []
        self._recorded: tuple[np.ndarray, ...] | None = None  # a compiled loop's calls, as arrays (record)
        #: Whether the loop passes the hands' wrenches (the controller asks for them, the wrist sensors exist).
        self.wants_wrenches = bool(getattr(controller, "wants_wrenches", False))
        if self.wants_wrenches and sensing.wrist_sensor is None:
            raise ParameterError("sensing: the controller reads wrist force sensors; set sensing wrist_sensor "
                                 "(their noise [N], e.g. 0.1)")
        self._wrench_rng = np.random.default_rng([sensing.seed, 1])
        self._wrenches: deque = deque(maxlen=sensing.delay + 1)

    @staticmethod
    def _quantize(x, counts):
        if counts is None:
            return x
        step = 2.0 * math.pi / counts
        return step * np.round(x / step)

    def measure(self, q, dq, theta, dtheta) -> tuple[np.ndarray, ...]:
        """The measurement of one sample of the true state (advances the noise, filter and delay)."""
        s, nv = self.sensing, self.nv
        q, dq, theta, dtheta = (np.asarray(a, float) for a in (q, dq, theta, dtheta))
        if self._noisy:
            n = self._rng.standard_normal((4, nv))
            q, theta = q + s.sigma_q * n[0], theta + s.sigma_theta * n[1]
            dq, dtheta = dq + s.sigma_dq * n[2], dtheta + s.sigma_dtheta * n[3]
        q, theta = self._quantize(q, s.link_counts), self._quantize(theta, s.motor_counts)
        if s.velocity == "difference":
            prev = self._previous if self._previous is not None else (q, theta)
            dq, dtheta = (q - prev[0]) / self.dt, (theta - prev[1]) / self.dt
            self._previous = (q, theta)
        if self._alpha is not None:
            if self._filtered is None:
                self._filtered = (dq, dtheta)
            a = self._alpha
            self._filtered = tuple(y + a * (u - y) for y, u in zip(self._filtered, (dq, dtheta), strict=True))
            dq, dtheta = self._filtered
        self._queue.append((q, dq, theta, dtheta))
        return self._queue[0]

    def __call__(self, t, q, dq, theta, dtheta, F=None) -> np.ndarray:
        m = self.measure(q, dq, theta, dtheta)
        sensed = m
        wrench = {}
        if self.wants_wrenches:  # the wrist sensors: the hands' wrenches F (12,) with their noise, delayed
            if F is None:
                raise ParameterError("sensing: the wrist force sensors need the loop to pass the hands' wrenches "
                                     "(the own plant)")
            sigma = self.sensing.wrist_sensor
            assert sigma is not None  # checked in __init__
            self._wrenches.append(np.asarray(F, float) + sigma * self._wrench_rng.standard_normal(12))
            wrench = {"F": self._wrenches[0]}
        if self.observer is not None:
            try:
                m = self._observe(m)
            except NumericalError as exc:  # the loop has left the model: a divergence, as for the plant
                log.info("at t = %.4f s %s", t, exc)
                return np.full(self.nv, np.nan)
        tau = self.controller(t, *(np.ascontiguousarray(a) for a in m), **wrench)
        if self._bounds is not None:
            clipped = np.clip(tau, -self._bounds, self._bounds)
            self.saturated += int(np.count_nonzero(clipped != tau))
            tau = clipped
        if self._steps is not None:
            if self._command is not None:
                limited = np.clip(tau, self._command - self._steps, self._command + self._steps)
                self.rate_limited += int(np.count_nonzero(limited != tau))
                tau = limited
            self._command = np.array(tau, float)
        if (self._bounds is not None or self._steps is not None) and hasattr(self.controller, "applied"):
            self.controller.applied(tau)  # a controller whose observer needs the torque applied
        self._torques.append(np.array(tau, float))
        self._k += 1
        self.measured.append((float(t), *sensed, np.array(tau, float)))
        return tau

    @property
    def measured(self) -> list:
        """Per call, ``(t, q, dq, theta, dtheta, tau)``: what the encoders gave and the torque commanded."""
        if self._recorded is not None:  # the compiled loop's calls, row by row (in the order they came)
            self._measured.extend(zip(*(a.tolist() if a.ndim == 1 else a for a in self._recorded), strict=True))
            self._recorded = None
        return self._measured

    def record(self, t, q, dq, theta, dtheta, tau) -> None:
        """Log calls made outside this object (the compiled loop): ``t`` (n,) [s], the measured ``q``, ``dq``,
        ``theta``, ``dtheta`` and the commanded ``tau`` (n, nv) each, after the calls logged so far."""
        arrays = (np.array(t, float), *(np.array(a, float) for a in (q, dq, theta, dtheta, tau)))
        if self._measured or self._recorded is not None:
            self.measured.extend(zip(arrays[0].tolist(), *arrays[1:], strict=True))
        else:
            self._recorded = arrays

    def measured_arrays(self) -> tuple[np.ndarray, ...] | None:
        """:attr:`measured` as arrays: ``t`` (n,) and ``q``, ``dq``, ``theta``, ``dtheta``, ``tau`` (n, nv);
        None before the first call."""
        if self._recorded is not None and not self._measured:
            return tuple(a.copy() for a in self._recorded)
        if not self.measured:
            return None
        return tuple(np.array(c) for c in zip(*self.measured, strict=True))

    def compiled(self, n_steps: int, q0=None):
        """The chain as the compiled loop runs it for a run of ``n_steps`` samples from this controller's start
        and the plant's link positions ``q0`` [rad]: ``(sensor, observer)`` (``daejnea._kernels.Sensor`` and
        ``Observer`` or None, loop.hpp), or None if it cannot (the controller has already run, or its observer
        has, or needs ``q0`` for its substeps). The noise is drawn here, ``n_steps`` (4, nv) normal vectors
        from this controller's generator, as :meth:`measure` draws them one sample at a time."""
        from daejnea import _kernels as kn

        observer = self.observer
        if self._k != 0 or (observer is not None and (observer._x is not None or
                                                      (observer._substeps is None and q0 is None))):
            return None
        s, nv = self.sensing, self.nv
        noise = self._rng.standard_normal((n_steps, 4, nv)) if self._noisy and n_steps > 0 else None
        steps = [0.0 if c is None else 2.0 * math.pi / c for c in (s.link_counts, s.motor_counts)]
        sigma = np.array([s.sigma_q, s.sigma_theta, s.sigma_dq, s.sigma_dtheta])
        model = None
        if observer is not None:  # its substeps from the first measured positions, as its first update takes them
            substeps = observer._substeps
            if substeps is None:
                q = np.asarray(q0, float)
                if noise is not None:
                    q = q + s.sigma_q * noise[0, 0]
                substeps = observer.plant.default_substeps(self._quantize(q, s.link_counts), observer.dt)
            model = kn.Observer(observer.plant.kernel, observer.dt, observer.alpha, observer.beta / observer.dt,
                                int(substeps), s.delay, n_steps)
        sensor = kn.Sensor(nv, self.dt, steps[0], steps[1], noise, sigma, s.velocity == "difference",
                           -1.0 if self._alpha is None else self._alpha, s.delay,
                           None if self._bounds is None else np.ascontiguousarray(self._bounds, float),
                           None if self._steps is None else np.ascontiguousarray(self._steps, float),
                           None if self._command is None else np.ascontiguousarray(self._command, float))
        if self.wants_wrenches:  # the wrist sensors' noise, from their own generator, as __call__ draws it
            assert s.wrist_sensor is not None  # checked in __init__
            wrench_noise = self._wrench_rng.standard_normal((n_steps, 12)) if n_steps > 0 else None
            sensor.set_wrist(float(s.wrist_sensor), wrench_noise)
        return sensor, model

    def _observe(self, m: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """The observer's estimate now, at sample k, from the measurement of sample ``j = max(0, k -
        delay)``: a new measurement corrects the observer's state at t_j (predicted over the period
        before it with the torque then held); the estimate is that state predicted through the torques
        held since t_j (none without a delay)."""
        observer = self.observer
        assert observer is not None  # called only with an observer
        k, d = self._k, self.sensing.delay
        j = max(0, k - d)
        held = list(self._torques)  # the torques of periods max(0, k - d - 1) .. k - 1
        if k == 0 or j > 0:  # the measurement of sample j is new
            q, dq, theta, dtheta = m
            m = observer.update(q, dq, theta, dtheta, held[0] if j > 0 else None)
        ahead = held[len(held) - (k - j):] if k > j else []
        return observer.predict(ahead) if ahead else m


class ModelObserver:
    """A state observer for the controller: it predicts the state over each period with a model of the
    plant (an :class:`~daejnea.sim.plant.ElasticPlant` built from the controllers' model, the same compiled
    RK4) under the torque held over that period, then corrects the prediction with the measured positions,
    per coordinate: ``x += alpha e``, ``x' += (beta / dt) e``, ``e = x_measured - x_predicted`` (x = q and
    theta). ``alpha = 1 - r^2``, ``beta = (1 - r)^2``, ``r = exp(-bandwidth dt)``: the critically damped
    gains of a position-velocity tracker of ``bandwidth`` [rad/s]. The measured velocities only start it
    (at the first sample). The estimate is what the controller gets. Behind a measurement delay of d
    samples (:class:`SensedController`), the observer's state follows the measured sample and the
    estimate is that state predicted through the d torques held since: the model compensates the delay.
    """

    def __init__(self, model_plant, *, dt: float, bandwidth: float, substeps: int | None = None):
        if not (math.isfinite(float(bandwidth)) and bandwidth > 0.0):
            raise ParameterError(f"observer bandwidth: must be > 0 [rad/s], got {bandwidth!r}")
        self.plant, self.dt, self.bandwidth = model_plant, float(dt), float(bandwidth)
        r = math.exp(-self.bandwidth * self.dt)
        self.alpha, self.beta = 1.0 - r * r, (1.0 - r) ** 2
        self._substeps = substeps
        self._x: np.ndarray | None = None  # the state (q, dq, theta, dtheta), from the first update

    def update(self, q, dq, theta, dtheta, tau_held) -> tuple[np.ndarray, ...]:
        """The estimate at this sample from its measurement and the torque held since the last one (the
        first call starts the observer at its measurement, ``tau_held`` unused)."""
        nv = self.plant.nv
        if self._x is None:
            self._x = np.concatenate([q, dq, theta, dtheta]).astype(float)
            if self._substeps is None:
                self._substeps = self.plant.default_substeps(self._x[:nv], self.dt)
        else:
            self._period(self._x, tau_held)
            x = self._x
            for pos, vel, meas in ((slice(0, nv), slice(nv, 2 * nv), q),
                                   (slice(2 * nv, 3 * nv), slice(3 * nv, None), theta)):
                e = np.asarray(meas, float) - x[pos]
                x[pos] += self.alpha * e
                x[vel] += (self.beta / self.dt) * e
        return self._split(self._x)

    def predict(self, torques) -> tuple[np.ndarray, ...]:
        """The estimate predicted from the last update through one period per torque of ``torques``
        (the torques held since the last measured sample: a delayed measurement); the observer's state
        stays at the measured sample."""
        assert self._x is not None, "ModelObserver.predict follows an update"
        x = self._x.copy()
        for tau in torques:
            self._period(x, tau)
        return self._split(x)

    def _period(self, x, tau) -> None:
        """``x`` (the model's state, in place) one period on under ``tau`` held."""
        if not self.plant.advance(x, tau, self.dt, self._substeps):
            raise NumericalError("the observer's prediction is not finite (the measurements left the model)")

    def _split(self, x) -> tuple[np.ndarray, ...]:
        nv = self.plant.nv
        return x[:nv].copy(), x[nv:2 * nv].copy(), x[2 * nv:3 * nv].copy(), x[3 * nv:].copy()
