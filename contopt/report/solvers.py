"""The "Solvers" table of the report: what each law is, how it treats a unilateral
constraint, and the settings it runs with (the same numerical settings for every law of a
scenario: :func:`contopt.sim.control.solver_options`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import contopt
from contopt.report.write import Cell, Table
from contopt.sim.control import solver_options

_LAWS = {
    "continuous": (
        "The continuous inverse of Mansard & Khatib: eqs. (7)-(16) (velocity), (31) "
        "(torque), projector recursion derived (verification report)",
        "an activated row: h of eq. (33) rises from 0 at the band's inner edge to 1 at the "
        "bound; reference of eq. (2) back to the inner edge",
    ),
    "pinv": (
        "The classical pseudo-inverse hierarchy, eqs. (3), (6) (velocity), (21)-(22) (torque)",
        "a binary row (eq. (3)): in as soon as it enters its band, out otherwise; same reference",
    ),
    "hqp": (
        "Lexicographic cascade of QPs, one per level (Kanoun et al. 2011), on the backend named",
        "a hard inequality, the velocity damper lam (lower - e) <= J dq <= lam (upper - e) "
        "(PD form at torque level), with a slack only where the levels above leave no room",
    ),
    "wqp": (
        "One weighted QP (the form of pink and mink): level k weighs 1e-4^k",
        "a hard inequality at every level (the same velocity damper)",
    ),
}


def _family(solver: str) -> str:
    return solver if solver in ("continuous", "pinv") else solver.split("-", 1)[0]


def _settings(solver: str) -> str:
    """The solver's own settings (backend tolerances and settings), as built."""
    try:
        s: Any = contopt.make_solver(solver)
    except contopt.ContoptError as exc:
        return f"not available: {exc}"
    parts = []
    if hasattr(s, "tol"):
        parts.append(f"check tolerance {s.tol:g}")
    backend = getattr(s, "backend", None)
    if backend is not None:
        settings = getattr(backend, "settings", {})
        shown = ", ".join(f"{k}={v}" for k, v in settings.items() if k != "verbose")
        parts.append(f"{backend.name}: {shown}" if shown else backend.name)
    if hasattr(s, "level_ratio"):
        parts.append(f"level ratio {s.level_ratio:g}")
    return "; ".join(parts) or "none beyond the scenario's"


def _scenario_settings(solver: str, scenarios: Sequence[Any]) -> str:
    """The scenario-wide settings the solver gets, per distinct value."""
    seen: dict[str, list[str]] = {}
    for sp in scenarios:
        opts = solver_options(solver, sp.scenario)
        shown = []
        for k, v in opts.items():
            if k == "options":
                shown += [f"damping {v.damping:g}", f"rcond {v.rcond:g}"]
            else:
                shown.append(f"{k} {v:g}")
        seen.setdefault(", ".join(shown) or "defaults", []).append(sp.name)
    if len(seen) == 1:
        return next(iter(seen))
    return "; ".join(f"{k} ({', '.join(v)})" for k, v in seen.items())


def solvers_table(solvers: Sequence[str], scenarios: Sequence[Any]) -> Table:
    """One row per solver of the report."""
    rows = []
    for s in solvers:
        law, unilateral = _LAWS.get(_family(s), ("a registered solver", "its own"))
        rows.append(
            [
                Cell(f"`{s}`"),
                Cell(law),
                Cell(unilateral),
                Cell(_scenario_settings(s, scenarios)),
                Cell(_settings(s)),
            ]
        )
    return Table(
        [
            "solver",
            "law",
            "a unilateral constraint (joint limit, obstacle) is",
            "scenario settings (the same for every law of a scenario)",
            "own settings",
        ],
        rows,
        caption="Solvers",
    )
