"""Friction compensation on the TALOS light-wrist example (docs/model-error.md): robust with and without it.

    python scripts/friction_compensation.py [--draws 8]

The robot file's losses (damping 2 N m s/rad, viscous 0.5 N m s/rad, Coulomb 1 N m on every joint) are the
plant's (its tanh at 0.05 rad/s; scripts/friction_study.py runs the default stick-slip plant) and the
controllers' model's; the model is off by up to +-10% (every
parameter, friction too; seed = draw), realistic sensing (20-bit encoders, differenced velocities, noise
1e-5 rad and 1e-3 rad/s, torques saturated at the effort limits; seed = draw). Reported: the 90th
percentile and the max of the late max object error, the worst internal force peak (squeeze 5 N).
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from daejnea.robots import JointLosses
from daejnea.sim.sensing import Sensing
from daejnea.study.experiment import run_experiment
from daejnea.study.scenario import load_scenario, robot_dissipation

ROOT = Path(__file__).resolve().parents[1]


def realistic_sensing(draw: int) -> Sensing:
    """20-bit encoders, differenced velocities, noise 1e-5 rad and 1e-3 rad/s, torques saturated at the
    effort limits; seed ``draw``."""
    return Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                   sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit="effort", seed=draw)


def robust_run(scenario, losses: JointLosses, *, draw: int, compensate: bool, spread: float = 0.1,
               plant=None) -> dict:
    """The metrics of one ``robust`` run of ``scenario`` whose robot file's losses are ``losses`` (the plant's,
    ``plant`` if given, and the controllers' model's, off by up to ``spread``; seed ``draw``), with or
    without friction compensation, at :func:`realistic_sensing`."""
    robot = replace(scenario.robot, elastic=replace(scenario.robot.elastic, losses=losses))
    run = replace(scenario, robot=robot, sensing=realistic_sensing(draw),
                  dissipation=robot_dissipation(robot) if plant is None else plant).with_options(
        controllers=("robust",), model_spread=spread, model_seed=draw, compensate_friction=compensate)
    return run_experiment(run, progress=False).runs["robust"].metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=8)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    scenario = load_scenario(ROOT / "examples" / "talos" / "lift_and_turn.toml")
    losses = JointLosses(spring_damping=2.0, viscous=0.5, coulomb=1.0)
    # the tanh plant: on the default stick-slip plant the results differ (docs/friction.md)
    robot = replace(scenario.robot, elastic=replace(scenario.robot.elastic, losses=losses))
    plant = replace(robot_dissipation(robot), friction_model="tanh", coulomb_velocity=0.05)
    for compensate in (False, True):
        late, peak, lost = [], [], 0
        for draw in range(args.draws):
            m = robust_run(scenario, losses, draw=draw, compensate=compensate, plant=plant)
            late.append(m["object_position_error_late_max_m"])
            peak.append(m["internal_force_peak_N"])
            lost += m["diverged_at_s"] is not None
        print(f"compensation {'on ' if compensate else 'off'}: late max object error p90 "
              f"{np.percentile(late, 90):.3g} m, max {max(late):.3g} m; internal force peak up to {max(peak):.3g} N; "
              f"{lost} runs diverged")


if __name__ == "__main__":
    main()
