r"""The controller interface: a law for a prioritised stack, called once per control step.

:class:`StackSolver` is what every solver implements and what a user holds in a control
loop (built once with :func:`contopt.make_solver`, called every step): its public
entry points :meth:`~StackSolver.solve_velocity` and :meth:`~StackSolver.solve_torque`
check and compile the stack (:func:`contopt.compile.compile_stack`), factor the inertia
at torque level (:func:`inertia_factor`, :math:`A = LL^\top`), call the law, time it and
refuse a non-finite command. A law implements :meth:`~StackSolver.velocity` and
:meth:`~StackSolver.torque` on compiled levels.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dpocon, dpotrf

from contopt._signature import checked
from contopt._validate import FloatArray, as_matrix, as_vector
from contopt.compile import CompiledLevel, compile_stack
from contopt.exceptions import InputError, SolverError
from contopt.prepared import PreparedStack
from contopt.solution import Solution
from contopt.stack import TORQUE_REFUSAL, StackEntry, VelocityLimit, top_velocity_limits


class StackSolver:
    """A control law for a prioritised stack.

    Subclasses implement :meth:`velocity` (and :meth:`torque` when ``supports_torque``):
    they receive compiled levels and return a :class:`~contopt.solution.Solution`.
    An instance keeps state between calls (warm starts, solver objects): create it once
    and call it every control step.
    """

    name: ClassVar[str] = ""
    family: ClassVar[str] = ""
    supports_torque: ClassVar[bool] = True
    #: Whether the law honours a :class:`~contopt.stack.VelocityLimit` by scaling its
    #: command (the projection laws); the QP laws hold it as a constraint.
    scales_velocity: ClassVar[bool] = False

    def __new__(cls, *args: Any, **options: Any) -> StackSolver:
        """Check the options against the constructor's signature before building.

        An unknown or missing option raises :class:`~contopt.exceptions.InputError`
        naming the solver and the options it takes (Python's own ``TypeError`` would
        leave the registry's callers, :func:`~contopt.solvers.make_solver`, with a
        foreign exception).
        """
        try:
            inspect.signature(cls.__init__).bind(None, *args, **options)
        except TypeError as exc:
            params = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
            raise InputError(
                f"options of solver {cls.name or cls.__name__!r}",
                f"some of ({', '.join(params)})",
                str(exc).removeprefix("got "),
            ) from exc
        return super().__new__(cls)

    def velocity(self, levels: list[CompiledLevel]) -> Solution:
        raise NotImplementedError

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        """``L`` is the lower Cholesky factor of the inertia ``A = L L^T``."""
        raise SolverError(f"solver {self.name!r} has no torque-level variant")

    # public entry points ---------------------------------------------------------
    def prepared_velocity(self, prepared: PreparedStack) -> Solution | None:
        """A law's fast path on a prepared stack, or None (the default: none, the stack
        is compiled as any other). A law that has one returns the same answer as
        :meth:`velocity` on the compiled levels."""
        return None

    def prepared_torque(
        self, prepared: PreparedStack, A: FloatArray, b: FloatArray
    ) -> Solution | None:
        """:meth:`prepared_velocity` at torque level (``A``, ``b`` checked)."""
        return None

    _shadow: PreparedStack | None = None
    _missed = False

    def _shadow_of(self, tasks: list[StackEntry]) -> PreparedStack | None:
        """The solver's kept prepared stack holding ``tasks``, or None (then the stack is
        compiled as given).

        A control loop that builds its entries anew at every step would otherwise pay
        the whole stack's checks and compilation at every step; here the structure is
        checked once and each step's entries are adopted into the kept stack
        (:meth:`PreparedStack.adopt`: their structure compared, their numbers checked
        by one sum per array), which every law then solves as it solves a prepared
        stack (its fast path where it has one: ``continuous``, ``pinv``, ``hqp-*``).
        A new structure is prepared again (every check, with the named errors of
        :func:`~contopt.compile.compile_stack`), except right after another change
        (that step is compiled as given): a stack whose structure changes at every
        step costs at most one preparation every other step."""
        if not isinstance(tasks, list | tuple):
            return None
        shadow = self._shadow
        if shadow is not None and shadow.adopt(tasks):
            self._missed = False
            return shadow
        if self._missed:  # the step before changed the structure too: this one as given
            self._missed = False
            return None
        self._missed = True
        self._shadow = shadow = PreparedStack(tasks)  # every check, named errors
        return shadow

    @checked
    def solve_velocity(self, tasks: list[StackEntry] | PreparedStack) -> Solution:
        t0 = time.perf_counter()
        if not isinstance(tasks, PreparedStack):
            shadow = self._shadow_of(tasks)
            if shadow is not None:
                tasks = shadow
        if isinstance(tasks, PreparedStack):
            limits = tasks.velocity_limits
            sol = self.prepared_velocity(tasks)
            if sol is None:
                sol = self._velocity_of(tasks.levels("velocity"))
        else:
            sol = self._velocity_of(compile_stack(tasks, "velocity"))
            limits = top_velocity_limits(tasks)
        if limits and self.scales_velocity:
            _scale_to_limits(sol, limits)
        sol.time_s = time.perf_counter() - t0
        _check_finite(sol, self.name)
        return sol

    def _velocity_of(self, levels: list[CompiledLevel]) -> Solution:
        with _linalg_failures(self.name, levels):
            return self.velocity(levels)

    @checked
    def solve_torque(
        self,
        tasks: list[StackEntry] | PreparedStack,
        inertia: ArrayLike,
        *,
        bias: ArrayLike | None = None,
    ) -> Solution:
        """Torque ``tau = A qdd + bias`` realising the stack (``bias`` keyword-only)."""
        t0 = time.perf_counter()
        if not isinstance(tasks, PreparedStack) and self.supports_torque:
            shadow = self._shadow_of(tasks)
            if shadow is not None:
                tasks = shadow
        if isinstance(tasks, PreparedStack) and tasks.velocity_limits:
            raise InputError("tasks[0]", TORQUE_REFUSAL, "a VelocityLimit")
        if isinstance(tasks, PreparedStack) and self.supports_torque:
            n = tasks.n
            A = as_matrix(inertia, "inertia", n, n)
            b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
            fast = self.prepared_torque(tasks, A, b)
            if fast is not None:
                fast.time_s = time.perf_counter() - t0
                _check_finite(fast, self.name)
                return fast
        levels = (
            tasks.levels("torque")
            if isinstance(tasks, PreparedStack)
            else compile_stack(tasks, "torque")
        )
        n = levels[0].J.shape[1]
        A = as_matrix(inertia, "inertia", n, n)
        b = np.zeros(n) if bias is None else as_vector(bias, "bias", n)
        if not self.supports_torque:
            raise SolverError(f"solver {self.name!r} has no torque-level variant")
        L = inertia_factor(A)
        with _linalg_failures(self.name, levels):
            sol = self.torque(levels, L, b)
        sol.time_s = time.perf_counter() - t0
        _check_finite(sol, self.name)
        return sol

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


#: Largest condition number (1-norm estimate) of an inertia matrix accepted as positive
#: definite. A matrix singular to working precision can pass a Cholesky factorisation on
#: round-off; the mass-normalised Jacobians ``J L^-T`` are then round-off too and the
#: solvers disagree by orders of magnitude. A robot's inertia has a condition number of
#: some 1e3 (the PA10 here: at most 1.4e3).
MAX_INERTIA_CONDITION = 1e12


def inertia_factor(A: FloatArray) -> FloatArray:
    """Lower Cholesky factor of a symmetric positive definite inertia matrix.

    The 1-norm condition number is estimated from the factor at every call (LAPACK
    ``dpocon``, a few microseconds at 7 x 7): the pivots' spread, which once decided
    whether to estimate it, is only a lower bound, and inertias of condition 1e13-1e18
    with equal pivots (``Q diag Q^T``) passed.
    """
    if not np.isfinite(A).all():
        raise InputError("inertia", "finite entries", "NaN or inf")
    # relative to the matrix's own size (an absolute floor let 1e-12 * (I + upper ones)
    # pass as symmetric while the same matrix times 1e12 was refused)
    asym = float(np.abs(A - A.T).max(initial=0.0))
    if asym > 1e-9 * float(np.abs(A).max(initial=0.0)):
        raise InputError(
            "inertia", "a symmetric matrix", f"an asymmetric one (max |A - A^T| = {asym:.3g})"
        )
    # LAPACK's dpotrf directly: scipy's cho_factor wrapper costs five times the
    # factorisation at these sizes
    c, info = dpotrf(A, lower=1, clean=1)
    if info != 0:
        raise InputError("inertia", "a positive definite matrix", "a non positive definite one")
    if c.size:
        rcond, _ = dpocon(c, float(np.abs(A).sum(axis=0).max()), uplo="L")
        if not rcond * MAX_INERTIA_CONDITION > 1.0:
            raise InputError(
                "inertia",
                f"a positive definite matrix (condition number below {MAX_INERTIA_CONDITION:g})",
                f"a numerically singular one (condition estimate {1.0 / max(rcond, 1e-300):.3g})",
            )
    return c


@contextmanager
def _linalg_failures(name: str, levels: list[CompiledLevel]) -> Iterator[None]:
    """Re-raise a LAPACK failure (NaN or inf reached a factorisation) as SolverError."""
    try:
        yield
    except np.linalg.LinAlgError as exc:
        raise SolverError(
            f"solver {name!r}: linear algebra failed ({exc}); a NaN or inf in a "
            "Jacobian or reference is the usual cause",
            problem=levels,
        ) from exc


def _scale_to_limits(sol: Solution, limits: list[VelocityLimit]) -> None:
    """Scale a projection law's command into its velocity limits (see
    :class:`~contopt.stack.VelocityLimit`); the factor goes to ``info``."""
    assert sol.dq is not None
    s = min(lim.scale(sol.dq) for lim in limits)
    if s < 1.0:
        sol.dq = sol.dq * s
    sol.info["velocity_scale"] = s


def _check_finite(sol: Solution, name: str) -> None:
    if not sol.is_finite():
        raise SolverError(
            f"solver {name!r} returned a non-finite command (NaN or inf in the inputs or "
            "the factorisations); it is not passed on",
            result=sol,
        )
