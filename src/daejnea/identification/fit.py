"""Identify a robot's elastic joints and payload from a log, and write the identified robot file."""

from __future__ import annotations

import logging
import math
import os
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from daejnea.config.schema import keys
from daejnea.core.errors import ParameterError
from daejnea.identification.log import LogError, RobotLog, read_log
from daejnea.identification.motor import MOTOR_PARAMETERS, DerivativeFilter, JointFit, fit_motor_side
from daejnea.identification.payload_fit import PayloadFit, fit_payload
from daejnea.robots import DualArm, JointLosses

#: The drive-loss keys a robot file's elastic tables take (:class:`~daejnea.robots.JointLosses`).
LOSS_KEYS = keys(JointLosses, readable=True)

__all__ = ["Identification", "identify"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Identification:
    """What :func:`identify` found.

    ``joints``: per arm joint a :class:`~daejnea.identification.motor.JointFit` (values, standard errors,
    residual, condition number, which parameters the log excites); ``payload``: a
    :class:`~daejnea.identification.payload_fit.PayloadFit` or None; ``prior``: the robot it started from;
    ``robot``: the prior with every identified, excited and physically valid value in place (K, B and
    the drive's losses per joint; the payload's mass and centre of mass and, when excited, its inertia); ``log``: the
    :class:`~daejnea.identification.log.RobotLog`; ``derivatives``: the
    :class:`~daejnea.identification.motor.DerivativeFilter` used; ``warnings``: one line per parameter the log
    does not determine (that parameter keeps the prior's value).
    """

    joints: list[JointFit]
    payload: PayloadFit | None
    prior: DualArm
    robot: DualArm
    log: RobotLog
    derivatives: DerivativeFilter
    warnings: list[str]

    @property
    def values(self) -> dict:
        return {f.joint: dict(f.values) for f in self.joints}

    @property
    def std_errors(self) -> dict:
        return {f.joint: dict(f.std_errors) for f in self.joints}

    @property
    def residuals(self) -> dict:
        """Per joint, the RMS of the torque the fit leaves unexplained [N m]."""
        return {f.joint: f.residual_rms for f in self.joints}

    def table(self) -> list[str]:
        """The fit as text lines: each value, its standard error and the prior's; the condition number."""
        K, B = self.prior.elastic.vectors(self.prior.nv)
        idx = {n: k for k, n in enumerate(self.prior.joint_names)}
        head = (f"{'joint':<26}{'K [N m/rad]':>14}{'+-':>10}{'prior':>10}{'B [kg m^2]':>13}{'+-':>10}{'prior':>9}"
                f"{'D':>10}{'f_v':>10}{'f_c':>10}{'f_s - f_c':>10}{'v_s':>7}{'cond':>8}{'resid. [N m]':>14}")
        lines = [head]
        for f in self.joints:
            k = idx[f.joint]
            v, e, x = f.values, f.std_errors, f.excited

            def cell(name, width, fmt, v=v, x=x):
                if name not in v:
                    return f"{'-':>{width}}"
                return f"{format(v[name], fmt) + ('' if x[name] else '?'):>{width}}"

            lines.append(f"{f.joint:<26}{cell('stiffness', 14, '.6g')}{e.get('stiffness', math.nan):>10.2g}"
                         f"{K[k]:>10.6g}{cell('motor_inertia', 13, '.5g')}{e.get('motor_inertia', math.nan):>10.2g}"
                         f"{B[k]:>9.4g}{cell('spring_damping', 10, '.3g')}{cell('viscous', 10, '.3g')}"
                         f"{cell('coulomb', 10, '.3g')}{cell('stribeck', 10, '.3g')}"
                         f"{format(v['stribeck_velocity'], '.2g') if x.get('stribeck') else '-':>7}"
                         f"{f.condition:>8.3g}{f.residual_rms:>14.3g}")
        lines.append("'?': not determined by this log (the prior's value is kept)")
        p = self.payload
        if p is not None:
            prior = self.prior.payload
            lines.append(f"payload: mass {p.mass:.6g} +- {p.mass_se:.2g} kg (prior {prior.mass:.6g})"
                         f"{'' if p.excited['mass'] else '?'}; centre of mass "
                         f"[{', '.join(f'{c:.4g}' for c in p.com)}] +- [{', '.join(f'{c:.1g}' for c in p.com_se)}] m "
                         f"(prior [{', '.join(f'{c:.4g}' for c in prior.com)}]){'' if p.excited['com'] else '?'}; "
                         f"inertia {'identified' if p.excited['inertia'] else 'not determined (prior kept)'}; "
                         f"condition {p.condition:.3g}")
        return lines

    def write(self, path) -> Path:
        """The prior's robot file with the identified values in place, and a header that records the log
        (path, SHA-256, duration) and the fit. It loads with ``daejnea info --robot``."""
        path = Path(path).expanduser().resolve()
        text = self.prior.robot_file_text
        if text is None or self.prior.robot_file is None:
            raise ParameterError("Identification.write: the prior robot was not loaded from a robot file")
        data = tomllib.loads(text)
        folder = Path(self.prior.robot_file).parent
        urdf = data["urdf"]
        if not urdf.startswith("package://") and not Path(urdf).is_absolute():
            data["urdf"] = os.path.relpath(folder / urdf, path.parent)
        if "package_dirs" in data:
            data["package_dirs"] = [os.path.relpath(folder / d, path.parent) for d in data["package_dirs"]]
        elastic = data.setdefault("elastic", {})
        tables = elastic.setdefault("joints", {})
        robot = self.robot
        K, B = robot.elastic.vectors(robot.nv)
        losses = robot.elastic.losses
        v = losses.vectors(robot.nv) if losses.active else None
        for k, name in enumerate(robot.joint_names):
            tables[name] = {"stiffness": float(K[k]), "motor_inertia": float(B[k])}
            if v is not None:  # the drive's losses beside K and B (JointLosses' keys)
                tables[name].update({key: float(getattr(v, key)[k]) for key in LOSS_KEYS})
        pl = robot.payload
        payload = data.setdefault("payload", {})
        payload["mass"] = float(pl.mass)
        payload["com"] = [float(c) for c in pl.com]
        inertia = np.asarray(pl.inertia, float)
        payload["inertia"] = {key: float(inertia[i, j]) for key, (i, j) in
                              {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2),
                               "izz": (2, 2)}.items()}
        lg = self.log
        header = [f"# identified by daejnea identify from the log {lg.source}" + (f" (run {lg.run})" if lg.run else ""),
                  f"#   sha256 {lg.sha256}, {lg.t.size} samples over {lg.duration:.6g} s",
                  f"#   prior: {self.prior.robot_file}",
                  f"#   derivatives: {self.derivatives.describe()}, then central differences"]
        header += [f"#   {line}" for line in self.table()]
        header += [f"#   warning: {w}" for w in self.warnings]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(header) + "\n" + _toml(data))
        return path


def identify(log, robot, *, derivatives: DerivativeFilter | None = None, losses: bool = True,
             payload: bool = True, run: str | None = None) -> Identification:
    """Identify ``robot``'s elastic joints (and payload) from ``log`` (a path or a
    :class:`~daejnea.identification.log.RobotLog`; ``run``: the run of a ``runs.npz``).

    Per arm joint the motor side, :func:`~daejnea.identification.motor.fit_motor_side` (K, B, and with
    ``losses`` the drive's :class:`~daejnea.robots.JointLosses`: spring damping, viscous and Coulomb
    friction and, where the log determines it, the static level and its Stribeck velocity); then, with ``payload``
    the payload from the link side (:func:`~daejnea.identification.payload_fit.fit_payload`).
    A parameter the log does not determine keeps the prior's value, with a warning naming the joint
    and the parameter; a K or B that is not positive is never used. The payload's fit uses each joint's
    K as identified (the prior's where it is not determined: such a joint carries little load).
    """
    flt = DerivativeFilter() if derivatives is None else derivatives
    lg = log if isinstance(log, RobotLog) else read_log(log, run=run)
    names = list(robot.joint_names)
    extra = [j for j in lg.joints if j not in names]
    if extra:
        raise LogError(f"log {lg.source}: joint(s) {extra} are not joints of robot {robot.name!r} "
                       f"({', '.join(names)})")
    lg = lg.select(names)
    fit = tuple(MOTOR_PARAMETERS) if losses else ("motor_inertia", "stiffness")
    joints = fit_motor_side(lg, flt, fit=fit)
    K = np.array(robot.elastic.stiffness, float)
    B = np.array(robot.elastic.motor_inertia, float)
    prior_losses = robot.elastic.losses.vectors(robot.nv)
    found_losses = {key: np.array(getattr(prior_losses, key)) for key in LOSS_KEYS}
    warnings = []
    for k, f in enumerate(joints):
        for name, unit in MOTOR_PARAMETERS.items():
            if name in f.excited and not f.excited[name] and name != "stribeck":
                kept = {"stiffness": K[k], "motor_inertia": B[k]}.get(name)
                kept = float(getattr(prior_losses, name)[k]) if kept is None else kept
                warnings.append(f"joint {f.joint}: the log does not determine {name} ({f.values[name]:.4g} +- "
                                f"{f.std_errors[name]:.2g} {unit}); kept the prior's {kept:g}")
        if f.excited["stiffness"]:
            K[k] = f.values["stiffness"]
        if f.excited["motor_inertia"]:
            B[k] = f.values["motor_inertia"]
        for name in ("spring_damping", "viscous", "coulomb"):
            if f.excited.get(name) and f.values[name] >= 0.0:
                found_losses[name][k] = f.values[name]
        if f.excited.get("coulomb") and f.values["coulomb"] >= 0.0:  # the static level: Coulomb + the excess
            excess = f.values["stribeck"] if f.excited.get("stribeck") else 0.0
            found_losses["static_friction"][k] = f.values["coulomb"] + excess
            if excess:
                found_losses["stribeck_velocity"][k] = f.values["stribeck_velocity"]
        found_losses["static_friction"][k] = max(found_losses["static_friction"][k], found_losses["coulomb"][k])
    for w in warnings:
        logger.warning(w)
    elastic = replace(robot.elastic, stiffness=K, motor_inertia=B, losses=JointLosses(**found_losses))
    found = replace(robot, elastic=elastic)
    pfit = None
    if payload:  # with each joint's K as identified, the prior's where the log does not determine it
        pfit = fit_payload(lg, robot.closed_chain(), K, flt, damping=found_losses["spring_damping"])
        p = robot.payload
        mass = pfit.mass if pfit.excited["mass"] else p.mass
        com = pfit.com if pfit.excited["com"] and pfit.excited["mass"] else p.com
        inertia = pfit.inertia if all(pfit.excited.values()) else p.inertia
        for key in ("mass", "com", "inertia"):
            if not pfit.excited[key]:
                warnings.append(f"payload: the log does not determine its {key}; kept the prior's")
                logger.warning(warnings[-1])
        found = replace(found, payload=type(p)(float(mass), np.asarray(inertia, float), p.size, np.asarray(com)))
    return Identification(joints, pfit, robot, found, lg, flt, warnings)


def _toml(data: dict) -> str:
    """A TOML document of ``data`` (strings, numbers, booleans, lists of them, nested tables)."""
    lines: list[str] = []

    def key(k: str) -> str:
        return k if k.replace("_", "").replace("-", "").isalnum() else '"' + k.replace('"', '\\"') + '"'

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float, np.floating, np.integer)):
            return repr(float(v)) if isinstance(v, (float, np.floating)) else str(int(v))
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(f"cannot write {v!r} as TOML")

    def table(prefix: str, d: dict):
        scalars = {k: v for k, v in d.items() if not (isinstance(v, dict) and _is_table(k, v))}
        if prefix:
            lines.append(f"\n[{prefix}]")
        lines.extend(f"{key(k)} = {value(v)}" for k, v in scalars.items())
        for k, v in d.items():
            if isinstance(v, dict) and _is_table(k, v):
                table(f"{prefix}.{key(k)}" if prefix else key(k), v)

    table("", data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table(name: str, d: dict) -> bool:
    """Dicts written as [tables]; small numeric ones (the payload's inertia) stay inline."""
    return not (name == "inertia" and all(isinstance(v, (int, float)) for v in d.values()))
