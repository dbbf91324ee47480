"""Reproduce the results table of docs/results.md: the Section V.B experiment under several settings.

Each row is `daejnea simulate` with the options shown; prints a Markdown table.
"""

from daejnea.robots import load_robot
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, run_experiment

ENCODERS = {"link_counts": 1 << 20, "motor_counts": 1 << 20, "velocity": "difference"}
ROWS = [  # label, robot, control settings, sensing
    ("exact model", "paper", {}, {}),
    ("exact model, CT at 2 rad/s (--ct-poles -2,-2)", "paper", {"ct_poles": (-2.0, -2.0), "controllers": ("ct",)}, {}),
    ("5% model error (--model-error 0.05)", "paper", {"model_error": 0.05, "ct_poles": (-2.0, -2.0)}, {}),
    ("20% model error (--model-error 0.2)", "paper", {"model_error": 0.2, "ct_poles": (-2.0, -2.0)}, {}),
    ("Baxter (--robot baxter)", "baxter", {}, {}),
    ("20-bit encoders, differenced velocities (--encoder-counts 1048576 --velocity difference)", "paper",
     {"ct_poles": (-2.0, -2.0)}, ENCODERS),
    ("the same through the model observer (--observer 300)", "paper",
     {"ct_poles": (-2.0, -2.0), "observer": 300.0}, ENCODERS),
    ("noise 1e-5 rad, 1e-3 rad/s (--noise 1e-5,1e-3)", "paper", {"ct_poles": (-2.0, -2.0)},
     {"sigma_q": 1e-5, "sigma_theta": 1e-5, "sigma_dq": 1e-3, "sigma_dtheta": 1e-3}),
]
KEYS = ["object_position_error_max_m", "object_position_error_rms_m", "object_position_error_late_max_m",
        "object_orientation_error_max_rad", "joint_error_max_rad", "motor_torque_peak_Nm",
        "internal_force_peak_N"]


def main():
    print("| run | controller | object position max [m] | rms [m] | max over 1-2 s [m] | orientation max [rad] "
          "| joint max [rad] | motor torque peak [N m] | internal force peak [N] |")
    print("|---" * 9 + "|")
    robots = {}
    for label, robot, kw, sensing in ROWS:
        robots.setdefault(robot, load_robot(robot, visuals=False))
        scenario = Scenario(robots[robot], control=ControlSettings(**kw), sensing=Sensing(**sensing))
        result = run_experiment(scenario, progress=False)
        for name, run in result.runs.items():
            m = run.metrics
            control = result.scenario.control
            speed = {"fl": -control.fl_poles[0], "ct": -control.ct_poles[0], "robust": control.robust.bandwidth}[name]
            ctrl = f"{name}, {speed:g} rad/s"
            if m["diverged_at_s"] is not None:
                print(f"| {label} | {ctrl} | diverges at t = {m['diverged_at_s']:.2f} s |" + " |" * 6)
                continue
            print(f"| {label} | {ctrl} | " + " | ".join(_number(m[k]) for k in KEYS) + " |")


def _number(x: float) -> str:
    """Two digits as docs/results.md writes them: 4.5e-3, 0.20, 87, 1100."""
    if x >= 100:
        return f"{float(f'{x:.2g}'):.0f}"
    if x >= 0.1:
        return f"{x:.0f}" if x >= 10 else f"{x:.1f}" if x >= 1 else f"{x:.2f}"
    mantissa, exponent = f"{x:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


if __name__ == "__main__":
    main()
