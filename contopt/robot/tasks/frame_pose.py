"""Position and orientation of a frame, world-aligned: ``J`` (6, n) [linear; angular]."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_vector
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, check_rotation, frozen


class FramePose(TaskBuilder):
    r"""Position and orientation of a frame, world-aligned: ``J`` (6, n) [linear; angular].

    The error is :math:`e = (p^* - p,\ \log_3(R^* R^T))`: the orientation part is the
    rotation vector, in world axes, that brings the current orientation to the
    target; the task is ``J dq = gain e`` with the LOCAL_WORLD_ALIGNED Jacobian (its
    angular rows map ``dq`` to the angular velocity in world axes, the first-order
    variation of that rotation vector near the target).

    Parameters
    ----------
    model : RobotModel
    frame : str
    target_R : array_like, shape (3, 3)
        Target orientation in the world (settable attribute).
    target_p : array_like, shape (3,)
        Target position [m] (settable attribute).
    gain : float
        :math:`\lambda` [1/s].
    kp, kd : float, optional
        Torque-level gains (default :math:`\lambda^2`, :math:`2\lambda`).
    weight : float
    name : str
    """

    has_target = True

    def __init__(
        self,
        model: RobotModel,
        frame: str,
        target_R: ArrayLike,
        target_p: ArrayLike,
        gain: float = 1.0,
        *,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        name: str | None = None,
    ) -> None:
        super().__init__(
            model, gain, kp=kp, kd=kd, weight=weight, name=f"pose:{frame}" if name is None else name
        )
        model.frame_id(frame)
        self.frame = frame
        self.target_R = target_R
        self.target_p = target_p
        self._target_p0 = self.target_p

    @property
    def target_R(self) -> FloatArray:
        """Target orientation, shape (3, 3)."""
        return self._target_R

    @target_R.setter
    def target_R(self, value: ArrayLike) -> None:
        self._target_R = frozen(check_rotation(value, "target_R").copy())

    @property
    def target_p(self) -> FloatArray:
        """Target position, shape (3,) [m]."""
        return self._target_p

    @target_p.setter
    def target_p(self, value: ArrayLike) -> None:
        self._target_p = frozen(as_vector(value, "target_p", 3).copy())

    def translate_target(self, offset: ArrayLike) -> None:
        """``target_p = initial target_p + offset`` [m] (the orientation is kept)."""
        self.target_p = self._target_p0 + as_vector(offset, "offset", 3)

    def error(self, q: ArrayLike) -> FloatArray:
        """``(p* - p, log3(R* R^T))``, shape (6,) [m; rad]."""
        R, p = self.model.frame_placement(q, self.frame)
        e = np.empty(6)
        e[:3] = self._target_p - p
        e[3:] = pin.log3(self._target_R @ R.T)
        return e

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """The LOCAL_WORLD_ALIGNED frame Jacobian (6, n)."""
        return self.model.frame_jacobian(q, self.frame)

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """:math:`\\dot J\\dot q` (6,)."""
        return self.model.jacobian_time_variation_times_dq(q, dq, self.frame)
