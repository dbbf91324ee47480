"""Validation of the plant against independent engines (the paper's Section V.A, and the closed chain).

The engines are the twins of :mod:`daejnea.sim.twins` (MuJoCo, and Pinocchio's constrained dynamics).
:func:`run_validation` runs Section V.A (the 2-link elastic arm, ``-50 cos(2 pi t)`` on both motors,
2 s), the paper's dual arm holding the cube, and the same with spring damping and motor friction
(MuJoCo only); it checks each max error against its stated tolerance (:data:`TOLERANCES`) and writes
plots, a JSON of the errors and ``validate.npz``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from daejnea.core.checks import optional_import
from daejnea.core.errors import ParameterError
from daejnea.robots.contact import GraspContact
from daejnea.sim.plant import Dissipation, ElasticPlant
from daejnea.sim.twins.mujoco_twin import WELD_SOLIMP, WELD_SOLREF, MujocoTwin
from daejnea.sim.twins.pinocchio_reference import PinocchioConstraintReference

__all__ = [
    "TOLERANCES",
    "STICK_VELOCITY",
    "VALIDATION_DISSIPATION",
    "VALIDATION_STICK_SLIP",
    "section_va_plant",
    "section_va_torque",
    "closed_chain_plant",
    "closed_chain_torque",
    "compare_section_va",
    "compare_closed_chain",
    "run_validation",
    "format_validation",
]


#: The stated tolerance of each check of :func:`run_validation` (max |daejnea - engine| over the run),
#: about ten times what was measured (the engines' own errors: MuJoCo's soft weld, RK4 steps); for the
#: stick-slip check about five times (1 s measured: q 4.2e-6 rad, q' 2.6e-5 rad/s, theta 4.4e-6 rad, object
#: 3.2e-7 m; the stick state of 0.05% of the motor-samples differs, 24% stuck in both), and its last row
#: makes sure that the run has both phases: the larger share of stuck or sliding motor-samples.
TOLERANCES = {
    "V.A q [rad]": 2e-8, "V.A dq [rad/s]": 2e-6, "V.A theta [rad]": 5e-9,
    "closed/mujoco q [rad]": 3e-7, "closed/mujoco dq [rad/s]": 2e-5,
    "closed/mujoco object p [m]": 5e-8, "closed/mujoco object R [rad]": 5e-8,
    "closed/pinocchio q [rad]": 1e-9, "closed/pinocchio dq [rad/s]": 1e-7,
    "closed/pinocchio object p [m]": 1e-9, "closed/pinocchio object R [rad]": 1e-9,
    "closed/pinocchio F [N, N m]": 5e-6,
    "losses/mujoco q [rad]": 3e-7, "losses/mujoco dq [rad/s]": 2e-5, "losses/mujoco theta [rad]": 3e-7,
    "losses/mujoco object p [m]": 5e-8,
    "stick-slip/mujoco q [rad]": 2e-5, "stick-slip/mujoco dq [rad/s]": 2e-4,
    "stick-slip/mujoco theta [rad]": 2e-5, "stick-slip/mujoco object p [m]": 2e-6,
    "stick-slip/mujoco stick mismatch [-]": 0.01, "stick-slip one phase only [-]": 0.9,
}

#: The losses of the third check: spring damping, viscous and (smoothed) Coulomb friction on every motor.
VALIDATION_DISSIPATION = Dissipation(spring_damping=5.0, viscous=0.5, coulomb=2.0, coulomb_velocity=0.05,
                                     friction_model="tanh")
#: The losses of the fourth check: spring damping, viscous and Coulomb friction on every motor with stiction
#: (the stick-slip model; MuJoCo's ``frictionloss``). Under the holding torque plus ``2 sin(2 pi t)`` N m
#: every motor sticks at first, breaks away when the added torque passes the Coulomb level, and sticks
#: again around each reversal.
VALIDATION_STICK_SLIP = Dissipation(spring_damping=5.0, viscous=0.5, coulomb=1.0, friction_model="stick-slip")
#: A motor sticks in a sample when its velocity is at most this [rad/s] (the stick-slip check's count).
STICK_VELOCITY = 1e-6


# --------------------------------------------------------------------------- scenarios


def section_va_plant() -> ElasticPlant:
    """Section V.A: the 2-link elastic arm (the package's two_link_arm.urdf), K = 1000, B = 3, no gravity."""
    from daejnea.robots.paper import TWO_LINK_URDF

    model = pin.buildModelFromUrdf(str(TWO_LINK_URDF))
    return ElasticPlant(model, 1000.0, 3.0, gravity=np.zeros(3))


def section_va_torque(t, *args) -> np.ndarray:
    """Section V.A motor torques: ``-50 cos(2 pi t)`` [N m] on both joints (controller signature)."""
    return np.full(2, -50.0 * np.cos(2.0 * np.pi * t))


def closed_chain_plant(*, rigid: bool = False, dissipation: Dissipation | None = None
                       ) -> tuple[ElasticPlant, np.ndarray]:
    """The paper's dual arm holding the cube (grasp at the midpoint of the hands at q0), g = -9.8 z.

    Returns ``(plant, q0)``.
    """
    from daejnea.robots import load_robot

    arm = load_robot("paper", visuals=False)
    return (ElasticPlant(arm.closed_chain(gravity=[0.0, 0.0, -9.8]), rigid=rigid, dissipation=dissipation),
            np.array(arm.q0))


def closed_chain_torque(plant: ElasticPlant, q0, amplitude: float = 2.0):
    """``(tau(t, ...), theta0)``: static holding torque at q0 plus ``amplitude sin(2 pi t)`` [N m]
    with alternating signs along each arm (a smooth, fixed, open-loop profile)."""
    tau_s, theta0 = plant.static_torque(q0)
    sign = np.where(np.arange(plant.nv) % 2 == 0, 1.0, -1.0)

    def tau(t, *args):
        return tau_s + amplitude * np.sin(2.0 * np.pi * t) * sign

    return tau, theta0


def _max_err(a, b) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


def compare_section_va(*, duration: float = 2.0, substeps: int | None = None, timestep: float = 1e-4,
                       progress: bool = False) -> dict:
    """Run Section V.A in the plant and in MuJoCo; max errors and both runs."""
    plant = section_va_plant()
    q0 = np.zeros(2)
    ours = plant.simulate(q0, duration=duration, substeps=substeps, controller=section_va_torque,
                          progress="V.A daejnea" if progress else False)
    twin = MujocoTwin(plant, timestep=timestep)
    mj = twin.simulate(q0, duration=duration, controller=section_va_torque,
                       progress="V.A mujoco" if progress else False)
    errors = {
        "q": _max_err(ours.q, mj.q),
        "dq": _max_err(ours.dq, mj.dq),
        "theta": _max_err(ours.theta, mj.theta),
        "dtheta": _max_err(ours.dtheta, mj.dtheta),
        "q_range": float(np.abs(ours.q).max()),
    }
    return {"errors": errors, "daejnea": ours, "mujoco": mj, "substeps": ours.substeps,
            "wall_time": {"daejnea": ours.wall_time, "mujoco": mj.wall_time}}


def _pose_errors(P1, P2) -> tuple[float, float]:
    pos = float(np.abs(P1[:, :3, 3] - P2[:, :3, 3]).max())
    rot = max(float(np.linalg.norm(pin.log3(A[:3, :3].T @ B[:3, :3]))) for A, B in zip(P1, P2, strict=True))
    return pos, rot


def compare_closed_chain(*, duration: float = 2.0, substeps: int | None = None, amplitude: float = 2.0,
                         engines=("mujoco", "pinocchio"), timestep: float = 1e-4, ref_substeps: int = 4,
                         progress: bool = False, dissipation: Dissipation | None = None) -> dict:
    """The paper's dual arm holding the cube under :func:`closed_chain_torque`: plant vs engines
    (with ``dissipation``, the plant's losses; the Pinocchio reference models none)."""
    plant, q0 = closed_chain_plant(dissipation=dissipation)
    if dissipation is not None and dissipation.active and "pinocchio" in engines:
        raise ParameterError("the Pinocchio constraint reference models no dissipation: compare with MuJoCo")
    tau, theta0 = closed_chain_torque(plant, q0, amplitude)
    ours = plant.simulate(q0, theta0=theta0, duration=duration, substeps=substeps, controller=tau,
                          progress="closed chain daejnea" if progress else False)
    out: dict[str, Any] = {"daejnea": ours, "substeps": ours.substeps, "errors": {},
                           "wall_time": {"daejnea": ours.wall_time},
                           "closure": {"daejnea": ours.max_closure_error[0]}}
    out["errors"]["q_range"] = float(np.abs(ours.q - q0).max())
    runs = {}
    if "mujoco" in engines:
        # the twin of the plant's own closed chain: the weld, whatever the robot file's grasp contact
        runs["mujoco"] = MujocoTwin(plant, timestep=timestep, contact=GraspContact()).simulate(
            q0, theta0=theta0, duration=duration, controller=tau,
            progress="closed chain mujoco" if progress else False)
    if "pinocchio" in engines:
        runs["pinocchio"] = PinocchioConstraintReference(plant).simulate(
            q0, theta0=theta0, duration=duration, substeps=ref_substeps, controller=tau,
            progress="closed chain pinocchio" if progress else False)
    for name, run in runs.items():
        pos, rot = _pose_errors(ours.object_pose, run.object_pose)
        e = {"q": _max_err(ours.q, run.q), "dq": _max_err(ours.dq, run.dq),
             "theta": _max_err(ours.theta, run.theta), "object_position": pos, "object_rotation": rot}
        if run.F is not None:
            e["F"] = _max_err(ours.F, run.F)
        if dissipation is not None and dissipation.stick_slip:  # the stick phases of each motor
            ours_stuck, stuck = (np.abs(r.dtheta) <= STICK_VELOCITY for r in (ours, run))
            e["stick_mismatch"] = float(np.mean(ours_stuck != stuck))
            e["stuck_fraction"] = float(np.mean(stuck))
            out["errors"]["stuck_fraction"] = float(np.mean(ours_stuck))
        out["errors"][name] = e
        out["wall_time"][name] = run.wall_time
        assert run.closure is not None  # an engine logs the closure of a closed chain
        out["closure"][name] = float(np.max(run.closure))
        out[name] = run
    return out


def run_validation(out_dir=None, json_path=None, *, progress: bool = True, closed_duration: float = 2.0,
                   losses_duration: float = 1.0, stick_slip_duration: float = 1.0) -> dict:
    """Validate the plant: Section V.A against MuJoCo, the closed chain against MuJoCo and Pinocchio, and
    the closed chain with :data:`VALIDATION_DISSIPATION` (tanh friction) and with
    :data:`VALIDATION_STICK_SLIP` (stick-slip friction, MuJoCo's ``frictionloss``; ``stick_slip_duration``
    long, which must hold both phases) against MuJoCo.

    Returns the summary (the JSON content): per scenario its errors, and ``checks``, one row per
    comparison ``{"name", "value", "tolerance", "ok"}`` against :data:`TOLERANCES`, and ``passed``. With
    ``out_dir``, writes the figures (like the paper's figs 6-7) ``va_positions.png``, ``va_errors.png``,
    ``closed_chain_positions.png``, ``closed_chain_errors.png`` and ``validate.npz`` (keys ``t`` and
    ``<engine>_q``, ``<engine>_dq``, ``<engine>_theta`` (T, 2) for engine in (daejnea, mujoco), Section
    V.A); with ``json_path``, the summary as JSON.
    """
    optional_import("mujoco", "validate", "the MuJoCo twin (daejnea validate)")  # before any work
    va = compare_section_va(progress=progress)
    cc = compare_closed_chain(duration=closed_duration, progress=progress)
    lo = compare_closed_chain(duration=losses_duration, progress=progress, engines=("mujoco",),
                              dissipation=VALIDATION_DISSIPATION)
    ss = compare_closed_chain(duration=stick_slip_duration, progress=progress, engines=("mujoco",),
                              dissipation=VALIDATION_STICK_SLIP)
    summary: dict[str, Any] = {
        "section_va": {"errors": va["errors"], "substeps": va["substeps"], "wall_time": va["wall_time"],
                       "duration": 2.0, "dt": 1e-3, "mujoco_timestep": 1e-4},
        "closed_chain": {"errors": cc["errors"], "substeps": cc["substeps"], "wall_time": cc["wall_time"],
                         "closure": cc["closure"], "duration": closed_duration, "dt": 1e-3,
                         "mujoco_timestep": 1e-4, "mujoco_weld_solref": list(WELD_SOLREF),
                         "mujoco_weld_solimp": list(WELD_SOLIMP)},
        "losses": {"errors": lo["errors"], "substeps": lo["substeps"], "wall_time": lo["wall_time"],
                   "closure": lo["closure"], "duration": losses_duration,
                   "dissipation": VALIDATION_DISSIPATION.describe()},
        "stick_slip": {"errors": ss["errors"], "substeps": ss["substeps"], "wall_time": ss["wall_time"],
                       "closure": ss["closure"], "duration": stick_slip_duration,
                       "dissipation": VALIDATION_STICK_SLIP.describe(), "stick_velocity": STICK_VELOCITY},
    }
    values = {"V.A q [rad]": va["errors"]["q"], "V.A dq [rad/s]": va["errors"]["dq"],
              "V.A theta [rad]": va["errors"]["theta"]}
    values["stick-slip/mujoco stick mismatch [-]"] = ss["errors"]["mujoco"]["stick_mismatch"]
    stuck = ss["errors"]["stuck_fraction"]
    values["stick-slip one phase only [-]"] = max(stuck, 1.0 - stuck)
    for scenario, result in (("closed", cc), ("losses", lo), ("stick-slip", ss)):
        for eng in ("mujoco", "pinocchio"):
            e = result["errors"].get(eng)
            if e:
                values.update({f"{scenario}/{eng} q [rad]": e["q"], f"{scenario}/{eng} dq [rad/s]": e["dq"],
                               f"{scenario}/{eng} theta [rad]": e["theta"],
                               f"{scenario}/{eng} object p [m]": e["object_position"],
                               f"{scenario}/{eng} object R [rad]": e["object_rotation"]})
                if "F" in e:
                    values[f"{scenario}/{eng} F [N, N m]"] = e["F"]
    summary["checks"] = [{"name": name, "value": values[name], "tolerance": tol, "ok": bool(values[name] <= tol)}
                         for name, tol in TOLERANCES.items() if name in values]
    summary["passed"] = all(c["ok"] for c in summary["checks"])

    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        from daejnea.viz.plots import plot_joint_comparison

        ours, mj = va["daejnea"], va["mujoco"]
        np.savez(out / "validate.npz", t=ours.t,
                 daejnea_q=ours.q, daejnea_dq=ours.dq, daejnea_theta=ours.theta,
                 mujoco_q=mj.q, mujoco_dq=mj.dq, mujoco_theta=mj.theta)
        files = plot_joint_comparison(out / "va", ours.t,
                                      {"daejnea": (ours.q, ours.dq), "MuJoCo": (mj.q, mj.dq)},
                                      ["joint 1", "joint 2"],
                                      "Section V.A: 2-link elastic arm, tau = -50 cos(2 pi t)")
        series = {"daejnea": (cc["daejnea"].q, cc["daejnea"].dq)}
        for eng, label in (("mujoco", "MuJoCo"), ("pinocchio", "Pinocchio constraints")):
            if eng in cc:
                series[label] = (cc[eng].q, cc[eng].dq)
        files += plot_joint_comparison(out / "closed_chain", cc["daejnea"].t, series,
                                       [f"a{i}" for i in range(1, 8)] + [f"b{i}" for i in range(1, 8)],
                                       "Dual arm holding the cube: holding torque + 2 sin(2 pi t)")
        summary["files"] = [str(f) for f in files] + [str(out / "validate.npz")]
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(summary, indent=2))
    return summary


def format_validation(summary: dict) -> list[str]:
    """The lines of the validation table: each check, its tolerance and whether it holds."""
    lines = ["validation of daejnea.sim.plant (max |daejnea - engine| over the run, against its tolerance)"]
    for c in summary["checks"]:
        lines.append(f"  {c['name']:34s} {c['value']:10.3e}  <= {c['tolerance']:.0e}  "
                     f"{'ok' if c['ok'] else 'EXCEEDED'}")
    for key, label in (("closed_chain", "closed chain"), ("losses", "with losses"),
                       ("stick_slip", "stick-slip")):
        part = summary[key]
        lines.append(f"  closure residual max [m|rad], {label}: "
                     + ", ".join(f"{k} {v:.2e}" for k, v in part["closure"].items()))
    wall = [("V.A", summary["section_va"]["wall_time"]), ("closed chain", summary["closed_chain"]["wall_time"]),
            ("with losses", summary["losses"]["wall_time"]), ("stick-slip", summary["stick_slip"]["wall_time"])]
    lines.append("  wall time [s]: " + "; ".join(label + " " + ", ".join(f"{k} {v:.2f}" for k, v in w.items())
                                                 for label, w in wall))
    ss = summary["stick_slip"]["errors"]
    lines.append(f"  stick-slip: motor-samples stuck, daejnea {ss['stuck_fraction']:.1%}, MuJoCo "
                 f"{ss['mujoco']['stuck_fraction']:.1%} (|theta'| <= {summary['stick_slip']['stick_velocity']:g} "
                 "rad/s)")
    failed = [c["name"] for c in summary["checks"] if not c["ok"]]
    lines.append("every check holds" if not failed else f"{len(failed)} check(s) exceed their tolerance: "
                 + ", ".join(failed))
    return lines
