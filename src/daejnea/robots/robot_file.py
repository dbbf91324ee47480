"""Robot files: one elastic dual arm described in TOML, next to its URDF.

The keys (every table and key is checked; an unknown one is an error that lists the valid ones)::

    name = "my-robot"                         # optional (default: the file's stem)
    description = "..."                       # optional, free text
    urdf = "my_robot.urdf"                    # relative to this file, absolute, or package://PKG/path
    package_dirs = ["../share"]               # optional: more folders for package:// URIs
    ee_frames = ["left_tool", "right_tool"]   # the hand frames of arm a, arm b
    gravity = [0.0, 0.0, -9.81]               # optional [m/s^2], base axes (default Pinocchio's)

    [locked_joints]                           # joints in neither arm (or in both, a torso), held here [rad or m]
    head_pan = 0.0

    [q0]                                      # the initial configuration: every arm joint [rad or m]
    left_s0 = 0.4

    [elastic.default]                         # optional, for arm joints not listed below
    stiffness = 1000.0                        # K [N m/rad]
    motor_inertia = 0.05                      # B [kg m^2], reflected to the joint
    spring_damping = 2.0                      # optional drive losses (default 0: lossless) [N m s/rad]:
                                              #   tau_e = K (theta - q) + D (theta' - q')
    viscous = 0.5                             # motor viscous friction [N m s/rad]
    coulomb = 1.0                             # motor Coulomb friction [N m]
    static_friction = 1.3                     # breakaway torque [N m], >= coulomb (default: coulomb)
    stribeck_velocity = 0.05                  # [rad/s]: static decays to Coulomb as exp(-(w / v_s)^2)
    load_friction = 0.0                       # [-]: adds load_friction |tau_e| to the friction levels
    [elastic.joints.left_w2]                  # per joint (any key; the others from [elastic.default])
    stiffness = 300.0
    motor_inertia = 0.01
    coulomb = 0.3

    [payload]
    mass = 1.0                                # [kg]
    com = [0.0, 0.0, 0.0]                     # optional: centre of mass in the object frame [m]
    inertia = { ixx = 0.01, ixy = 0.0, ixz = 0.0, iyy = 0.01, iyz = 0.0, izz = 0.01 }  # about the com [kg m^2]
    size = [0.2, 0.3, 0.2]                    # the box drawn in the viewer [m]

    [grasp]                                   # optional: the object frame in hand a's frame (URDF origin)
    xyz = [0.0, 0.0, 0.15]                    # [m]
    rpy = [0.0, 0.0, 0.0]                     # [rad]
    contact = "weld"                          # optional: "weld" (default) or "friction", with friction,
                                              #  margin, max_squeeze, [grasp.hand_a], [grasp.hand_b]
                                              #  (daejnea.robots.contact)

    [limits.joints.left_w2]                   # optional: override the URDF's limits of a joint
    position = [-1.5, 1.5]                    # [rad or m]
    velocity = 2.0                            # [rad/s or m/s]
    effort = 15.0                             # motor torque [N m or N]
    torque_rate = 2000.0                      # motor torque rate the drive allows [N m/s or N/s]
    [limits.default]                          # optional: for every arm joint not given one above
    torque_rate = 5000.0                      # [N m/s or N/s] (none by default)

Without ``[grasp]``, the object frame is midway between the hands at q0, with hand a's axes.
Instead of ``[q0]``, a file may give the object's initial pose and both grasps; q0 then comes from
inverse kinematics (per arm, within the joint limits, from ``[ik_seed]`` and then from further
deterministic starts, :func:`solve_initial_configuration`)::

    [initial_object]                          # the object frame in the base [m, rad]
    xyz = [0.6, 0.0, 0.3]
    rpy = [0.0, 0.0, 0.0]
    [grasp]                                   # the object frame in hand a's frame (required here)
    xyz = [0.0, 0.0, 0.15]
    [grasp_b]                                 # the object frame in hand b's frame (required here)
    xyz = [0.0, 0.0, 0.15]
    rpy = [0.0, 3.141592653589793, 0.0]
    [ik_seed]                                 # optional: arm joint -> value [rad or m] (default: 0, or
    left_e1 = 1.2                             #  the middle of the joint's range when 0 is outside it)

Every error is a :class:`~daejnea.core.errors.RobotFileError` that names the file, the key or joint, the
value and what is valid.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from daejnea.config.schema import keys, read_table
from daejnea.config.toml import Table, read_toml
from daejnea.core.errors import DaejneaError, ParameterError, RobotFileError
from daejnea.core.geometry import pose_from_xyz_rpy
from daejnea.robots.builtin import BUILTIN_ROBOTS, builtin_robot_file
from daejnea.robots.contact import read_grasp_contact
from daejnea.robots.dual_arm import DualArm
from daejnea.robots.losses import JointLosses
from daejnea.robots.parameters import ElasticJoints, Payload
from daejnea.robots.reduction import check_locked_joints
from daejnea.robots.urdf import package_dirs, read_urdf, resolve_package_uri

__all__ = ["ROBOT_FILE_KEYS", "load_robot", "load_robot_file", "solve_initial_configuration"]

log = logging.getLogger(__name__)

#: The keys of a robot file's top level.
ROBOT_FILE_KEYS = ("name", "description", "urdf", "package_dirs", "ee_frames", "gravity", "locked_joints",
                   "q0", "initial_object", "ik_seed", "elastic", "payload", "grasp", "grasp_b", "limits")
_LOSS_KEYS = keys(JointLosses, readable=True)
_ELASTIC_KEYS = ("stiffness", "motor_inertia", *_LOSS_KEYS)
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_POSE_KEYS = ("xyz", "rpy")
_GRASP_KEYS = (*_POSE_KEYS, "contact", "friction", "margin", "max_squeeze", "hand_a", "hand_b")
_LIMIT_KEYS = ("position", "velocity", "effort", "torque_rate")
#: Hand pose accuracy required of the initial-object inverse kinematics [m, rad].
IK_TOLERANCE = 1e-10


def load_robot(spec, *, visuals: bool = False) -> DualArm:
    """A dual arm from ``spec``: a built-in robot's name (``"paper"``, ``"baxter"``) or a robot file.

    visuals: also read the URDF's meshes into ``visual_model`` (seconds for a large robot; a viewer that
    needs them loads them itself, :meth:`~daejnea.robots.DualArm.viewer_models`)."""
    spec_s = str(spec)
    if spec_s in BUILTIN_ROBOTS:
        return load_robot_file(builtin_robot_file(spec_s), visuals=visuals)
    path = Path(spec_s)
    if path.suffix.lower() == ".urdf":
        raise RobotFileError(path, None, "this is a URDF; daejnea needs a robot file (TOML) that adds the hands, "
                                         "the elastic joints, the payload and q0 to it. Write one with: "
                                         f"daejnea robot-template {spec_s} --out {path.with_suffix('.toml').name}")
    if path.suffix.lower() != ".toml" and not path.exists():
        raise RobotFileError(path, None, f"not a built-in robot ({', '.join(BUILTIN_ROBOTS)}) and no such robot "
                                         f"file")
    return load_robot_file(path, visuals=visuals)


def _pose(table: Table | None) -> np.ndarray:
    if table is None:
        return np.eye(4)
    return pose_from_xyz_rpy(table.vector("xyz", 3, default=(0, 0, 0), unit="m"),
                             table.vector("rpy", 3, default=(0, 0, 0), unit="rad"))


def _urdf_path(top: Table, folder: Path, dirs: list[Path]) -> Path:
    spec = top.string("urdf", required=True, what="the URDF: a path relative to this file, absolute, or "
                                                   "package://PKG/path")
    if spec.startswith("package://"):
        try:
            return resolve_package_uri(spec, [folder, *dirs])
        except DaejneaError as exc:
            raise top.fail("urdf", str(exc)) from None
    path = Path(spec).expanduser()
    path = path if path.is_absolute() else folder / path
    if not path.is_file():
        raise top.fail("urdf", f"no such file: {path.resolve()}")
    return path.resolve()


def _joint_table(top: Table, key: str, names: list[str], what: str) -> dict[str, float] | None:
    """A table ``joint = value`` whose joints must be among ``names``."""
    t = top.table(key, None)
    if t is None:
        return None
    for k in t.keys():
        if k not in names:
            raise t.fail(k, f"{k!r} is not {what}; valid joints: {', '.join(names)}")
    return t.numbers_by_name("rad or m")


def _elastic(top: Table, arm_names: list[str]) -> ElasticJoints:
    el = top.table("elastic", ("default", "joints"), required=True,
                   what="the elastic joints: [elastic.default] and/or [elastic.joints.NAME] with stiffness "
                        "[N m/rad] and motor_inertia [kg m^2]")
    default = el.table("default", _ELASTIC_KEYS)
    d = {}
    tables = {}  # joint -> its [elastic.joints.NAME] table
    if default is not None:
        d["stiffness"] = default.number("stiffness", unit="N m/rad", positive=True)
        d["motor_inertia"] = default.number("motor_inertia", unit="kg m^2", positive=True)
    per = {}
    joints = el.table("joints", None)
    if joints is not None:
        for name in joints.keys():
            if name not in arm_names:
                raise joints.fail(name, f"{name!r} is not an arm joint; valid joints: {', '.join(arm_names)}")
            t = tables[name] = joints.table(name, _ELASTIC_KEYS, required=True)  # present: a key of joints
            per[name] = {"stiffness": t.number("stiffness", unit="N m/rad", positive=True),
                         "motor_inertia": t.number("motor_inertia", unit="kg m^2", positive=True)}
    K: list[float] = []
    B: list[float] = []
    # per arm joint, the table its value comes from
    source: dict[str, list[Table | None]] = {"stiffness": [], "motor_inertia": []}
    for name in arm_names:
        for key, out, unit in (("stiffness", K, "N m/rad"), ("motor_inertia", B, "kg m^2")):
            v = per.get(name, {}).get(key)
            source[key].append(default if v is None else tables[name])
            v = d.get(key) if v is None else v
            if v is None:
                raise RobotFileError(top.path, f"[elastic.joints.{name}] {key}",
                                     f"missing for arm joint {name!r} [{unit}], and [elastic.default] gives no "
                                     f"{key}; give it for this joint or in [elastic.default]")
            out.append(v)
    losses = _losses(default, tables, arm_names)
    try:
        return ElasticJoints(np.array(K), np.array(B), losses)
    except DaejneaError as exc:  # the checks above come first; whichever rejects a value, name its table
        # (only a ParameterError names a field and an index, and then its value too)
        field = exc.field if isinstance(exc, ParameterError) else None
        i = exc.index if isinstance(exc, ParameterError) else None
        if field not in source or i is None:
            raise RobotFileError(top.path, "[elastic]", str(exc)) from None
        assert isinstance(exc, ParameterError) and field is not None and exc.value is not None
        unit = "N m/rad" if field == "stiffness" else "kg m^2"
        value = float(exc.value)
        table = source[field][i]
        assert table is not None  # a value came from this table (else the loop above raised)
        raise table.fail(field, f"must be > 0 [{unit}]" if np.isfinite(value) else
                         f"expected a finite number [{unit}]") from None


def _losses(default: Table | None, tables: dict[str, Table], arm_names: list[str]) -> JointLosses:
    """The drives' losses (:class:`~daejnea.robots.losses.JointLosses`) of ``[elastic.default]`` and the
    ``[elastic.joints.NAME]`` tables: per arm joint its own table's value, else the default's, else the
    lossless default (``static_friction``: the joint's Coulomb level). Each key is read as its field
    declares; a breakaway torque below the Coulomb level names the table that gives it."""
    given = {name: read_table(t, JointLosses) for name, t in tables.items()}
    base = {} if default is None else read_table(default, JointLosses)
    if not base and not any(given.values()):
        return JointLosses()
    zero = JointLosses()
    columns: dict[str, list[float]] = {k: [] for k in _LOSS_KEYS}
    for name in arm_names:
        own = given.get(name, {})
        row = {k: own.get(k, base.get(k, getattr(zero, k))) for k in _LOSS_KEYS}
        if row["static_friction"] is None:
            row["static_friction"] = row["coulomb"]
        elif row["static_friction"] < row["coulomb"]:
            table = tables[name] if "static_friction" in own else default
            assert table is not None  # static_friction came from one of the two tables
            raise table.fail("static_friction", f"the breakaway torque static_friction = {row['static_friction']:g} "
                                                f"N m of joint {name!r} is below its Coulomb level "
                                                f"{row['coulomb']:g} N m: it must be >= coulomb")
        for k in _LOSS_KEYS:
            columns[k].append(row[k])
    return JointLosses(**{k: np.array(v) for k, v in columns.items()})


def _payload(top: Table) -> Payload:
    p = top.table("payload", ("mass", "com", "inertia", "size"), required=True,
                  what="the grasped object: mass, com, inertia, size")
    mass = p.number("mass", required=True, unit="kg", positive=True)
    com = p.vector("com", 3, default=(0, 0, 0), unit="m")
    it = p.table("inertia", _INERTIA_KEYS, required=True,
                 what="{ ixx, ixy, ixz, iyy, iyz, izz } about the centre of mass [kg m^2]")
    v = {k: it.number(k, required=True, unit="kg m^2") for k in _INERTIA_KEYS}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    size = p.vector("size", 3, required=True, unit="m", what="the box drawn in the viewer, 3 edge lengths")
    if np.any(size <= 0):
        raise p.fail("size", "every edge length must be > 0 [m]")
    try:
        return Payload(mass, inertia, size, com)
    except DaejneaError as exc:
        raise RobotFileError(top.path, "[payload] inertia", str(exc).removeprefix("Payload: ")) from None


def _limits(top: Table, arm_names: list[str]) -> dict:
    lim = top.table("limits", ("joints", "default"))
    if lim is None:
        return {}
    joints = lim.table("joints", None)
    out: dict[str, dict[str, tuple | float]] = {}
    default = lim.table("default", ("torque_rate",))  # for every arm joint its own table leaves without
    if default is not None and "torque_rate" in default:
        rate = default.number("torque_rate", required=True, unit="N m/s or N/s", positive=True)
        out = {name: {"torque_rate": rate} for name in arm_names}
    for name in ([] if joints is None else joints.keys()):
        assert joints is not None  # name is one of its keys
        if name not in arm_names:
            raise joints.fail(name, f"{name!r} is not an arm joint; valid joints: {', '.join(arm_names)}")
        t = joints.table(name, _LIMIT_KEYS, required=True)  # present: a key of joints
        entry: dict[str, tuple | float] = dict(out.get(name, {}))
        if "position" in t:
            pair = t.vector("position", 2, required=True, unit="rad or m")  # present (checked above)
            if not pair[0] < pair[1]:
                raise t.fail("position", "expected [lower, upper] with lower < upper [rad or m]")
            entry["position"] = tuple(pair)
        for key, unit in (("velocity", "rad/s or m/s"), ("effort", "N m or N"), ("torque_rate", "N m/s or N/s")):
            if key in t:
                entry[key] = t.number(key, required=True, unit=unit, positive=True)  # present (checked above)
        out[name] = entry
    return out


def load_robot_file(path, *, visuals: bool = False) -> DualArm:
    """The :class:`~daejnea.robots.dual_arm.DualArm` described by the robot file ``path`` (see the module
    docstring). Raises :class:`~daejnea.core.errors.RobotFileError` naming the file and the key."""
    path = Path(path).expanduser().resolve()
    data, text = read_toml(path, RobotFileError)
    top = Table(path, data, "", ROBOT_FILE_KEYS, RobotFileError)
    folder = path.parent
    extra = [folder / d for d in (top.strings("package_dirs") or [])]
    dirs = package_dirs(extra)
    urdf = _urdf_path(top, folder, dirs)
    ee_frames = top.strings("ee_frames", 2, required=True, what="the hand frames of arm a and arm b")
    gravity = top.vector("gravity", 3, unit="m/s^2")
    try:
        full, _, source = read_urdf(urdf, visuals=False)
    except DaejneaError as exc:
        raise top.fail("urdf", str(exc)) from None
    movable = [full.names[j] for j in range(1, full.njoints)]
    locked = _joint_table(top, "locked_joints", movable, "a movable joint of the URDF") or {}
    try:
        arm_ids = check_locked_joints(full, (ee_frames[0], ee_frames[1]), locked)
    except DaejneaError as exc:
        raise RobotFileError(path, None, str(exc)) from exc
    arm_names = [full.names[j] for j in sorted(arm_ids[0] + arm_ids[1])]  # the reduced model's order
    elastic = _elastic(top, arm_names)
    payload = _payload(top)
    limits = _limits(top, arm_names)
    grasp_t = top.table("grasp", _GRASP_KEYS)
    contact = read_grasp_contact(grasp_t)
    # a [grasp] table that only declares the contact leaves the object frame at its default
    grasp_pose = None if grasp_t is None or (not any(k in grasp_t for k in _POSE_KEYS)
                                              and any(k in grasp_t for k in _GRASP_KEYS[2:])) else _pose(grasp_t)
    q0 = _joint_table(top, "q0", arm_names, "an arm joint")
    if q0 is not None and len(q0) < len(arm_names):
        missing = [n for n in arm_names if n not in q0]
        raise RobotFileError(path, "[q0]", f"no value for arm joint(s) {', '.join(missing)}; [q0] gives every arm "
                                           f"joint [rad or m]: {', '.join(arm_names)}")
    initial = top.table("initial_object", _POSE_KEYS)
    if (q0 is None) == (initial is None):
        raise RobotFileError(path, None, "give exactly one of [q0] (every arm joint) and [initial_object] (the "
                                         "object's initial pose, with [grasp] and [grasp_b])")
    seed = None
    if initial is not None:
        for key in ("grasp", "grasp_b"):
            if key not in top:
                raise top.missing(key, f"with [initial_object], the object frame in hand {'ab'[key == 'grasp_b']}'s "
                                       f"frame: xyz [m], rpy [rad]")
        seed = _joint_table(top, "ik_seed", arm_names, "an arm joint") or {}
    else:
        for key in ("grasp_b", "ik_seed"):
            if key in top:
                raise top.fail(key, "only used with [initial_object]; with [q0], hand b's grasp follows from q0")
    name = top.string("name", default=path.stem)
    top.string("description")
    try:
        arm = DualArm.from_urdf(
            urdf, (ee_frames[0], ee_frames[1]), elastic=elastic, payload=payload,
            q0=q0 if q0 is not None else _seed(source, arm_names, seed, limits),
            locked_joints=locked, grasp=grasp_pose, limits=limits, gravity=gravity, contact=contact,
            name=name, visuals=visuals, package_dirs=extra, robot_file=path, robot_file_text=text)
        if initial is not None:
            b_M_obj = _pose(top.table("grasp_b", _POSE_KEYS))
            q = solve_initial_configuration(arm, _pose(initial), arm.a_M_obj, b_M_obj, arm.q0)
            arm = replace(arm, q0=q, b_M_obj=b_M_obj)
            arm.q0.setflags(write=False)
            arm.b_M_obj.setflags(write=False)
    except RobotFileError:
        raise
    except DaejneaError as exc:
        raise RobotFileError(path, None, str(exc)) from exc
    return arm


def _seed(source, arm_names, seed: Mapping[str, float] | None, limits) -> dict[str, float]:
    """The IK seed: the given values, else 0 (or the middle of the range when 0 is outside it)."""
    out = {}
    for n in arm_names:
        if seed and n in seed:
            out[n] = seed[n]
            continue
        j = source.joints[n]
        lo, hi = limits.get(n, {}).get("position", (j.lower, j.upper))
        out[n] = 0.0 if lo is None or lo <= 0.0 <= hi else 0.5 * (lo + hi)
    return out


def _levenberg_marquardt(residual, jacobian, x, lo, hi, *, tol: float, max_iter: int = 200) -> np.ndarray:
    """Box-constrained Levenberg-Marquardt: ``x <- clip(x - (J^T J + mu I)^-1 J^T r)``, ``mu`` adapted."""
    r = residual(x)
    cost, mu = r @ r, 1e-3
    for _ in range(max_iter):
        if np.sqrt(cost) <= tol:
            break
        J = jacobian(x)
        g = J.T @ r
        H = J.T @ J
        while True:
            step = np.linalg.solve(H + mu * np.diag(np.diag(H) + 1e-9), -g)
            trial = np.clip(x + step, lo, hi)
            rt = residual(trial)
            if rt @ rt < cost:
                x, r, cost, mu = trial, rt, rt @ rt, max(mu / 3.0, 1e-12)
                break
            mu *= 4.0
            if mu > 1e12:
                return x
    return x


def solve_initial_configuration(arm: DualArm, oMo, a_M_obj, b_M_obj, seed, *, restarts: int = 30) -> np.ndarray:
    """The configuration that puts both hands on the object at pose ``oMo`` (4, 4), within the joint limits.

    Each arm is solved separately (box-constrained Levenberg-Marquardt on ``log6`` of its hand's pose
    error, Pinocchio Jacobians) from ``seed`` (nq,), then from ``restarts`` further starts drawn
    uniformly in the joint ranges with a fixed seed. Raises
    :class:`~daejnea.core.errors.UnreachableTrajectory` naming the hand that misses and by how much [m, rad]
    (attributes ``arm``, ``miss`` (m, rad) and ``gap`` (3,), from the hand to its grasp pose, base axes).
    """
    from daejnea.core.errors import UnreachableTrajectory

    model = arm.model
    data = model.createData()
    q = np.array(seed, float)
    lo, hi = arm.limits.lower, arm.limits.upper
    rng = np.random.default_rng(0)
    for k, (frame, kMo) in enumerate(zip(arm.ee_frames, (a_M_obj, b_M_obj), strict=True)):
        fid = model.getFrameId(frame)
        target = pin.SE3(np.asarray(oMo) @ np.linalg.inv(kMo))  # oMk = oMo kMo^-1
        idx = arm.arm_v_idx[k]

        def residual(x, idx=idx, fid=fid, target=target):
            q[idx] = x
            pin.framesForwardKinematics(model, data, q)
            return pin.log6(target.actInv(data.oMf[fid])).vector

        def jacobian(x, idx=idx, fid=fid, target=target):
            q[idx] = x
            pin.framesForwardKinematics(model, data, q)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)  # d(oMf) = oMf exp(J dq)
            return pin.Jlog6(target.actInv(data.oMf[fid])) @ J[:, idx]

        span_lo = np.where(np.isfinite(lo[idx]), lo[idx], -np.pi)
        span_hi = np.where(np.isfinite(hi[idx]), hi[idx], np.pi)
        starts = [np.clip(np.asarray(seed, float)[idx], lo[idx], hi[idx])]
        starts += [rng.uniform(span_lo, span_hi) for _ in range(restarts)]
        best: tuple[np.ndarray, tuple[float, float], np.ndarray] | None = None
        for x0 in starts:
            x = _levenberg_marquardt(residual, jacobian, x0, lo[idx], hi[idx], tol=0.1 * IK_TOLERANCE)
            err = residual(x)
            miss = (float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:])))
            if best is None or max(miss) < max(best[1]):
                best = (x.copy(), miss, -target.rotation @ err[:3])  # the hand to its grasp, base axes
            if max(miss) <= IK_TOLERANCE:
                break
        assert best is not None  # starts holds the seed at least
        q[idx] = best[0]
        if max(best[1]) > IK_TOLERANCE:
            exc = UnreachableTrajectory(
                f"[initial_object]: hand {'ab'[k]} ({frame!r}) cannot reach its grasp pose within the joint "
                f"limits: it misses by {best[1][0]:.3g} m and {best[1][1]:.3g} rad at best (from the seed and "
                f"{restarts} other starts); move the object, change the grasp or give an [ik_seed]")
            exc.arm, exc.residual, exc.miss, exc.gap = frame, max(best[1]), best[1], best[2]
            raise exc
    log.debug("initial configuration by IK: %s", q)
    return q
