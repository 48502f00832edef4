"""Timing solvers step by step, guarded against solvers that never return.

:func:`run_cases` times a list of :class:`Case` (one sequence of control steps each):
at every step each solver is called in turn (:func:`time_interleaved`), so that a drift
of the machine's speed affects them all alike. A solver that raises is recorded with
its message and dropped from that case. A solver that does not return (a backend stuck
in compiled code cannot be interrupted from Python) or kills its process is caught by
timing the cases in a forked worker of :func:`contopt.runtime.processes.run_isolated`,
one case after the other: around every call the worker beats the index of the solver it
calls (:func:`~contopt.runtime.processes.beat`, -1 between calls), and when no beat comes
for ``stall_timeout`` seconds the worker is killed (an ``"idle"`` outcome), the solver of
its last beat is recorded as an error and excluded, and a new worker resumes at the
interrupted case; the results of the cases finished before are kept. The worker's
standard output is sent to /dev/null (backends print banners from C); results come back
through its pipe. Without ``fork`` (Windows) the cases run in process, unguarded.
"""

from __future__ import annotations

import gc
import sys
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import contopt
from contopt.bench.common import Cell, Progress, error_text
from contopt.exceptions import SolverError
from contopt.runtime.processes import Outcome, beat, default_start_method, run_isolated


@dataclass
class Case:
    """One timed sequence: ``calls[t](solver)`` is control step t.

    ``group`` says which solver instances the case uses: one instance per solver and
    group, built once (the stack benchmark groups by level, scaling by size).
    ``outputs``: a dict the calls may fill in the timing process (the runs benchmark puts
    each run's metrics there); :func:`run_cases` copies it back into this dict for every
    case timed to its end.
    """

    label: str
    group: Hashable
    level: str
    calls: list[Callable[[Any], object]]
    build: Callable[[str], Any] | None = None  # name -> solver; None: contopt.make_solver
    outputs: dict[Any, Any] | None = None


class _Beat:
    """Where the timing process is: the index of the solver being called, or -1."""

    def enter(self, i: int) -> None:
        beat(i)

    def leave(self) -> None:
        beat(-1)


def build_solvers(
    names: Sequence[str],
    beat: _Beat,
    index: dict[str, int],
    build: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """``name -> solver``, or ``name -> Cell`` (error) when it cannot be built."""
    make = contopt.make_solver if build is None else build
    out: dict[str, Any] = {}
    for name in names:
        beat.enter(index[name])
        try:
            out[name] = make(name)
        except Exception as exc:  # noqa: BLE001  (recorded in the table)
            out[name] = Cell("error", message=error_text(exc))
        beat.leave()
    return out


def _failure(solver: Any, exc: Exception, level: str) -> Cell:
    if (
        level == "torque"
        and isinstance(exc, SolverError)
        and (not getattr(solver, "supports_torque", True) or "torque" in str(exc).lower())
    ):
        return Cell("n/a", message=str(exc))
    return Cell("error", message=error_text(exc))


def time_interleaved(
    solvers: dict[str, Any],
    case: Case,
    warmup: int,
    prog: Progress,
    beat: _Beat,
    index: dict[str, int],
) -> dict[str, Cell]:
    """Call every solver in turn at every step of ``case``; time the steps after
    ``warmup`` (garbage collector paused). Returns ``name -> Cell``."""
    alive = {k: s for k, s in solvers.items() if not isinstance(s, Cell)}
    cells: dict[str, Cell] = {k: s for k, s in solvers.items() if isinstance(s, Cell)}
    times: dict[str, list[float]] = {k: [] for k in alive}
    enabled = gc.isenabled()
    gc.disable()
    try:
        for t, call in enumerate(case.calls):
            for name in list(alive):
                beat.enter(index[name])
                t0 = time.perf_counter()
                try:
                    call(alive[name])
                except Exception as exc:  # noqa: BLE001  (recorded in the table)
                    cells[name] = _failure(alive.pop(name), exc, case.level)
                    beat.leave()
                    continue
                dt = time.perf_counter() - t0
                beat.leave()
                if t >= warmup:
                    times[name].append(dt)
            prog.step()
    finally:
        if enabled:
            gc.enable()
    for name in alive:
        cells[name] = Cell.of(times[name])
    return {k: cells[k] for k in solvers}


class _Timer:
    """The case function of the timing process: times case ``ci`` with the solvers
    ``names``, keeping the instances built for a group for the group's next cases.

    Returns ``(name -> Cell, the case's outputs)``.
    """

    def __init__(
        self, cases: list[Case], names: list[str], warmup: int, label: str, start: int
    ) -> None:
        self.cases, self.names, self.warmup, self.label = cases, names, warmup, label
        self.index = {n: i for i, n in enumerate(names)}
        self.steps = sum(len(c.calls) for c in cases[start:])
        self.prog: Progress | None = None
        self.built: dict[Hashable, dict[str, Any]] = {}

    def __call__(self, ci: int) -> tuple[dict[str, Cell], dict[Any, Any] | None]:
        if self.prog is None:
            self.prog = Progress(self.label, self.steps)
        case, b = self.cases[ci], _Beat()
        if case.group not in self.built:
            self.built[case.group] = build_solvers(self.names, b, self.index, case.build)
        group = self.built[case.group]
        cells = time_interleaved(group, case, self.warmup, self.prog, b, self.index)
        if ci == len(self.cases) - 1:
            self.prog.close()
        return cells, None if case.outputs is None else dict(case.outputs)


def run_cases(
    cases: list[Case], names: Sequence[str], warmup: int, label: str, stall_timeout: float
) -> list[dict[str, Cell]]:
    """``name -> Cell`` for every case (see the module notes)."""
    results: list[dict[str, Cell]] = [{} for _ in cases]
    if default_start_method() != "fork":  # in process, unguarded
        timer = _Timer(cases, list(names), warmup, label, 0)
        for ci in range(len(cases)):
            results[ci].update(timer(ci)[0])
        return results
    dead: dict[str, tuple[int, Cell]] = {}  # name -> (first case not timed, its cell)
    stopped: list[Outcome] = []

    def collect(o: Outcome) -> bool:
        """Keep a case timed to its end; stop at the first that is not."""
        if o.status != "done":
            stopped.append(o)
            return True
        cells, outputs = o.value
        results[o.spec].update(cells)
        kept = cases[o.spec].outputs
        if kept is not None and outputs is not None:
            kept.update(outputs)
        return False

    start = 0
    while start < len(cases):
        alive = [n for n in names if n not in dead]
        stopped.clear()
        run_isolated(
            _Timer(cases, alive, warmup, label, start),
            range(start, len(cases)),
            workers=1,
            timeout_s=None,
            quiet="stdout",
            idle_s=stall_timeout,
            start_method="fork",
            on_outcome=collect,
        )
        if not stopped:
            break
        o = stopped[0]
        start = o.spec
        if o.status == "idle":
            why = f"no answer within {stall_timeout:g} s (killed)"
        elif o.status == "crash":
            why = f"the process died (exit code {o.exitcode})"
        else:
            why = o.error or o.status
        if o.status not in ("idle", "crash") or o.marker is None or o.marker < 0:
            raise RuntimeError(f"{label}: the timing process failed outside a solver: {why}")
        name = alive[o.marker]
        where = cases[start].label
        msg = f"error: {why} at {where}; not timed further"
        dead[name] = (start, Cell("error", message=msg))
        print(f"{label}: {name}: {why} at {where}; excluded", file=sys.stderr, flush=True)
    for ci, r in enumerate(results):
        for name, (first, cell) in dead.items():
            if ci >= first:
                r[name] = cell
    return [{n: r[n] for n in names if n in r} for r in results]
