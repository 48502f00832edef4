"""Timing solvers step by step, guarded against solvers that never return.

:func:`run_cases` times a list of :class:`Case` (one sequence of control steps each):
at every step each solver is called in turn (:func:`time_interleaved`), so that a drift
of the machine's speed affects them all alike. A solver that raises is recorded with
its message and dropped from that case. A solver that does not return (a backend stuck
in compiled code cannot be interrupted from Python) is caught by running the cases in a
forked child process watched by the parent: when no call completes for
``stall_timeout`` seconds the child is killed, the solver it was in is recorded as an
error and excluded, and a new child resumes at the interrupted case. The child's
standard output is sent to /dev/null (backends print banners from C); results come back
through a pipe. Without ``fork`` (Windows) the cases run in process, unguarded.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import contopt
from contopt.bench.common import Cell, Progress, error_text
from contopt.exceptions import SolverError


@dataclass
class Case:
    """One timed sequence: ``calls[t](solver)`` is control step t.

    ``group`` says which solver instances the case uses: one instance per solver and
    group, built once (the stack benchmark groups by level, scaling by size).
    """

    label: str
    group: Hashable
    level: str
    calls: list[Callable[[Any], object]]
    build: Callable[[str], Any] | None = None  # name -> solver; None: contopt.make_solver


class _Beat:
    """Where the child is: a call counter and the index of the solver being called."""

    def __init__(self, ctx: Any | None) -> None:
        self.count = ctx.Value("q", 0, lock=False) if ctx is not None else None
        self.current = ctx.Value("i", -1, lock=False) if ctx is not None else None

    def enter(self, i: int) -> None:
        if self.current is not None:
            self.current.value = i

    def leave(self) -> None:
        if self.count is not None and self.current is not None:
            self.count.value += 1
            self.current.value = -1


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


def _work(
    cases: list[Case],
    names: list[str],
    warmup: int,
    label: str,
    start: int,
    beat: _Beat,
    send: Callable[[tuple[int, dict[str, Cell]]], None],
) -> None:
    index = {n: i for i, n in enumerate(names)}
    prog = Progress(label, sum(len(c.calls) for c in cases[start:]))
    built: dict[Hashable, dict[str, Any]] = {}
    for ci in range(start, len(cases)):
        case = cases[ci]
        if case.group not in built:
            built[case.group] = build_solvers(names, beat, index, case.build)
        send((ci, time_interleaved(built[case.group], case, warmup, prog, beat, index)))
    prog.close()


def _child(
    cases: list[Case],
    names: list[str],
    warmup: int,
    label: str,
    start: int,
    beat: _Beat,
    conn: Any,
) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the command line's handler
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    sys.stdout = open(os.devnull, "w")  # lives as long as the child
    _work(cases, names, warmup, label, start, beat, conn.send)
    conn.send(None)
    conn.close()


def run_cases(
    cases: list[Case], names: Sequence[str], warmup: int, label: str, stall_timeout: float
) -> list[dict[str, Cell]]:
    """``name -> Cell`` for every case (see the module notes)."""
    results: list[dict[str, Cell]] = [{} for _ in cases]
    try:
        ctx: Any = mp.get_context("fork")
    except ValueError:
        ctx = None
    if ctx is None:
        _work(
            cases,
            list(names),
            warmup,
            label,
            0,
            _Beat(None),
            lambda msg: results[msg[0]].update(msg[1]),
        )
        return results
    dead: dict[str, tuple[int, Cell]] = {}  # name -> (first case not timed, its cell)
    start = 0
    while start < len(cases):
        alive = [n for n in names if n not in dead]
        beat = _Beat(ctx)
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(
            target=_child, args=(cases, alive, warmup, label, start, beat, send), daemon=True
        )
        proc.start()
        send.close()
        why = _watch(proc, recv, beat, results, stall_timeout)
        proc.join()
        recv.close()
        if why is None:
            break
        start = next((i for i, r in enumerate(results) if not r), len(cases))
        cur = beat.current.value if beat.current is not None else -1
        if cur < 0:
            raise RuntimeError(f"{label}: the timing process failed outside a solver: {why}")
        name = alive[cur]
        where = cases[start].label if start < len(cases) else "the end"
        msg = f"error: {why} at {where}; not timed further"
        dead[name] = (start, Cell("error", message=msg))
        print(f"{label}: {name}: {why} at {where}; excluded", file=sys.stderr, flush=True)
    for ci, r in enumerate(results):
        for name, (first, cell) in dead.items():
            if ci >= first:
                r[name] = cell
    return [{n: r[n] for n in names if n in r} for r in results]


def _watch(
    proc: Any, recv: Any, beat: _Beat, results: list[dict[str, Cell]], stall: float
) -> str | None:
    """Collect the child's results; ``None`` when it finished, else why it was stopped."""
    assert beat.count is not None
    last, since = -1, time.monotonic()
    while True:
        if recv.poll(0.2):
            try:
                msg = recv.recv()
            except EOFError:
                proc.join(timeout=10)
                return f"the process died (exit code {proc.exitcode})"
            if msg is None:
                return None
            ci, cells = msg
            results[ci].update(cells)
            continue
        if not proc.is_alive():
            proc.join()
            return f"the process died (exit code {proc.exitcode})"
        count = beat.count.value
        now = time.monotonic()
        if count != last:
            last, since = count, now
        elif now - since > stall:
            proc.kill()
            return f"no answer within {stall:g} s (killed)"
