"""Robots: the dual arm and its parameters, robot files, the shipped robots.

* :class:`DualArm` (:mod:`.dual_arm`): the Pinocchio model of two arms with their hands, elastic
  joints, payload, grasp, limits and initial configuration;
* :class:`ElasticJoints`, :class:`Payload` (:mod:`.parameters`), :class:`JointLosses` (:mod:`.losses`: the
  drives' spring damping and friction); :class:`GraspContact`, :class:`HandContact` (:mod:`.contact`): a
  welded grasp or one held by friction;
* :func:`load_robot`: a built-in robot (``"paper"``, ``"baxter"``) or a robot file (:mod:`.robot_file`);
* :func:`~daejnea.robots.template.robot_template` (:mod:`.template`): a commented robot file for a URDF;
* the URDF reader (:mod:`.urdf`), the two arms' model reduced from it (:mod:`.reduction`), the limits
  (:mod:`.limits`), the paper's numbers (:mod:`.paper`).
"""

from daejnea.robots.builtin import BUILTIN_ROBOTS
from daejnea.robots.contact import GraspContact, HandContact
from daejnea.robots.dual_arm import DualArm, JointSummary
from daejnea.robots.limits import JointLimits, LimitViolation
from daejnea.robots.losses import JointLosses
from daejnea.robots.parameters import BodyParameters, ElasticJoints, Payload, validate_inertia
from daejnea.robots.robot_file import load_robot, load_robot_file

__all__ = [
    "BUILTIN_ROBOTS",
    "BodyParameters",
    "DualArm",
    "ElasticJoints",
    "GraspContact",
    "HandContact",
    "JointLimits",
    "JointLosses",
    "JointSummary",
    "LimitViolation",
    "Payload",
    "load_robot",
    "load_robot_file",
    "validate_inertia",
]
