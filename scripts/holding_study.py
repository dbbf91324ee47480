"""Holding the object (docs/holding.md): fl, robust with its internal-force loop and passivity on four dual
arms, at realistic sensing, over random model spreads; the grasp held by friction on the MuJoCo contact
plant; the response to a push.

    python scripts/holding_study.py [--draws 4] [--out daejnea-out/holding_study] [--workers 2]
                                    [--margin 0.5] [--pad 0.04]

Three parts, one job each run (``scripts/study_pool.run_study``, rows in ``OUT/results.csv``):

- ``own``: the project's plant (a weld), each robot (the paper's, Baxter, the PR2 example, the TALOS
  light-wrist example), each spread (+-10%, +-30%: every link mass and inertia, the payload's, each
  joint's K and B in the controllers' model off by its own uniform random fraction) and draw (its seed
  sets the model error and the noise); a planned squeeze of 4 N; 20-bit differenced encoders, noise
  1e-5 rad and 1e-3 rad/s, torques saturated at the robot's effort limits (the PR2 example at 60 N m).
- ``contact``: the MuJoCo plant with contact pads (``[grasp] contact = "friction"``, a 4 x 4 cm patch on
  both hands (``--pad``; the PR2 and TALOS motions turn the object: point contacts cannot hold them), margin
  0.5 N (``--margin``), the least squeeze that holds), friction 0.5 and 0.8, +-10% spread, two draws, the same
  sensing: the slip of the hands on the object (``grasp_slip_max_m``) and whether it was dropped. The runs
  start in the plan's state (:func:`daejnea.sim.twins.mujoco_twin.plan_start`).
- ``push``: each robot held at rest (exact model, perfect sensing, 4 N squeeze), 10 N along the base x axis
  from 0.2 s for 4 s: the deflection at the push's end against what the commanded impedance gives (passivity's
  ``f / k``), and the recovery time after the push.

``robust`` runs with its internal-force loop (``force_weight = 30``, ``force_integral = 40``, the values
the scenario template shows); ``passivity`` with its defaults, and on the paper's robot and Baxter also with
a stiffer impedance (``passivity, stiff``, :data:`VARIANTS`); ``robust, wrist sensors``: its internal-force
loop reads wrist force/torque sensors (noise 0.1 N, 0.1 N m) instead of the deflections (no push). Few
draws per cell (the default 4): the percentiles are those of 4 numbers.
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from robust_study import ROBOTS
from study_pool import realistic_sensing, run_study

SPREADS = (0.1, 0.3)
FRICTIONS = (0.5, 0.8)
CONTACT_SPREAD = 0.1
CONTROLLERS = ("fl", "robust", "passivity")
#: The paper's robot and Baxter also run passivity with a stiffer impedance (as stiff as their joints'
#: springs allow under +-30% model error): label -> {robot: PassivityGains fields}.
STIFF = "passivity, stiff"
VARIANTS = {STIFF: {"paper": {"stiffness": (8e3, 8e3, 8e3), "rotational_stiffness": (8e2, 8e2, 8e2),
                              "damping_ratio": 2.0},
                    "baxter": {"stiffness": (3e3, 3e3, 3e3), "rotational_stiffness": (3e2, 3e2, 3e2)}}}
#: robust whose internal-force loop reads wrist force/torque sensors (their noise [N, N m]), every robot.
WRIST = "robust, wrist sensors"
WRIST_NOISE = 0.1
SQUEEZE = 4.0
PUSH_N = 10.0
PAD_M = (0.04, 0.04)
#: The cone margin of the contact part [N] (``--margin``).
MARGIN_N = 0.5
KEYS = ("object_position_error_late_max_m", "object_position_error_max_m", "internal_force_error_max_N",
        "internal_force_error_late_max_N", "saturated_fraction", "diverged_at_s", "grasp_slip_max_m",
        "grasp_dropped", "push_deflection_max_m", "push_deflection_end_m", "push_recovery_s")


@functools.cache
def _base(label: str):
    from daejnea.robots import load_robot
    from daejnea.study.scenario import Scenario, load_scenario

    path, _ = ROBOTS[label]
    scenario = Scenario(load_robot(label)) if path is None else load_scenario(path)
    control = scenario.control
    robust = replace(control.robust, force_weight=30.0, force_integral=40.0)
    return replace(scenario, task=replace(scenario.task, squeeze=SQUEEZE), control=replace(control, robust=robust))


def _with_friction(scenario, friction: float, margin: float = MARGIN_N, pad: float = PAD_M[0]):
    from daejnea.robots import GraspContact, HandContact

    hand = HandContact("patch", pad=(pad, pad))
    arm = replace(scenario.robot, contact=GraspContact("friction", friction, margin, math.inf, (hand, hand)))
    return replace(scenario, robot=arm, task=replace(scenario.task, squeeze=0.0))


def _calibrated_margin(scenario, controller: str, draw: int) -> float:
    """The contact part's margin [N] calibrated for one controller and draw: the same motion with the object
    held by a weld (the project's plant, the controllers' model as off), the loss of cone margin its hands'
    wrenches show against the plan's (:func:`daejnea.dynamics.friction_grasp.cone_margin_loss`, both hands),
    plus :data:`MARGIN_N`."""
    from daejnea.dynamics.friction_grasp import cone_margin_loss, contact_frames
    from daejnea.study.experiment import run_experiment

    weld = scenario.with_options(controllers=(controller,), model_spread=CONTACT_SPREAD, model_seed=draw)
    result = run_experiment(weld, progress=False)
    r = result.runs[controller]
    grasp = result.planned.system.system.grasp
    n = r.F.shape[0]
    loss = cone_margin_loss(grasp.contact, contact_frames(*grasp.placements), r.object_pose, r.F,
                            result.plan.F[:n, 0])
    return MARGIN_N + max(0.0, float(loss.max()))


def run(job: tuple) -> dict:
    from daejnea.core.errors import DaejneaError
    from daejnea.sim.loop import Push
    from daejnea.study.experiment import run_experiment
    from daejnea.study.scenario import SinusoidMotion

    part, label, cell, draw, name, margin, pad = job
    _, limit = ROBOTS[label]
    base = _base(label)
    controller = name
    sensing = realistic_sensing(draw, limit)
    if name == WRIST:
        controller = "robust"
        sensing = replace(sensing, wrist_sensor=WRIST_NOISE)
    if name in VARIANTS:
        controller = "passivity"
        gains = replace(base.control.passivity, **VARIANTS[name][label])
        base = replace(base, control=replace(base.control, passivity=gains))
    extra: dict = {}
    if part == "own":
        scenario = replace(base, sensing=sensing).with_options(
            controllers=(controller,), model_spread=cell, model_seed=draw)
    elif part == "contact":
        if margin is None:  # calibrated on the weld: the loss of cone margin that its hands' wrenches show
            try:
                margin = _calibrated_margin(replace(_with_friction(base, cell, MARGIN_N, pad), sensing=sensing),
                                            controller, draw)
            except DaejneaError as exc:
                head = {"part": part, "robot": label, "cell": cell, "draw": draw, "controller": name, "margin": "",
                        "pad": pad}
                return {**head, **dict.fromkeys(KEYS), "commanded_m": None, "error": str(exc)}
        scenario = replace(_with_friction(base, cell, margin, pad), sensing=sensing).with_options(
            controllers=(controller,), model_spread=CONTACT_SPREAD, model_seed=draw, engine="mujoco")
    else:  # push
        task = replace(base.task, duration=8.0, motion=SinusoidMotion(amplitude=0.0),
                       push=Push(0.2, 4.0, (PUSH_N, 0.0, 0.0)))
        scenario = replace(base, task=task).with_options(controllers=(controller,))
    head = {"part": part, "robot": label, "cell": cell, "draw": draw, "controller": name,
            "margin": margin if part == "contact" else "", "pad": pad if part == "contact" else ""}
    try:
        result = run_experiment(scenario, progress=False)
    except DaejneaError as exc:  # e.g. a plan that the friction cannot hold: a lost run, with its line
        return {**head, **dict.fromkeys(KEYS), "commanded_m": None, "error": str(exc)}
    r = result.runs[controller]
    if part == "push":
        # passivity's commanded stiffness is along the object's axes: f / k along base x at the plan's start
        R = r.object_pose[0, :3, :3]
        f = np.array([PUSH_N, 0.0, 0.0])
        k = base.control.passivity.stiffness
        if k is None:  # the default impedance: the controller computes it from the springs
            from daejnea.control.passivity import PassivityControl

            k = PassivityControl(result.planned.system.system, result.plan, result.scenario.task.dt,
                                 base.control.passivity).gains.stiffness
        extra["commanded_m"] = float(np.linalg.norm(R @ ((R.T @ f) / np.array(k))))
    m = r.metrics
    return {**head, **{k: m.get(k) for k in KEYS}, "commanded_m": extra.get("commanded_m"), "error": ""}


def _controllers(label: str) -> tuple[str, ...]:
    return CONTROLLERS + (WRIST,) + tuple(v for v, robots in VARIANTS.items() if label in robots)


def _g(x, unit="m") -> str:
    return f"{x:.2g} {unit}"


def table(rows: list[dict]) -> list[str]:
    from daejnea.study.metrics import is_lost

    def cell_rows(part, label, cell, c):
        return [r for r in rows if r["part"] == part and r["robot"] == label and float(r["cell"]) == cell
                and r["controller"] == c]

    out = ["### Model error (the project's plant, a weld)", "",
           "| robot | spread | controller | lost | late error median | 90% | max | internal force error max "
           "| ... second half |", "|---|---|---|---|---|---|---|---|---|"]
    for label in ROBOTS:
        for spread in SPREADS:
            for c in _controllers(label):
                runs = cell_rows("own", label, spread, c)
                if not runs:
                    continue
                kept = [r for r in runs if not is_lost(r)]
                late = [float(r["object_position_error_late_max_m"]) for r in kept]
                stats = (f"{_g(np.median(late))} | {_g(np.percentile(late, 90))} | {_g(max(late))} | "
                         f"{_g(max(float(r['internal_force_error_max_N']) for r in kept), 'N')} | "
                         f"{_g(max(float(r['internal_force_error_late_max_N']) for r in kept), 'N')}"
                         if kept else "| | | |")
                out.append(f"| {label} | +-{spread:.0%} | {c} | {len(runs) - len(kept)} of {len(runs)} | {stats} |")
    margins = sorted({float(r["margin"]) for r in rows if r["part"] == "contact" and r.get("margin") not in (None, "")})
    margin = ", ".join(f"{v:g}" for v in margins) or f"{MARGIN_N:g}"
    pads = sorted({float(r["pad"]) for r in rows if r["part"] == "contact" and r.get("pad") not in (None, "")})
    pad = ", ".join(f"{100 * v:g} x {100 * v:g}" for v in pads) or f"{100 * PAD_M[0]:g} x {100 * PAD_M[1]:g}"
    out += ["", f"### The MuJoCo contact plant ({pad} cm patches, margin {margin} N, +-{CONTACT_SPREAD:.0%} "
            "model error)", "",
            "| robot | friction | margin | controller | lost | plan refused | dropped | slip max, median "
            "| slip max, max | late error max |", "|---|---|---|---|---|---|---|---|---|---|"]
    for label in ROBOTS:
        for mu in FRICTIONS:
            for c in _controllers(label):
                runs = cell_rows("contact", label, mu, c)
                if not runs:
                    continue
                lost = sum(is_lost(r) for r in runs)
                refused = sum(bool(r["error"]) for r in runs)
                dropped = sum(r["grasp_dropped"] in (True, 1, "True") for r in runs)
                slip = [float(r["grasp_slip_max_m"]) for r in runs if not r["error"]]
                kept = [float(r["object_position_error_late_max_m"]) for r in runs if not is_lost(r)]
                slips = f"{_g(np.median(slip))} | {_g(max(slip))}" if slip else "|"
                by_draw = sorted(runs, key=lambda r: int(r["draw"]))  # the margins draw by draw, once if equal
                at = ", ".join(dict.fromkeys(f"{float(r['margin']):.3g} N" for r in by_draw
                                             if r.get("margin") not in (None, "")))
                out.append(f"| {label} | {mu:g} | {at} | {c} | {lost} of {len(runs)} | {refused} | "
                           f"{dropped} of {len(runs)} | {slips} | {_g(max(kept)) if kept else ''} |")
    out += ["", f"### A {PUSH_N:g} N push along base x (exact model, held at rest)", "",
            "| robot | controller | commanded f/k | deflection at the push's end | against commanded | peak "
            "| recovery |", "|---|---|---|---|---|---|---|"]
    for label in ROBOTS:
        for c in _controllers(label)[1:]:
            for r in cell_rows("push", label, 0, c):  # no push row for the wrist sensors' variant
                k, d = float(r["commanded_m"]), float(r["push_deflection_end_m"])
                rec = r["push_recovery_s"]
                rec = "-" if rec in (None, "", "None") else f"{float(rec):.2f} s"
                against = "(no impedance)" if c == "robust" else f"{d / k - 1:+.1%}"
                out.append(f"| {label} | {c} | {_g(k)} | {_g(d)} | {against} | "
                           f"{_g(float(r['push_deflection_max_m']))} | {rec} |")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="daejnea-out/holding_study")
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated labels of ROBOTS")
    parser.add_argument("--parts", default="own,contact,push", help="comma-separated: own, contact, push")
    parser.add_argument("--controllers", nargs="+", help="only these (of fl, robust, passivity and the variants)")
    parser.add_argument("--margin", type=float, default=MARGIN_N,
                        help="the contact part's cone margin [N]; 0: calibrated per run on the weld")
    parser.add_argument("--pad", type=float, default=PAD_M[0], help="the contact part's square pads' edge [m]")
    parser.add_argument("--contact-draws", default="0,1", help="comma-separated: the contact part's draws")
    parser.add_argument("--frictions", default=",".join(f"{mu:g}" for mu in FRICTIONS),
                        help="comma-separated: the contact part's friction coefficients")
    parser.add_argument("--table", metavar="CSV", help="only print the tables of a results.csv of this study")
    args = parser.parse_args()
    if args.table:
        with open(args.table, newline="") as f:
            print("\n".join(table(list(csv.DictReader(f)))))
        return
    robots = [r.strip() for r in args.robots.split(",")]
    parts = {p.strip() for p in args.parts.split(",")}
    jobs: list[tuple] = []
    if "push" in parts:
        jobs += [("push", label, 0, 0, c, None, None) for label in robots for c in _controllers(label)[1:]
                 if c != WRIST]
    if "contact" in parts:
        frictions = [float(mu) for mu in args.frictions.split(",")]
        draws = [int(d) for d in args.contact_draws.split(",")]
        jobs += [("contact", label, mu, d, c, args.margin or None, args.pad) for label in robots for mu in frictions
                 for d in draws for c in _controllers(label)]
    if "own" in parts:
        jobs += [("own", label, s, d, c, None, None) for label in robots for s in SPREADS for d in range(args.draws)
                 for c in _controllers(label)]
    if args.controllers:
        jobs = [job for job in jobs if job[4] in args.controllers]
    run_study(run, jobs, args.workers, Path(args.out), table)


if __name__ == "__main__":
    main()
