"""Robot models for both engines (Pinocchio, MuJoCo) and the stack entries built on them.

:class:`RobotModel` loads one MJCF or URDF file in Pinocchio and MuJoCo and checks that
they agree; the task builders of :mod:`contopt.robot.tasks` (:class:`JointLimits`,
:class:`Posture`, :class:`FramePosition`, :class:`FramePose`, :class:`VisualServo`,
:class:`ObstacleAvoidance`) turn it into :class:`contopt.Task` /
:class:`contopt.Inequality` entries at velocity level (``builder.velocity(q)``) or torque
level (``builder.torque(q, dq)``); :mod:`contopt.robot.vision` holds the camera model
and the image-moment features.
"""

from contopt.robot.catalog import load_robot, robot_names
from contopt.robot.model import Capsule, RobotModel
from contopt.robot.tasks import (
    Builder,
    FramePose,
    FramePosition,
    InequalityBuilder,
    JointLimits,
    ObstacleAvoidance,
    Posture,
    TaskBuilder,
    VisualServo,
)

__all__ = [
    "Builder",
    "Capsule",
    "FramePose",
    "FramePosition",
    "InequalityBuilder",
    "JointLimits",
    "ObstacleAvoidance",
    "Posture",
    "RobotModel",
    "TaskBuilder",
    "VisualServo",
    "load_robot",
    "robot_names",
]
