"""Friction compensation on the TALOS light-wrist example (docs/model-error.md, docs/friction.md): robust with and
without it, and with the motor-side disturbance observer.

    python scripts/friction_compensation.py [--draws 8] [--scenario examples/talos/lift_and_turn.toml]

The robot file's losses (damping 2 N m s/rad, viscous 0.5 N m s/rad, Coulomb 1 N m and breakaway 1.3 N m on
every joint) are the plant's (its default stick-slip friction) and the controllers' model's; the model is off
by up to +-10% (every parameter, friction too; seed = draw), realistic sensing (20-bit encoders, differenced
velocities, noise 1e-5 rad and 1e-3 rad/s, torques saturated at the effort limits; seed = draw). Three
settings of ``robust``: no compensation, the model's friction along the plan, and that plus the observer
(``OBSERVED``). Reported: the 90th percentile and the max of the late max object error, the worst deviation of
the internal force from the plan's squeeze, the lost runs.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from daejnea.control.robust import DISTURBANCE_OBSERVER, RobustGains
from daejnea.robots import JointLosses
from daejnea.sim.sensing import Sensing
from daejnea.study.experiment import run_experiment
from daejnea.study.scenario import load_scenario, robot_dissipation

ROOT = Path(__file__).resolve().parents[1]
#: The losses of the study: damping 2 N m s/rad, viscous 0.5 N m s/rad, Coulomb 1 N m, breakaway 1.3 N m.
LOSSES = JointLosses(spring_damping=2.0, viscous=0.5, coulomb=1.0, static_friction=1.3)
#: ``robust`` with the motor-side disturbance observer and a faster link integral (docs/friction.md).
OBSERVED = RobustGains(integral=20.0, disturbance_observer=DISTURBANCE_OBSERVER)
#: ... and the internal-force loop on wrist force sensors, its weight on the integral (the weight on the error
#: itself reads the deflections, biased by the model's K).
HOLDING = replace(OBSERVED, force_weight=1.0, force_integral=100.0)
#: The wrist sensors' noise [N, N m] with ``HOLDING``.
WRIST_SIGMA = 0.1


def realistic_sensing(draw: int, wrist_sensor: float | None = None) -> Sensing:
    """20-bit encoders, differenced velocities, noise 1e-5 rad and 1e-3 rad/s, torques saturated at the
    effort limits (``wrist_sensor``: the noise [N] of wrist force sensors, None: none); seed ``draw``."""
    return Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                   sigma_dq=1e-3, sigma_dtheta=1e-3, torque_limit="effort", seed=draw, wrist_sensor=wrist_sensor)


def robust_run(scenario, losses: JointLosses, *, draw: int, compensate: bool, spread: float = 0.1,
               plant=None, gains: RobustGains | None = None, wrist_sensor: float | None = None) -> dict:
    """The metrics of one ``robust`` run of ``scenario`` whose robot file's losses are ``losses`` (the plant's,
    ``plant`` if given, and the controllers' model's, off by up to ``spread``; seed ``draw``), with or
    without friction compensation, with the scenario's gains or ``gains``, at :func:`realistic_sensing`."""
    robot = replace(scenario.robot, elastic=replace(scenario.robot.elastic, losses=losses))
    if gains is None:  # the scenario's gains, without the observer that a model with friction turns on
        own = scenario.control.robust
        gains = own if own.disturbance_observer is not None else replace(own, disturbance_observer=0.0)
    control = replace(scenario.control, robust=gains)
    run = replace(scenario, robot=robot, sensing=realistic_sensing(draw, wrist_sensor), control=control,
                  dissipation=robot_dissipation(robot) if plant is None else plant).with_options(
        controllers=("robust",), model_spread=spread, model_seed=draw, compensate_friction=compensate)
    return run_experiment(run, progress=False).runs["robust"].metrics


#: The settings compared: (label, compensate, gains, wrist sensor noise).
SETTINGS = (("no compensation", False, None, None), ("compensation", True, None, None),
            ("compensation + observer", True, OBSERVED, None),
            ("compensation + observer + force loop on wrist sensors", True, HOLDING, WRIST_SIGMA))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--scenario", default=str(ROOT / "examples" / "talos" / "lift_and_turn.toml"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    scenario = load_scenario(Path(args.scenario))
    print("| robust | late max object error p90 | max | internal force off the squeeze, worst | lost |")
    print("|---|---|---|---|---|")
    for label, compensate, gains, wrist in SETTINGS:
        ms = [robust_run(scenario, LOSSES, draw=d, compensate=compensate, gains=gains, wrist_sensor=wrist)
              for d in range(args.draws)]
        late = [m["object_position_error_late_max_m"] for m in ms]
        lost = sum(m["diverged_at_s"] is not None for m in ms)
        print(f"| {label} | {np.percentile(late, 90):.2g} m | {max(late):.2g} m | "
              f"{max(m['internal_force_error_max_N'] for m in ms):.2f} N | {lost} of {len(ms)} |", flush=True)


if __name__ == "__main__":
    main()
