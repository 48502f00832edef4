r"""External anchors of the stack benchmark: what a user would write instead of contopt.

A speed figure of contopt's laws means something against the code a controller writer
would otherwise run. For the standard stack (an inequality on top, then equality
tasks), that is the exact lexicographic cascade written directly on a QP solver:

.. math::

    \dot q_i = \arg\min_x \|J_i x - r_i\|^2 \quad\text{s.t.}\quad
    \lambda(l - e) \le C x \le \lambda(u - e),\;
    J_j x = J_j \dot q_j \;(j < i),

one QP per equality level, the inequality of the top level as the velocity damper
bounds (the same bounds ``hqp-*`` uses) and each level above kept at the value it
attained (equality rows). Two anchors, timed in the same process and loop as contopt's
solvers:

* ``anchor:daqp`` -- ``daqp.solve`` called directly (equality rows ``sense = 5``), with
  the settings of contopt's DAQP backend, read from it (proximal iterations for the semidefinite
  Hessians :math:`J_i^\top J_i`);
* ``anchor:qpsolvers-daqp`` -- the same cascade through ``qpsolvers.solve_qp(...,
  solver="daqp")``, the interface most users call.

Velocity level only (``solve_torque`` raises :class:`~contopt.exceptions.SolverError`,
shown as n/a). The anchors take the benchmark's stack objects and read their arrays
(``J``, ``value``, ``lower``, ``upper``, ``gain``, ``ref``): no checks, no compilation.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np

from contopt.exceptions import MissingDependency, SolverError
from contopt.stack import Inequality, StackEntry

_INF = 1e30


def daqp_settings() -> dict[str, Any]:
    """The settings of contopt's DAQP backend (those ``hqp-daqp`` runs with), read from
    the backend itself."""
    from contopt.solvers.backends import make_backend

    backend: Any = make_backend("daqp")  # DaqpBackend: its settings dict
    return dict(backend.settings)


def _bounds(ineq: Inequality) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(C, lo, up)`` of the velocity damper of ``ineq``."""
    lam = ineq.gain
    lo = np.maximum(lam * (ineq.lower - ineq.value), -_INF)
    up = np.minimum(lam * (ineq.upper - ineq.value), _INF)
    return ineq.J, lo, up


class _Cascade:
    name = "anchor"
    supports_torque = False

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        C: np.ndarray,
        lo: np.ndarray,
        up: np.ndarray,
        E: np.ndarray,
        e: np.ndarray,
    ) -> np.ndarray:
        raise NotImplementedError

    def solve_velocity(self, stack: Sequence[StackEntry]) -> Any:
        top, *tasks = stack
        if not isinstance(top, Inequality):
            raise SolverError(f"{self.name}: expects an Inequality on top of the stack")
        C, lo, up = _bounds(top)
        n = C.shape[1]
        E = np.zeros((0, n))
        e = np.zeros(0)
        dq = np.zeros(n)
        for t in tasks:
            J, r = t.J, t.ref  # type: ignore[union-attr]
            dq = self.level_qp(J.T @ J, -(J.T @ r), C, lo, up, E, e)
            E = np.vstack([E, J])
            e = np.concatenate([e, J @ dq])
        return SimpleNamespace(dq=dq)

    def solve_torque(self, *args: Any, **kwargs: Any) -> Any:
        raise SolverError(f"{self.name}: no torque variant (velocity-level anchor)")


class DaqpCascade(_Cascade):
    """The cascade on ``daqp.solve``."""

    name = "anchor:daqp"

    def __init__(self) -> None:
        try:
            import daqp
        except ImportError as exc:
            raise MissingDependency("the daqp anchor", "daqp", "daqp") from exc
        self._solve = daqp.solve
        self._settings = daqp_settings()

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        C: np.ndarray,
        lo: np.ndarray,
        up: np.ndarray,
        E: np.ndarray,
        e: np.ndarray,
    ) -> np.ndarray:
        A = np.vstack([E, C]) if E.size else C
        bu = np.concatenate([e, up])
        bl = np.concatenate([e, lo])
        sense = np.zeros(bu.size, dtype=np.int32)
        sense[: e.size] = 5
        x, _, flag, _ = self._solve(H, f, A, bu, bl, sense, **self._settings)
        if flag < 1:
            raise SolverError(f"{self.name}: daqp exit flag {flag}")
        return np.asarray(x)


class QpsolversCascade(_Cascade):
    """The cascade on ``qpsolvers.solve_qp(..., solver="daqp")``."""

    name = "anchor:qpsolvers-daqp"

    def __init__(self) -> None:
        try:
            import qpsolvers
        except ImportError as exc:
            raise MissingDependency("the qpsolvers anchor", "qpsolvers", "qp") from exc
        if "daqp" not in qpsolvers.available_solvers:
            raise MissingDependency("the qpsolvers anchor", "daqp", "daqp")
        self._solve_qp = qpsolvers.solve_qp
        self._settings = daqp_settings()

    def level_qp(
        self,
        H: np.ndarray,
        f: np.ndarray,
        C: np.ndarray,
        lo: np.ndarray,
        up: np.ndarray,
        E: np.ndarray,
        e: np.ndarray,
    ) -> np.ndarray:
        x = self._solve_qp(
            H,
            f,
            G=np.vstack([C, -C]),
            h=np.concatenate([up, -lo]),
            A=E if E.size else None,
            b=e if E.size else None,
            solver="daqp",
            **self._settings,
        )
        if x is None:
            raise SolverError(f"{self.name}: no solution")
        return np.asarray(x)


#: The anchors by name.
ANCHORS: dict[str, type[_Cascade]] = {c.name: c for c in (DaqpCascade, QpsolversCascade)}
NAMES = tuple(ANCHORS)


def make_anchor(name: str) -> Any:
    """An anchor by name (see :data:`NAMES`)."""
    if name not in ANCHORS:
        raise SolverError(f"unknown anchor {name!r}; expected one of {', '.join(NAMES)}")
    return ANCHORS[name]()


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
