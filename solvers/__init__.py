"""The stack solvers (installed as ``contopt.solvers``) and their registry.

Laws: :mod:`.continuous` (the continuous inverse of the paper), :mod:`.pinv` (the
classical pseudo-inverse hierarchy), :mod:`.hqp` (lexicographic cascade of QPs) and
:mod:`.wqp` (one weighted QP), with :mod:`.projection`, :mod:`.qpstack` and :mod:`.qp`
for what they share. QP backends: one module each in :mod:`.backends`.
:func:`make_solver` builds one by name; :func:`solve_velocity` / :func:`solve_torque`
are the one-call form.
"""

from __future__ import annotations

from contopt.interface import StackSolver
from contopt.solvers import backends
from contopt.solvers.continuous import ContinuousSolver
from contopt.solvers.hqp import HqpSolver
from contopt.solvers.pinv import PinvSolver
from contopt.solvers.qpstack import QPStackSolver
from contopt.solvers.registry import (
    available_solvers,
    make_solver,
    missing_solvers,
    register,
    register_missing,
)
from contopt.solvers.solve import solve_torque, solve_velocity
from contopt.solvers.wqp import WqpSolver

FAMILIES: dict[str, type[QPStackSolver]] = {"hqp": HqpSolver, "wqp": WqpSolver}


def qp_solver_class(family: str, backend: str) -> type[QPStackSolver]:
    """The solver class ``<family>-<backend>``, e.g. ``hqp-daqp``."""
    base = FAMILIES[family]
    doc = (base.__doc__ or "").split("\n", 1)[0]
    return type(
        f"{base.__name__}_{backend}",
        (base,),
        {
            "name": f"{family}-{backend}",
            "backend_name": backend,
            "__module__": base.__module__,
            "__doc__": f"{doc} Backend: {backend}.",
        },
    )


def register_builtin() -> None:
    """Register the laws and, for every declared backend, its QP solvers."""
    register("continuous", ContinuousSolver)
    register("pinv", PinvSolver)
    for spec in backends.specs():
        for family in spec.families:
            name = f"{family}-{spec.name}"
            if spec.installed():
                register(name, qp_solver_class(family, spec.name))
            else:
                register_missing(name, spec.install_hint())


register_builtin()

__all__ = [
    "StackSolver",
    "available_solvers",
    "make_solver",
    "missing_solvers",
    "qp_solver_class",
    "register",
    "register_missing",
    "register_builtin",
    "solve_torque",
    "solve_velocity",
]
