"""One identification pass with friction (docs/identification.md, "With friction"): excite, simulate at
realistic sensing on a plant with the issue's losses, identify; the errors against the plant's values.

    python scripts/identify_friction.py [ROBOT ...] [--duration 20] [--draw 0] [--coulomb 1] [--tanh] [--table]

ROBOT: a built-in robot's name or a robot file (default: the four robots of the friction study: paper,
examples/pr2/pr2.toml, baxter, examples/talos/talos.toml). The plant: ROBOT's robot file with every joint's
K and B off by its own uniform fraction within +-10% (seed 1000 + draw), spring damping 2 N m s/rad,
viscous 0.5 N m s/rad, Coulomb 1 N m (``--coulomb C``: C; at 0 its error is the absolute one [N m]),
breakaway (static friction) 1.3 times it at the default Stribeck velocity 0.05 rad/s, in the plant's
default stick-slip model (``--tanh``: a comparison row per robot on the tanh
model at 0.01 rad/s, no breakaway); the ``daejnea excite`` motion of the robot file (one pass of
``--duration`` s) under ``robust`` (the robot file as its model), 20-bit encoders on both sides,
differenced velocities, noise 1e-5 rad and 1e-3 rad/s. Prints one markdown table row per robot (and
plant).
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace

import numpy as np

from daejnea.identification import identify
from daejnea.identification.excite import excitation_scenario
from daejnea.identification.log import RobotLog
from daejnea.identification.motor import DerivativeFilter
from daejnea.robots import load_robot
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study.experiment import run_experiment

#: The issue's losses on the plant's default stick-slip friction (breakaway 1.3 N m).
PLANT = Dissipation(spring_damping=2.0, viscous=0.5, coulomb=1.0, static_friction=1.3)
#: The same on the tanh model (no stiction), for comparison.
TANH_PLANT = Dissipation(spring_damping=2.0, viscous=0.5, coulomb=1.0, friction_model="tanh", coulomb_velocity=0.01)
ROBOTS = ("paper", "examples/pr2/pr2.toml", "baxter", "examples/talos/talos.toml")
#: The identified values whose errors are reported (identify's names, the plant's).
VALUES = ("stiffness", "motor_inertia", "viscous", "coulomb")


def identification_errors(prior, plant: Dissipation, *, duration: float = 20.0, draw: int = 0) -> dict:
    """One pass on ``prior`` (a :class:`~daejnea.robots.DualArm`) with the plant's losses ``plant``: the
    relative errors per joint of K, B, viscous and Coulomb (the absolute error [N m s/rad, N m] of a level
    that is zero), the number of values left undetermined, the excite and simulate wall times [s] and the
    :class:`~daejnea.identification.Identification` result."""
    t0 = time.perf_counter()
    _, scenario, _ = excitation_scenario(prior, duration=duration)
    t_excite = time.perf_counter() - t0
    rng = np.random.default_rng(1000 + draw)
    truth = replace(prior, elastic=prior.elastic.scaled(stiffness_factor=1 + rng.uniform(-0.1, 0.1, prior.nv),
                                                        motor_inertia_factor=1 + rng.uniform(-0.1, 0.1, prior.nv)))
    sensing = Sensing(link_counts=2**20, motor_counts=2**20, velocity="difference", sigma_q=1e-5, sigma_theta=1e-5,
                      sigma_dq=1e-3, sigma_dtheta=1e-3, seed=draw)
    t0 = time.perf_counter()
    # the plan of the true robot (B up to 10% off the robot file's) may cross an effort limit by a little where
    # the robot file's plan stays within it (a 5 N m wrist): the motion is the robot file's all the same
    run = run_experiment(replace(scenario, robot=truth, sensing=sensing, dissipation=plant), progress=False,
                         model=prior, allow_violations=True).runs["robust"]
    t_sim = time.perf_counter() - t0
    names = prior.joint_names
    lg = RobotLog(run.log["t"], tuple(names), *(np.stack([run.log[f"{k}_{j}"] for j in names], axis=1)
                                                for k in ("q", "theta", "tau")))
    smooth = plant.coulomb_velocity if plant.friction_model == "tanh" else None
    ident = identify(lg, prior, derivatives=DerivativeFilter(coulomb_velocity=smooth))
    v = ident.values

    def error(name: str) -> np.ndarray:
        got = np.array([v[j][name] for j in names])
        level = np.broadcast_to(getattr(plant, name), got.shape)
        return np.where(level > 0, np.abs(got / np.where(level > 0, level, 1.0) - 1), np.abs(got - level))

    return {"K": np.abs(ident.robot.elastic.stiffness / truth.elastic.stiffness - 1),
            "B": np.abs(ident.robot.elastic.motor_inertia / truth.elastic.motor_inertia - 1),
            "viscous": error("viscous"), "coulomb": error("coulomb"),
            "left": sum(not f.excited[p] for f in ident.joints for p in VALUES),
            "excite_s": t_excite, "simulate_s": t_sim, "identified": ident}


def pc(x) -> str:
    return f"{100 * x:.2g}%"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("robots", nargs="*", default=ROBOTS)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--draw", type=int, default=0)
    ap.add_argument("--coulomb", type=float, default=1.0, help="the plant's Coulomb level [N m] (breakaway 1.3x)")
    ap.add_argument("--tanh", action="store_true", help="a comparison row per robot on the tanh friction model")
    ap.add_argument("--table", action="store_true", help="print identify's table")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    print("| robot | plant | K median | K worst | B median | B worst | f_v worst | f_c worst | values not determined "
          "| excite [s] | simulate [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    c = args.coulomb
    plants = [("stick-slip", PLANT if c == 1.0 else replace(PLANT, coulomb=c, static_friction=1.3 * c))]
    plants += [("tanh", TANH_PLANT if c == 1.0 else replace(TANH_PLANT, coulomb=c))] if args.tanh else []
    for spec in args.robots:
        prior = load_robot(spec)
        for label, plant in plants:
            e = identification_errors(prior, plant, duration=args.duration, draw=args.draw)
            fc = pc(e["coulomb"].max()) if c > 0 else f"{e['coulomb'].max():.2g} N m"
            name = spec if "/" not in spec else f"{spec.split('/')[-2]} example"
            print(f"| {name} | {label} | {pc(np.median(e['K']))} | {pc(e['K'].max())} | {pc(np.median(e['B']))} | "
                  f"{pc(e['B'].max())} | {pc(e['viscous'].max())} | {fc} | {e['left']} | "
                  f"{e['excite_s']:.0f} | {e['simulate_s']:.0f} |", flush=True)
            if args.table:
                print("\n".join(e["identified"].table()))


if __name__ == "__main__":
    main()
