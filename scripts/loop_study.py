"""The feedback-linearization loop under realistic sensing and plant losses: the tables of docs/loop.md.

Each row is `daejnea simulate --controller fl` with the options shown (the paper's experiment, 2 s);
prints the max object position error over the second second (after the transient) and the peak motor
torque. Runs on two processes; about a minute.
"""

from concurrent.futures import ProcessPoolExecutor

from daejnea.robots import load_robot
from daejnea.sim.plant import Dissipation
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, Task, run_experiment

N1 = dict(sigma_q=1e-5, sigma_theta=1e-5, sigma_dq=1e-3, sigma_dtheta=1e-3, seed=1)
N2 = dict(sigma_q=1e-4, sigma_theta=1e-4, sigma_dq=1e-2, sigma_dtheta=1e-2, seed=1)


def encoders(bits, velocity="difference"):
    return dict(link_counts=1 << bits, motor_counts=1 << bits, velocity=velocity)


SENSING = [("exact", {}, ""), ("noise 1e-5 rad, 1e-3 rad/s", N1, "--noise 1e-5,1e-3 --seed 1"),
           ("noise 1e-4 rad, 1e-2 rad/s", N2, "--noise 1e-4,1e-2 --seed 1"),
           ("20-bit encoders, exact velocities", encoders(20, "measured"), "--encoder-counts 1048576"),
           ("20-bit encoders, differenced", encoders(20), "--encoder-counts 1048576 --velocity difference"),
           ("16-bit encoders, differenced", encoders(16), "--encoder-counts 65536 --velocity difference"),
           ("12-bit encoders, differenced", encoders(12), "--encoder-counts 4096 --velocity difference"),
           ("delay of 1 sample", {"delay": 1}, "--delay 1"),
           ("delay of 5 samples", {"delay": 5}, "--delay 5"),
           ("20-bit encoders, differenced, delay of 2 samples", {**encoders(20), "delay": 2},
            "--encoder-counts 1048576 --velocity difference --delay 2")]
LOSSES = [("spring damping 0.5 N m s/rad", Dissipation(spring_damping=0.5), "--spring-damping 0.5"),
          ("spring damping 2", Dissipation(spring_damping=2.0), "--spring-damping 2"),
          ("spring damping 10", Dissipation(spring_damping=10.0), "--spring-damping 10"),
          ("damping 2, friction 0.5 N m s/rad + 1 N m, tanh model",
           Dissipation(spring_damping=2.0, viscous=0.5, coulomb=1.0, friction_model="tanh"),
           "--spring-damping 2 --friction 0.5,1 --friction-model tanh"),
          ("damping 2, friction 0.5 N m s/rad + 1 N m, stick-slip",
           Dissipation(spring_damping=2.0, viscous=0.5, coulomb=1.0), "--spring-damping 2 --friction 0.5,1"),
          ("the same with a breakaway of 1.3 N m",
           Dissipation(spring_damping=2.0, viscous=0.5, coulomb=1.0, static_friction=1.3),
           "--spring-damping 2 --friction 0.5,1 --static-friction 1.3")]


def run(args):
    sensing, dissipation, control = args
    robot = load_robot("paper", visuals=False)
    scenario = Scenario(robot, Task(), ControlSettings(controllers=("fl",), **control), sensing=Sensing(**sensing),
                        dissipation=dissipation)
    m = run_experiment(scenario, progress=False).runs["fl"].metrics
    return m["object_position_error_late_max_m"], m["motor_torque_peak_Nm"], m["diverged_at_s"]


def cell(result):
    err, tau, diverged = result
    return f"diverges at {diverged:.2f} s" if diverged is not None else f"{err:.1e} m, {tau:.0f} N m"


def main():
    variants = [("hold extrapolated (default)", {}), ("plain hold (--hold plain)",
                                                      {"hold_compensation": False}),
                ("velocities low-passed at 200 Hz (--velocity-filter 200)", "lp"),
                ("model observer, 300 rad/s (--observer 300)", {"observer": 300.0})]
    jobs = []
    for _, sensing, _ in SENSING:
        for _, v in variants:
            if v == "lp":
                jobs.append(({**sensing, "velocity_filter": 200.0}, Dissipation(), {}))
            else:
                jobs.append((sensing, Dissipation(), v))
    jobs += [({}, d, {}) for _, d, _ in LOSSES]
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(run, jobs))
    print("| sensing (`daejnea simulate --controller fl` options) | " + " | ".join(v for v, _ in variants) + " |")
    print("|---" * (len(variants) + 1) + "|")
    for i, (label, _, options) in enumerate(SENSING):
        row = results[i * len(variants):(i + 1) * len(variants)]
        print(f"| {label} (`{options or 'defaults'}`) | " + " | ".join(cell(r) for r in row) + " |")
    print()
    print("| plant losses, not in the controller | FL, max over 1-2 s and peak torque |")
    print("|---|---|")
    for (label, _, options), r in zip(LOSSES, results[len(SENSING) * len(variants):], strict=True):
        print(f"| {label} (`{options}`) | {cell(r)} |")


if __name__ == "__main__":
    main()
