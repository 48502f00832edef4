r"""Position and orientation of a frame, in world axes or in pink's and mink's local form.

Two conventions (``convention``), both with the error *towards* the target (desired minus
current, as every :class:`~contopt.robot.tasks.base.TaskBuilder`) and rows
[linear; angular]:

``"world"`` (default)
    :math:`e = (p^* - p,\ \log_3(R^* R^\top))`: the position error and the rotation
    vector, in world axes, that brings the current orientation to the target; ``J`` is
    the LOCAL_WORLD_ALIGNED frame Jacobian (the first-order variation of both parts
    near the target).
``"local"`` (pink's and mink's ``FrameTask``)
    With :math:`T` the frame's placement and :math:`T^*` the target, and
    :math:`M = T^{*-1}T` the frame in the target's axes,
    :math:`e = -\log_6(M)` (a twist in the frame's own axes, linear first) and
    :math:`J = J_{\log_6}(M)\,J_{\text{local}}`. Derivation: the frame moves by
    :math:`\dot T = T\,\hat\nu` with the body twist :math:`\nu = J_{\text{local}}\dot q`,
    so :math:`\dot M = M\hat\nu` (a right perturbation) and
    :math:`\tfrac{d}{dt}\log_6(M) = J_{\log_6}(M)\,\nu` exactly (Pinocchio's ``Jlog6``
    is the right Jacobian of :math:`\log_6`); then ``J dq = gain e`` makes
    :math:`\log_6(M)` decay as :math:`e^{-\lambda t}`, at any distance from the target,
    not only near it. pink's ``FrameTask`` has the error :math:`\log_6(T^{-1}T^*) = e`
    and the Jacobian :math:`-J` (its Jacobian is of the error, ours of the current
    value) and solves :math:`-J\Delta q = -\alpha e`: the same rows, with
    :math:`\Delta q = \dot q\,dt` and :math:`\lambda = \alpha/dt`. At torque level the drift is
    :math:`\dot J\dot q = J_{\log_6}(M)\,\dot J_{\text{local}}\dot q
    + \dot J_{\log_6}(M)\,\nu`, the second term by a central difference of ``Jlog6``
    along :math:`M\exp(\pm\epsilon\nu)` (error :math:`O(\epsilon^2)`, about 1e-10).

``position_cost`` and ``orientation_cost`` (pink's and mink's names) multiply the rows:
the entry is ``Task(W J, W gain e)`` with :math:`W = \mathrm{diag}(c_p, c_o)`, so that a
least-squares level (every law) and the weighted QP minimise
:math:`\|W(J\dot q - \lambda e)\|^2`. A cost of 0 leaves that part free (its rows are
zero). ``weight`` is, as everywhere, the task's weight in the ``wqp`` baseline only.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_broadcast, as_vector
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, check_rotation, frozen

Convention = Literal["world", "local"]
CONVENTIONS = ("world", "local")

#: Step of the central difference of Jlog6 along the twist, relative to |nu| [rad].
_FD_STEP = 1e-5


class FramePose(TaskBuilder):
    r"""Position and orientation of a frame: ``J`` (6, n) [linear; angular].

    See the module docstring for the two conventions and the costs.

    Parameters
    ----------
    model : RobotModel
    frame : str
    target_R : pinocchio.SE3, array_like (4, 4) or array_like (3, 3)
        The target: an SE3 placement or a homogeneous matrix (then no ``target_p``), or
        its rotation matrix in the world (with ``target_p``). Settable as ``target``
        (an SE3), or ``target_R`` / ``target_p``.
    target_p : array_like, shape (3,), optional
        Target position [m], with a rotation matrix as ``target_R``.
    gain : float
        :math:`\lambda` [1/s].
    convention : {"world", "local"}
        The error and Jacobian (module docstring); ``"local"`` is pink's and mink's.
    position_cost, orientation_cost : float or array_like (3,)
        Non-negative multipliers of the position and orientation rows (not both zero).
    kp, kd : float, optional
        Torque-level gains (default :math:`\lambda^2`, :math:`2\lambda`).
    weight : float
        Weight of the task in the ``wqp`` baseline.
    lm_damping : float
        Levenberg-Marquardt term (:class:`~contopt.robot.tasks.base.TaskBuilder`).
    name : str
    """

    has_target = True

    def __init__(
        self,
        model: RobotModel,
        frame: str,
        target_R: pin.SE3 | ArrayLike,
        target_p: ArrayLike | None = None,
        gain: float = 1.0,
        *,
        convention: Convention = "world",
        position_cost: ArrayLike = 1.0,
        orientation_cost: ArrayLike = 1.0,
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
            name=f"pose:{frame}" if name is None else name,
        )
        self._fid = model.frame_id(frame)
        self.frame = frame
        if convention not in CONVENTIONS:
            raise InputError("convention", f"one of {CONVENTIONS}", repr(convention))
        self.convention: Convention = convention
        cost = np.concatenate(
            (
                as_broadcast(position_cost, "position_cost", 3),
                as_broadcast(orientation_cost, "orientation_cost", 3),
            )
        )
        if not np.isfinite(cost).all() or (cost < 0).any() or not cost.any():
            raise InputError(
                "position_cost/orientation_cost",
                "finite costs >= 0, not all zero",
                repr(cost.tolist()),
            )
        self.cost = None if (cost == 1.0).all() else frozen(cost)
        R, p = _placement(target_R, target_p)
        self.target_R = R
        self.target_p = p
        self._target_p0 = self.target_p

    @property
    def target(self) -> pin.SE3:
        """The target placement (an SE3, settable)."""
        return pin.SE3(self._target_R, self._target_p)

    @target.setter
    def target(self, value: pin.SE3 | ArrayLike) -> None:
        R, p = _placement(value, None)
        self.target_R, self.target_p = R, p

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

    # ------------------------------------------------------------------ the task
    def _relative(self, q: ArrayLike) -> pin.SE3:
        """:math:`M = T^{*-1} T`, the frame in the target's axes."""
        R, p = self.model.frame_placement(q, self.frame)
        return pin.SE3(self._target_R, self._target_p).actInv(pin.SE3(R, p))

    def error(self, q: ArrayLike) -> FloatArray:
        """``(p* - p, log3(R* R^T))`` (world) or ``-log6(T*^-1 T)`` (local), shape (6,)."""
        if self.convention == "local":
            return -np.array(pin.log6(self._relative(q)).vector)
        R, p = self.model.frame_placement(q, self.frame)
        e = np.empty(6)
        e[:3] = self._target_p - p
        e[3:] = pin.log3(self._target_R @ R.T)
        return e

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """LOCAL_WORLD_ALIGNED frame Jacobian (world) or ``Jlog6(M) J_local`` (local)."""
        if self.convention == "local":
            return self.error_and_jacobian(q)[1]
        return self.model.frame_jacobian(q, self.frame)

    def error_and_jacobian(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(e, J)``; in the local convention from one :math:`M`."""
        if self.convention == "world":
            return self.error(q), self.jacobian(q)
        M = self._relative(q)
        Jl = self.model.frame_jacobian(q, self.frame, "local")
        return -np.array(pin.log6(M).vector), np.asarray(pin.Jlog6(M) @ Jl)

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """:math:`\\dot J\\dot q` (6,) of the convention's Jacobian."""
        if self.convention == "world":
            return self.model.jacobian_time_variation_times_dq(q, dq, self.frame)
        M = self._relative(q)
        nu = self.model.frame_jacobian(q, self.frame, "local") @ np.asarray(dq, dtype=float)
        acc = self.model.frame_local_acceleration_at_zero_qdd(q, dq, self.frame)
        out = np.asarray(pin.Jlog6(M) @ acc)
        size = float(np.linalg.norm(nu))
        if size > 0.0:
            eps = _FD_STEP / size
            step = pin.exp6(eps * nu)
            dJ = (pin.Jlog6(M * step) - pin.Jlog6(M * step.inverse())) / (2.0 * eps)
            out = out + dJ @ nu
        return out


def _placement(value: pin.SE3 | ArrayLike, p: ArrayLike | None) -> tuple[FloatArray, FloatArray]:
    """``(R, p)`` of an SE3, a (4, 4) homogeneous matrix, or a rotation and ``p``."""
    if isinstance(value, pin.SE3):
        if p is not None:
            raise InputError("target_p", "None beside an SE3 target", "a position")
        return np.array(value.rotation), np.array(value.translation)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            "target_R", "an SE3, a (4, 4) or a (3, 3) matrix", type(value).__name__
        ) from None
    if a.shape == (4, 4):
        if p is not None:
            raise InputError("target_p", "None beside a homogeneous (4, 4) target", "a position")
        if not np.allclose(a[3], [0.0, 0.0, 0.0, 1.0], rtol=0.0, atol=1e-12):
            raise InputError("target", "a homogeneous matrix (last row 0 0 0 1)", str(a[3]))
        return a[:3, :3], a[:3, 3]
    if p is None:
        raise InputError(
            "target_p",
            "a position (3,) beside a rotation target_R, or an SE3 / (4, 4) target",
            "None",
        )
    return a, np.asarray(p)
