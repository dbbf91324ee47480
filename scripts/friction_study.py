"""The friction study (docs/friction.md): identification, control with and without friction compensation,
and run time, per robot and Coulomb level, on the plant's default stick-slip friction.

    python scripts/friction_study.py [--robots paper baxter examples/pr2/lift_and_turn.toml
                                      examples/talos/lift_and_turn.toml] [--levels 0 0.5 1 2] [--draws 1]
                                     [--duration 20] [--no-identify] [--no-control]

A robot is a built-in robot's name (its default scenario) or a scenario file. At each Coulomb level ``c``
[N m] every joint's losses are spring damping 2 N m s/rad, viscous 0.5 N m s/rad, Coulomb ``c`` and
breakaway ``1.3 c`` (the plant's stick-slip model). Per draw:

* identification (scripts/identify_friction.py): one ``excite`` pass of ``--duration`` s, K and B off by up
  to 10%, 20-bit differenced encoders, noise 1e-5 rad / 1e-3 rad/s; the relative errors of K, B, viscous
  and Coulomb (the absolute error [N m] at ``c = 0``);
* control (scripts/friction_compensation.py): ``robust`` on the scenario whose robot file carries those
  losses, the model off by up to +-10% (friction too), the same sensing with the torques saturated at the
  effort limits, in the settings of ``friction_compensation.SETTINGS`` (without and with friction
  compensation, with the motor-side disturbance observer, and with the internal-force loop on wrist force
  sensors), and in those of ``RULE`` (the observer's with the link bandwidth 40 rad/s, and
  ``daejnea.control.robust.WRIST_SENSED_FRICTION`` on wrist sensors); the late max object error, the internal force's
  largest deviation from the plan's squeeze, and the loop's wall time over the same run (same setting and
  draw) on a lossless plant. ``--settings 4 5`` runs only those of the settings (0-based, in that order).

Prints two markdown tables: identification, one row per robot and level (errors as median / worst over
joints and draws); control, one row per robot, level and setting (90th percentile / worst over draws).
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from friction_compensation import OBSERVED, SETTINGS, WRIST_SIGMA, robust_run  # noqa: E402
from identify_friction import identification_errors  # noqa: E402

from daejnea.control.robust import DISTURBANCE_OBSERVER, WRIST_SENSED_FRICTION  # noqa: E402
from daejnea.robots import BUILTIN_ROBOTS, JointLosses, load_robot  # noqa: E402
from daejnea.sim.plant import Dissipation  # noqa: E402
from daejnea.study.scenario import Scenario, load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("paper", "baxter", "examples/pr2/lift_and_turn.toml", "examples/talos/lift_and_turn.toml")
#: The settings of one rule for every robot (docs/friction.md): the link bandwidth 40 rad/s with the observer, and
#: ``WRIST_SENSED_FRICTION`` (the same bandwidth, the internal-force loop on the sensors' wrench) with it on wrist
#: sensors.
RULE = (("compensation + observer, bandwidth 40", True, replace(OBSERVED, bandwidth=40.0), None),
        ("compensation + observer + WRIST_SENSED_FRICTION on wrist sensors", True,
         replace(WRIST_SENSED_FRICTION, disturbance_observer=DISTURBANCE_OBSERVER), WRIST_SIGMA))


def scenario_of(spec: str) -> Scenario:
    """A built-in robot's default scenario, or the scenario file ``spec`` (relative to the repository)."""
    if spec in BUILTIN_ROBOTS:
        return Scenario(robot=load_robot(spec))
    path = Path(spec)
    return load_scenario(path if path.is_absolute() or path.exists() else ROOT / path)


def losses_at(coulomb: float) -> JointLosses:
    """The study's drive losses at Coulomb level ``coulomb`` [N m]."""
    return JointLosses(spring_damping=2.0, viscous=0.5, coulomb=coulomb, static_friction=1.3 * coulomb)


def pct(a) -> str:
    return f"{np.median(a):.2%} / {np.max(a):.2%}"


def identification_row(spec: str, scenario: Scenario, c: float, draws: int, duration: float) -> str:
    """One row of the identification table: the errors of K, B, viscous and Coulomb, the undetermined."""
    ids = [identification_errors(scenario.robot, Dissipation.of(losses_at(c)), duration=duration, draw=d)
           for d in range(draws)]
    cat = {k: np.concatenate([e[k] for e in ids]) for k in ("K", "B", "viscous", "coulomb")}
    fc = pct(cat["coulomb"]) if c > 0 else f"{np.median(cat['coulomb']):.2g} / {np.max(cat['coulomb']):.2g} N m"
    cells = [name_of(spec), f"{c:g}", pct(cat["K"]), pct(cat["B"]), pct(cat["viscous"]), fc,
             str(sum(e["left"] for e in ids))]
    return "| " + " | ".join(cells) + " |"


def name_of(spec: str) -> str:
    return Path(spec).parent.name if spec.endswith(".toml") else spec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", nargs="+", default=ROBOTS)
    ap.add_argument("--levels", nargs="+", type=float, default=(0.0, 0.5, 1.0, 2.0))
    ap.add_argument("--draws", type=int, default=1)
    ap.add_argument("--duration", type=float, default=20.0, help="the excite pass [s]")
    ap.add_argument("--no-identify", action="store_true", help="control and run time only")
    ap.add_argument("--no-control", action="store_true", help="identification only")
    ap.add_argument("--settings", nargs="+", type=int, default=None,
                    help="the control settings to run (0-based indices into SETTINGS + RULE; default: all)")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    scenarios = {spec: scenario_of(spec) for spec in args.robots}
    if not args.no_identify:
        print("| robot | Coulomb [N m] | K err med / worst | B err med / worst | viscous err med / worst "
              "| Coulomb err med / worst | undetermined |")
        print("|---|---|---|---|---|---|---|")
        for spec, scenario in scenarios.items():
            for c in args.levels:
                print(identification_row(spec, scenario, c, args.draws, args.duration), flush=True)
        print()
    if args.no_control:
        return
    settings = SETTINGS + RULE
    if args.settings is not None:
        settings = tuple(settings[i] for i in args.settings)
    print("| robot | Coulomb [N m] | robust | late error p90 / max [m] | squeeze dev. worst [N] "
          "| run time / lossless, worst | lost |")
    print("|---|---|---|---|---|---|---|")
    for spec, scenario in scenarios.items():
        # the same run (scenario, model draw, sensing, gains) on a lossless plant
        reference = {label: [robust_run(scenario, JointLosses(), draw=d, compensate=False, gains=gains,
                                        wrist_sensor=wrist)["wall_time_s"] for d in range(args.draws)]
                     for label, _, gains, wrist in settings}
        for c in args.levels:
            for label, compensate, gains, wrist in settings:
                ms = [robust_run(scenario, losses_at(c), draw=d, compensate=compensate, gains=gains,
                                 wrist_sensor=wrist) for d in range(args.draws)]
                late = [m["object_position_error_late_max_m"] for m in ms]
                lost = sum(m["diverged_at_s"] is not None for m in ms)
                ratio = max(m["wall_time_s"] / r for m, r in zip(ms, reference[label], strict=True))
                cells = [name_of(spec), f"{c:g}", label, f"{np.percentile(late, 90):.2e} / {max(late):.2e}",
                         f"{max(m['internal_force_error_max_N'] for m in ms):.2f}", f"{ratio:.2f}x",
                         f"{lost} of {len(ms)}"]
                print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
