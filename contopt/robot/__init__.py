"""Robot models for both engines (Pinocchio, MuJoCo) and the stack entries built on them.

:class:`RobotModel` loads one MJCF or URDF file in Pinocchio and MuJoCo and checks that
they agree; the task builders (:class:`JointLimits`, :class:`Posture`,
:class:`FramePosition`, :class:`FramePose`, :class:`ObstacleAvoidance`) turn it into
:class:`contopt.Task` / :class:`contopt.Inequality` entries at velocity level
(``builder.velocity(q)``) or torque level (``builder.torque(q, dq)``).
"""

from contopt.robot.model import Capsule, RobotModel
from contopt.robot.tasks import FramePose, FramePosition, JointLimits, Posture
from contopt.robot.tasks.obstacles import ObstacleAvoidance

__all__ = [
    "Capsule",
    "FramePose",
    "FramePosition",
    "JointLimits",
    "ObstacleAvoidance",
    "Posture",
    "RobotModel",
]
