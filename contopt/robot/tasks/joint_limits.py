r"""Joint-limit avoidance, eqs. (32)-(33): ``q_min <= q <= q_max`` as an Inequality."""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt._validate import FloatArray, as_positive
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import InequalityBuilder, frozen
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind


class JointLimits(InequalityBuilder):
    r"""Joint-limit avoidance, eqs. (32)-(33): ``q_min <= q <= q_max`` as an Inequality.

    ``J`` is the identity (rows of the limited joints only), ``value = q`` and the band
    width is the paper's :math:`\beta` in normalised units turned into radians:
    ``buffer = beta (q_max - q_min) / 2``, so that the activation equals eq. (33) on
    :math:`q^N = 2 (q - q_{min})/(q_{max} - q_{min}) - 1`. At torque level
    ``velocity = dq`` and ``drift = 0``.

    Parameters
    ----------
    model : RobotModel
    buffer_fraction : float
        :math:`\beta` in (0, 1]: width of each transition band as a fraction of half the
        joint range.
    gain : float
        :math:`\lambda` [1/s] of the inequality (see :class:`contopt.Inequality`).
    name : str
    """

    def __init__(
        self,
        model: RobotModel,
        buffer_fraction: float = 0.1,
        gain: float = 10.0,
        *,
        name: str = "joint_limits",
    ) -> None:
        super().__init__(model, name)
        beta = as_positive(buffer_fraction, "buffer_fraction")
        if beta > 1.0:
            raise InputError("buffer_fraction", "a value in (0, 1] (normalised units)", repr(beta))
        rows = np.flatnonzero(np.isfinite(model.q_min) & np.isfinite(model.q_max))
        if rows.size == 0:
            raise InputError("model", "at least one joint with finite limits", "none")
        self.rows = rows
        self.beta = beta
        self.gain = as_positive(gain, "gain")
        self.lower = frozen(model.q_min[rows].copy())
        self.upper = frozen(model.q_max[rows].copy())
        self.buffer = frozen(beta * (self.upper - self.lower) / 2.0)
        self.J = frozen(np.eye(model.n)[rows])  # (m, n)
        self._zero_drift = frozen(np.zeros(rows.size))

    def bounds(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(q_min, q_max, buffer)`` of the limited joints [rad]."""
        return self.lower, self.upper, self.buffer

    def evaluate(self, q: FloatArray) -> tuple[FloatArray, FloatArray, object]:
        """``(q[rows], I[rows], None)``."""
        return q[self.rows], self.J, None

    def rates(
        self, q: FloatArray, dq: FloatArray, J: FloatArray, aux: object
    ) -> tuple[FloatArray, FloatArray]:
        """``(dq[rows], 0)``."""
        return dq[self.rows], self._zero_drift

    def row_names(self) -> list[str]:
        """``<joint>_min`` for every limited joint, then ``<joint>_max``."""
        joints = [self.model.joint_names[i] for i in self.rows]
        return [f"{j}_min" for j in joints] + [f"{j}_max" for j in joints]


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> JointLimits:
    return JointLimits(robot, p["buffer"], p["gain"], name=name)


KIND = register_kind(
    TaskKind(
        name="joint_limits",
        builder=JointLimits,
        params=(
            Param(
                "buffer",
                "number",
                0.1,
                positive=True,
                maximum=1.0,
                doc="beta of eq. (33), fraction of half the range",
            ),
            Param("gain", "number", 10.0, positive=True, rate=True),
        ),
        build=_build,
        doc="joint-limit avoidance, eqs. (32)-(33).",
    )
)
