"""Robot models for both engines (Pinocchio, MuJoCo) and the stack entries built on them.

:class:`RobotModel` loads one MJCF or URDF file in Pinocchio and MuJoCo and checks that
they agree; the task builders (:class:`JointLimits`, :class:`Posture`,
:class:`FramePosition`, :class:`FramePose`, :class:`ObstacleAvoidance`) turn it into
:class:`contopt.Task` / :class:`contopt.Inequality` entries at velocity or torque level.
"""

from .model import Capsule, RobotModel

__all__ = ["Capsule", "RobotModel"]
