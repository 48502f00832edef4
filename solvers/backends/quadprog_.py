"""quadprog through qpsolvers: Goldfarb-Idnani's dual active set, dense, no warm start.

It needs :math:`H \\succ 0`: the cascade's semidefinite Hessians get the relative
regularisation of :mod:`._qpsolvers` (``needs_pd``). It takes no settings.
"""

from __future__ import annotations

from contopt.solvers.backends._qpsolvers import QpsolversBackend
from contopt.solvers.backends.base import BackendSpec


class QuadprogBackend(QpsolversBackend):
    """quadprog (no settings; the Hessian regularised to be positive definite)."""

    name = "quadprog"
    needs_pd = True


BACKEND = BackendSpec(
    name="quadprog",
    requires=(("qpsolvers", "qpsolvers"), ("quadprog", "quadprog")),
    extra="fast",
    factory=QuadprogBackend,
    tolerance=1e-7,
    agreement=1e-7,
    probe_setting="factor",  # quadprog takes none: any setting must still be refused cleanly
    rank=4,
)
