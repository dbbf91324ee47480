"""The bumpless start of ``robust`` (``[control.robust] bumpless = true``) against the default start, on the
example robots under a +-10% model error (the ``daejnea simulate --model-error`` setting: every dynamic
parameter of the controllers' model scaled) and on the friction plant with the motor-side observer
(docs/friction.md's setting: the study's losses, a 10% model spread, realistic sensing, seed 0).

Reported per run: the object's max position error over the run and over its second half [m], and the first
step, ``max |tau_0 - tau_held|`` [N m] (the first command against the plant's holding torque; the robot's
torque-rate limit, when it declares one, bounds it to rate dt).

    python scripts/bumpless_start.py            # a few minutes on 2 cores
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))

from friction_compensation import LOSSES, OBSERVED, realistic_sensing  # noqa: E402

from daejnea.robots import BUILTIN_ROBOTS, load_robot  # noqa: E402
from daejnea.sim.plant import ElasticPlant  # noqa: E402
from daejnea.study.experiment import run_experiment  # noqa: E402
from daejnea.study.scenario import Scenario, load_scenario, robot_dissipation  # noqa: E402

SPECS = ("paper", "baxter", "../examples/pr2/lift_and_turn.toml", "../examples/talos/lift_and_turn.toml",
         "limits_robots/g1_task.toml")


def scenario_of(spec: str) -> Scenario:
    if spec in BUILTIN_ROBOTS:
        return Scenario(robot=load_robot(spec, visuals=False))
    return load_scenario(ROOT / spec)


def run(scenario: Scenario, bumpless: bool) -> tuple[float, float, float, object]:
    control = replace(scenario.control, robust=replace(scenario.control.robust, bumpless=bumpless))
    result = run_experiment(replace(scenario, control=control), progress=False)
    r = result.runs["robust"]
    plant = ElasticPlant(result.planned.system.system, dissipation=scenario.plant_dissipation)
    tau0 = plant.static_torque(scenario.robot.q0, hand_wrenches=result.plan.F[0, 0])[0]
    m = r.metrics
    return (m["object_position_error_max_m"], m["object_position_error_late_max_m"],
            float(np.abs(r.tau[0] - tau0).max()), m["diverged_at_s"])


def row(name: str, setting: str, scenario: Scenario) -> None:
    cells = []
    for bumpless in (False, True):
        peak, late, step, diverged = run(scenario, bumpless)
        lost = f" (diverged at {diverged:.3f} s)" if diverged is not None else ""
        cells.append(f"{peak:.3g} / {late:.3g} / {step:.3g}{lost}")
    print(f"| {name} | {setting} | {cells[0]} | {cells[1]} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="*", default=list(SPECS))
    parser.add_argument("--no-friction", action="store_true", help="skip the friction plant's rows")
    args = parser.parse_args()
    print("| robot | setting | default: max / late / first step | bumpless: max / late / first step |")
    print("|---|---|---|---|")
    for spec in args.robots:
        base = scenario_of(spec).with_options(controllers=("robust",))
        name = base.robot.name
        for err in (0.0, 0.1, -0.1):
            row(name, f"model error {err:+g}", base.with_options(model_error=err))
        if not args.no_friction:
            robot = replace(base.robot, elastic=replace(base.robot.elastic, losses=LOSSES))
            friction = replace(base, robot=robot, sensing=realistic_sensing(0), dissipation=robot_dissipation(robot),
                               control=replace(base.control, robust=OBSERVED)).with_options(
                model_spread=0.1, model_seed=0)
            row(name, "friction, spread 0.1, observer", friction)


if __name__ == "__main__":
    main()
