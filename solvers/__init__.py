"""Registry of the stack solvers.

Each backend module registers its solvers when it imports; a solver whose
dependency is missing is recorded with the extra that installs it, so that asking
for it raises :class:`~contopt.exceptions.SolverNotAvailable` naming that extra.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from contopt.exceptions import SolverNotAvailable

from .base import StackSolver

_FACTORIES: dict[str, Callable[..., StackSolver]] = {}
_MISSING: dict[str, str] = {}


def register(name: str, factory: Callable[..., StackSolver]) -> None:
    """Register a solver factory under a stable name."""
    _FACTORIES[name] = factory


def register_missing(name: str, why: str) -> None:
    """Record a known solver that cannot be built here, with the reason and remedy."""
    _MISSING.setdefault(name, why)


def available_solvers() -> list[str]:
    """Names of the solvers that really work in this installation."""
    return list(_FACTORIES)


def make_solver(name: str | StackSolver, **options: Any) -> StackSolver:
    """Build the solver registered as ``name`` (an instance is returned as it is)."""
    if isinstance(name, StackSolver):
        return name
    if not isinstance(name, str):
        raise SolverNotAvailable(f"solver: expected a registered name, got {type(name).__name__}")
    if name in _FACTORIES:
        return _FACTORIES[name](**options)
    if name in _MISSING:
        raise SolverNotAvailable(f"solver {name!r} is not available here: {_MISSING[name]}")
    raise SolverNotAvailable(
        f"solver {name!r} is not registered; available: {', '.join(available_solvers())}"
    )


def _load() -> None:
    from . import continuous_, pinv_

    register("continuous", continuous_.ContinuousSolver)
    register("pinv", pinv_.PinvSolver)
    try:
        from . import hqp_  # noqa: F401  (registers hqp-* and wqp-*)
    except ImportError as exc:  # qpsolvers itself missing
        register_missing("hqp-*", f"install qpsolvers ({exc})")


_load()

__all__ = ["StackSolver", "available_solvers", "make_solver", "register", "register_missing"]
