"""The registry of stack solvers: names, factories, and why a known name cannot be built.

:mod:`contopt.solvers` registers the laws (``continuous``, ``pinv``) and, for every
declared QP backend (:mod:`contopt.solvers.backends`), ``hqp-<backend>`` and
``wqp-<backend>``; a backend whose package is missing is recorded with what installs
it, so that asking for it raises :class:`~contopt.exceptions.SolverNotAvailable`
naming that extra.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from contopt._signature import checked
from contopt.exceptions import InputError, SolverNotAvailable
from contopt.interface import StackSolver

_FACTORIES: dict[str, Callable[..., StackSolver]] = {}
_MISSING: dict[str, str] = {}


def register(name: str, factory: Callable[..., StackSolver]) -> None:
    """Register a solver factory under a stable name."""
    _FACTORIES[name] = factory
    _MISSING.pop(name, None)


def register_missing(name: str, why: str) -> None:
    """Record a known solver that cannot be built here, with the reason and remedy."""
    if name not in _FACTORIES:
        _MISSING.setdefault(name, why)


def available_solvers() -> list[str]:
    """Names of the solvers whose packages are installed here, in listing order (found
    without importing them; a broken package fails in :func:`make_solver`)."""
    return list(_FACTORIES)


def missing_solvers() -> dict[str, str]:
    """Known solvers that cannot be built here, with what installs them."""
    return dict(_MISSING)


@checked
def make_solver(name: str | StackSolver, **options: Any) -> StackSolver:
    """Build the solver registered as ``name`` (an instance is returned as it is).

    Raises
    ------
    InputError
        ``name`` is neither a string nor a :class:`~contopt.interface.StackSolver`, or an
        option is unknown to the solver.
    SolverNotAvailable
        ``name`` is not registered, or its package is not installed (the message names
        the extra that installs it).
    """
    if isinstance(name, StackSolver):
        return name
    if not isinstance(name, str):
        raise InputError(
            "solver", "a registered solver name (str) or a solver instance", type(name).__name__
        )
    if name in _FACTORIES:
        return _FACTORIES[name](**options)
    if name in _MISSING:
        raise SolverNotAvailable(f"solver {name!r} is not available here: {_MISSING[name]}")
    raise SolverNotAvailable(
        f"solver {name!r} is not registered; available: {', '.join(available_solvers())}"
    )
