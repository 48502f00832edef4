"""A run's wall-time budget: ``simulate(..., budget=Budget(seconds))`` stops a run that spends it.

The loop (:func:`contopt.sim.loop.run_loop`) starts a :class:`BudgetClock` when its
first control step begins and checks it at every control step, between building the
stack and solving it. The run is stopped once ``seconds`` of wall time have passed, or
earlier when, from :attr:`Budget.project_after` seconds on, its pace projects a total
beyond :attr:`Budget.project_margin` times ``seconds``: it would be stopped anyway, and
waiting for the budget would only spend the caller's time (the report's, which gives
every run a budget). The loop records the stop like a solver error: ``failed`` =
``"BudgetExceeded at t = ... s: stopped ..."``, and the trace and the metrics cover the
part simulated.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from contopt.exceptions import InputError, SolverError

#: From this many seconds of wall time on, a run's pace is projected to its end.
PROJECT_AFTER = 2.0
#: A run whose projected wall time exceeds this many times its budget is stopped early.
PROJECT_MARGIN = 1.5


class BudgetExceeded(SolverError):
    """The run's wall-time budget is spent, or would be at its pace (raised by
    :meth:`BudgetClock.check`; the loop records it as ``failed``)."""


@dataclass(frozen=True)
class Budget:
    """Wall time allowed to a simulated run.

    Attributes
    ----------
    seconds : float
        Wall time [s] after which the run is stopped (``inf``: never).
    project_after : float
        Wall time [s] from which the pace is projected (:data:`PROJECT_AFTER`).
    project_margin : float
        A projected total beyond ``project_margin * seconds`` stops the run
        (:data:`PROJECT_MARGIN`).
    """

    seconds: float
    project_after: float = PROJECT_AFTER
    project_margin: float = PROJECT_MARGIN

    def __post_init__(self) -> None:
        for name, v, strict in (
            ("seconds", self.seconds, False),
            ("project_after", self.project_after, False),
            ("project_margin", self.project_margin, True),
        ):
            ok = isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v)
            if not (ok and (v > 0 if strict else v >= 0)):
                expected = "a number > 0" if strict else "a number >= 0"
                raise InputError(f"budget {name}", expected, repr(v))

    def start(self, steps: int) -> BudgetClock:
        """A clock started now, for a run of ``steps`` control steps."""
        return BudgetClock(self, steps)


class BudgetClock:
    """A started :class:`Budget`: :meth:`check` once per control step."""

    __slots__ = ("budget", "steps", "t0", "deadline", "project_from", "quiet_until", "limit")

    def __init__(self, budget: Budget, steps: int) -> None:
        self.budget = budget
        self.steps = steps
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + budget.seconds
        self.project_from = self.t0 + budget.project_after
        self.quiet_until = min(self.deadline, self.project_from)
        self.limit = budget.project_margin * budget.seconds

    def check(self, done: int) -> None:
        """Raise :class:`BudgetExceeded` when the run must stop; ``done`` steps are behind it.

        Until the projection starts: one clock reading and one comparison.
        """
        now = time.perf_counter()
        if now <= self.quiet_until:
            return
        seconds = self.budget.seconds
        if now > self.deadline:
            raise BudgetExceeded(
                f"stopped after the run's budget of {seconds:.0f} s of wall time "
                "(the metrics cover the part simulated)"
            )
        if now > self.project_from and done > 0:
            projected = (now - self.t0) * self.steps / done
            if projected > self.limit:
                raise BudgetExceeded(
                    f"stopped: at its pace the run would take {projected:.0f} s of "
                    f"wall time, beyond its budget of {seconds:.0f} s (the metrics "
                    "cover the part simulated)"
                )


__all__ = ["PROJECT_AFTER", "PROJECT_MARGIN", "Budget", "BudgetClock", "BudgetExceeded"]
