"""Reproduce the README's results table: the Section V.B experiment under several settings.

Each row is `daejnea simulate` with the options shown; prints a Markdown table.
"""

from daejnea.robots import load_robot
from daejnea.sim.sensing import Sensing
from daejnea.study import ControlSettings, Scenario, run_experiment

ENCODERS = {"link_counts": 1 << 20, "motor_counts": 1 << 20, "velocity": "difference"}
ROWS = [  # label, robot, control settings, sensing
    ("exact model", "paper", {}, {}),
    ("exact model, CT at 2 rad/s (--ct-poles -2,-2)", "paper", {"ct_poles": (-2.0, -2.0)}, {}),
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
            poles = result.scenario.control.fl_poles if name == "fl" else result.scenario.control.ct_poles
            ctrl = f"{name} ({-poles[0]:g} rad/s)"
            if m["diverged_at_s"] is not None:
                print(f"| {label} | {ctrl} | diverges at t = {m['diverged_at_s']:.2f} s |" + " |" * 6)
                continue
            print(f"| {label} | {ctrl} | " + " | ".join(f"{m[k]:.2g}" for k in KEYS) + " |")


if __name__ == "__main__":
    main()
