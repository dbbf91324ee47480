"""Planning and closed-loop experiments of a :class:`~daejnea.study.scenario.Scenario`.

* :func:`plan_scenario`: the DA-EJNEA plan of the scenario's object motion (:mod:`daejnea.planning.planner`),
  with the limits checked.
* :func:`run_experiment`: the plan, then each controller tracking it in closed loop at ``1/dt`` with a
  zero-order hold on the elastic closed-chain plant (:mod:`daejnea.sim.plant`), each run one compiled call
  when every part of it is compiled (:func:`daejnea.sim.loop.compiled_parts`; the Python loop otherwise, and
  with ``DAEJNEA_LOOP=python``):

  - ``fl``: feedback linearization on the DA-EJNEA (:class:`~daejnea.control.fl.FeedbackLinearization`);
  - ``ct``: computed torque on the rigid model (:class:`~daejnea.control.ct.ComputedTorque`).

  Both start at rest at ``q0`` with the springs holding the robot and the object statically with
  the plan's hand wrenches ``F(0)``, its squeeze included (the paper's plan starts with a non-zero
  acceleration, so there is a transient); on the MuJoCo contact plant (a grasp held by friction) they
  start in the plan's state instead (:func:`~daejnea.sim.twins.mujoco_twin.plan_start`). The controllers may
  use a model whose dynamic parameters are off by ``model_error``
  (:func:`~daejnea.control.model_error.perturbed_robot`).

Its metrics are those of :mod:`daejnea.study.metrics`; :mod:`daejnea.study.outputs` prints and writes
them.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from daejnea.control.ct import ComputedTorque
from daejnea.control.fl import FeedbackLinearization
from daejnea.control.gains import FLGains, PDGains
from daejnea.core.errors import ParameterError, SingularConfiguration, UnreachableTrajectory
from daejnea.study.metrics import grasp_metrics, push_metrics, run_limit_violations, tracking_metrics
from daejnea.study.scenario import Scenario
from daejnea.study.task import WaypointMotion

if TYPE_CHECKING:
    from daejnea.planning.planner import Plan, Planner

__all__ = ["ControllerRun", "ExperimentResult", "PlanResult", "plan_scenario", "run_experiment"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The plan of a scenario: ``scenario`` (with its task retimed if its timing asked for it), ``plan``
    (:class:`~daejnea.planning.planner.Plan`), ``system`` (:class:`~daejnea.planning.planner.Planner`),
    ``violations`` of the joint limits (:class:`~daejnea.robots.LimitViolation`; empty unless they were
    allowed), ``wall_time`` [s], ``given_duration`` [s] the task's duration before its time scaling and
    ``plans`` how many the time scaling ran."""

    scenario: Scenario
    plan: Plan
    system: Planner
    violations: list
    wall_time: float
    given_duration: float = float("nan")
    plans: int = 1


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
    loop_cpu: float = float("nan")  # CPU time [s] of the calling thread in the closed loop (daejnea bench)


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
        a_M_obj, b_M_obj = system.system.grasp.placements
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


def plan_scenario(scenario: Scenario, *, progress: bool | None = None, allow_violations: bool = False,
                  ignore: frozenset = frozenset()) -> PlanResult:
    """The DA-EJNEA plan of the scenario's task, timed by its ``timing`` (:mod:`daejnea.planning.time_scaling`),
    within the robot's joint limits: a plan that crosses one (position, velocity, effort, torque rate) is
    refused, :class:`~daejnea.core.errors.LimitsExceeded` naming the joint, the limit, where and by how much,
    unless ``allow_violations`` (then its violations are reported). ``ignore``: ``(joint, kind)`` pairs not
    checked (e.g. a limit crossed holding the object at rest, which no motion is to blame for)."""
    from daejnea.planning.planner import Planner
    from daejnea.planning.time_scaling import refusal, retime

    robot, task = scenario.robot, scenario.task
    t0 = time.perf_counter()
    chain = robot.closed_chain()
    built: dict[int, tuple] = {}

    def plan_of(n: int):
        t = task if n == task.periods else task.retimed(n)
        system = Planner(chain, squeeze=t.squeeze, ik_method=t.ik, joint_limits=robot.limits, **t.ik_options)
        trajectory = t.motion.trajectory(system.initial_object_pose())
        try:
            plan = system.plan(trajectory, t.times, progress=progress)
        except (UnreachableTrajectory, SingularConfiguration) as exc:
            raise _reword_unreachable(exc, replace(scenario, task=t), trajectory, system) from None
        built[n] = (t, system)
        return plan

    timed = retime(plan_of, robot.limits, task.periods, task.timing, ignore=ignore,
                   margin=task.limit_margin)
    new_task, system = built[timed.periods]
    scenario = replace(scenario, task=new_task)
    plan = replace(timed.plan, provenance=scenario.describe())
    wall = time.perf_counter() - t0
    if timed.violations and not allow_violations:
        raise refusal(timed.violations, new_task.duration, task.duration, task.timing,
                      "allow_violations=True (--allow-limit-violations) plans it anyway, with warnings")
    assert plan.closure_residual is not None  # Planner.plan records it
    log.info("plan: %d samples in %.2f s (worst closure residual %.1e)", plan.n_samples, wall,
             np.max(plan.closure_residual))
    if new_task.duration != task.duration:
        log.info("plan: timing %r: duration %.4g s -> %.4g s (%d plans)", task.timing, task.duration,
                 new_task.duration, timed.tried)
    return PlanResult(scenario, plan, system, timed.violations, wall, task.duration, timed.tried)


def run_experiment(scenario: Scenario, *, progress: bool | None = None, model=None,
                   allow_violations: bool = False, planned: PlanResult | None = None) -> ExperimentResult:
    """Plan the scenario's object motion (:func:`plan_scenario`, refused if it crosses a joint limit unless
    ``allow_violations``; or ``planned``, that plan if made already: a sweep's runs of one robot and task
    share it), then run each of its controllers on the elastic closed chain.

    model: the controllers' own :class:`~daejnea.robots.DualArm` (e.g. an identified one; the same
    kinematics as the scenario's robot, which stays the plant); default: the scenario's robot, off by
    its ``model_error`` and ``model_spread``."""
    from daejnea.sim.plant import ElasticPlant
    from daejnea.sim.sensing import ModelObserver, SensedController

    if planned is None:
        planned = plan_scenario(scenario, progress=progress, allow_violations=allow_violations)
    scenario = planned.scenario  # its task retimed by the time scaling, if it was
    plan, system = planned.plan, planned.system
    robot, control, sensing = scenario.robot, scenario.control, scenario.sensing
    grasp = system.system.grasp
    if model is not None and list(model.joint_names) != list(robot.joint_names):
        raise ParameterError(f"run_experiment: the model's joints {list(model.joint_names)} are not the robot's "
                             f"{list(robot.joint_names)}")
    model_robot = control.model(robot) if model is None else model
    # the controllers' closed chain (their model, the plan's grasp and gravity) and the plant's
    own_chain = system.system if model_robot is robot else model_robot.closed_chain(grasp,
                                                                                      gravity=system.system.gravity)
    plant = ElasticPlant(system.system, dissipation=scenario.plant_dissipation)
    q0 = robot.q0.copy()
    # at rest, the springs deflected to hold the chain and the object with the plan's hand wrenches F(0)
    # (its squeeze included; an object accelerating at t = 0 keeps only what balances it at rest)
    tau0, theta0 = plant.static_torque(q0, hand_wrenches=plan.F[0, 0])
    nv = robot.nv
    dtheta0 = np.zeros(nv)
    if scenario.engine == "mujoco" and grasp.contact.held_by_friction:  # the contact plant: the plan's start
        from daejnea.sim.twins.mujoco_twin import plan_start

        tau0, theta0, dtheta0 = plan_start(plan)
    @functools.cache
    def own_plan():  # the feedforward of robust and passivity: the DA-EJNEA plan with the controllers' model
        from daejnea.planning.planner import Planner

        if model_robot is robot:
            return plan
        own = Planner(own_chain, squeeze=scenario.task.squeeze, ik_method=scenario.task.ik, joint_limits=robot.limits,
                      **scenario.task.ik_options)
        if own.same_kinematics(system):  # a model error changes the dynamics only: the plan's IK levels reused
            return own.replan(plan, system)
        trajectory = scenario.task.motion.trajectory(system.initial_object_pose())
        return own.plan(trajectory, scenario.task.times, progress=False)

    def robust():
        from daejnea.control.robust import RobustTracking, sensed_gains

        gains = control.robust  # on wrist sensors, its defaults are WRIST_SENSED's
        if sensing.wrist_sensor is not None:
            gains = sensed_gains(gains, own_chain)
        return RobustTracking(own_chain, own_plan(), scenario.task.dt, gains, held_torque=tau0,
                              friction_velocity=control.compensation,
                              wrench_sensor=sensing.wrist_sensor is not None and gains.force_weight > 0
                              and gains.force_integral > 0)

    def passivity():
        from daejnea.control.passivity import PassivityControl

        return PassivityControl(own_chain, own_plan(), scenario.task.dt, control.passivity)

    controllers = {
        "fl": lambda: FeedbackLinearization(own_chain, plan, FLGains.from_poles(control.fl_poles, nv),
                                            hold_compensation=control.hold_compensation,
                                            friction_velocity=control.compensation),
        "ct": lambda: ComputedTorque(own_chain, plan, PDGains.from_poles(control.ct_poles, nv),
                                     friction_velocity=control.compensation),
        "robust": robust,
        "passivity": passivity,
    }
    push = scenario.task.push
    if push is not None and scenario.engine != "own":
        raise ParameterError(f"[task.push] needs the own plant; the {scenario.engine!r} engine takes no push")
    result = ExperimentResult(planned, {})

    @functools.cache
    def twin():  # the MuJoCo twin of the same plant, built once for every controller
        from daejnea.sim.twins.mujoco_twin import MujocoTwin

        return MujocoTwin(plant)

    rate_limited = bool(np.isfinite(robot.limits.torque_rate).any())  # the drives' slew limit, by default
    for name in control.controllers:
        ctrl = controllers[name]()
        if sensing.active or control.observer or rate_limited:  # every controller sees the same noise (seed)
            observer = None if not control.observer else ModelObserver(
                ElasticPlant(own_chain), dt=scenario.task.dt,
                bandwidth=control.observer)
            # the torque rate limited from the holding torque the run starts with
            ctrl = SensedController(ctrl, sensing, nv=nv, dt=scenario.task.dt, effort=robot.limits.effort,
                                    observer=observer, torque_rate=robot.limits.torque_rate, initial_torque=tau0)
        t0, c0 = time.perf_counter(), time.thread_time()
        engine = plant if scenario.engine == "own" else twin()
        options: dict = {"object_state": True} if scenario.engine == "mujoco" else {"push": push}
        sim = engine.simulate(q0, np.zeros(nv), theta0, dtheta0, duration=scenario.task.duration,
                              dt=scenario.task.dt, controller=ctrl,
                              progress=f"simulate {name}" if progress is not False else False,
                              stop_on_divergence=True, **options)
        wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
        V = sim.object_V
        n = sim.t.size
        metrics = tracking_metrics(sim.q, sim.object_pose, V, sim.tau, sim.F, plan, n, grasp)
        if push is not None:
            metrics.update(push_metrics(sim.t, sim.object_pose, plan, push))
        metrics["wall_time_s"] = wall
        metrics["diverged_at_s"] = sim.diverged_at
        metrics["saturated_fraction"] = (ctrl.saturated / max(1, n * nv)) if isinstance(ctrl, SensedController) else 0.0
        metrics.update(grasp_metrics(system.system, sim.q, sim.object_pose))  # slip and drop (a friction grasp)
        if sim.diverged_at is not None:
            log.info("%s: the closed loop diverged at t = %.3f s (metrics up to then)", name, sim.diverged_at)
        violations = run_limit_violations(robot.limits, sim.t, sim.q, sim.dq, sim.tau, held=tau0)
        # a closed chain logs the hand wrenches and the object's motion (the twin with object_state)
        assert sim.F is not None and sim.object_pose is not None and V is not None
        result.runs[name] = ControllerRun(name, sim.t, sim.q, sim.dq, sim.theta, sim.tau, sim.F,
                                          sim.object_pose, V, metrics, wall, violations, _log(ctrl, sim, robot),
                                          cpu)
    return result


def _log(ctrl, sim, robot) -> dict:
    """The run as its robot logs it: the encoders as measured (the true state without sensing) and the
    commanded torque, one row per control instant (:mod:`daejnea.identification.log`)."""
    from daejnea.identification.log import log_columns
    from daejnea.sim.sensing import SensedController

    measured = ctrl.measured_arrays() if isinstance(ctrl, SensedController) else None
    if measured is not None:
        t, q, dq, th, dth, tau = measured
    else:
        n = max(1, sim.t.size - 1)  # the last sample repeats the previous torque: not a command
        t, q, dq, th, dth, tau = (a[:n] for a in (sim.t, sim.q, sim.dq, sim.theta, sim.dtheta, sim.tau))
    return log_columns(t, robot.joint_names, q, th, tau, dq, dth)

