"""QP backends of the ``hqp-*`` and ``wqp-*`` solvers: one module per backend.

Every module of this package whose name does not start with ``_`` and is not ``base``
declares one backend as its attribute ``BACKEND`` (a
:class:`~contopt.solvers.backends.base.BackendSpec`): adding a backend is adding one
file here (and its package to the extra it names in ``pyproject.toml``). The modules
are read without importing the wrapped packages; :func:`make_backend` imports one when
its adapter is built.

:data:`TOLERANCES` and :data:`AGREEMENT` are the per-backend tables of contopt's checks
and of the agreement expected in the tests and the robustness campaign, built from
the declarations.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import lru_cache
from typing import Any

from contopt.exceptions import SolverNotAvailable
from contopt.solvers.backends.base import Backend, BackendSpec


@lru_cache(maxsize=1)
def _discover() -> tuple[BackendSpec, ...]:
    found: list[BackendSpec] = []
    for info in pkgutil.iter_modules(__path__):
        if info.name.startswith("_") or info.name == "base":
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        spec = getattr(module, "BACKEND", None)
        if not isinstance(spec, BackendSpec):
            raise TypeError(f"{module.__name__}: expected a BACKEND = BackendSpec(...) declaration")
        found.append(spec)
    names = [s.name for s in found]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise TypeError(f"backends declared twice: {twice}")
    return tuple(sorted(found, key=lambda s: (s.rank, s.name)))


def specs() -> tuple[BackendSpec, ...]:
    """Every declared backend, installed or not, in listing order."""
    return _discover()


def get(name: str) -> BackendSpec:
    """The declaration of backend ``name`` (:class:`SolverNotAvailable` if none)."""
    for s in _discover():
        if s.name == name:
            return s
    raise SolverNotAvailable(
        f"QP backend {name!r} is not declared; declared: {', '.join(s.name for s in _discover())}"
    )


def make_backend(name: str, **settings: Any) -> Backend:
    """Build the adapter of backend ``name``; a missing package raises
    :class:`SolverNotAvailable` naming what to install."""
    spec = get(name)
    if not spec.installed():
        raise SolverNotAvailable(f"QP backend {name!r} is not installed: {spec.install_hint()}")
    try:
        return spec.factory(**settings)
    except ImportError as exc:  # found but broken
        raise SolverNotAvailable(
            f"QP backend {name!r} failed to import ({exc}): {spec.install_hint()}"
        ) from exc


TOLERANCES: dict[str, float] = {s.name: s.tolerance for s in _discover()}
AGREEMENT: dict[str, float] = {s.name: s.agreement for s in _discover()}

__all__ = ["AGREEMENT", "TOLERANCES", "Backend", "BackendSpec", "get", "make_backend", "specs"]
