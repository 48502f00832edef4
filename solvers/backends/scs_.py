"""SCS through qpsolvers: a first-order (ADMM) conic solver, sparse, cold at every QP.

Its tolerances are tightened to 1e-7 (first-order methods stop early otherwise) with up to
20000 iterations.
"""

from __future__ import annotations

from contopt.solvers.backends._qpsolvers import QpsolversBackend
from contopt.solvers.backends.base import BackendSpec


class ScsBackend(QpsolversBackend):
    """SCS (``eps_abs = eps_rel = 1e-7``, CSC matrices)."""

    name = "scs"
    defaults = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20_000}
    sparse = True


BACKEND = BackendSpec(
    name="scs",
    requires=(("qpsolvers", "qpsolvers"), ("scs", "scs")),
    extra="extra",
    factory=ScsBackend,
    tolerance=1e-4,
    agreement=2e-3,
    high_accuracy={"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 200_000},
    rank=8,
)
