"""Planning and closed-loop experiments of a :class:`~daejnea.study.scenario.Scenario`.

* :func:`plan_scenario`: the DA-EJNEA plan of the scenario's object motion (:mod:`daejnea.planning.planner`),
  with the limits checked.
* :func:`run_experiment`: the plan, then each controller tracking it in closed loop at ``1/dt`` with a
  zero-order hold on the elastic closed-chain plant (:mod:`daejnea.sim.plant`):

  - ``fl``: feedback linearization on the DA-EJNEA (:class:`~daejnea.control.fl.FeedbackLinearization`);
  - ``ct``: computed torque on the rigid model (:class:`~daejnea.control.ct.ComputedTorque`).

  Both start at rest at ``q0`` with the springs holding the robot and the object statically with
  the plan's hand wrenches ``F(0)``, its squeeze included (the paper's plan starts with a non-zero
  acceleration, so there is a transient). The controllers may
  use a model whose dynamic parameters are off by ``model_error``
  (:func:`~daejnea.control.model_error.perturbed_robot`).
* :func:`write_outputs` and :func:`load_runs`: the files of ``daejnea simulate`` (plots, metrics JSON,
  runs npz, HTML replay), each with the provenance of the robot and the scenario.
"""

from __future__ import annotations

import functools
import json
import logging
import time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from daejnea.config.provenance import PROVENANCE_KEY, check_urdf, provenance_array, read_provenance
from daejnea.control.ct import ComputedTorque
from daejnea.control.fl import FeedbackLinearization, FLEstimator
from daejnea.control.gains import FLGains, PDGains
from daejnea.core.errors import DaejneaError, ParameterError, SingularConfiguration, UnreachableTrajectory
from daejnea.study.scenario import CONTROLLER_NAMES, Scenario, WaypointMotion
from daejnea.system import ClosedChainSystem

if TYPE_CHECKING:
    from daejnea.planning.planner import Plan, Planner

__all__ = ["LOST_ERROR_M", "LOST_SATURATED", "ControllerRun", "ExperimentResult", "PlanResult", "SavedRuns",
           "format_table", "internal_forces", "is_lost", "load_runs",
           "plan_scenario", "plan_summary", "run_experiment", "write_outputs"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The plan of a scenario: ``plan`` (:class:`~daejnea.planning.planner.Plan`), ``system``
    (:class:`~daejnea.planning.planner.Planner`), ``violations`` of the joint limits
    (:class:`~daejnea.robots.LimitViolation`), ``wall_time`` [s]."""

    scenario: Scenario
    plan: Plan
    system: Planner
    violations: list
    wall_time: float


@dataclass(frozen=True, eq=False)
class ControllerRun:
    """One closed-loop run: the plant's samples, its tracking metrics and the limits it crossed."""

    name: str
    t: np.ndarray
    q: np.ndarray              # (T, nv)
    dq: np.ndarray             # (T, nv)
    theta: np.ndarray          # (T, nv)
    tau: np.ndarray            # (T, nv) motor torque applied [N m]
    F: np.ndarray              # (T, 12) hand wrenches on the object (plant)
    object_pose: np.ndarray    # (T, 4, 4)
    object_V: np.ndarray       # (T, 6) V_o of the plant
    metrics: dict
    wall_time: float
    violations: list = field(default_factory=list)
    # what the robot logs (daejnea.identification.log): measured encoders, commands
    log: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """A plan and the controllers' runs (name -> :class:`ControllerRun`)."""

    planned: PlanResult
    runs: dict = field(default_factory=dict)

    @property
    def scenario(self) -> Scenario:
        return self.planned.scenario

    @property
    def plan(self):
        return self.planned.plan

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario.describe(),
            "duration": self.scenario.task.duration,
            "dt": self.scenario.task.dt,
            "plan": {"wall_time_s": self.planned.wall_time,
                     "limit_violations": [_violation(v) for v in self.planned.violations]},
            "controllers": {name: {**run.metrics, "limit_violations": [_violation(v) for v in run.violations]}
                            for name, run in self.runs.items()},
        }


def _violation(v) -> dict:
    return {"joint": v.joint, "kind": v.kind, "value": v.value, "limit": v.limit, "time": v.time,
            "first_time": v.first_time, "samples": v.samples}


def _reword_unreachable(exc: UnreachableTrajectory | SingularConfiguration, scenario: Scenario, trajectory,
                        system) -> UnreachableTrajectory | SingularConfiguration:
    """Name the waypoint the motion was heading to when the IK lost it, and how far out of reach it is."""
    from daejnea.robots.robot_file import solve_initial_configuration

    motion = scenario.task.motion
    t = getattr(exc, "time", None)
    if not isinstance(motion, WaypointMotion) or t is None or not np.isfinite(t):
        return exc
    k = int(min(np.searchsorted([w.t for w in motion.waypoints], t, side="left"), len(motion.waypoints) - 1))
    w = motion.waypoints[k]
    far = ""
    try:  # the hands at the waypoint itself, each arm as close as its joint limits let it
        a_M_obj, b_M_obj = system.grasp.placements
        solve_initial_configuration(scenario.robot, trajectory.pose(w.t), a_M_obj, b_M_obj,
                                    scenario.robot.q0, restarts=3)
    except UnreachableTrajectory as at_waypoint:
        miss = at_waypoint.miss
        assert miss is not None  # solve_initial_configuration says by how much
        gap = at_waypoint.gap / max(np.linalg.norm(at_waypoint.gap), 1e-300)
        far = (f"; there, hand {at_waypoint.arm!r} misses its grasp by {miss[0]:.3g} m towards ["
               + ", ".join(f"{x:.2f}" for x in gap) + f"] (base axes) and {miss[1]:.3g} rad at best")
    new = type(exc)(f"waypoint {k + 1} (t = {w.t:g} s, xyz {list(w.xyz)} m, rpy {list(w.rpy)} rad) is out of the "
                    f"robot's reach{far}; on the way to it, {exc}")
    new.__dict__.update(exc.__dict__)
    new.waypoint = k
    return new


def plan_scenario(scenario: Scenario, *, progress: bool | None = None) -> PlanResult:
    """The DA-EJNEA plan of the scenario's task, and the joint limits it crosses."""
    from daejnea.planning.planner import Planner

    robot, task = scenario.robot, scenario.task
    t0 = time.perf_counter()
    system = Planner(robot, squeeze=task.squeeze, ik_method=task.ik)
    trajectory = task.motion.trajectory(system.initial_object_pose())
    try:
        plan = system.plan(trajectory, task.times, progress=progress)
    except (UnreachableTrajectory, SingularConfiguration) as exc:
        raise _reword_unreachable(exc, scenario, trajectory, system) from None
    plan = replace(plan, provenance=scenario.describe())
    wall = time.perf_counter() - t0
    violations = robot.limits.check(plan.t, plan.q[:, 0], plan.q[:, 1], plan.tau)
    assert plan.closure_residual is not None  # Planner.plan records it
    log.info("plan: %d samples in %.2f s (worst closure residual %.1e)", plan.n_samples, wall,
             np.max(plan.closure_residual))
    return PlanResult(scenario, plan, system, violations, wall)


def internal_forces(object_pose, F, grasp) -> np.ndarray:
    """The internal force [N] at each sample: the squeeze ``s = (f_a - f_b) . u / 2`` (> 0 presses the
    hands together), with ``u`` the unit vector from hand a's grasp point to hand b's
    (:func:`~daejnea.dynamics.object.squeeze_force`; eq. (49)'s ``s`` for the Moore-Penrose distribution).

    object_pose: (T, 4, 4); F: (T, 12) hand wrenches ON the object (base axes, at the hands). This is
    the one definition of "internal force" of the plan summary, the runs' metrics and the sweeps.
    """
    r = np.einsum("tij,kj->tki", object_pose[:, :3, :3], grasp.lever_arms_in_object)
    u = r[:, 0] - r[:, 1]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return 0.5 * np.einsum("ti,ti->t", F[:, :3] - F[:, 6:9], u)


def plan_summary(plan, grasp) -> dict:
    """Peak motor torque per joint [N m], peak internal force [N] (:func:`internal_forces`), worst
    closure residual [m, rad]."""
    peak_tau = np.max(np.abs(plan.tau), axis=0)
    return {
        "samples": plan.n_samples,
        "duration": float(plan.t[-1] - plan.t[0]),
        "peak_motor_torque": {str(n): float(v) for n, v in zip(plan.joint_names, peak_tau, strict=True)},
        "peak_internal_force": float(np.max(np.abs(internal_forces(plan.object_pose, plan.F[:, 0], grasp)))),
        "worst_closure_residual": (float(np.max(plan.closure_residual))
                                   if plan.closure_residual is not None else float("nan")),
    }


def _metrics(run_q, run_pose, run_V, run_tau, run_F, plan, n, grasp) -> dict:
    """Tracking metrics over the first ``n`` samples (all of them unless the loop diverged)."""
    ep = run_pose[:, :3, 3] - plan.object_pose[:n, :3, 3]
    ev = run_V - plan.object_V[:n, 0]
    # |log3(R_d^T R)| = atan2(sin, cos) of the rotation between them (accurate at small angles)
    E = np.einsum("tji,tjk->tik", plan.object_pose[:n, :3, :3], run_pose[:, :3, :3])
    sin = 0.5 * np.linalg.norm(np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0],
                                         E[:, 1, 0] - E[:, 0, 1]], axis=1), axis=1)
    eo = np.arctan2(sin, 0.5 * (np.trace(E, axis1=1, axis2=2) - 1.0))
    sq = internal_forces(run_pose, run_F, grasp)
    planned = internal_forces(plan.object_pose[:1], plan.F[:1, 0], grasp)[0]
    return {
        "object_position_error_max_m": float(np.linalg.norm(ep, axis=1).max()),
        "object_position_error_rms_m": float(np.sqrt(np.mean(np.sum(ep**2, axis=1)))),
        "object_velocity_error_max_m_s": float(np.linalg.norm(ev[:, :3], axis=1).max()),
        "object_orientation_error_max_rad": float(eo.max()),
        "joint_error_max_rad": float(np.abs(run_q - plan.q[:n, 0]).max()),
        "motor_torque_peak_Nm": float(np.abs(run_tau).max()),
        "internal_force_peak_N": float(np.abs(sq).max()),
        # the plant starts holding the plan's F(0) (see run_experiment): what it misses of its squeeze
        "internal_force_error_initial_N": float(abs(sq[0] - planned)),
        "object_position_error_final_m": float(np.linalg.norm(ep[-1])),
        # the second half of the run: after the transient of starting at rest
        "object_position_error_late_max_m": float(np.linalg.norm(ep[n // 2:], axis=1).max()),
    }


#: A run is lost when its loop diverged, when its object position error over the second half of the run
#: exceeds this [m], or when more than :data:`LOST_SATURATED` of its torque samples are at the limit.
LOST_ERROR_M = 0.05
#: The fraction of a run's torque samples at the limit above which it is lost (see :data:`LOST_ERROR_M`).
LOST_SATURATED = 0.05


def is_lost(metrics: dict) -> bool:
    """Whether the run of these metrics is lost (see :data:`LOST_ERROR_M`): diverged, late error above
    5 cm, or more than 5% of its torques saturated. Missing or non-numeric metrics count as lost."""
    try:
        late = float(metrics["object_position_error_late_max_m"])
        saturated = float(metrics.get("saturated_fraction") or 0.0)
    except (KeyError, TypeError, ValueError):
        return True
    diverged = metrics.get("diverged_at_s")
    return bool(diverged not in (None, "", "None") or not late <= LOST_ERROR_M or saturated > LOST_SATURATED)


def run_experiment(scenario: Scenario, *, progress: bool | None = None, model=None) -> ExperimentResult:
    """Plan the scenario's object motion, then run each of its controllers on the elastic closed chain.

    model: the controllers' own :class:`~daejnea.robots.DualArm` (e.g. an identified one; the same
    kinematics as the scenario's robot, which stays the plant); default: the scenario's robot, off by
    its ``model_error`` and ``model_spread``."""
    from daejnea.sim.plant import ElasticPlant
    from daejnea.sim.sensing import ModelObserver, SensedController

    planned = plan_scenario(scenario, progress=progress)
    plan, system = planned.plan, planned.system
    trajectory = scenario.task.motion.trajectory(system.initial_object_pose())
    robot, control, sensing = scenario.robot, scenario.control, scenario.sensing
    grasp = system.grasp
    if model is not None and list(model.joint_names) != list(robot.joint_names):
        raise ParameterError(f"run_experiment: the model's joints {list(model.joint_names)} are not the robot's "
                             f"{list(robot.joint_names)}")
    model_robot = control.model(robot) if model is None else model
    # the controllers' closed chain (their model, the plan's grasp and gravity) and the plant's
    own_chain = system.system if model_robot is robot else ClosedChainSystem.of(model_robot, grasp,
                                                                                  gravity=system.gravity)
    chain = FLEstimator(own_chain)
    plant = ElasticPlant(system.system, dissipation=scenario.dissipation)
    q0 = robot.q0.copy()
    # at rest, the springs deflected to hold the chain and the object with the plan's hand wrenches F(0)
    # (its squeeze included; an object accelerating at t = 0 keeps only what balances it at rest)
    _, theta0 = plant.static_torque(q0, hand_wrenches=plan.F[0, 0])
    nv = robot.nv
    def robust():
        from daejnea.control.robust import RobustTracking
        from daejnea.planning.planner import Planner

        # its feedforward: the DA-EJNEA plan of the same motion with the controller's own model
        own = plan if model_robot is robot else Planner(
            own_chain, squeeze=scenario.task.squeeze, ik_method=scenario.task.ik).plan(
            trajectory, scenario.task.times, progress=False)
        return RobustTracking(own_chain, own, scenario.task.dt, control.robust,
                              friction_velocity=control.compensation)

    controllers = {
        "fl": lambda: FeedbackLinearization(chain, plan, FLGains.from_poles(control.fl_poles, nv),
                                            hold_compensation=control.hold_compensation,
                                            friction_velocity=control.compensation),
        "ct": lambda: ComputedTorque(chain, plan, PDGains.from_poles(control.ct_poles, nv),
                                     friction_velocity=control.compensation),
        "robust": robust,
    }
    result = ExperimentResult(planned, {})

    @functools.cache
    def twin():  # the MuJoCo twin of the same plant, built once for every controller
        from daejnea.sim.twins.mujoco_twin import MujocoTwin

        return MujocoTwin(plant)

    for name in control.controllers:
        ctrl = controllers[name]()
        if sensing.active or control.observer:  # every controller sees the same noise (the same seed)
            observer = None if not control.observer else ModelObserver(
                ElasticPlant(own_chain), dt=scenario.task.dt,
                bandwidth=control.observer)
            ctrl = SensedController(ctrl, sensing, nv=nv, dt=scenario.task.dt, effort=robot.limits.effort,
                                    observer=observer)
        t0 = time.perf_counter()
        engine = plant if scenario.engine == "own" else twin()
        options = {"object_state": True} if scenario.engine == "mujoco" else {}
        sim = engine.simulate(q0, np.zeros(nv), theta0, np.zeros(nv), duration=scenario.task.duration,
                              dt=scenario.task.dt, controller=ctrl,
                              progress=f"simulate {name}" if progress is not False else False,
                              stop_on_divergence=True, **options)
        wall = time.perf_counter() - t0
        V = sim.object_V
        n = sim.t.size
        metrics = _metrics(sim.q, sim.object_pose, V, sim.tau, sim.F, plan, n, grasp)
        metrics["wall_time_s"] = wall
        metrics["diverged_at_s"] = sim.diverged_at
        metrics["saturated_fraction"] = (ctrl.saturated / max(1, n * nv)) if isinstance(ctrl, SensedController) else 0.0
        if sim.diverged_at is not None:
            log.info("%s: the closed loop diverged at t = %.3f s (metrics up to then)", name, sim.diverged_at)
        violations = robot.limits.check(sim.t, sim.q, sim.dq, sim.tau)
        # a closed chain logs the hand wrenches and the object's motion (the twin with object_state)
        assert sim.F is not None and sim.object_pose is not None and V is not None
        result.runs[name] = ControllerRun(name, sim.t, sim.q, sim.dq, sim.theta, sim.tau, sim.F,
                                          sim.object_pose, V, metrics, wall, violations, _log(ctrl, sim, robot))
    return result


def _log(ctrl, sim, robot) -> dict:
    """The run as its robot logs it: the encoders as measured (the true state without sensing) and the
    commanded torque, one row per control instant (:mod:`daejnea.identification.log`)."""
    from daejnea.identification.log import log_columns
    from daejnea.sim.sensing import SensedController

    if isinstance(ctrl, SensedController) and ctrl.measured:
        t, q, dq, th, dth, tau = (np.array(c) for c in zip(*ctrl.measured, strict=True))
    else:
        n = max(1, sim.t.size - 1)  # the last sample repeats the previous torque: not a command
        t, q, dq, th, dth, tau = (a[:n] for a in (sim.t, sim.q, sim.dq, sim.theta, sim.dtheta, sim.tau))
    return log_columns(t, robot.joint_names, q, th, tau, dq, dth)


def format_table(result: ExperimentResult) -> str:
    """The per-controller metrics as a text table."""
    keys = [
        ("object position error max", "object_position_error_max_m", "m"),
        ("object position error rms", "object_position_error_rms_m", "m"),
        ("  ... max over the second half", "object_position_error_late_max_m", "m"),
        ("object velocity error max", "object_velocity_error_max_m_s", "m/s"),
        ("object orientation error max", "object_orientation_error_max_rad", "rad"),
        ("joint error max", "joint_error_max_rad", "rad"),
        ("motor torque peak", "motor_torque_peak_Nm", "N m"),
        ("internal force peak", "internal_force_peak_N", "N"),
        ("wall time", "wall_time_s", "s"),
    ]
    names = list(result.runs)
    lines = [f"{'metric':<32}" + "".join(f"{n:>14}" for n in names) + "  unit"]
    if any(result.runs[n].metrics.get("saturated_fraction") for n in names):
        keys.insert(-1, ("torques at the limit (fraction)", "saturated_fraction", ""))
    for label, key, unit in keys:
        lines.append(f"{label:<32}" + "".join(f"{result.runs[n].metrics[key]:14.3e}" for n in names)
                     + f"  {unit}")
    lines.append(f"{'diverged at':<32}" + "".join(
        f"{'no':>14}" if result.runs[n].metrics["diverged_at_s"] is None
        else f"{result.runs[n].metrics['diverged_at_s']:>12.3f} s" for n in names)
        + "  (metrics up to then)" * any(result.runs[n].metrics["diverged_at_s"] is not None for n in names))
    if "fl" in result.runs and "ct" in result.runs:
        ratio = (result.runs["ct"].metrics["object_position_error_max_m"]
                 / result.runs["fl"].metrics["object_position_error_max_m"])
        lines.append(f"computed torque / feedback linearization, max object position error: {ratio:.3g}")
    return "\n".join(lines)


def write_outputs(result: ExperimentResult, out_dir, *, json_path=None, html_path=None, plots=None) -> dict:
    """PNG plots (figs 8-10), JSON metrics, run npz and the HTML replay; returns the paths.

    ``plots``: a :class:`~daejnea.viz.background.BackgroundPlots` to draw the figures in while this process writes
    the rest (default: drawn here first)."""
    from daejnea.viz import Run, replay_html
    from daejnea.viz.background import BackgroundPlots
    from daejnea.viz.plots import plot_object_tracking, plot_pose_errors

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = result.plan
    robot = result.scenario.robot
    record = result.scenario.describe()
    paths: dict[str, str | list[str]] = {}
    z_d, dz_d = plan.object_pose[:, 2, 3], plan.object_V[:, 0, 2]
    runs = {CONTROLLER_NAMES[n]: (r.object_pose[:, 2, 3], r.object_V[:, 2]) for n, r in result.runs.items()}
    plots = BackgroundPlots(process=False) if plots is None else plots
    figures = [plots.submit(plot_object_tracking, out / "simulate", plan.t, (z_d, dz_d), runs),
               plots.submit(plot_pose_errors, out / "simulate", plan.object_pose,
                            {n: r.object_pose for n, r in result.runs.items()}, plan.t)]
    json_path = Path(json_path) if json_path else out / "results.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result.to_json(), indent=2))
    paths["json"] = str(json_path)
    npz = out / "runs.npz"
    arrays = {"t": plan.t, "desired_q": plan.q[:, 0], "desired_object_pose": plan.object_pose,
              "desired_object_V": plan.object_V[:, 0], "payload_size": np.asarray(robot.payload.size, float),
              "controllers": np.array(list(result.runs)), PROVENANCE_KEY: provenance_array(record)}
    for n, r in result.runs.items():
        for key in ("q", "dq", "theta", "tau", "F", "object_pose", "object_V"):
            arrays[f"{n}_{key}"] = getattr(r, key)
        arrays.update({f"{n}_log_{c}": v for c, v in r.log.items()})
    np.savez(npz, **arrays)
    paths["npz"] = str(npz)
    html = Path(html_path) if html_path else out / "replay.html"
    html.parent.mkdir(parents=True, exist_ok=True)
    model, visuals = robot.viewer_models()
    replay_html(html, model, visuals, [Run(n, r.t, r.q, r.object_pose) for n, r in result.runs.items()],
                desired_object_pose=plan.object_pose, desired_t=plan.t, payload_size=robot.payload.size,
                payload_com=robot.payload.com)
    paths["html"] = str(html)
    paths["plots"] = [str(p) for job in figures for p in job.result()]
    for k, v in paths.items():
        log.info("wrote %s: %s", k, v)
    return paths


@dataclass(frozen=True, eq=False)
class SavedRuns:
    """A ``runs.npz`` read back: the ``provenance`` record, the runs (:class:`~daejnea.viz.Run`; a
    diverged run is shorter than the plan), the desired object poses at the plan's times
    ``desired_t``, the payload's box size and centre of mass."""

    provenance: dict
    runs: list
    desired_object_pose: np.ndarray
    desired_t: np.ndarray
    payload_size: np.ndarray
    payload_com: np.ndarray


def load_runs(path, *, allow_changed_urdf: bool = False) -> SavedRuns:
    """Read ``runs.npz`` written by :func:`write_outputs`; raise if the URDF changed since (see
    :func:`~daejnea.config.provenance.check_urdf`)."""
    from daejnea.viz import Run

    path = Path(path)
    where = f"run file {str(path)!r}"
    if not path.is_file():
        raise DaejneaError(f"{where} not found (write one with `daejnea simulate`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["controllers"]] if "controllers" in z.files else []
            need = ["t", "controllers", "desired_object_pose", "payload_size", PROVENANCE_KEY]
            need += [f"{n}_{k}" for n in names for k in ("q", "object_pose")]
            missing = [k for k in need if k not in z.files]
            if missing:
                raise DaejneaError(f"{where} lacks arrays {missing}; is it a `daejnea simulate` runs.npz?")
            record = read_provenance(z, where)
            assert record is not None  # PROVENANCE_KEY is among the arrays checked above
            t = z["t"]
            runs = [Run(n, t[:len(z[f"{n}_q"])], z[f"{n}_q"], z[f"{n}_object_pose"]) for n in names]
            saved = SavedRuns(record, runs, z["desired_object_pose"], t, z["payload_size"],
                              np.array(record["robot"].get("payload_com", (0.0, 0.0, 0.0)), float))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise DaejneaError(f"{where} is not a `daejnea simulate` runs.npz ({exc})") from None
    check_urdf(saved.provenance["robot"], where, allow_changed=allow_changed_urdf)
    return saved
