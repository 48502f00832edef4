"""QPALM through qpsolvers: a proximal augmented Lagrangian method, sparse matrices.

Its proximal outer loop handles the cascade's semidefinite Hessians without a
regularisation. Tolerances are tightened from QPALM's defaults (1e-4) to 1e-9, with up
to 10000 iterations. qpsolvers passes a setting QPALM does not know on without a word
(found by the malformed-input campaign), so the names are checked here.
"""

from __future__ import annotations

from typing import Any

from contopt.solvers.backends._qpsolvers import QpsolversBackend
from contopt.solvers.backends.base import BackendSpec, check_setting_names


class QpalmBackend(QpsolversBackend):
    """QPALM (``eps_abs = eps_rel = 1e-9``, CSC matrices)."""

    name = "qpalm"
    defaults = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 10_000}
    sparse = True

    def check_settings(self, settings: dict[str, Any]) -> None:
        import qpalm

        known = qpalm.Settings()
        check_setting_names("qpalm", settings, lambda k: hasattr(known, k), "qpalm.Settings")


BACKEND = BackendSpec(
    name="qpalm",
    requires=(("qpsolvers", "qpsolvers"), ("qpalm", "qpalm")),
    extra="extra",
    factory=QpalmBackend,
    tolerance=1e-5,
    agreement=1e-5,
    high_accuracy={"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iter": 100_000},
)
