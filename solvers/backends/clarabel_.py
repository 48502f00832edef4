"""Clarabel through qpsolvers: an interior-point conic solver, sparse matrices.

Duality gap 1e-12: with the default 1e-8 a degenerate active bound is left 3e-4 inside
(an interior point stops at about the square root of the gap tolerance). The retry
after a failed attempt goes back to 1e-8 (tighter ends "AlmostSolved" there).
"""

from __future__ import annotations

from contopt.solvers.backends._qpsolvers import QpsolversBackend
from contopt.solvers.backends.base import BackendSpec


class ClarabelBackend(QpsolversBackend):
    """Clarabel (duality gap 1e-12, CSC matrices)."""

    name = "clarabel"
    defaults = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12}
    retry = {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8}
    sparse = True


BACKEND = BackendSpec(
    name="clarabel",
    requires=(("qpsolvers", "qpsolvers"), ("clarabel", "clarabel")),
    extra="extra",
    factory=ClarabelBackend,
    tolerance=1e-5,
    agreement=1e-5,
    high_accuracy={"tol_gap_abs": 1e-14, "tol_gap_rel": 1e-14, "tol_feas": 1e-12},
    probe_setting="tol_gap_abs",
    rank=6,
)
