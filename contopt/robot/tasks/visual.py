r"""The image-moment visual task of section V-A on a camera site: :class:`VisualServo`.

Features :math:`s = (x_g, y_g, a_n)` of the :math:`n_p \ge 4` target points
(:func:`contopt.robot.vision.features`, kind ``"paper"``), task Jacobian
:math:`J_s = L_s M J_q` (:func:`contopt.robot.vision.task_jacobian`) and reference
:math:`\dot s^* = -\lambda (s - s^*)`. At torque level the reference is
:math:`\ddot s^* - \dot J_s \dot q = -k_p (s - s^*) - k_d J_s \dot q - \dot J_s\dot q`, where
the drift :math:`\dot J_s\dot q` is the second derivative of :math:`s` along the straight
path :math:`q + t\dot q` (zero joint acceleration), computed by a central second
difference of the features (only forward kinematics of the camera site, on a
``pinocchio.Data`` of its own).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_matrix, as_positive, as_vector
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import TaskBuilder, frozen
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind

_FD_STEP = 1e-4  # [rad] largest joint displacement of the drift's second difference


def _point_rows() -> FloatArray:
    """(9, 12) matrix ``[A_x | A_y]``: the point rows of vision's interaction matrix are
    ``L_x = F A_x``, ``L_y = F A_y`` with ``F = (1, x, y, 1/Z, x/Z, y/Z, xy, x^2, y^2)``."""
    A = np.zeros((9, 12))
    # L_x = [-1/Z, 0, x/Z, xy, -(1 + x^2), y]
    A[3, 0], A[4, 2], A[6, 3], A[0, 4], A[7, 4], A[2, 5] = -1, 1, 1, -1, -1, 1
    # L_y = [0, -1/Z, y/Z, 1 + y^2, -xy, -x]
    A[3, 7], A[5, 8], A[0, 9], A[8, 9], A[6, 10], A[1, 11] = -1, 1, 1, 1, -1, -1
    return A


_POINT_ROWS = _point_rows()


class VisualServo(TaskBuilder):
    r"""Image-moment visual task on a camera site (section V-A), features ``(x_g, y_g, a_n)``.

    The error is :math:`e = s^* - s(q)` (the paper's task function is :math:`s - s^*`),
    the Jacobian :math:`J_s = L_s M J_q` and the drift the second difference described
    in the module docstring.

    Parameters
    ----------
    model : RobotModel
    points : array_like, shape (N, 3)
        Target points in the world [m], N >= 4 (settable attribute).
    desired : array_like, shape (3,)
        :math:`s^* = (x_g^*, y_g^*, a_n^*)`; :math:`a_n^* = Z^*` is the desired depth [m].
    gain : float
        :math:`\lambda` [1/s].
    frame : str
        Site in the pinhole convention (z forward, x right, y down): ``"camera"``.
    a_star : float, optional
        :math:`a^*`, the desired value of :math:`a = \mu_{20} + \mu_{02}`. Default: the
        value for the target seen frontally at depth :math:`Z^*`,
        :math:`a^* = \sum_k \|P_k - \bar P\|^2 / Z^{*2}`, exact for a planar target
        (then :math:`a_n` is the depth at a frontal view).
    kp, kd : float, optional
        Torque-level gains (default :math:`\lambda^2`, :math:`2\lambda`).
    weight : float
    name : str
    """

    has_target = True
    #: Whether :meth:`jacobian` uses the compiled kernel (when Numba is installed); the
    #: NumPy of :meth:`_evaluate` is the reference.
    compiled = True

    def __init__(
        self,
        model: RobotModel,
        points: ArrayLike,
        desired: ArrayLike,
        gain: float = 1.0,
        *,
        frame: str = "camera",
        a_star: float | None = None,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        name: str = "visual",
    ) -> None:
        lam = as_positive(gain, "gain")
        kp = lam**2 if kp is None else kp  # its own earlier form, kept to the last bit
        super().__init__(model, gain, kp=kp, kd=kd, weight=weight, name=name)
        self.frame = frame
        self._fid = model.frame_id(frame)
        self.desired = frozen(as_vector(desired, "desired", 3).copy())
        if not self.desired[2] > 0.0:
            raise InputError("desired", "a_n* (the desired depth) > 0", f"{self.desired[2]:g}")
        self.z_star = float(self.desired[2])
        self._last: tuple[bytes, FloatArray] | None = None
        self.points = points
        self._points0 = self.points
        self.a_star = self._frontal_area() if a_star is None else as_positive(a_star, "a_star")
        self._data_fd = model.pin_model.createData()

    @property
    def points(self) -> FloatArray:
        """Target points in the world, shape (N, 3) [m]."""
        return self._points

    @points.setter
    def points(self, value: ArrayLike) -> None:
        pts = as_matrix(value, "points", None, 3)
        if pts.shape[0] < 4:
            raise InputError("points", "at least 4 target points", f"{pts.shape[0]}")
        self._points = frozen(pts.copy())
        self._last = None

    def translate_target(self, offset: ArrayLike) -> None:
        """``points = initial points + offset`` [m] (every point moved alike)."""
        self.points = self._points0 + as_vector(offset, "offset", 3)[None, :]

    def _frontal_area(self) -> float:
        d = self._points - self._points.mean(axis=0)
        return float(np.sum(d * d)) / self.z_star**2

    def _evaluate(self, R: FloatArray, p: FloatArray, with_L: bool) -> tuple[FloatArray, Any]:
        r"""``(s, L_s)`` at the camera pose ``(R, p)``; ``L_s`` (3, 6) only if ``with_L``.

        The formulas of :func:`contopt.robot.vision.project`, :func:`~contopt.robot.vision.features`
        and :func:`~contopt.robot.vision.interaction_matrix` (kind ``"paper"``) without their
        argument checks (the tests compare both). With the point rows
        :math:`L_{x_k}, L_{y_k}` linear in :math:`F_k = (1, x, y, 1/Z, x/Z, y/Z, xy, x^2,
        y^2)`, :math:`L_{x_g}, L_{y_g}` use the mean of :math:`F_k` and
        :math:`L_a = 2\sum_k (\tilde x_k L_{x_k} + \tilde y_k L_{y_k})` its moments.
        """
        Pc = (self._points - p) @ R  # (N, 3) in the camera frame
        Z = Pc[:, 2]
        if Z.min() <= 0.0:
            k = int(np.argmin(Z))
            raise InputError(
                f"{self.name}: target points",
                "points in front of the camera (Z > 0)",
                f"point {k} at Z = {Z[k]:.3g} m",
            )
        iz = 1.0 / Z
        x = Pc[:, 0] * iz
        y = Pc[:, 1] * iz
        n_p = x.size
        xg, yg = x.sum() / n_p, y.sum() / n_p
        dx, dy = x - xg, y - yg
        a = float(dx @ dx + dy @ dy)
        if a <= 0.0:
            raise InputError(f"{self.name}: image", "points not all at one image position")
        an = self.z_star * np.sqrt(self.a_star / a)
        s = np.array([xg, yg, an])
        if not with_L:
            return s, None
        F = np.empty((n_p, 9))
        F[:, 0] = 1.0
        F[:, 1] = x
        F[:, 2] = y
        F[:, 3] = iz
        F[:, 4] = x * iz
        F[:, 5] = y * iz
        F[:, 6] = x * y
        F[:, 7] = x * x
        F[:, 8] = y * y
        W = np.empty((3, n_p))
        W[0] = 1.0 / n_p
        W[1] = 2.0 * dx
        W[2] = 2.0 * dy
        P = (W @ F) @ _POINT_ROWS  # (3, 12): [mean F; 2 sum dx F; 2 sum dy F] @ [A_x | A_y]
        L = np.empty((3, 6))
        L[0] = P[0, :6]
        L[1] = P[0, 6:]
        L[2] = (-0.5 * an / a) * (P[1, :6] + P[2, 6:])
        return s, L

    def features(self, q: ArrayLike) -> FloatArray:
        """:math:`s(q)`, shape (3,)."""
        qv = np.asarray(q, dtype=float)
        if self._last is not None and self._last[0] == qv.tobytes():
            return self._last[1]
        R, p = self.model.frame_placement(qv, self.frame)
        return self._evaluate(R, p, False)[0]

    def error(self, q: ArrayLike) -> FloatArray:
        """:math:`s^* - s(q)`, shape (3,)."""
        return self.desired - self.features(q)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """:math:`J_s = L_s M J_q` (3, n) (:func:`contopt.robot.vision.task_jacobian`)."""
        return self._jacobian(np.asarray(q, dtype=float))[1]

    def error_and_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s* - s, J_s)`` from one placement of the camera."""
        s, J = self._jacobian(q)
        return self.desired - s, J

    def _jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s, J_s)``, :math:`J_s = L_s M J_q` (:func:`contopt.robot.vision.task_jacobian`),
        by the compiled kernel when :attr:`compiled` (the same formulas in one call;
        ``tests/test_vision.py`` compares both), else by :meth:`_evaluate`."""
        R, p = self.model.frame_placement(q, self.frame)
        Jw = self.model.frame_jacobian(q, self.frame)  # (6, n) world-aligned
        kernel = _kernel() if self.compiled else None
        status = -1
        if kernel is not None:
            s, J, status = kernel(self._points, R, p, Jw, self.z_star, self.a_star)
        if status != 0:  # NumPy: the reference, and the named errors
            s, L = self._evaluate(R, p, True)
            J = L[:, :3] @ (R.T @ Jw[:3]) + L[:, 3:] @ (R.T @ Jw[3:])
        self._last = (q.tobytes(), s)
        return s, J

    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        r""":math:`\dot J_s\dot q = \frac{d^2}{dt^2} s(q + t\dot q)|_{t=0}`, central difference."""
        qv = np.asarray(q, dtype=float)
        dqv = np.asarray(dq, dtype=float)
        speed = float(np.abs(dqv).max())
        if speed == 0.0:
            return np.zeros(3)
        h = _FD_STEP / speed
        s = self.features(qv)
        sp = self._features_fd(qv + h * dqv)
        sm = self._features_fd(qv - h * dqv)
        return (sp - 2.0 * s + sm) / (h * h)

    def _features_fd(self, q: FloatArray) -> FloatArray:
        pm, data = self.model.pin_model, self._data_fd
        pin.forwardKinematics(pm, data, q)
        M = pin.updateFramePlacement(pm, data, self._fid)
        R, p = np.asarray(M.rotation), np.asarray(M.translation)
        kernel = _kernel() if self.compiled else None
        if kernel is not None:  # the features alone: a Jacobian of no columns
            s, _, status = kernel(self._points, R, p, _NO_COLUMNS, self.z_star, self.a_star)
            if status == 0:
                return s  # type: ignore[no-any-return]
        return self._evaluate(R, p, False)[0]


_KERNEL: list[Any] = []
_NO_COLUMNS = np.zeros((6, 0))


def _kernel() -> Any:
    """The compiled features and Jacobian (:mod:`._visual_kernel`), None without Numba;
    imported (compiled, or loaded from Numba's cache) on first use."""
    if not _KERNEL:
        try:
            from contopt.robot.tasks._visual_kernel import features_jacobian
        except ImportError:
            _KERNEL.append(None)
        else:
            _KERNEL.append(features_jacobian)
    return _KERNEL[0]


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> VisualServo:
    vs = VisualServo(
        robot,
        p["points"],
        p["desired"],
        p["gain"],
        frame=p["frame"],
        a_star=p["a_star"],
        weight=p["weight"],
        name=name,
    )
    vs.velocity(q0)  # the target must be in front of the camera at q0
    return vs


def _check(p: dict[str, Any]) -> tuple[str, str, Any] | None:
    if p["desired"][2] <= 0:
        return "desired", "a_n* (desired depth) > 0", p["desired"][2]
    return None


KIND = register_kind(
    TaskKind(
        name="visual",
        builder=VisualServo,
        params=(
            Param("points", "points", at_least=4, doc="N >= 4 world points [m]"),
            Param("desired", "vector", size=3, doc="x_g*, y_g*, a_n* (the desired depth [m])"),
            Param("gain", "number", 1.0, positive=True, rate=True),
            Param("frame", "string", "camera"),
            Param("a_star", "number", None, positive=True),
            Param("weight", "number", 1.0, positive=True),
        ),
        build=_build,
        check=_check,
        doc="image-moment visual servoing on a camera site (section V-A).",
    )
)
