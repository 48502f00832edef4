"""Joint-space posture task ``J = I``, ``e = q_ref - q``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_vector
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, frozen
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind


class Posture(TaskBuilder):
    """Joint-space posture task ``J = I``, ``ref = gain (q_ref - q)`` (no drift).

    Parameters
    ----------
    model : RobotModel
    q_ref : array_like, shape (n,)
        Reference posture (settable attribute).
    gain : float
        :math:`\\lambda` [1/s].
    kp, kd : float, optional
        Torque-level gains (default :math:`\\lambda^2`, :math:`2\\lambda`).
    weight : float
        Weight in the weighted-QP baseline.
    lm_damping : float
        Levenberg-Marquardt term (:class:`~contopt.robot.tasks.base.TaskBuilder`).
    name : str
    """

    def __init__(
        self,
        model: RobotModel,
        q_ref: ArrayLike,
        gain: float = 1.0,
        *,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        lm_damping: float = 0.0,
        name: str = "posture",
    ) -> None:
        super().__init__(model, gain, kp=kp, kd=kd, weight=weight, lm_damping=lm_damping, name=name)
        self.J = frozen(np.eye(model.n))  # (n, n)
        self._zero = frozen(np.zeros(model.n))
        self.q_ref = q_ref

    @property
    def q_ref(self) -> FloatArray:
        """Reference posture, shape (n,)."""
        return self._q_ref

    @q_ref.setter
    def q_ref(self, value: ArrayLike) -> None:
        self._q_ref = frozen(as_vector(value, "q_ref", self.model.n).copy())

    def error(self, q: ArrayLike) -> FloatArray:
        """``q_ref - q`` (n,) [rad]."""
        return self._q_ref - np.asarray(q, dtype=float)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """The identity (n, n)."""
        return self.J

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """0: the Jacobian is constant."""
        return self._zero


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> Posture:
    q_ref = q0 if p["q_ref"] is None else np.array(p["q_ref"])
    return Posture(robot, q_ref, p["gain"], weight=p["weight"], name=name)


KIND = register_kind(
    TaskKind(
        name="posture",
        builder=Posture,
        params=(
            Param("q_ref", "angles", None, doc="default q0, in angle_unit"),
            Param("gain", "number", 1.0, positive=True, rate=True),
            Param("weight", "number", 1.0, positive=True),
        ),
        build=_build,
        doc="joint-space posture.",
    )
)
