"""The ``daejnea`` command line.

Each subcommand is one :class:`Command`: a function that adds its arguments to its parser and a
function that runs it and returns the exit code. Add a subcommand by writing those two functions
and appending a ``Command`` to :data:`COMMANDS`.

Every :class:`~daejnea.core.errors.DaejneaError` becomes one line ``daejnea: error: <message>`` on
stderr and exit code 2, without a traceback; so does a usage error (unknown option or value).
``plan`` and ``simulate`` print every joint limit the motion crosses; with ``--strict`` a crossed
limit makes the exit code 1. The library's log messages (``logging``) are shown: INFO on stdout
with the command's output, warnings on stderr.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from daejnea.core.errors import DaejneaError

__all__ = ["COMMANDS", "Command", "build_parser", "main"]


class Command(NamedTuple):
    """One subcommand: ``configure(parser)`` adds its arguments; ``run(args) -> exit code``."""

    name: str
    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


# ---- shared arguments -------------------------------------------------------------------------

_ROBOT_HELP = "the paper's dual arm (default), Rethink Baxter, or a robot file (TOML)"


def _add_robot(parser: argparse.ArgumentParser, default: str | None = "paper") -> None:
    parser.add_argument("--robot", default=default, metavar="paper|baxter|FILE.toml", help=_ROBOT_HELP)


def _fmt_vec(v, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x: .{digits}f}" for x in np.asarray(v, dtype=float).ravel()) + "]"


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _poles(text: str) -> tuple:
    try:
        return tuple(complex(p.replace("i", "j")) if ("j" in p or "i" in p) else float(p)
                     for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated poles like -20,-20,-20,-20, got {text!r}") \
            from None


# ---- daejnea info -------------------------------------------------------------------------------


def _configure_info(parser: argparse.ArgumentParser) -> None:
    _add_robot(parser)


def _limit_text(lo: float, hi: float) -> str:
    return "none" if not np.isfinite(lo) and not np.isfinite(hi) else f"[{lo:.4g}, {hi:.4g}]"


def _run_info(args: argparse.Namespace) -> int:
    import pinocchio as pin

    from daejnea.robots import load_robot

    arm = load_robot(args.robot, visuals=False)
    model = arm.model
    lim = arm.limits
    out = []
    source = f" ({arm.robot_file})" if arm.robot_file else ""
    out.append(f"robot {arm.name!r}{source}")
    out.append(f"  URDF {arm.source.path} (sha256 {arm.source.sha256[:16]}...)")
    fa, fb = arm.ee_frames
    out.append(f"  nq = {arm.nq}, nv = {arm.nv}; end-effector frames: a = {fa!r}, b = {fb!r}")
    if arm.locked_joints:
        out.append("  locked joints: " + ", ".join(f"{k} = {v:g}" for k, v in arm.locked_joints.items()))
    out.append("")
    out.append("joints (axis in the joint frame; limits: position [rad or m], velocity, motor effort):")
    out.append(f"  {'#':>3} {'name':<24} {'type':<10} {'pinocchio':<18} {'axis':<26} arm  "
               f"{'position':<20} {'velocity':>9} {'effort':>9}")
    for js in arm.joint_summaries():
        k = js.v_index
        out.append(
            f"  {k:>3} {js.name:<24} {js.kind:<10} {js.pinocchio_type:<18} "
            f"{_fmt_vec(js.axis, 3):<26} {'ab'[js.arm]:<4} {_limit_text(lim.lower[k], lim.upper[k]):<20} "
            f"{lim.velocity[k]:>9.4g} {lim.effort[k]:>9.4g}"
        )
    out.append("")
    out.append("bodies (links merged by fixed joints) [kg]:")
    for j in range(1, model.njoints):
        links = [f.name for f in model.frames if f.parentJoint == j and f.type == pin.FrameType.BODY]
        out.append(f"  {model.names[j]:<24} {model.inertias[j].mass:8.4f}  ({', '.join(links)})")
    fixed_mass = model.inertias[0].mass
    base = f" (fixed base: {fixed_mass:.4f} kg)" if fixed_mass else ""
    out.append(f"  total moving mass: {arm.total_mass:.4f} kg{base}")
    out.append(f"  gravity: {_fmt_vec(arm.gravity, 3)} m/s^2")
    out.append("")
    p = arm.payload
    out.append(f"payload: mass {p.mass:g} kg, box {_fmt_vec(p.size, 3)} m, centre of mass {_fmt_vec(p.com, 3)} m "
               f"(object frame), inertia about the com [kg m^2]:")
    out += [f"  {_fmt_vec(row, 6)}" for row in p.inertia]
    out.append("")
    out.append("elastic joints:")
    out.append(f"  stiffness K [N m/rad]:     {_fmt_vec(arm.elastic.stiffness, 1)}")
    out.append(f"  motor inertia B [kg m^2]:  {_fmt_vec(arm.elastic.motor_inertia, 3)}")
    losses = arm.elastic.losses
    if not losses.active:
        out.append("  losses: none (lossless drives)")
    else:
        from daejnea.config.schema import params

        v = losses.vectors(arm.nv)
        for key, spec in params(losses).items():
            out.append(f"  {key + spec.unit_text + ':':<26} {_fmt_vec(getattr(v, key), 4)}")
    out.append("")
    out.append(f"q0 [rad]: {_fmt_vec(arm.q0, 4)}")
    poses = arm.ee_placements()
    for label, frame, M in zip("ab", arm.ee_frames, poses, strict=True):
        rpy = pin.rpy.matrixToRpy(M.rotation)
        out.append(f"end-effector {label} ({frame}) at q0, base frame:")
        out.append(f"  position [m]:    {_fmt_vec(M.translation, 4)}")
        out.append(f"  rpy [rad]:       {_fmt_vec(rpy, 4)}")
        out += [f"  R row {i}:        {_fmt_vec(row, 4)}" for i, row in enumerate(M.rotation)]
    d = np.linalg.norm(poses[0].translation - poses[1].translation)
    za, zb = poses[0].rotation[:, 2], poses[1].rotation[:, 2]
    out.append(f"distance between the end-effectors at q0: {d:.4f} m (z_a . z_b = {float(za @ zb):.4f})")
    oMo = arm.object_pose()
    out.append(f"object frame at q0: position {_fmt_vec(oMo[:3, 3], 4)} m, rpy "
               f"{_fmt_vec(pin.rpy.matrixToRpy(oMo[:3, :3]), 4)} rad (grasp: {_fmt_vec(arm.a_M_obj[:3, 3], 4)} m "
               f"in hand a)")
    print("\n".join(out))
    return 0


# ---- scenario arguments of plan and simulate ----------------------------------------------------------


def _add_task_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario of `plan` and `simulate`: a file, and options that override it."""
    parser.add_argument("--scenario", default=None, metavar="FILE.toml",
                        help="a scenario file (robot, task, controllers); the options below override it")
    _add_robot(parser, default=None)
    for name in _TASK_OPTIONS:
        _add_option(parser, name)
    parser.add_argument("--strict", action="store_true", help="exit with code 1 if a joint limit is crossed")


#: The scenario options (daejnea.study.scenario.OPTIONS) that plan and simulate take as flags, in the order of
#: their help; then simulate's controller options and its loop options.
_TASK_OPTIONS = ("duration", "dt", "squeeze", "amplitude", "frequency", "ik")
_CONTROL_OPTIONS = ("fl_poles", "ct_poles", "model_error")
_LOOP_OPTIONS = ("encoder_counts", "velocity", "velocity_filter", "delay", "torque_limit", "observer",
                 "model_spread", "seed", "stiffness_scale", "spring_damping", "plant")


def _add_option(parser, name: str) -> None:
    """The flag ``--name`` of the scenario option ``name``: its parser, choices and help from its field."""
    from daejnea.study.scenario import OPTIONS

    option = OPTIONS[name]
    p = option.param
    kw: dict[str, Any] = {"default": None, "help": option.help_text}
    if option.metavar is not None:
        kw["metavar"] = option.metavar
    if option.type is not None:
        kw["type"] = option.type
    elif name in ("fl_poles", "ct_poles"):
        kw["type"] = _poles
    elif p.choices is not None:
        kw["choices"] = p.choices
    elif p.kind == "number":
        kw["type"] = _positive_float if p.minimum == "> 0" else float
    elif p.kind == "integer":
        kw["type"] = int
    parser.add_argument("--" + name.replace("_", "-"), **kw)


def _add_loop_arguments(parser: argparse.ArgumentParser) -> None:
    """The loop as a real robot sees it (simulate; each overrides the scenario file's)."""
    g = parser.add_argument_group("sensing, actuation and plant losses (all off by default)")
    for name in _LOOP_OPTIONS:
        _add_option(g, name)
        if name == "encoder_counts":
            g.add_argument("--noise", type=_floats(2), default=None, metavar="SIGMA_Q,SIGMA_DQ",
                           help="Gaussian noise on positions [rad] and measured velocities [rad/s], link and "
                                "motor side")
        elif name == "torque_limit":
            g.add_argument("--hold", choices=("extrapolated", "plain"), default=None,
                           help="feedback linearization's torque over a period: the law extrapolated to "
                                "mid-period (default) or held as computed")
    g.add_argument("--friction", type=_floats(2), default=None, metavar="VISCOUS,COULOMB",
                   help="plant motor friction [N m s/rad, N m] (Coulomb smoothed by tanh, see daejnea.sim.plant)")


def _floats(n: int):
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}") from None
        if len(values) != n:
            raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {text!r}")
        return values

    return parse


def _loop_options(args: argparse.Namespace, scenario=None) -> dict:
    """``Scenario.with_options`` keywords for the loop options given on the command line (but
    ``--stiffness-scale``: :func:`_scenario_from_args` applies it, once)."""
    out = {}
    for name in _LOOP_OPTIONS:
        if name != "stiffness_scale" and getattr(args, name, None) is not None:
            out[name] = getattr(args, name)
    if getattr(args, "noise", None) is not None:
        out["sigma_q"], out["sigma_dq"] = args.noise
    limit = out.get("torque_limit")
    if limit is not None:
        try:
            out["torque_limit"] = limit if limit == "effort" else float(limit)
        except ValueError:
            raise DaejneaError(f"--torque-limit {limit!r}: expected \"effort\" or a torque [N m]") from None
    if getattr(args, "friction", None) is not None:
        out["viscous"], out["coulomb"] = args.friction
    if getattr(args, "hold", None) is not None:
        out["hold_compensation"] = args.hold == "extrapolated"
    return out


def _scenario_from_args(args: argparse.Namespace, **extra):
    """The scenario of ``--scenario`` (or the default one) with the command-line overrides."""
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    robot = None if args.robot is None else load_robot(args.robot, visuals=False)
    if args.scenario is not None:
        scenario = load_scenario(args.scenario, robot=robot)
    else:
        scenario = Scenario(robot if robot is not None else load_robot("paper", visuals=False))
    options = {k: getattr(args, k) for k in (*_TASK_OPTIONS, "stiffness_scale") if hasattr(args, k)}
    options.update(extra)
    options.update(_loop_options(args, scenario))
    return scenario.with_options(**{k: v for k, v in options.items() if v is not None})


def _report_limits(violations, what: str) -> int:
    """Print the limit report of ``what``; return how many limits were crossed."""
    from daejnea.robots.limits import format_violations

    print("\n".join(format_violations(violations, what)))
    return len(violations)


# ---- daejnea plan -------------------------------------------------------------------------------


def _configure_plan(parser: argparse.ArgumentParser) -> None:
    _add_task_arguments(parser)
    parser.add_argument("--out", required=True, help="output .npz file")


def _run_plan(args: argparse.Namespace) -> int:
    from daejnea.study.experiment import plan_scenario, plan_summary

    scenario = _scenario_from_args(args)
    planned = plan_scenario(scenario)
    plan = planned.plan
    path = plan.save(args.out)
    summary = plan_summary(plan, planned.system.grasp)
    task = scenario.task
    peak = summary["peak_motor_torque"]
    worst = max(peak, key=peak.get)
    print(f"plan: robot {scenario.robot.name}, {summary['samples']} samples over {summary['duration']:.3f} s "
          f"(dt {task.dt:g} s), squeeze {task.squeeze:g} N -> {path}")
    print(f"  peak motor torque {peak[worst]:.3f} N m (joint {worst}); per joint: "
          + ", ".join(f"{v:.2f}" for v in peak.values()))
    print(f"  peak internal force (squeeze) {summary['peak_internal_force']:.3f} N, worst closure residual "
          f"{summary['worst_closure_residual']:.2e} m/rad, wall time {planned.wall_time:.2f} s")
    crossed = _report_limits(planned.violations, "plan")
    return 1 if crossed and args.strict else 0


# ---- daejnea validate ---------------------------------------------------------------------------


def _configure_validate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="daejnea-out/validate", help="folder for plots and validate.npz")
    parser.add_argument("--json", default=None, help="write the max errors as JSON to this file")


def _run_validate(args: argparse.Namespace) -> int:
    from daejnea.sim.validation import format_validation, run_validation

    summary = run_validation(args.out, args.json, progress=True)
    for line in format_validation(summary):
        print(line)
    return 0 if summary["passed"] else 1


# ---- daejnea simulate ---------------------------------------------------------------------------


def _configure_simulate(parser: argparse.ArgumentParser) -> None:
    _add_task_arguments(parser)
    parser.add_argument("--controller", default=None,
                        help="comma-separated: fl (feedback linearization, eqs 56-58), ct (computed torque), robust "
                             "(DA-EJNEA feedforward with LQR feedback and integral action, daejnea.control.robust); "
                             "default fl,ct,robust")
    for name in _CONTROL_OPTIONS:
        _add_option(parser, name)
    _add_loop_arguments(parser)
    parser.add_argument("--out", default="daejnea-out", help="output folder (default ./daejnea-out)")
    parser.add_argument("--json", default=None, help="results JSON (default OUT/results.json)")
    parser.add_argument("--html", default=None, help="meshcat HTML replay (default OUT/replay.html)")
    parser.add_argument("--no-files", action="store_true", help="print the table only")


def _run_simulate(args: argparse.Namespace) -> int:
    from daejnea.study.experiment import format_table, run_experiment, write_outputs
    from daejnea.viz.background import BackgroundPlots

    controllers = None if args.controller is None else tuple(
        c.strip() for c in args.controller.split(",") if c.strip())
    scenario = _scenario_from_args(args, controllers=controllers, fl_poles=args.fl_poles,
                                   ct_poles=args.ct_poles, model_error=args.model_error)
    # the figures' process starts now: matplotlib loads on another core while this one simulates
    plots = None if args.no_files else BackgroundPlots()
    try:
        result = run_experiment(scenario, progress=None)
        print(format_table(result))
        crossed = _report_limits(result.planned.violations, "plan")
        for name, run in result.runs.items():
            crossed += _report_limits(run.violations, f"{name} run")
        if not args.no_files:
            write_outputs(result, args.out, json_path=args.json, html_path=args.html, plots=plots)
    finally:
        if plots is not None:
            plots.close()
    return 1 if crossed and args.strict else 0


# ---- daejnea play -------------------------------------------------------------------------------


def _configure_play(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="runs.npz written by `daejnea simulate`")
    parser.add_argument("--robot", default=None, metavar="paper|baxter|FILE.toml",
                        help="show the runs on this robot (its joints must be the run's) instead of the robot "
                             "recorded in the run file (the default)")
    parser.add_argument("--allow-changed-urdf", action="store_true",
                        help="replay even if the URDF changed since the run was made")
    parser.add_argument("--no-realtime", action="store_true", help="stream as fast as possible")
    parser.add_argument("--open", action="store_true", help="open the viewer in a web browser")
    parser.add_argument("--no-wait", action="store_true",
                        help="stop the viewer once the runs have streamed (default: serve until Ctrl-C, so that "
                             "the viewer's Animations panel can replay them)")


def _run_play(args: argparse.Namespace) -> int:
    from daejnea.config.provenance import replay_model
    from daejnea.study.experiment import load_runs
    from daejnea.viz import close_visualizer, play_live, scene_legend, start_visualizer

    saved = load_runs(args.file, allow_changed_urdf=args.allow_changed_urdf or args.robot is not None)
    if args.robot is not None:
        from daejnea.robots import load_robot

        robot = load_robot(args.robot)
        if list(robot.joint_names) != list(saved.provenance["robot"]["joint_names"]):
            raise DaejneaError(f"--robot {args.robot}: its joints {list(robot.joint_names)} are not those of the "
                               f"run {saved.provenance['robot']['joint_names']}")
        model, visuals = robot.viewer_models()
    else:
        model, visuals = replay_model(saved.provenance["robot"])
    import time

    vis = start_visualizer()
    print(f"daejnea: meshcat viewer at {vis.url()}", flush=True)
    for label, _ in scene_legend([r.name for r in saved.runs]):
        print(f"  {label}", flush=True)
    try:
        play_live(model, visuals, saved.runs, desired_object_pose=saved.desired_object_pose,
                  desired_t=saved.desired_t, payload_size=saved.payload_size, payload_com=saved.payload_com,
                  realtime=not args.no_realtime, open_browser=args.open, vis=vis)
        if not args.no_wait:
            print(f"streamed; serving at {vis.url()} until Ctrl-C (replay from the Animations panel)", flush=True)
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        close_visualizer(vis)
    return 0


# ---- daejnea robot-template ----------------------------------------------------------------------------


def _configure_template(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("urdf", help="the URDF of the dual arm")
    parser.add_argument("--out", default=None, help="write the robot file here (default: print it)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out file")


def _run_template(args: argparse.Namespace) -> int:
    from daejnea.robots.template import robot_template

    text = robot_template(args.urdf, out=args.out)
    if args.out is None:
        print(text)
        return 0
    out = Path(args.out)
    if out.exists() and not args.force:
        raise DaejneaError(f"{out} exists; pass --force to overwrite it")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}: fill in the values marked FILL IN and check those marked GUESS, then try "
          f"`daejnea info --robot {out}`")
    return 0


# ---- daejnea sweep ------------------------------------------------------------------------------


def _configure_sweep(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("spec", help="a sweep file (TOML: the base scenario, draws, seed and the [grid] of axes)")
    parser.add_argument("--out", default="daejnea-out/sweep", help="folder of results.csv, sweep.json and plots")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                        help="an existing Dask scheduler (default: a local cluster, one worker per core)")
    parser.add_argument("--workers", type=int, default=None, help="workers of the local cluster (default: cores)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the runs and an estimated time (the first run, timed here); run nothing else")
    parser.add_argument("--restart", action="store_true", help="replace the table in --out instead of resuming it")


def _run_sweep(args: argparse.Namespace) -> int:
    """Exit 1 (one line) on a :class:`~daejnea.study.sweep.SweepError`: a run that cannot start on a worker
    or be timed, a worker with other versions than this client."""
    import csv
    import time

    from daejnea.study.sweep import SweepError, estimate_seconds, load_sweep, run_sweep, summarize, swept_axes

    spec = load_sweep(args.spec)
    if args.workers is not None and args.workers < 1:
        raise DaejneaError(f"--workers {args.workers}: at least 1")
    axes = ", ".join(f"{k} ({len(v)})" for k, v in spec.grid.items()) or "none"
    print(f"sweep {spec.path}: {spec.n_runs} runs = {spec.draws} draws x grid axes {axes}")
    start = time.perf_counter()
    try:
        if args.dry_run:
            workers = args.workers or (os.cpu_count() or 1)
            per_run, total = estimate_seconds(spec, workers)
            where = f"the scheduler at {args.scheduler}" if args.scheduler else f"{workers} local workers"
            print(f"estimated {per_run:.3g} s per run, {total / 60:.3g} min on {where} (the first run, timed "
                  f"here on one core)")
            return 0
        table = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                          restart=args.restart)
    except SweepError as exc:
        print(f"daejnea: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    with table.open(newline="") as f:
        rows = list(csv.DictReader(f))
    print(f"{len(rows)} runs in {table} ({time.perf_counter() - start:.1f} s)")
    by = ["controller", *swept_axes(spec)]
    err, tau = "object_position_error_late_max_m", "motor_torque_peak_Nm"
    width = max(12, *(len(a) + 2 for a in by))
    print("".join(f"{a:<{width}}" for a in by) + f"{'runs':>6}{'lost':>6}{'diverged':>10}"
          f"{'error median':>14}{'90%':>10}{'max':>10}{'torque median':>15}{'max':>8}")
    for key, s in summarize(rows, by).items():
        print("".join(f"{v:<{width}}" for v in key) + f"{s['runs']:>6}{s['lost']:>6}{s['diverged']:>10}"
              f"{s[err]['median']:14.2e}{s[err]['p90']:10.2e}{s[err]['max']:10.2e}"
              f"{s[tau]['median']:15.0f}{s[tau]['max']:8.0f}")
    print("error: max object position error over the last half of the run [m]; torque: peak motor torque [N m];"
          " both over the runs that did not diverge. lost: diverged, a late error above 5 cm, or more than 5% of"
          " the torques at the limit")
    return 0


# ---- daejnea identify and excite ---------------------------------------------------------------


def _configure_identify(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="the robot's log: npz or CSV (columns t, q_<joint>, theta_<joint>, tau_<joint>), "
                                    "or a runs.npz of `daejnea simulate`")
    parser.add_argument("--robot", required=True, metavar="PRIOR.toml",
                        help="the prior robot file (its joints name the log's columns; kept where the log says "
                             "nothing)")
    parser.add_argument("--out", default=None, metavar="IDENTIFIED.toml", help="write the identified robot file here")
    parser.add_argument("--run", dest="run_name", default=None, help="the run of a runs.npz (default: its only run)")
    parser.add_argument("--cutoff", type=_positive_float, default=20.0, metavar="HZ",
                        help="the derivative filter's cutoff (zero-phase Butterworth; default 20 Hz)")
    parser.add_argument("--no-losses", action="store_true",
                        help="fit K and B only (no spring damping, no motor friction)")
    parser.add_argument("--no-payload", action="store_true", help="leave the payload at the prior's")


def _run_identify(args: argparse.Namespace) -> int:
    from daejnea.identification import identify
    from daejnea.identification.motor import DerivativeFilter
    from daejnea.robots import load_robot

    prior = load_robot(args.robot)
    ident = identify(args.log, prior, run=args.run_name, derivatives=DerivativeFilter(cutoff=args.cutoff),
                     losses=not args.no_losses, payload=not args.no_payload)
    lg = ident.log
    print(f"identify: robot {prior.name}, log {lg.source}" + (f" (run {lg.run})" if lg.run else "")
          + f", {lg.t.size} samples over {lg.duration:.3f} s")
    print("\n".join(ident.table()))
    if args.out is not None:
        path = ident.write(args.out)
        print(f"wrote {path}: try `daejnea info --robot {path}`")
    return 0


def _configure_excite(parser: argparse.ArgumentParser) -> None:
    _add_robot(parser)
    parser.add_argument("--duration", type=_positive_float, default=20.0, help="[s] (default 20)")
    parser.add_argument("--dt", type=_positive_float, default=1e-3, help="[s] (default 0.001)")
    parser.add_argument("--squeeze", type=float, default=5.0, help="planned internal force [N] (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="the waypoints' random draw (default 0)")
    parser.add_argument("--focus", default=None, metavar="IDENTIFIED.toml",
                        help="a second pass: the robot file `identify` wrote; the motion aims at the joints it "
                             "left undetermined (instead of --robot)")
    parser.add_argument("--out", required=True, metavar="EXCITE.toml", help="the scenario file to write")


def _run_excite(args: argparse.Namespace) -> int:
    from daejnea.identification.excite import excitation_scenario, scenario_text, undetermined_joints
    from daejnea.robots import load_robot

    robot = load_robot(args.robot if args.focus is None else args.focus)
    focus = None if args.focus is None else undetermined_joints(robot)
    if focus == []:
        print(f"excite: {args.focus} leaves no joint undetermined: no second pass needed")
        return 0
    if focus:
        print(f"excite: aimed at {', '.join(focus)}")
    points, _, scale = excitation_scenario(robot, duration=args.duration, dt=args.dt, squeeze=args.squeeze,
                                           seed=args.seed, focus=focus)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scenario_text(robot, points, duration=args.duration, dt=args.dt, squeeze=args.squeeze, out=out,
                                 seed=args.seed, scale=scale))
    print(f"wrote {out}: {len(points)} waypoints over {args.duration:g} s within the limits of {robot.name} "
          f"(phase amplitudes x{scale:.3g} or more); run it (`daejnea simulate --scenario {out}`), then "
          f"`daejnea identify` its log")
    return 0


# ---- daejnea bench ------------------------------------------------------------------------------

def _configure_bench(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="fewer repetitions, no robot-loading and cold-start measurements")


def _run_bench(args: argparse.Namespace) -> int:
    from daejnea.bench import run_bench

    for line in run_bench(quick=args.quick).lines():
        print(line)
    return 0


# ---- registry and entry point --------------------------------------------------------------------

COMMANDS: list[Command] = [
    Command("bench", "time the recursion against pinocchio.rnea (ratios measured in the same run)",
            _configure_bench, _run_bench),
    Command("excite", "write a scenario whose motion excites every joint's motor side and the payload, within "
            "the limits", _configure_excite, _run_excite),
    Command("identify", "identify the elastic joints (K, B, damping, friction) and the payload from a log",
            _configure_identify, _run_identify),
    Command("info", "print the robot's joints, limits, masses, payload, elastic parameters and poses at q0",
            _configure_info, _run_info),
    Command("plan", "plan the object's motion with the DA-EJNEA, check the joint limits, write an npz",
            _configure_plan, _run_plan),
    Command("play", "replay a saved run live in meshcat", _configure_play, _run_play),
    Command("robot-template", "write a commented robot file (TOML) to fill in for a URDF",
            _configure_template, _run_template),
    Command("simulate", "the dual-arm experiment: feedback linearization vs computed torque",
            _configure_simulate, _run_simulate),
    Command("validate", "validate the simulator against MuJoCo (Section V.A) and the closed chain; exit 1 if a "
            "comparison exceeds its tolerance", _configure_validate, _run_validate),
    Command("sweep", "a robustness study: a grid and Monte Carlo sweep of closed-loop runs on Dask",
            _configure_sweep, _run_sweep),
]


_NEGATIVE_VALUE = re.compile(r"^-\.?\d")  # -2,-2  -1e-3  -.5


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line, like every other error of the command line.

    A value that starts with a minus sign (``--ct-poles -2,-2``, ``--squeeze -1e-3``) is taken as
    the option's value, not as another option.
    """

    def parse_known_args(self, args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        takes_value = {s for a in self._actions if a.nargs is None and a.option_strings for s in a.option_strings}
        joined, i = [], 0
        while i < len(args):
            if args[i] in takes_value and i + 1 < len(args) and _NEGATIVE_VALUE.match(args[i + 1]):
                joined.append(f"{args[i]}={args[i + 1]}")
                i += 2
            else:
                joined.append(args[i])
                i += 1
        return super().parse_known_args(joined, namespace)

    def error(self, message):
        self.exit(2, f"daejnea: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="daejnea",
        description="Dynamics and control of dual-arm robots with elastic joints (the DA-EJNEA).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.configure(p)
        p.set_defaults(run=cmd.run)
    return parser


class _OneLine(logging.Formatter):
    """INFO as the message (stdout, with the command's output); warnings as ``daejnea: warning: ...``."""

    def format(self, record):
        text = " ".join(super().format(record).split())
        return text if record.levelno < logging.WARNING else f"daejnea: {record.levelname.lower()}: {text}"


def _log_handlers() -> list[logging.Handler]:
    """The library's log to the terminal: INFO on stdout, warnings and errors on stderr."""
    info = logging.StreamHandler(sys.stdout)
    info.addFilter(lambda record: record.levelno < logging.WARNING)
    warn = logging.StreamHandler(sys.stderr)
    warn.setLevel(logging.WARNING)
    logger = logging.getLogger("daejnea")
    for h in (info, warn):
        h.setFormatter(_OneLine("%(message)s"))
        logger.addHandler(h)
    logger.setLevel(logging.INFO)
    return [info, warn]


def main(argv: list[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else 2
    handlers = _log_handlers()
    try:
        return int(args.run(args))
    except DaejneaError as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        print(f"daejnea: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output's reader stopped (`daejnea info | head`): not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - Python flushes stdout again at exit
        return 0
    except OSError as exc:  # a path that cannot be written or read
        where = f"{exc.filename!r}: " if exc.filename else ""
        print(f"daejnea: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    finally:
        for h in handlers:
            logging.getLogger("daejnea").removeHandler(h)


if __name__ == "__main__":
    sys.exit(main())
