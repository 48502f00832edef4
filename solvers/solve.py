"""The one-call form of the controller interface: ``solve_velocity`` and ``solve_torque``."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from contopt._signature import checked
from contopt.interface import StackSolver
from contopt.solution import Solution
from contopt.solvers.registry import make_solver
from contopt.stack import StackEntry


@checked
def solve_velocity(
    tasks: list[StackEntry], solver: str | StackSolver = "continuous", **options: Any
) -> Solution:
    """Joint velocity realising the stack ``tasks`` (highest priority first).

    ``solver`` is a registered name (see :func:`available_solvers`) or a solver
    instance from :func:`contopt.solvers.make_solver`; in a control loop pass an
    instance, built once, so that its kept prepared stack and compiled kernels are
    reused (the answer is the same either way).
    """
    return make_solver(solver, **options).solve_velocity(tasks)


@checked
def solve_torque(
    tasks: list[StackEntry],
    inertia: ArrayLike,
    *,
    solver: str | StackSolver = "continuous",
    bias: ArrayLike | None = None,
    **options: Any,
) -> Solution:
    """Joint torque ``tau = A qdd + bias`` realising the stack at acceleration level.

    Each task's ``ref`` is its desired :math:`J\\ddot q` (that is
    :math:`\\ddot e^* - \\dot J\\dot q`); ``inertia`` is the joint-space mass matrix A,
    ``bias`` the gravity and Coriolis forces (default zero). The arguments after
    ``inertia`` are keyword-only, as in :meth:`StackSolver.solve_torque`.
    """
    return make_solver(solver, **options).solve_torque(tasks, inertia, bias=bias)
