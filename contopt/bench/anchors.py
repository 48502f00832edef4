r"""External anchors of the stack benchmark: what a user would write instead of contopt.

A speed figure of contopt's laws means something against the code a controller writer
would otherwise run. For the standard stack (an inequality on top, then equality
tasks), that is the exact lexicographic cascade written directly on a QP solver:

.. math::

    \dot q_i = \arg\min_x \|J_i x - r_i\|^2 + \epsilon\|x\|^2 \quad\text{s.t.}\quad
    \lambda(l - e) \le C x \le \lambda(u - e),\;
    J_j x = J_j \dot q_j \;(j < i),

one QP per equality level, the inequality of the top level as the velocity damper
bounds (the same bounds ``hqp-*`` uses) and each level above kept at the value it
attained (equality rows). The anchors, timed in the same process and loop as contopt's
solvers, each with the settings a user would give it (:attr:`settings`, printed in the
report):

* ``anchor:daqp`` -- ``daqp.solve`` called directly with DAQP's default settings
  (equality rows ``sense = 5``) on the regularised Hessian :math:`J_i^\top J_i +
  \epsilon I`, :math:`\epsilon =` :data:`REGULARISATION`: the smallest power of ten at
  which DAQP factorises every level's Hessian of the benchmark's stacks directly. Below
  it DAQP's own safeguard (``eps_prox = -1e-6``, automatic) finds the Hessian singular
  and switches to proximal iterations: at 1e-11 on the second level of the 14- to
  56-joint chains, at 1e-12 and below (pink's 1e-12 included) on every level with fewer
  rows than joints, 3 outer iterations each. At 1e-10 the cascade's answer is within
  3e-10 of ``hqp-daqp``'s on every stack of the benchmark;
* ``anchor:daqp-proximal`` -- the same calls with contopt's DAQP settings (proximal
  iterations, ``eps_prox = 1e-2``, ``eta_prox = 1e-13``, ``primal_tol = 1e-9``) and no
  regularisation: the anchor the benchmark used before, kept as one more row;
* ``anchor:qpsolvers-daqp`` -- the cascade of ``anchor:daqp`` (same Hessian, DAQP's
  defaults) through ``qpsolvers.solve_qp(..., solver="daqp")``, the interface most users
  call;
* ``anchor:daqp-hierarchical`` -- DAQP's hierarchical mode: the whole lexicographic
  problem in one ``daqp.solve(None, None, A, bu, bl, sense, break_points=bp)`` call
  (daqp 0.11: ``break_points[0]`` ends the hard rows, the damper bounds, and
  ``break_points[i]`` ends level i; every level's rows are made soft by DAQP and its
  slacks minimised, weighted by ``1 / rho_soft``, before they are made hard for the
  levels below; the final freedom is DAQP's least norm :math:`\|x\|`). With the
  default ``rho_soft = 1e-6`` the levels are met only to about rho_soft (a residual of
  2.3e-6 where the optimum is 1e-16), so its answer is checked, not assumed.

Every anchor's answer is checked against ``hqp-daqp`` on every timed stack
(:func:`check`): the largest difference goes into the report, and an anchor beyond
:data:`AGREEMENT` is flagged and not used as the reference of any ratio.

Velocity level only (``solve_torque`` raises :class:`~contopt.exceptions.SolverError`,
shown as n/a). The anchors take the benchmark's stack objects and read their arrays
(``J``, ``value``, ``lower``, ``upper``, ``gain``, ``ref``): no checks, no compilation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from contopt.exceptions import MissingDependency, SolverError
from contopt.stack import Inequality, StackEntry

_INF = 1e30
#: :math:`\epsilon` of the user's Hessian :math:`J^\top J + \epsilon I` (see the module
#: docstring for why 1e-10).
REGULARISATION = 1e-10
#: Largest difference from ``hqp-daqp`` (of ``dq`` where the stack determines it, and of
#: every level's residual norm) with which an anchor counts as computing the same answer.
AGREEMENT = 1e-8
#: The reference law of the check.
REFERENCE_LAW = "hqp-daqp"
#: DAQP exit flags of an answer: optimal, and soft-optimal (soft rows left violated, as
#: the least-squares levels of the hierarchical mode are).
_SOLVED = (1, 2)


def daqp_settings() -> dict[str, Any]:
    """The settings of contopt's DAQP backend (those ``hqp-daqp`` runs with), read from
    the backend itself."""
    from contopt.solvers.backends import make_backend

    backend: Any = make_backend("daqp")  # DaqpBackend: its settings dict
    return dict(backend.settings)


def _import_daqp(what: str) -> Any:
    try:
        import daqp
    except ImportError as exc:
        raise MissingDependency(what, "daqp", "daqp") from exc
    return daqp


def daqp_defaults() -> str:
    """DAQP's default settings as the installed package reports them (its version too)."""
    from importlib.metadata import version

    daqp = _import_daqp("the daqp anchors")
    s = daqp.Model().settings
    keys = ("primal_tol", "eps_prox", "eta_prox", "iter_limit", "rho_soft")
    return f"daqp {version('daqp')}'s defaults (" + ", ".join(f"{k} {s[k]:g}" for k in keys) + ")"


def _fmt(settings: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in settings.items())


def _bounds(ineq: Inequality) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(C, lo, up)`` of the velocity damper of ``ineq``."""
    lam = ineq.gain
    lo = np.maximum(lam * (ineq.lower - ineq.value), -_INF)
    up = np.minimum(lam * (ineq.upper - ineq.value), _INF)
    return ineq.J, lo, up


def _split(stack: Sequence[StackEntry], name: str) -> tuple[Inequality, list[Any]]:
    top, *tasks = stack
    if not isinstance(top, Inequality):
        raise SolverError(f"{name}: expects an Inequality on top of the stack")
    return top, tasks


class _Cascade:
    """The cascade, one QP per task level: the damper rows ``C`` first (``m0`` rows),
    then the rows of the levels above kept as equalities, in arrays built once per step."""

    name = "anchor"
    supports_torque = False

    def __init__(self, regularisation: float, settings: Mapping[str, Any]) -> None:
        self.regularisation = float(regularisation)
        self.settings = dict(settings)
        #: Levels that DAQP solved with proximal iterations (``info["nodes"] > 1``).
        self.proximal_levels = 0

    def describe(self) -> str:
        raise NotImplementedError

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        bu: np.ndarray,
        bl: np.ndarray,
        sense: np.ndarray,
        m0: int,
    ) -> np.ndarray:
        raise NotImplementedError

    def solve_velocity(self, stack: Sequence[StackEntry]) -> Any:
        top, tasks = _split(stack, self.name)
        C, lo, up = _bounds(top)
        m0, n = C.shape
        A = np.vstack([C, *(t.J for t in tasks[:-1])])
        m = A.shape[0]
        bu = np.concatenate([up, np.zeros(m - m0)])
        bl = np.concatenate([lo, np.zeros(m - m0)])
        sense = np.zeros(m, dtype=np.int32)
        sense[m0:] = 5
        end, eps, dq = m0, self.regularisation, np.zeros(n)
        for i, t in enumerate(tasks):
            J = t.J
            H = J.T @ J
            if eps:
                H.flat[:: n + 1] += eps
            dq = self.level_qp(H, -(J.T @ t.ref), A[:end], bu[:end], bl[:end], sense[:end], m0)
            if i + 1 < len(tasks):
                k = end + J.shape[0]
                bu[end:k] = bl[end:k] = J @ dq
                end = k
        return SimpleNamespace(dq=dq)

    def solve_torque(self, *args: Any, **kwargs: Any) -> Any:
        raise SolverError(f"{self.name}: no torque variant (velocity-level anchor)")


class DaqpCascade(_Cascade):
    """The cascade on ``daqp.solve``: DAQP's defaults, :math:`J^\\top J + \\epsilon I`."""

    name = "anchor:daqp"

    def __init__(
        self, regularisation: float = REGULARISATION, settings: Mapping[str, Any] | None = None
    ) -> None:
        super().__init__(regularisation, settings or {})
        self._solve = _import_daqp("the daqp anchor").solve

    def describe(self) -> str:
        how = _fmt(self.settings) if self.settings else daqp_defaults()
        return (
            f"daqp.solve(H, f, A, bu, bl, sense) per level, {how}; "
            f"H = J^T J + {self.regularisation:g} I"
        )

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        bu: np.ndarray,
        bl: np.ndarray,
        sense: np.ndarray,
        m0: int,
    ) -> np.ndarray:
        x, _, flag, info = self._solve(H, f, A, bu, bl, sense, **self.settings)
        if flag not in _SOLVED:
            raise SolverError(f"{self.name}: daqp exit flag {flag}")
        if info["nodes"] > 1:
            self.proximal_levels += 1
        return np.asarray(x)


class DaqpProximalCascade(DaqpCascade):
    """The cascade on ``daqp.solve`` with contopt's DAQP settings (proximal iterations)
    and no regularisation: the benchmark's former anchor."""

    name = "anchor:daqp-proximal"

    def __init__(self) -> None:
        super().__init__(0.0, daqp_settings())

    def describe(self) -> str:
        return (
            "daqp.solve(H, f, A, bu, bl, sense) per level with contopt's DAQP settings "
            f"({_fmt(self.settings)}); H = J^T J (proximal iterations)"
        )


class QpsolversCascade(_Cascade):
    """The cascade of :class:`DaqpCascade` through ``qpsolvers.solve_qp(...,
    solver="daqp")``."""

    name = "anchor:qpsolvers-daqp"

    def __init__(
        self, regularisation: float = REGULARISATION, settings: Mapping[str, Any] | None = None
    ) -> None:
        super().__init__(regularisation, settings or {})
        try:
            import qpsolvers
        except ImportError as exc:
            raise MissingDependency("the qpsolvers anchor", "qpsolvers", "qp") from exc
        if "daqp" not in qpsolvers.available_solvers:
            raise MissingDependency("the qpsolvers anchor", "daqp", "daqp")
        self._solve_qp = qpsolvers.solve_qp

    def describe(self) -> str:
        how = _fmt(self.settings) if self.settings else "no solver keyword: " + daqp_defaults()
        return (
            "qpsolvers.solve_qp(H, f, G=[C; -C], h=[up; -lo], A, b, solver='daqp') per "
            f"level, {how}; H = J^T J + {self.regularisation:g} I"
        )

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        bu: np.ndarray,
        bl: np.ndarray,
        sense: np.ndarray,
        m0: int,
    ) -> np.ndarray:
        C = A[:m0]
        neq = A.shape[0] - m0
        x = self._solve_qp(
            H,
            f,
            G=np.vstack([C, -C]),
            h=np.concatenate([bu[:m0], -bl[:m0]]),
            A=A[m0:] if neq else None,
            b=bu[m0:] if neq else None,
            solver="daqp",
            **self.settings,
        )
        if x is None:
            raise SolverError(f"{self.name}: no solution")
        return np.asarray(x)


class DaqpHierarchical:
    """The whole lexicographic problem in one call of DAQP's hierarchical mode."""

    name = "anchor:daqp-hierarchical"
    supports_torque = False

    def __init__(self, settings: Mapping[str, Any] | None = None) -> None:
        self._solve = _import_daqp("the daqp anchor").solve
        self.settings = dict(settings or {})
        self.proximal_levels = 0

    def describe(self) -> str:
        how = _fmt(self.settings) if self.settings else daqp_defaults()
        return (
            "one daqp.solve(None, None, [C; J_1; ...], [up; r_1; ...], [lo; r_1; ...], "
            f"sense=0, break_points=[m_C, m_C + m_1, ...]), {how}"
        )

    def solve_velocity(self, stack: Sequence[StackEntry]) -> Any:
        top, tasks = _split(stack, self.name)
        C, lo, up = _bounds(top)
        refs = [t.ref for t in tasks]
        A = np.vstack([C, *(t.J for t in tasks)])
        bu = np.concatenate([up, *refs])
        bl = np.concatenate([lo, *refs])
        bp = np.cumsum([C.shape[0], *(r.size for r in refs)], dtype=np.intc)
        sense = np.zeros(bu.size, dtype=np.intc)
        x, _, flag, _ = self._solve(None, None, A, bu, bl, sense, break_points=bp, **self.settings)
        if flag not in _SOLVED:
            raise SolverError(f"{self.name}: daqp exit flag {flag}")
        return SimpleNamespace(dq=np.asarray(x))

    def solve_torque(self, *args: Any, **kwargs: Any) -> Any:
        raise SolverError(f"{self.name}: no torque variant (velocity-level anchor)")


#: The anchors by name.
ANCHORS: dict[str, type[Any]] = {
    c.name: c for c in (DaqpCascade, DaqpProximalCascade, QpsolversCascade, DaqpHierarchical)
}
NAMES = tuple(ANCHORS)


def make_anchor(name: str) -> Any:
    """An anchor by name (see :data:`NAMES`)."""
    if name not in ANCHORS:
        raise SolverError(f"unknown anchor {name!r}; expected one of {', '.join(NAMES)}")
    return ANCHORS[name]()


# ------------------------------------------------------------------ the check


@dataclass(frozen=True)
class Reference:
    """``hqp-daqp``'s answer to one stack: ``dq``, every task level's residual norm, and
    whether the task rows determine ``dq`` (rank n: no least-norm freedom left)."""

    dq: np.ndarray
    residuals: np.ndarray
    determined: bool


def _residuals(tasks: Sequence[Any], dq: np.ndarray) -> np.ndarray:
    return np.array([float(np.linalg.norm(t.J @ dq - t.ref)) for t in tasks])


def references(stacks: Sequence[Sequence[StackEntry]]) -> list[Reference]:
    """The reference answers of :func:`check`, from ``hqp-daqp`` (untimed)."""
    import contopt

    law = contopt.make_solver(REFERENCE_LAW)
    out = []
    for st in stacks:
        tasks = list(st[1:])
        dq = law.solve_velocity(list(st)).dq
        assert dq is not None  # a velocity law always answers dq
        n = dq.size
        rank = np.linalg.matrix_rank(np.vstack([t.J for t in tasks])) if tasks else 0
        out.append(Reference(dq, _residuals(tasks, dq), rank == n))
    return out


@dataclass(frozen=True)
class AnchorCheck:
    """How far an anchor's answers are from ``hqp-daqp``'s over a set of stacks."""

    name: str
    stacks: int
    dq: float | None  # max abs difference of dq over the determined stacks; None: none
    residual: float  # max abs difference of a level's residual norm
    proximal_levels: int  # levels DAQP solved with proximal iterations (cascade anchors)
    error: str | None = None

    @property
    def agrees(self) -> bool:
        return (
            self.error is None
            and self.residual <= AGREEMENT
            and (self.dq is None or self.dq <= AGREEMENT)
        )

    def note(self) -> str:
        if self.error is not None:
            return f"FLAGGED {self.name}: {self.error}; not used as a reference"
        dq = "dq n/a (no stack determines it)" if self.dq is None else f"dq to {self.dq:.1e}"
        what = (
            f"{dq}, level residual norms to {self.residual:.1e} (max abs over "
            f"{self.stacks} stacks: every step of the case); {self.proximal_levels} "
            "levels solved with proximal iterations"
        )
        if self.agrees:
            return f"{self.name} answers {REFERENCE_LAW}'s: {what}"
        return (
            f"FLAGGED {self.name} disagrees with {REFERENCE_LAW} beyond {AGREEMENT:g}: "
            f"{what}; its times are shown, not used as a reference"
        )


def check(
    anchor: Any, stacks: Sequence[Sequence[StackEntry]], refs: Sequence[Reference]
) -> AnchorCheck:
    """Compare ``anchor``'s answers with the references (``hqp-daqp``) on ``stacks``."""
    name = getattr(anchor, "name", type(anchor).__name__)
    before = getattr(anchor, "proximal_levels", 0)
    ddq: float | None = None
    dres = 0.0
    for st, ref in zip(stacks, refs, strict=True):
        try:
            dq = np.asarray(anchor.solve_velocity(list(st)).dq)
        except Exception as exc:  # an anchor that fails is flagged with its message
            msg = f"{type(exc).__name__}: {exc}"
            return AnchorCheck(name, len(stacks), ddq, dres, 0, error=msg)
        if not np.isfinite(dq).all():
            return AnchorCheck(name, len(stacks), ddq, dres, 0, error="non-finite dq")
        diff = np.abs(_residuals(list(st[1:]), dq) - ref.residuals)
        dres = max(dres, float(np.max(diff, initial=0.0)))
        if ref.determined:
            ddq = max(ddq or 0.0, float(np.abs(dq - ref.dq).max()))
    proximal = getattr(anchor, "proximal_levels", 0) - before
    return AnchorCheck(name, len(stacks), ddq, dres, proximal)


#: The continuous law on its NumPy reference path, timed beside the default one.
REFERENCE = "continuous[numpy]"
#: The continuous law on a :class:`~contopt.PreparedStack` updated at each step.
PREPARED = "continuous[prepared]"


class PreparedLaw:
    """``continuous`` as a control loop runs it with a prepared stack: each timed step
    copies the step's numbers into the prepared stack (:meth:`PreparedStack.update`,
    with its checks) and solves it. The stack is prepared on the first call."""

    name = PREPARED
    supports_torque = True

    def __init__(self) -> None:
        import contopt

        self.solver = contopt.make_solver("continuous")
        self.prepared: Any = None

    def _update(self, stack: Sequence[StackEntry]) -> Any:
        import contopt

        if self.prepared is None:
            self.prepared = contopt.PreparedStack(list(stack))
        for i, t in enumerate(stack):
            if isinstance(t, Inequality):
                if t.velocity is None:
                    self.prepared.update(i, J=t.J, value=t.value)
                else:
                    self.prepared.update(i, J=t.J, value=t.value, velocity=t.velocity)
            else:
                self.prepared.update(i, J=t.J, ref=t.ref)  # type: ignore[union-attr]
        return self.prepared

    def solve_velocity(self, stack: Sequence[StackEntry]) -> Any:
        return self.solver.solve_velocity(self._update(stack))

    def solve_torque(self, stack: Sequence[StackEntry], A: Any, bias: Any = None) -> Any:
        return self.solver.solve_torque(self._update(stack), A, bias=bias)


def build(name: str) -> Any:
    """``name -> solver`` for the benchmark's guard: anchors by name, the NumPy path of
    the continuous law as :data:`REFERENCE`, else contopt's solvers."""
    import contopt

    if name.startswith("anchor:"):
        return make_anchor(name)
    if name == REFERENCE:
        return contopt.make_solver("continuous", path="numpy")
    if name == PREPARED:
        return PreparedLaw()
    return contopt.make_solver(name)
