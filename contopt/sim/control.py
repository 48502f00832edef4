r"""Controller assembly: scenario task specs turned into task builders and a stack.

The controller is what runs at every control step: it reads ``(q, dq)``, asks each task
builder for its stack entry (Pinocchio kinematics and dynamics through
:class:`~contopt.robot.RobotModel`; the builders of :mod:`contopt.robot.tasks`, each
built from its scenario kind, :mod:`contopt.robot.tasks.kinds`), and calls the solver
built once before the loop. It knows builders only through their base classes: a
:class:`~contopt.robot.tasks.base.TaskBuilder` has an error, an
:class:`~contopt.robot.tasks.base.InequalityBuilder` bounds and named rows, a builder
with ``has_target`` is moved by ``move_target`` events.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray
from contopt.exceptions import ScenarioError
from contopt.interface import StackSolver
from contopt.inverse import InverseOptions
from contopt.prepared import PreparedStack
from contopt.robot import (
    Builder,
    InequalityBuilder,
    JointLimits,
    ObstacleAvoidance,
    RobotModel,
    TaskBuilder,
)
from contopt.robot.tasks import task_kinds
from contopt.sim.scenario import Scenario, TaskSpec
from contopt.solvers import make_solver
from contopt.stack import Inequality, StackEntry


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
        q0 = scenario.initial_configuration(robot)
        self.levels: list[list[Builder]] = []
        self.infos: list[LevelInfo] = []
        for lv in scenario.ordered_levels():
            builders = [self._builder(t, q0, scenario) for t in lv]
            self.levels.append(builders)
            self.infos.append(
                LevelInfo("+".join(t.name for t in lv), [t.name for t in lv], [t.kind for t in lv])
            )
        self.main: Builder | None = next(
            (b for bs in self.levels for b in bs if b.has_target), None
        )
        self.solver_name = solver
        self.solver: StackSolver = make_solver(solver, **solver_options(solver, scenario))
        self._prepared: PreparedStack | None = None
        self._row_layout: tuple[int, int, int, np.ndarray] | None = None
        self.constraint_level = next(
            (
                i
                for i, bs in enumerate(self.levels)
                if any(isinstance(b, InequalityBuilder) for b in bs)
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
        where = sc.source or sc.name
        try:
            return task_kinds()[t.kind].build(self.robot, dict(t.params), q0, t.name)
        except (ValueError, KeyError) as exc:  # InputError is a ValueError
            raise ScenarioError(f"{where}: task {t.name!r} ({t.kind}): {exc}") from exc

    def move_target(self, offset: ArrayLike) -> None:
        """Set the main task's target to its initial value plus ``offset`` [m]."""
        if self.main is not None:
            self.main.translate_target(offset)

    # ---------------------------------------------------------------- per step
    def prepared(self, stack: list[list[StackEntry]]) -> PreparedStack:
        """The solver's input for ``stack`` (from :meth:`stack`): a
        :class:`~contopt.PreparedStack` checked completely at the first step, which
        adopts the builders' entries at the next ones (:meth:`PreparedStack.adopt`: the
        builders' bounds, bands and gains are fixed, so the structure does not change;
        the numbers are checked by one sum per array)."""
        p = self._prepared
        if p is None or not p.adopt(stack):
            # the first step, or numbers that adopt() refuses: every check, named errors
            p = self._prepared = PreparedStack(stack)  # type: ignore[arg-type]
        return p

    def stack(self, q: FloatArray, dq: FloatArray) -> list[list[StackEntry]]:
        """The stack at ``(q, dq)`` (MuJoCo's state, checked by the loop), one list of
        entries per level."""
        if self.level == "velocity":
            return [[b.velocity_trusted(q) for b in bs] for bs in self.levels]
        return [[b.torque_trusted(q, dq) for b in bs] for bs in self.levels]

    def errors(self, q: FloatArray, stack: list[list[StackEntry]]) -> FloatArray:
        """Norm of each level's error (n_levels,).

        A task: the norm of its error (visual :math:`\\|s - s^*\\|`, frame position
        :math:`\\|p^* - p\\|` [m], posture :math:`\\|q_{ref} - q\\|` [rad]); an inequality:
        the norm of its bound violation (0 while every row is inside its bounds).
        """
        out = np.zeros(len(self.levels))
        for i, (bs, entries) in enumerate(zip(self.levels, stack, strict=True)):
            sq = 0.0
            for b, e in zip(bs, entries, strict=True):
                if isinstance(e, Inequality):
                    # the distance inside the bounds (< 0: violated by as much); one pass
                    # when every row is inside, as at nearly every step
                    inside = np.minimum(e.value - e.lower, e.upper - e.value)
                    if not float(inside.min()) >= 0.0:
                        v = np.maximum(e.lower - e.value, 0.0) + np.maximum(e.value - e.upper, 0.0)
                        sq += float(v @ v)
                elif isinstance(b, TaskBuilder):
                    err = b.current_error(q)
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
        return [
            name
            for b in self.levels[self.constraint_level]
            if isinstance(b, InequalityBuilder)
            for name in b.row_names()
        ]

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
        if self._row_layout is None:  # the level's structure is fixed: counted once
            self._row_layout = _row_layout(entries)
        n_rows, n_act, n_qp, act_index = self._row_layout
        a = sol_acts[k] if k < len(sol_acts) else None
        if a is None:
            return np.full(n_rows, np.nan)
        a = np.asarray(a, dtype=float)
        out: list[FloatArray] = []
        if a.size == n_act:  # activated-row layout (continuous, pinv)
            return a[act_index]
        if a.size == n_qp:  # one indicator per inequality row (QP solvers)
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


def _row_layout(entries: list[StackEntry]) -> tuple[int, int, int, np.ndarray]:
    """``(n_rows, n_act, n_qp, act_index)`` of a constraint level: its unilateral rows,
    its activated rows (both sides of each finite bound, tasks' rows), its QP inequality
    rows, and where the unilateral rows lie among the activated ones."""
    index: list[np.ndarray] = []
    pos = n_qp = 0
    for e in entries:
        if isinstance(e, Inequality):
            m = int(np.isfinite(e.lower).sum() + np.isfinite(e.upper).sum())
            index.append(np.arange(pos, pos + m))
            n_qp += e.J.shape[0]
        else:
            m = e.J.shape[0]
        pos += m
    act_index = np.concatenate(index) if index else np.zeros(0, dtype=int)
    return act_index.size, pos, n_qp, act_index


def solver_options(solver: str, sc: Scenario) -> dict[str, Any]:
    """Options for :func:`make_solver`: the scenario's numerical settings, the same for
    every law.

    The damping :math:`\\lambda` (``solver.damping``) is the damped least-squares inverse
    of ``continuous`` and ``pinv`` (:class:`~contopt.inverse.InverseOptions`), the damped
    increment of each level of ``hqp-*`` (equal to ``pinv``'s on task stacks) and the
    term :math:`\\lambda^2\\|x\\|^2` of ``wqp-*`` (whose own default, 1e-12, stays when
    :math:`\\lambda = 0`); the rank tolerance ``solver.rcond`` is that of ``continuous``,
    ``pinv`` and the rows kept by ``hqp-*``. A solver of another family gets no option.
    """
    family = solver.split("-", 1)[0]
    if solver in ("continuous", "pinv"):
        return {"options": InverseOptions(rcond=sc.rcond, damping=sc.damping)}
    if family == "hqp":
        return {"rcond": sc.rcond, "damping": sc.damping}
    if family == "wqp" and sc.damping > 0.0:
        return {"damping": sc.damping**2}
    return {}
