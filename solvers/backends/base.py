"""What a QP backend is: its declaration (:class:`BackendSpec`) and its adapter (:class:`Backend`).

A backend module of :mod:`contopt.solvers.backends` holds both: the adapter class that
turns a :class:`~contopt.solvers.qp.LevelQP` into the backend's call, and a module
attribute ``BACKEND = BackendSpec(...)`` declaring everything else about it (the
packages it needs and the extra that installs them, contopt's tolerances for it, its
settings for the robustness campaign). The registry, the agreement tables, the
report's version list and the campaigns are built from these declarations; the
wrapped package itself is imported only when an adapter is built.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from contopt.exceptions import InputError
from contopt.solvers.qp import LevelQP, QPResult


@dataclass(frozen=True)
class BackendSpec:
    """The declaration of one QP backend.

    Attributes
    ----------
    name : str
        The backend's name in solver names: ``hqp-<name>``, ``wqp-<name>``.
    requires : tuple of (module, distribution)
        Modules the adapter imports and the pip distributions that provide them.
    extra : str
        The extra of contopt that installs them (``pip install contopt[<extra>]``).
    factory : callable
        ``factory(**settings) -> Backend``: the adapter class.
    tolerance : float
        Relative tolerance of contopt's checks of this backend's answers: a constraint
        violation ``r`` of ``z`` passes when ``r <= tol * (1 + |K z|_inf)``, and a
        level's cost may exceed the reference by ``tol`` times its scale.
    agreement : float
        Agreement expected between this backend's answer and the exact one (the tests
        and the robustness campaign; first-order methods are looser).
    high_accuracy : dict or None
        Settings of the campaign's high-accuracy run (None: the backend has none).
    probe_setting : str
        A numeric setting that the malformed-input campaign sets to NaN (a NaN
        tolerance turns a backend's stopping test off); a backend that takes no
        setting names any, which must then be refused cleanly.
    families : tuple of str
        Solver families built on it (``"hqp"``, ``"wqp"``).
    rank : int
        Position in listings (``available_solvers``, reports): lower first.
    """

    name: str
    requires: tuple[tuple[str, str], ...]
    extra: str
    factory: Callable[..., Backend]
    tolerance: float
    agreement: float
    high_accuracy: dict[str, Any] | None = None
    probe_setting: str = "eps_abs"
    families: tuple[str, ...] = ("hqp", "wqp")
    rank: int = 100

    @property
    def distributions(self) -> tuple[str, ...]:
        """The pip distributions of :attr:`requires`."""
        return tuple(d for _, d in self.requires)

    def missing(self) -> list[str]:
        """The distributions whose module is not installed (found without importing it)."""
        return [d for m, d in self.requires if importlib.util.find_spec(m) is None]

    def installed(self) -> bool:
        return not self.missing()

    def install_hint(self) -> str:
        """``pip install <missing distributions> (or contopt[<extra>])``."""
        need = self.missing() or list(self.distributions)
        return f"pip install {' '.join(need)} (or contopt[{self.extra}])"


class Backend:
    """A QP backend: :meth:`solve` turns one :class:`~contopt.solvers.qp.LevelQP` into
    the wrapped solver's call.

    Every call starts from the backend's cold state: a new solver object (or the
    package's one-shot function) per QP, no iterate, working set, penalty parameter or
    preconditioner kept from an earlier call. A warm start is an optimisation that must
    never show in the answer, and on these QPs it did: on the weighted QP of a redundant
    arm (damping 1e-12, Hessian eigenvalues of 1e-12 in the self-motion directions) a
    warm-started iterative backend stops within its tolerance of the optimum *from where
    it started*, which leaves the self-motion it had (a reused ``wqp-proxqp`` kept
    7e-3 rad/s of self-motion after the target was met, and returned up to 36 rad/s
    where the exact answer is 0 in a random sequence; a fresh one returned 1e-14).
    ``slot`` names the QP's place in a control step (a level of the cascade, its final
    least-norm level, the weighted QP); it labels the call, nothing is kept under it.
    """

    name: str = ""

    #: ``solve(slot, qp, retry)``: ``retry`` is True on the second attempt after a
    #: failed one; a backend may then use more robust (slower) settings.

    def solve(self, slot: Any, qp: LevelQP, retry: bool = False) -> QPResult:
        raise NotImplementedError


def check_setting_names(
    backend: str, settings: dict[str, Any], known: Callable[[str], bool], where: str
) -> None:
    """Refuse settings a backend does not know (for backends that would ignore them);
    ``where`` says where the valid names are listed."""
    unknown = sorted(k for k in settings if not known(k))
    if unknown:
        raise InputError(f"{backend} settings", f"names of {where}", f"unknown {unknown}")
