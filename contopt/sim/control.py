r"""Controller assembly: scenario task specs turned into task builders and a stack.

The controller is what runs at every control step: it reads ``(q, dq)``, asks each task
builder for its stack entry (Pinocchio kinematics and dynamics through
:class:`~contopt.robot.RobotModel`, the camera projection of the target points from
the camera site's pose), and calls the solver built once before the loop.

:class:`VisualServo` is the 3-row visual task of section V-A: features
:math:`s = (x_g, y_g, a_n)` of the :math:`n_p \ge 4` target points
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

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray
from contopt.exceptions import InputError, ScenarioError
from contopt.inverse import InverseOptions
from contopt.robot import FramePosition, JointLimits, ObstacleAvoidance, Posture, RobotModel
from contopt.sim.scenario import Scenario, TaskSpec
from contopt.solvers import StackSolver, make_solver
from contopt.stack import Inequality, StackEntry, Task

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


class VisualServo:
    r"""Image-moment visual task on a camera site (section V-A), features ``(x_g, y_g, a_n)``.

    Parameters
    ----------
    model : RobotModel
    points : array_like, shape (N, 3)
        Target points in the world [m], N >= 4 (settable attribute).
    desired : array_like, shape (3,)
        :math:`s^* = (x_g^*, y_g^*, a_n^*)`; :math:`a_n^* = Z^*` is the desired depth [m].
    gain : float
        :math:`\lambda` [1/s]; torque level :math:`k_p = \lambda^2`, :math:`k_d = 2\lambda`.
    frame : str
        Site in the pinhole convention (z forward, x right, y down): ``"camera"``.
    a_star : float, optional
        :math:`a^*`, the desired value of :math:`a = \mu_{20} + \mu_{02}`. Default: the
        value for the target seen frontally at depth :math:`Z^*`,
        :math:`a^* = \sum_k \|P_k - \bar P\|^2 / Z^{*2}`, exact for a planar target
        (then :math:`a_n` is the depth at a frontal view).
    weight : float
    name : str
    """

    def __init__(
        self,
        model: RobotModel,
        points: ArrayLike,
        desired: ArrayLike,
        gain: float = 1.0,
        *,
        frame: str = "camera",
        a_star: float | None = None,
        weight: float = 1.0,
        name: str = "visual",
    ) -> None:
        self.model = model
        self.frame = frame
        self._fid = model.frame_id(frame)
        self.gain = float(gain)
        self.kp, self.kd = self.gain**2, 2.0 * self.gain
        self.weight = float(weight)
        self.name = name
        self.desired = np.array(desired, dtype=float)  # (3,)
        self.z_star = float(self.desired[2])
        self._last: tuple[bytes, FloatArray] | None = None
        self.points = points
        self.a_star = self._frontal_area() if a_star is None else float(a_star)
        self._data_fd = model.pin_model.createData()

    @property
    def points(self) -> FloatArray:
        """Target points in the world, shape (N, 3) [m]."""
        return self._points

    @points.setter
    def points(self, value: ArrayLike) -> None:
        self._points = np.array(value, dtype=float)
        self._last = None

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
        """:math:`s(q) - s^*`, shape (3,)."""
        return self.features(q) - self.desired

    def _jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s, J_s)``, :math:`J_s = L_s M J_q` (:func:`contopt.robot.vision.task_jacobian`)."""
        R, p = self.model.frame_placement(q, self.frame)
        s, L = self._evaluate(R, p, True)
        Jw = self.model.frame_jacobian(q, self.frame)  # (6, n) world-aligned
        J = L[:, :3] @ (R.T @ Jw[:3]) + L[:, 3:] @ (R.T @ Jw[3:])
        self._last = (q.tobytes(), s)
        return s, J

    def velocity(self, q: ArrayLike) -> Task:
        """``Task(J_s, -gain (s - s*))`` (3, n)."""
        qv = np.asarray(q, dtype=float)
        s, J = self._jacobian(qv)
        return Task.trusted(J, -self.gain * (s - self.desired), None, self.weight, self.name)

    def torque(self, q: ArrayLike, dq: ArrayLike) -> Task:
        """``Task(J_s, -kp (s - s*) - kd J_s dq - dJ_s dq)``."""
        qv = np.asarray(q, dtype=float)
        dqv = np.asarray(dq, dtype=float)
        s, J = self._jacobian(qv)
        ref = -self.kp * (s - self.desired) - self.kd * (J @ dqv) - self.drift(qv, dqv, s)
        return Task.trusted(J, ref, None, self.weight, self.name)

    def drift(self, q: FloatArray, dq: FloatArray, s: FloatArray | None = None) -> FloatArray:
        r""":math:`\dot J_s\dot q = \frac{d^2}{dt^2} s(q + t\dot q)|_{t=0}`, central difference."""
        speed = float(np.abs(dq).max())
        if speed == 0.0:
            return np.zeros(3)
        h = _FD_STEP / speed
        if s is None:
            s = self.features(q)
        sp = self._features_fd(q + h * dq)
        sm = self._features_fd(q - h * dq)
        return (sp - 2.0 * s + sm) / (h * h)

    def _features_fd(self, q: FloatArray) -> FloatArray:
        pm, data = self.model.pin_model, self._data_fd
        pin.forwardKinematics(pm, data, q)
        M = pin.updateFramePlacement(pm, data, self._fid)
        return self._evaluate(np.asarray(M.rotation), np.asarray(M.translation), False)[0]


Builder = JointLimits | VisualServo | FramePosition | Posture | ObstacleAvoidance


@dataclass
class LevelInfo:
    """Names and row layout of one priority level."""

    name: str
    task_names: list[str]
    kinds: list[str]


class Controller:
    """The stack of a scenario, evaluated at each control step, and its solver.

    Parameters
    ----------
    scenario : Scenario
    robot : RobotModel
    solver : str
        Registered solver name; built here, once (:func:`contopt.make_solver`).
    level : {"velocity", "torque"}
    """

    def __init__(self, scenario: Scenario, robot: RobotModel, solver: str, level: str) -> None:
        self.robot = robot
        self.level = level
        q0 = np.array(scenario.q0)
        self.levels: list[list[Builder]] = []
        self.infos: list[LevelInfo] = []
        for lv in scenario.ordered_levels():
            builders = [self._builder(t, q0, scenario) for t in lv]
            self.levels.append(builders)
            self.infos.append(
                LevelInfo("+".join(t.name for t in lv), [t.name for t in lv], [t.kind for t in lv])
            )
        self.main = self._find_main()
        self._main_target0 = None if self.main is None else self._target(self.main).copy()
        self.solver_name = solver
        self.solver: StackSolver = make_solver(solver, **_solver_options(solver, scenario))
        self.constraint_level = next(
            (
                i
                for i, bs in enumerate(self.levels)
                if any(isinstance(b, JointLimits | ObstacleAvoidance) for b in bs)
            ),
            None,
        )
        self.limits: JointLimits | None = next(
            (b for bs in self.levels for b in bs if isinstance(b, JointLimits)), None
        )
        self.obstacles: ObstacleAvoidance | None = None
        self._obstacle_slot: tuple[int, int] | None = None
        for i, bs in enumerate(self.levels):
            for j, b in enumerate(bs):
                if isinstance(b, ObstacleAvoidance) and self.obstacles is None:
                    self.obstacles, self._obstacle_slot = b, (i, j)

    # ---------------------------------------------------------------- building
    def _builder(self, t: TaskSpec, q0: FloatArray, sc: Scenario) -> Builder:
        p, r, where = t.params, self.robot, sc.source or sc.name
        try:
            if t.kind == "joint_limits":
                return JointLimits(r, p["buffer"], p["gain"], name=t.name)
            if t.kind == "visual":
                vs = VisualServo(
                    r,
                    p["points"],
                    p["desired"],
                    p["gain"],
                    frame=p["frame"],
                    a_star=p["a_star"],
                    weight=p["weight"],
                    name=t.name,
                )
                vs.velocity(q0)  # the target must be in front of the camera at q0
                return vs
            if t.kind == "frame_position":
                return FramePosition(
                    r, p["frame"], p["target"], p["gain"], weight=p["weight"], name=t.name
                )
            if t.kind == "posture":
                q_ref = q0 if p["q_ref"] is None else np.array(p["q_ref"])
                return Posture(r, q_ref, p["gain"], weight=p["weight"], name=t.name)
            return ObstacleAvoidance(
                r,
                [(np.array(c), rad) for c, rad in p["spheres"]],
                bodies=p["bodies"],
                margin=p["margin"],
                buffer=p["buffer"],
                gain=p["gain"],
                name=t.name,
            )
        except (ValueError, KeyError) as exc:  # InputError is a ValueError
            raise ScenarioError(f"{where}: task {t.name!r} ({t.kind}): {exc}") from exc

    def _find_main(self) -> VisualServo | FramePosition | None:
        for bs in self.levels:
            for b in bs:
                if isinstance(b, VisualServo | FramePosition):
                    return b
        return None

    @staticmethod
    def _target(b: VisualServo | FramePosition) -> FloatArray:
        return b.points if isinstance(b, VisualServo) else b.target

    def move_target(self, offset: ArrayLike) -> None:
        """Set the main task's target to its initial value plus ``offset`` [m]."""
        if self.main is None or self._main_target0 is None:
            return
        off = np.asarray(offset, dtype=float)
        if isinstance(self.main, VisualServo):
            self.main.points = self._main_target0 + off[None, :]
        else:
            self.main.target = self._main_target0 + off

    # ---------------------------------------------------------------- per step
    def stack(self, q: FloatArray, dq: FloatArray) -> list[list[StackEntry]]:
        """The stack at ``(q, dq)``, one list of entries per level."""
        if self.level == "velocity":
            return [[b.velocity(q) for b in bs] for bs in self.levels]
        return [[b.torque(q, dq) for b in bs] for bs in self.levels]

    def errors(self, q: FloatArray, stack: list[list[StackEntry]]) -> FloatArray:
        """Norm of each level's error (n_levels,).

        Visual: :math:`\\|s - s^*\\|`; frame position :math:`\\|p^* - p\\|` [m]; posture
        :math:`\\|q_{ref} - q\\|` [rad]; an inequality level: the norm of its bound
        violation (0 while every row is inside its bounds).
        """
        out = np.zeros(len(self.levels))
        for i, (bs, entries) in enumerate(zip(self.levels, stack, strict=True)):
            sq = 0.0
            for b, e in zip(bs, entries, strict=True):
                if isinstance(e, Inequality):
                    v = np.maximum(e.lower - e.value, 0.0) + np.maximum(e.value - e.upper, 0.0)
                    sq += float(v @ v)
                elif isinstance(b, VisualServo):
                    err = b.error(q)
                    sq += float(err @ err)
                elif isinstance(b, FramePosition):
                    err = b.error(q)
                    sq += float(err @ err)
                elif isinstance(b, Posture):
                    err = b.q_ref - q
                    sq += float(err @ err)
            out[i] = np.sqrt(sq)
        return out

    def obstacle_distances(self, q: FloatArray, stack: list[list[StackEntry]]) -> FloatArray:
        """Surface distances (n_pairs,) [m] of the obstacle entry (its ``value``), or ()."""
        if self._obstacle_slot is None:
            return np.zeros(0)
        i, j = self._obstacle_slot
        return stack[i][j].value  # type: ignore[union-attr]

    # ---------------------------------------------------------------- rows of the constraint level
    def row_names(self) -> list[str]:
        """Names of the unilateral rows of the constraint level (activated-row order)."""
        if self.constraint_level is None:
            return []
        names: list[str] = []
        for b in self.levels[self.constraint_level]:
            if isinstance(b, JointLimits):
                jn = [self.robot.joint_names[i] for i in b.rows]
                names += [f"{j}_min" for j in jn] + [f"{j}_max" for j in jn]
            elif isinstance(b, ObstacleAvoidance):
                names += [f"{b.name}:{c}/{k}" for c, k in b.pairs]
        return names

    def row_activations(self, sol_acts: list[Any], stack: list[list[StackEntry]]) -> FloatArray:
        """Activations of the constraint level's unilateral rows as the solver used them.

        Continuous: :math:`h` of eq. (33); pinv: its binary activation; QP solvers: the
        active-set indicator of each inequality row of ``Solution.activations`` given per
        row of ``J`` (both sides in one row), assigned to the side nearer to ``value``.
        NaN when the solver reports nothing.
        """
        k = self.constraint_level
        if k is None:
            return np.zeros(0)
        entries = stack[k]
        n_rows = sum(
            int(np.isfinite(e.lower).sum() + np.isfinite(e.upper).sum())
            for e in entries
            if isinstance(e, Inequality)
        )
        a = sol_acts[k] if k < len(sol_acts) else None
        if a is None:
            return np.full(n_rows, np.nan)
        a = np.asarray(a, dtype=float)
        n_act = sum(
            int(np.isfinite(e.lower).sum() + np.isfinite(e.upper).sum())
            if isinstance(e, Inequality)
            else e.J.shape[0]
            for e in entries
        )
        n_qp = sum(e.J.shape[0] for e in entries if isinstance(e, Inequality))
        out: list[FloatArray] = []
        if a.size == n_act:  # activated-row layout (continuous, pinv)
            pos = 0
            for e in entries:
                if isinstance(e, Inequality):
                    m = int(np.isfinite(e.lower).sum() + np.isfinite(e.upper).sum())
                    out.append(a[pos : pos + m])
                    pos += m
                else:
                    pos += e.J.shape[0]
        elif a.size == n_qp:  # one indicator per inequality row (QP solvers)
            pos = 0
            for e in entries:
                if not isinstance(e, Inequality):
                    continue
                m = e.J.shape[0]
                ai = a[pos : pos + m]
                pos += m
                lower_side = (e.value - e.lower) <= (e.upper - e.value)
                fl, fu = np.isfinite(e.lower), np.isfinite(e.upper)
                out.append(np.where(lower_side, ai, 0.0)[fl])
                out.append(np.where(~lower_side, ai, 0.0)[fu])
        else:
            return np.full(n_rows, np.nan)
        return np.concatenate(out) if out else np.zeros(0)


def _solver_options(solver: str, sc: Scenario) -> dict[str, Any]:
    """Options for :func:`make_solver`: InverseOptions for continuous / pinv only."""
    if solver in ("continuous", "pinv"):
        return {"options": InverseOptions(rcond=sc.rcond, damping=sc.damping_for(solver) or 0.0)}
    return {}
