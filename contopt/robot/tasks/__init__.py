r"""Builders of stack entries on a :class:`~contopt.robot.RobotModel`.

Each builder is made once (its arguments and the shapes of what it produces are
checked then) and asked at every control step for

* ``velocity(q)``: the entry for velocity control (``J dq = ref``);
* ``torque(q, dq)``: the entry for torque control, whose ``ref`` is the desired
  :math:`J\ddot q`, that is :math:`k_p e - k_d J\dot q - \dot J\dot q` for a task with
  error :math:`e`; an :class:`~contopt.Inequality` gets ``velocity = J dq`` and
  ``drift = dJ dq`` and builds its own PD reference (:mod:`contopt.stack`).

Bilateral tasks use the velocity-level gain :math:`\lambda` (``gain``), and at torque
level :math:`k_p = \lambda^2`, :math:`k_d = 2\lambda` (critical damping, the same rule
as :class:`~contopt.Inequality`) unless ``kp`` / ``kd`` are given. The entries are built
with ``Task.trusted`` / ``Inequality.trusted``; constant arrays (identity Jacobians,
bounds) are shared between calls and read-only.

:class:`ObstacleAvoidance` lives in :mod:`contopt.robot.tasks.obstacles` and is re-exported here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_matrix, as_positive, as_vector
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.robot.tasks.obstacles import ObstacleAvoidance
from contopt.stack import Inequality, Task

__all__ = ["FramePose", "FramePosition", "JointLimits", "ObstacleAvoidance", "Posture"]

_ROTATION_TOL = 1e-6


def _frozen(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def _gains(gain: float, kp: float | None, kd: float | None) -> tuple[float, float, float]:
    lam = as_positive(gain, "gain")
    kp_ = lam * lam if kp is None else as_positive(kp, "kp", allow_zero=True)
    kd_ = 2.0 * lam if kd is None else as_positive(kd, "kd", allow_zero=True)
    return lam, kp_, kd_


def _state(model: RobotModel, q: ArrayLike, name: str = "q") -> FloatArray:
    a = np.asarray(q, dtype=float)
    if a.shape != (model.n,):
        raise InputError(name, f"shape ({model.n},)", f"shape {a.shape}")
    return a


def _rotation(R: ArrayLike, name: str) -> FloatArray:
    a = as_matrix(R, name, 3, 3)
    err = max(float(np.abs(a.T @ a - np.eye(3)).max()), abs(float(np.linalg.det(a)) - 1.0))
    if err > _ROTATION_TOL:
        raise InputError(
            name, f"a rotation matrix (tolerance {_ROTATION_TOL:g})", f"error {err:.3g}"
        )
    return a


class JointLimits:
    r"""Joint-limit avoidance, eqs. (32)-(33): ``q_min <= q <= q_max`` as an Inequality.

    ``J`` is the identity (rows of the limited joints only), ``value = q`` and the band
    width is the paper's :math:`\beta` in normalised units turned into radians:
    ``buffer = beta (q_max - q_min) / 2``, so that the activation equals eq. (33) on
    :math:`q^N = 2 (q - q_{min})/(q_{max} - q_{min}) - 1`.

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
        beta = as_positive(buffer_fraction, "buffer_fraction")
        if beta > 1.0:
            raise InputError("buffer_fraction", "a value in (0, 1] (normalised units)", repr(beta))
        rows = np.flatnonzero(np.isfinite(model.q_min) & np.isfinite(model.q_max))
        if rows.size == 0:
            raise InputError("model", "at least one joint with finite limits", "none")
        self.model = model
        self.rows = rows
        self.beta = beta
        self.gain = as_positive(gain, "gain")
        self.name = str(name)
        self.lower = _frozen(model.q_min[rows].copy())
        self.upper = _frozen(model.q_max[rows].copy())
        self.buffer = _frozen(beta * (self.upper - self.lower) / 2.0)
        self.J = _frozen(np.eye(model.n)[rows])  # (m, n)
        self._zero_drift = _frozen(np.zeros(rows.size))
        q0 = model.neutral()
        Inequality(self.J, q0[rows], self.lower, self.upper, buffer=self.buffer, gain=self.gain)

    def velocity(self, q: ArrayLike) -> Inequality:
        """Inequality on ``q`` (rows of the limited joints), shape (m, n)."""
        qv = _state(self.model, q)
        return Inequality.trusted(
            self.J, qv[self.rows], self.lower, self.upper, self.buffer, self.gain, name=self.name
        )

    def torque(self, q: ArrayLike, dq: ArrayLike) -> Inequality:
        """As :meth:`velocity`, with ``velocity = dq`` and ``drift = 0``."""
        qv = _state(self.model, q)
        dqv = _state(self.model, dq, "dq")
        return Inequality.trusted(
            self.J,
            qv[self.rows],
            self.lower,
            self.upper,
            self.buffer,
            self.gain,
            velocity=dqv[self.rows],
            drift=self._zero_drift,
            name=self.name,
        )


class Posture:
    """Joint-space posture task ``J = I``, ``ref = gain (q_ref - q)``.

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
        name: str = "posture",
    ) -> None:
        self.model = model
        self.gain, self.kp, self.kd = _gains(gain, kp, kd)
        self.weight = as_positive(weight, "weight")
        self.name = str(name)
        self.J = _frozen(np.eye(model.n))  # (n, n)
        self.q_ref = q_ref
        Task(self.J, self.gain * (self.q_ref - model.neutral()))

    @property
    def q_ref(self) -> FloatArray:
        """Reference posture, shape (n,)."""
        return self._q_ref

    @q_ref.setter
    def q_ref(self, value: ArrayLike) -> None:
        self._q_ref = _frozen(as_vector(value, "q_ref", self.model.n).copy())

    def velocity(self, q: ArrayLike) -> Task:
        """``Task(I, gain (q_ref - q))``."""
        qv = _state(self.model, q)
        return Task.trusted(self.J, self.gain * (self._q_ref - qv), None, self.weight, self.name)

    def torque(self, q: ArrayLike, dq: ArrayLike) -> Task:
        """``Task(I, kp (q_ref - q) - kd dq)`` (no drift: ``J`` is constant)."""
        qv = _state(self.model, q)
        dqv = _state(self.model, dq, "dq")
        ref = self.kp * (self._q_ref - qv) - self.kd * dqv
        return Task.trusted(self.J, ref, None, self.weight, self.name)


class FramePosition:
    """Position of a frame's origin in the world: ``J = J_v`` (3, n), ``ref = gain (p* - p)``.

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
    name : str
    """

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
        name: str | None = None,
    ) -> None:
        self.model = model
        self.frame = frame
        model.frame_id(frame)
        self.gain, self.kp, self.kd = _gains(gain, kp, kd)
        self.weight = as_positive(weight, "weight")
        self.name = f"position:{frame}" if name is None else str(name)
        self.target = target
        q0 = model.neutral()
        Task(model.frame_jacobian(q0, frame)[:3], self.error(q0))

    @property
    def target(self) -> FloatArray:
        """Target position, shape (3,) [m]."""
        return self._target

    @target.setter
    def target(self, value: ArrayLike) -> None:
        self._target = _frozen(as_vector(value, "target", 3).copy())

    def error(self, q: ArrayLike) -> FloatArray:
        """``p* - p(q)``, shape (3,) [m]."""
        return self._target - self.model.frame_placement(_state(self.model, q), self.frame)[1]

    def velocity(self, q: ArrayLike) -> Task:
        """``Task(J_v, gain (p* - p))`` with ``J_v`` the world-aligned linear Jacobian."""
        qv = _state(self.model, q)
        J = self.model.frame_jacobian(qv, self.frame)[:3]
        return Task.trusted(J, self.gain * self.error(qv), None, self.weight, self.name)

    def torque(self, q: ArrayLike, dq: ArrayLike) -> Task:
        """``Task(J_v, kp (p* - p) - kd J_v dq - dJ_v dq)``."""
        qv = _state(self.model, q)
        dqv = _state(self.model, dq, "dq")
        J = self.model.frame_jacobian(qv, self.frame)[:3]
        drift = self.model.jacobian_time_variation_times_dq(qv, dqv, self.frame)[:3]
        ref = self.kp * self.error(qv) - self.kd * (J @ dqv) - drift
        return Task.trusted(J, ref, None, self.weight, self.name)


class FramePose:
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
        self.model = model
        self.frame = frame
        model.frame_id(frame)
        self.gain, self.kp, self.kd = _gains(gain, kp, kd)
        self.weight = as_positive(weight, "weight")
        self.name = f"pose:{frame}" if name is None else str(name)
        self.target_R = target_R
        self.target_p = target_p
        q0 = model.neutral()
        Task(model.frame_jacobian(q0, frame), self.error(q0))

    @property
    def target_R(self) -> FloatArray:
        """Target orientation, shape (3, 3)."""
        return self._target_R

    @target_R.setter
    def target_R(self, value: ArrayLike) -> None:
        self._target_R = _frozen(_rotation(value, "target_R").copy())

    @property
    def target_p(self) -> FloatArray:
        """Target position, shape (3,) [m]."""
        return self._target_p

    @target_p.setter
    def target_p(self, value: ArrayLike) -> None:
        self._target_p = _frozen(as_vector(value, "target_p", 3).copy())

    def error(self, q: ArrayLike) -> FloatArray:
        """``(p* - p, log3(R* R^T))``, shape (6,) [m; rad]."""
        R, p = self.model.frame_placement(_state(self.model, q), self.frame)
        e = np.empty(6)
        e[:3] = self._target_p - p
        e[3:] = pin.log3(self._target_R @ R.T)
        return e

    def velocity(self, q: ArrayLike) -> Task:
        """``Task(J, gain e)`` with the LOCAL_WORLD_ALIGNED Jacobian (6, n)."""
        qv = _state(self.model, q)
        J = self.model.frame_jacobian(qv, self.frame)
        return Task.trusted(J, self.gain * self.error(qv), None, self.weight, self.name)

    def torque(self, q: ArrayLike, dq: ArrayLike) -> Task:
        """``Task(J, kp e - kd J dq - dJ dq)``."""
        qv = _state(self.model, q)
        dqv = _state(self.model, dq, "dq")
        J = self.model.frame_jacobian(qv, self.frame)
        drift = self.model.jacobian_time_variation_times_dq(qv, dqv, self.frame)
        ref = self.kp * self.error(qv) - self.kd * (J @ dqv) - drift
        return Task.trusted(J, ref, None, self.weight, self.name)
