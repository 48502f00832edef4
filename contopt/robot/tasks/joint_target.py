"""Some joints to target angles: ``e = q* - q[joints]``, ``J`` the rows of the identity.

A joint-space task on a subset of the joints (a posture task on the others' behalf:
keep the wrist at an angle while the arm does something else); at torque level the
reference is :math:`k_p e - k_d \\dot q[joints]` (the Jacobian is constant).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_vector
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, frozen
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind


class JointTarget(TaskBuilder):
    """Joints ``joints`` (names) to the angles ``target`` [rad]: ``J dq = gain (q* - q)``.

    Parameters
    ----------
    model : RobotModel
    joints : sequence of str
        Names of the joints (distinct, of the model).
    target : array_like, shape (len(joints),)
        Target angles [rad] (settable attribute).
    gain : float
        :math:`\\lambda` [1/s].
    kp, kd : float, optional
        Torque-level gains (default :math:`\\lambda^2`, :math:`2\\lambda`).
    weight : float
    name : str
    """

    def __init__(
        self,
        model: RobotModel,
        joints: Sequence[str],
        target: ArrayLike,
        gain: float = 1.0,
        *,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        name: str = "joint_target",
    ) -> None:
        super().__init__(model, gain, kp=kp, kd=kd, weight=weight, name=name)
        names = list(joints)
        unknown = [j for j in names if j not in model.joint_names]
        if not names or unknown or len(set(names)) != len(names):
            raise InputError(
                "joints", f"distinct joint names among {model.joint_names}", repr(names)
            )
        self.joints = names
        self.rows = np.array([model.joint_names.index(j) for j in names])
        self.J = frozen(np.eye(model.n)[self.rows])  # (k, n)
        self._zero = frozen(np.zeros(self.rows.size))
        self.target = target

    @property
    def target(self) -> FloatArray:
        """Target angles, shape (k,) [rad]."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike) -> None:
        self._target = frozen(as_vector(value, "target", self.rows.size).copy())

    def error(self, q: ArrayLike) -> FloatArray:
        """``q* - q[joints]`` (k,) [rad]."""
        return self._target - np.asarray(q, dtype=float)[self.rows]

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """The rows of the identity (k, n)."""
        return self.J

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """0: the Jacobian is constant."""
        return self._zero


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> JointTarget:
    return JointTarget(robot, p["joints"], p["target"], p["gain"], weight=p["weight"], name=name)


KIND = register_kind(
    TaskKind(
        name="joint_target",
        builder=JointTarget,
        params=(
            Param("joints", "strings", expected="a list of joint names"),
            Param("target", "vector", doc="[rad], one per joint"),
            Param("gain", "number", 1.0, positive=True, rate=True),
            Param("weight", "number", 1.0, positive=True),
        ),
        build=_build,
        doc="some joints to target angles.",
    )
)
