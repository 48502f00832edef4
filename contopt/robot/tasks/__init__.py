r"""Task builders on a :class:`~contopt.robot.RobotModel`, one module each.

Each builder is made once (its arguments are checked then) and asked at every control
step for its stack entry: ``velocity(q)`` for velocity control (``J dq = ref``) and
``torque(q, dq)`` for torque control, whose ``ref`` is the desired :math:`J\ddot q`.
Both are derived once in :mod:`.base` from what a builder defines (its error, Jacobian
and drift; for an inequality its value, Jacobian, bounds and rates), in the manner of
pink's and mink's tasks.

Bilateral tasks: :class:`Posture`, :class:`FramePosition`, :class:`FramePose`,
:class:`VisualServo` (the image-moment task of section V-A). Unilateral tasks:
:class:`JointLimits` (eqs. (32)-(33)), :class:`ObstacleAvoidance`. Each module that
declares a scenario task kind registers it (:mod:`.kinds`): a new kind is one new
module here.
"""

import importlib
import pkgutil

from contopt.robot.tasks.base import Builder, InequalityBuilder, TaskBuilder
from contopt.robot.tasks.frame_pose import FramePose
from contopt.robot.tasks.frame_position import FramePosition
from contopt.robot.tasks.joint_limits import JointLimits
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind, task_kinds
from contopt.robot.tasks.obstacles import ObstacleAvoidance
from contopt.robot.tasks.posture import Posture
from contopt.robot.tasks.visual import VisualServo


def discover() -> None:
    """Import every module of this folder, so that the kinds they declare are registered
    (the built-in ones are imported above; this finds a module added beside them)."""
    for info in pkgutil.iter_modules(__path__):
        if not info.name.startswith("_"):
            importlib.import_module(f"{__name__}.{info.name}")


discover()

__all__ = [
    "Builder",
    "FramePose",
    "FramePosition",
    "InequalityBuilder",
    "JointLimits",
    "ObstacleAvoidance",
    "Param",
    "Posture",
    "TaskBuilder",
    "TaskKind",
    "VisualServo",
    "discover",
    "register_kind",
    "task_kinds",
]
