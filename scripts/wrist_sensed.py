"""``robust`` with ``WRIST_SENSED`` on wrist sensors against ``robust`` without the internal-force loop
(docs/passivity.md, "One setting on every robot").

    python scripts/wrist_sensed.py [--robots paper baxter examples/pr2/lift_and_turn.toml
                                    examples/talos/lift_and_turn.toml] [--draws 4] [--squeeze 4]

A robot is a built-in robot's name (its default scenario, the paper's sinusoid, with a planned squeeze of
``--squeeze`` N) or a scenario file (its own task and squeeze). Sensing as a robot has it: 20-bit encoders on
both sides of each spring, differenced velocities, noise 1e-5 rad and 1e-3 rad/s, torques saturated at the
effort limits; ``WRIST_SENSED`` reads wrist force/torque sensors of noise 0.1 N (N m), alone and with
``sensed_state = true`` (the state's motor error corrected by the sensors' wrench). The controllers' model:
exact, off by +10% and -10% (``model_error``), and off by a random +-10% per parameter (``model_spread``,
seeds 0 to ``--draws`` - 1). Per case: the internal force's largest deviation from the plan's over the run,
and the late and the largest object position error of ``WRIST_SENSED`` over those without the loop (and the
same for ``sensed_state``).
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from friction_study import name_of, scenario_of  # noqa: E402

from daejnea.control.robust import WRIST_SENSED, RobustGains  # noqa: E402
from daejnea.sim.sensing import Sensing  # noqa: E402
from daejnea.study.experiment import run_experiment  # noqa: E402

ROBOTS = ("paper", "baxter", "examples/pr2/lift_and_turn.toml", "examples/talos/lift_and_turn.toml")
#: The wrist sensors' noise [N, N m].
WRIST_SIGMA = 0.1


def metrics(scenario, gains: RobustGains, *, error: float, spread: float, seed: int, wrist: float | None) -> dict:
    """One ``robust`` run's metrics: the controllers' model off by ``error`` and then ``spread`` (seed ``seed``)."""
    sensing = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                      sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit="effort", seed=seed, wrist_sensor=wrist)
    run = replace(scenario, sensing=sensing, control=replace(scenario.control, robust=gains)).with_options(
        controllers=("robust",), model_error=error, model_spread=spread, model_seed=seed)
    return run_experiment(run, progress=False).runs["robust"].metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", nargs="+", default=ROBOTS)
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--squeeze", type=float, default=4.0, help="the squeeze [N] planned on a built-in robot")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    cases = [("exact", 0.0, 0.0, 0), ("+10%", 0.1, 0.0, 0), ("-10%", -0.1, 0.0, 0)]
    cases += [(f"+-10% spread, seed {d}", 0.0, 0.1, d) for d in range(args.draws)]
    print("| robot | model | internal force error max, without the loop | with `WRIST_SENSED` | with `sensed_state` "
          "| late error without | late error ratio | largest error without | largest error ratio "
          "| ratios with `sensed_state` | lost |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for spec in args.robots:
        scenario = scenario_of(spec)
        if not spec.endswith(".toml"):
            scenario = scenario.with_options(squeeze=args.squeeze)
        for label, error, spread, seed in cases:
            a = metrics(scenario, RobustGains(), error=error, spread=spread, seed=seed, wrist=None)
            b = metrics(scenario, WRIST_SENSED, error=error, spread=spread, seed=seed, wrist=WRIST_SIGMA)
            c = metrics(scenario, replace(WRIST_SENSED, sensed_state=True), error=error, spread=spread, seed=seed,
                        wrist=WRIST_SIGMA)
            late, top = "object_position_error_late_max_m", "object_position_error_max_m"
            lost = sum(m["diverged_at_s"] is not None for m in (a, b, c))
            cells = [name_of(spec), label, f"{a['internal_force_error_max_N']:.2f} N",
                     f"{b['internal_force_error_max_N']:.2f} N", f"{c['internal_force_error_max_N']:.2f} N",
                     f"{a[late]:.2e} m", f"{b[late] / a[late]:.2f}x", f"{a[top]:.2e} m", f"{b[top] / a[top]:.2f}x",
                     f"{c[late] / a[late]:.2f}x / {c[top] / a[top]:.2f}x", str(lost)]
            print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
