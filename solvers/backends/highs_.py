"""HiGHS through qpsolvers: an active-set QP solver, sparse matrices.

HiGHS 1.16 reports a convex QP whose Hessian is singular "Unbounded" (it takes a flat
direction for a descent ray): it gets the relative regularisation of
:mod:`._qpsolvers` (``needs_pd``). Its QP solver sometimes cycles on these small
degenerate QPs (tighter feasibility tolerances than the default 1e-7 make it worse):
a 50 ms time limit bounds the cost of a failure (several of its usual steps). Its own
``qp_regularization_value`` (default 1e-7) biases its answers by up to 2e-3 on
ill-conditioned levels and turns some QPs "Unbounded"; without it some QPs end "Solve
error": the first attempt goes without, the retry with the default. HiGHS reports an
unknown option on stdout and goes on, so the names are checked here.
"""

from __future__ import annotations

from typing import Any

from contopt.solvers.backends._qpsolvers import QpsolversBackend
from contopt.solvers.backends.base import BackendSpec, check_setting_names


class HighsBackend(QpsolversBackend):
    """HiGHS (silent, 50 ms time limit, no QP regularisation on the first attempt)."""

    name = "highs"
    defaults = {"output_flag": False, "time_limit": 0.05, "qp_regularization_value": 0.0}
    retry = {"qp_regularization_value": 1e-7}
    needs_pd = True
    sparse = True

    def check_settings(self, settings: dict[str, Any]) -> None:
        import highspy

        options = highspy.HighsOptions()
        check_setting_names(
            "highs", settings, lambda k: hasattr(options, k), "highspy.HighsOptions"
        )


BACKEND = BackendSpec(
    name="highs",
    requires=(("qpsolvers", "qpsolvers"), ("highspy", "highspy")),
    extra="extra",
    factory=HighsBackend,
    tolerance=1e-5,
    agreement=1e-5,
    high_accuracy={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    probe_setting="time_limit",
    rank=7,
)
