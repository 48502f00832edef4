"""Run many cases in a few worker processes, so that a crash costs one case, not the run.

:func:`run_isolated` sends the cases one at a time to ``workers`` processes. A worker
that dies while running a case (a segmentation fault in a backend, ``os._exit``, an
abort) is counted as a *crash* of that case, with its exit code (negative: the
signal), and a fresh worker takes its place; a case that runs longer than
``timeout_s`` is a *timeout*: its worker is killed and replaced too. The other cases
are not affected.

With ``per_case=True`` every case gets a process of its own, forked for it and gone
after it: no case can see what an earlier one left behind in a worker (a corrupted
backend object, a changed global), at a few milliseconds per case.

Workers are forked from the caller where the platform allows it (Linux), so they
share the modules the caller imported (warm the backends up before calling); the case
function must then be any callable. Elsewhere they are spawned, and the case function
and its specs must be picklable. Their stdout and stderr go to ``/dev/null`` unless
``quiet=False`` (several backends print banners there).
"""

from __future__ import annotations

import faulthandler
import multiprocessing as mp
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

CaseFunction = Callable[[Any], Any]


@dataclass
class Outcome:
    """What became of one case.

    ``status`` is ``"done"`` (``value`` holds what the case function returned),
    ``"crash"`` (the worker died: ``exitcode``, negative for a signal) or ``"timeout"``.
    """

    index: int
    spec: Any
    status: str
    value: Any = None
    exitcode: int | None = None
    seconds: float = 0.0


@dataclass
class PoolStats:
    """Counts of one :func:`run_isolated` call."""

    cases: int
    workers_started: int
    crashes: int
    timeouts: int
    seconds: float


def _serve(func: CaseFunction, conn: Connection, quiet: bool, one_shot: bool = False) -> None:
    """Worker loop: receive ``(index, spec)``, send ``(index, value, seconds)``
    (``one_shot``: one case, then exit)."""
    # a worker forked from the command line inherits its SIGTERM handler (which turns
    # the signal into an exception): here SIGTERM must end the worker, not a case
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if quiet:
        faulthandler.disable()  # pytest's writes a crash's traceback to a saved stderr
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, spec = msg
        t0 = time.perf_counter()
        try:
            value = func(spec)
        except BaseException as exc:  # noqa: BLE001  (a case function should not raise)
            value = {"worker_error": f"{type(exc).__name__}: {exc}"}
        conn.send((index, value, time.perf_counter() - t0))
        if one_shot:
            conn.close()
            return


class _Worker:
    def __init__(self, ctx: Any, func: CaseFunction, quiet: bool, one_shot: bool = False) -> None:
        parent, child = ctx.Pipe()
        self.one_shot = one_shot
        self.proc = ctx.Process(
            target=_serve, args=(func, child, quiet, one_shot), daemon=True
        )
        self.proc.start()
        child.close()
        self.conn: Connection = parent
        self.job: tuple[int, Any] | None = None
        self.t0 = 0.0

    def give(self, index: int, spec: Any) -> None:
        self.job = (index, spec)
        self.t0 = time.perf_counter()
        self.conn.send((index, spec))

    def close(self, kill: bool = False) -> int | None:
        if kill:
            self.proc.kill()
        else:
            try:
                self.conn.send(None)
            except (OSError, ValueError):
                pass
        self.proc.join(timeout=5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()
        return self.proc.exitcode


def _context() -> Any:
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    return mp.get_context(method)


def run_isolated(
    func: CaseFunction,
    specs: Sequence[Any],
    workers: int = 2,
    timeout_s: float = 30.0,
    quiet: bool = True,
    per_case: bool = False,
) -> tuple[list[Outcome], PoolStats]:
    """Run ``func(spec)`` for every spec in worker processes; outcomes in spec order.

    ``per_case``: one fresh process per case (``workers`` of them at a time).
    """
    t_start = time.perf_counter()
    ctx = _context()
    sys.stdout.flush()
    sys.stderr.flush()
    pending: deque[tuple[int, Any]] = deque(enumerate(specs))
    outcomes: list[Outcome | None] = [None] * len(specs)
    started = crashes = timeouts = 0
    pool: list[_Worker] = []

    def start() -> _Worker:
        nonlocal started
        started += 1
        return _Worker(ctx, func, quiet, per_case)

    def feed(w: _Worker) -> None:
        if pending:
            w.give(*pending.popleft())

    try:
        for _ in range(max(1, min(workers, len(specs)))):
            w = start()
            pool.append(w)
            feed(w)
        while any(w.job is not None for w in pool):
            busy = [w for w in pool if w.job is not None]
            now = time.perf_counter()
            wait_s = max(0.0, min(w.t0 + timeout_s for w in busy) - now)
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], wait_s))
            now = time.perf_counter()
            for k, w in enumerate(pool):
                if w.job is None:
                    continue
                index, spec = w.job
                got = None
                # a worker may have sent its answer and exited since ``wait`` returned:
                # read the pipe before looking at whether it is alive
                dead = not w.proc.is_alive()
                if dead or w.conn in ready or w.proc.sentinel in ready:
                    try:
                        if w.conn.poll():
                            got = w.conn.recv()
                    except (EOFError, OSError):
                        got = None
                if got is not None:
                    i, value, seconds = got
                    outcomes[i] = Outcome(i, spec, "done", value, None, seconds)
                    w.job = None
                    if per_case:
                        code = w.close()
                        if code not in (0, None):  # died on its way out: the case crashed
                            crashes += 1
                            outcomes[i] = Outcome(i, spec, "crash", None, code, seconds)
                        if pending:
                            pool[k] = start()
                            feed(pool[k])
                        continue
                    feed(w)
                    continue
                late = now - w.t0 > timeout_s
                if not (dead or late):
                    continue
                code = w.close(kill=not dead)
                status = "crash" if dead else "timeout"
                crashes += dead
                timeouts += not dead
                outcomes[index] = Outcome(index, spec, status, None, code, now - w.t0)
                w.job = None
                if pending or not per_case:
                    pool[k] = start()
                    feed(pool[k])
    finally:
        for w in pool:
            w.close(kill=w.job is not None)
    done = [o for o in outcomes if o is not None]
    assert len(done) == len(specs)
    stats = PoolStats(len(specs), started, crashes, timeouts, time.perf_counter() - t_start)
    return done, stats
