"""Position of a frame's origin in the world: ``J = J_v`` (3, n), ``e = p* - p``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_vector
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, frozen
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind


class FramePosition(TaskBuilder):
    """Position of a frame's origin in the world: ``J = J_v`` (3, n), ``ref = gain (p* - p)``.

    ``J_v`` is the linear part of the LOCAL_WORLD_ALIGNED frame Jacobian and the drift
    its :math:`\\dot J_v\\dot q`.

    Parameters
    ----------
    model : RobotModel
    frame : str
        Site, body or joint name (e.g. ``"ee"`` or ``"camera"``).
    target : array_like, shape (3,)
        Target position [m] (settable attribute).
    gain : float
        :math:`\\lambda` [1/s].
    kp, kd : float, optional
        Torque-level gains (default :math:`\\lambda^2`, :math:`2\\lambda`).
    weight : float
    lm_damping : float
        Levenberg-Marquardt term (:class:`~contopt.robot.tasks.base.TaskBuilder`).
    name : str
    """

    has_target = True

    def __init__(
        self,
        model: RobotModel,
        frame: str,
        target: ArrayLike,
        gain: float = 1.0,
        *,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        lm_damping: float = 0.0,
        name: str | None = None,
    ) -> None:
        super().__init__(
            model,
            gain,
            kp=kp,
            kd=kd,
            weight=weight,
            lm_damping=lm_damping,
            name=f"position:{frame}" if name is None else name,
        )
        model.frame_id(frame)
        self.frame = frame
        self.target = target
        self._target0 = self.target

    @property
    def target(self) -> FloatArray:
        """Target position, shape (3,) [m]."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike) -> None:
        self._target = frozen(as_vector(value, "target", 3).copy())

    def translate_target(self, offset: ArrayLike) -> None:
        """``target = initial target + offset`` [m]."""
        self.target = self._target0 + as_vector(offset, "offset", 3)

    def error(self, q: ArrayLike) -> FloatArray:
        """``p* - p(q)``, shape (3,) [m]."""
        return self._target - self.model.frame_placement(q, self.frame)[1]

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """``J_v`` (3, n), world-aligned."""
        return self.model.frame_jacobian(q, self.frame)[:3]

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """:math:`\\dot J_v\\dot q` (3,)."""
        return self.model.jacobian_time_variation_times_dq(q, dq, self.frame)[:3]


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> FramePosition:
    frame = p["frame"] or robot.end_effector
    if p["target"] is not None:
        target = np.asarray(p["target"], dtype=float)
    else:  # relative to where the frame starts: the same entry means something on any arm
        target = robot.frame_placement(q0, frame)[1] + np.asarray(p["offset"], dtype=float)
    return FramePosition(robot, frame, target, p["gain"], weight=p["weight"], name=name)


def _check(p: dict[str, Any]) -> tuple[str, str, Any] | None:
    if (p["target"] is None) == (p["offset"] is None):
        return ("target", "exactly one of target and offset", "both" if p["target"] else "neither")
    return None


KIND = register_kind(
    TaskKind(
        name="frame_position",
        builder=FramePosition,
        params=(
            Param("frame", "string", "", doc='default "": the robot\'s end effector'),
            Param("target", "vector", None, size=3, doc="[m], world"),
            Param("offset", "vector", None, size=3, doc="[m], from the frame's position at q0"),
            Param("gain", "number", 1.0, positive=True, rate=True),
            Param("weight", "number", 1.0, positive=True),
        ),
        build=_build,
        check=_check,
        doc="position of a frame's origin in the world (``target``), or relative to where it "
        "starts (``offset``).",
    )
)
