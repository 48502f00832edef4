"""Supervised worker processes: a crash, a hang or an exception costs one case, not the run.

:func:`run_isolated` runs ``func(spec)`` for every spec in ``workers`` processes, one case
at a time per process, and returns one :class:`Outcome` per spec, in spec order, with the
:class:`PoolStats` of the call. The calling thread supervises: it hands the cases out,
collects the answers and watches the processes. The report (its simulated runs and the
verification suite, :mod:`contopt.report.runs`), the benchmarks (solvers timed step by
step, :mod:`contopt.bench.guard`) and the robustness campaigns
(:mod:`contopt.verification.robustness`) all run their work through it. This module
imports nothing else from contopt.

Statuses of an :class:`Outcome`
-------------------------------
``"done"``
    ``func`` returned; ``value`` holds what it returned.
``"error"``
    ``func`` raised an :class:`Exception` (or returned a value that cannot be pickled
    back); ``error`` holds ``"TypeName: message"``. The worker goes on with the next case.
``"crash"``
    The worker died during the case (a segmentation fault in a backend, ``os._exit``,
    ``sys.exit``, an abort): ``exitcode`` is its exit status, negative for a signal. A
    fresh worker takes its place. With ``per_case=True``, a worker that answers and then
    fails to exit cleanly also makes its case a crash.
``"timeout"``
    The case ran longer than its allowance, ``timeout_s`` seconds (a number, or a
    function of the spec giving the number; ``None`` or ``inf``: no limit), counted
    from the moment it was sent to its worker (a new spawned worker's start-up counts
    against its first case): its worker was killed and replaced.
``"idle"``
    With ``idle_s``: the case went ``idle_s`` seconds without calling :func:`beat`
    (counted from its start, then from its last beat; checked a few times a second): its
    worker was killed and replaced. ``marker`` says where it stood.
``"cancelled"``
    The call was stopped (``on_outcome`` returned true, or ``stop`` was set) before the
    case ended; a case that was running had its worker killed, one not started has
    ``seconds`` = 0.

Heartbeat: a case function calls :func:`beat(marker) <beat>` to say that it is alive and
where it is: an integer, e.g. the index of the solver it is about to call, ``-1`` for
nowhere in particular. Outside a supervised worker :func:`beat` does nothing. Every
outcome carries the last marker of its case (``None`` when it never beat), so that a
crash, a timeout or an idle kill names the place it happened.

Isolation: with ``per_case=True`` every case gets a process of its own, started for it and
gone after it: no case can see what an earlier one left behind in a worker (a corrupted
backend object, a changed global), at a few milliseconds per case when forked.

Start method: ``"fork"`` by default where the platform has it (Linux): the workers share
the modules the caller imported (warm the backends up before calling) and ``func`` may be
any callable, a closure included. ``"spawn"`` (the default elsewhere) starts fresh
interpreters: ``func``, ``initializer`` and the specs must be picklable and every worker
pays its imports; a caller that runs threads needs it (forking a process with threads
may deadlock the child). The specs go to the workers, and the values come back, through
pipes: they are pickled whatever the start method.

Output: the workers' stdout and stderr go to ``/dev/null`` with ``quiet=True`` (several
backends print banners there), stdout alone with ``quiet="stdout"``, neither with
``quiet=False``.

Interruption: when supervising ends with an exception (``KeyboardInterrupt``, the command
line's ``Terminated`` on SIGTERM, an exception raised by ``on_outcome``), every worker is
killed and joined before the exception goes on: no process is left behind. The workers
ignore SIGINT (a Ctrl-C in a terminal reaches the whole process group; the caller
decides) and take the default action on SIGTERM (a forked worker would otherwise inherit
the command line's handler). ``stop`` (a :class:`threading.Event`) lets another thread end
a call: it is looked at every 0.1 s, and the call returns with the unfinished cases
``"cancelled"``.
"""

from __future__ import annotations

import faulthandler
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, Literal

CaseFunction = Callable[[Any], Any]

#: Statuses of an :class:`Outcome` (see the module notes).
STATUSES = ("done", "error", "crash", "timeout", "idle", "cancelled")

_NO_MARK = -(2**63)  # the marker slot before the case's first beat
_POLL = 0.2  # longest wait between two looks at the heartbeats [s]
_STOP_POLL = 0.1  # longest wait between two looks at ``stop`` [s]

# the heartbeat of this process when it is a supervised worker: the number of beats and
# the last marker, in memory shared with the supervisor (None outside a worker)
_COUNT: Any = None
_MARK: Any = None
_BEATS = 0


def beat(marker: int = -1) -> None:
    """Tell the supervisor that the case is alive, at ``marker`` (an integer).

    Restarts the idle clock of ``idle_s`` and records ``marker`` as the case's last one
    (:attr:`Outcome.marker`). Does nothing outside a worker of :func:`run_isolated`. Costs
    two writes to shared memory (keep them outside a timed window).
    """
    global _BEATS
    count = _COUNT
    if count is not None:
        _BEATS += 1
        count.value = _BEATS
        _MARK.value = marker


@dataclass
class Outcome:
    """What became of one case.

    Attributes
    ----------
    index : int
        Position of the case in ``specs``.
    spec : Any
        The spec itself.
    status : str
        One of :data:`STATUSES`: ``"done"``, ``"error"``, ``"crash"``, ``"timeout"``,
        ``"idle"``, ``"cancelled"`` (see the module notes).
    value : Any
        What ``func`` returned (``"done"`` only; else None).
    exitcode : int or None
        Exit status of the worker that died or was killed (``"crash"``: negative for a
        signal; ``"timeout"`` / ``"idle"``: that of the kill, -9 on POSIX).
    seconds : float
        Wall time of the case: measured in the worker when it answered, else by the
        supervisor up to the crash, the kill or the cancellation.
    error : str or None
        ``"TypeName: message"`` of the exception (``"error"`` only).
    marker : int or None
        The last marker the case gave :func:`beat`; None when it did not beat.
    """

    index: int
    spec: Any
    status: str
    value: Any = None
    exitcode: int | None = None
    seconds: float = 0.0
    error: str | None = None
    marker: int | None = None


@dataclass
class PoolStats:
    """Counts of one :func:`run_isolated` call (``seconds``: its wall time)."""

    cases: int
    workers_started: int
    crashes: int
    timeouts: int
    seconds: float
    idle: int = 0
    errors: int = 0
    cancelled: int = 0


def _serve(
    func: CaseFunction,
    conn: Connection,
    heart: tuple[Any, Any],
    quiet: bool | str,
    one_shot: bool,
    initializer: Callable[[], None] | None,
) -> None:
    """Worker loop: receive ``(index, spec)``, send ``(index, status, value, error,
    seconds)``; ``None`` or a closed pipe ends it (``one_shot``: one case, then exit)."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if quiet:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        if quiet is True:
            faulthandler.disable()  # pytest's writes a crash's traceback to a saved stderr
            os.dup2(devnull, 2)
        os.close(devnull)
    global _COUNT, _MARK
    _COUNT, _MARK = heart
    if initializer is not None:
        initializer()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, spec = msg
        _MARK.value = _NO_MARK
        t0 = time.perf_counter()
        status, value, error = "done", None, None
        try:
            value = func(spec)
        except Exception as exc:  # noqa: BLE001  (the case's outcome, not the worker's)
            status, error = "error", f"{type(exc).__name__}: {exc}"
        seconds = time.perf_counter() - t0
        try:
            conn.send((index, status, value, error, seconds))
        except OSError:  # the supervisor is gone
            return
        except Exception as exc:  # noqa: BLE001  (a value pickle refuses; nothing was sent)
            why = f"the value could not be sent back: {type(exc).__name__}: {exc}"
            conn.send((index, "error", None, why, seconds))
        if one_shot:
            conn.close()
            return


class _Worker:
    """One worker process, its pipe, its heartbeat and the case it holds."""

    def __init__(
        self,
        ctx: Any,
        func: CaseFunction,
        quiet: bool | str,
        one_shot: bool,
        initializer: Callable[[], None] | None,
        registry: list[_Worker],
    ) -> None:
        parent, child = ctx.Pipe()
        self.count = ctx.RawValue("q", 0)
        self.mark = ctx.RawValue("q", _NO_MARK)
        # a forked worker would write the caller's buffered output again at its exit
        sys.stdout.flush()
        sys.stderr.flush()
        self.proc = ctx.Process(
            target=_serve,
            args=(func, child, (self.count, self.mark), quiet, one_shot, initializer),
        )
        self.conn: Connection = parent
        self.job: int | None = None
        self.t0 = 0.0
        self.allowance = math.inf
        self.beats = 0
        self.beat_t = 0.0
        self.closed = False
        registry.append(self)  # before it exists: an interruption cannot leak it
        self.proc.start()
        child.close()

    def give(self, index: int, spec: Any, allowance: float) -> None:
        self.job = index
        self.t0 = self.beat_t = time.perf_counter()
        self.allowance = allowance
        self.beats = self.count.value
        self.conn.send((index, spec))

    def observe(self, now: float) -> None:
        """Note a beat since the last look."""
        count = self.count.value
        if count != self.beats:
            self.beats, self.beat_t = count, now

    def deadline(self, idle_s: float | None) -> float:
        idle = math.inf if idle_s is None else self.beat_t + idle_s
        return min(self.t0 + self.allowance, idle)

    def marker(self) -> int | None:
        m = int(self.mark.value)
        return None if m == _NO_MARK else m

    def close(self, kill: bool = False) -> int | None:
        if self.closed:
            return self.proc.exitcode
        self.closed = True
        if self.proc.pid is None:  # interrupted before it started
            self.conn.close()
            return None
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


def default_start_method() -> str:
    """``"fork"`` where the platform has it, else ``"spawn"``."""
    return "fork" if "fork" in mp.get_all_start_methods() else "spawn"


def run_isolated(
    func: CaseFunction,
    specs: Sequence[Any],
    workers: int = 2,
    timeout_s: float | Callable[[Any], float | None] | None = 30.0,
    quiet: bool | Literal["stdout"] = True,
    per_case: bool = False,
    *,
    idle_s: float | None = None,
    start_method: str | None = None,
    on_outcome: Callable[[Outcome], object] | None = None,
    stop: threading.Event | None = None,
    initializer: Callable[[], None] | None = None,
) -> tuple[list[Outcome], PoolStats]:
    """Run ``func(spec)`` for every spec in worker processes; outcomes in spec order.

    Parameters
    ----------
    func : callable
        The case function, called in a worker with one spec. It may call :func:`beat`.
    specs : sequence
        One spec per case, sent to the workers in order.
    workers : int
        Processes at a time (at most one per case, at least one).
    timeout_s : float, callable or None
        Wall-time allowance of a case [s], or a function of the spec returning it;
        ``None`` or ``inf``: none. Beyond it the case is a ``"timeout"``.
    quiet : bool or "stdout"
        Send the workers' stdout and stderr (``True``), stdout alone (``"stdout"``) or
        neither (``False``) to ``/dev/null``.
    per_case : bool
        One fresh process per case (``workers`` of them at a time).
    idle_s : float, optional
        Kill a case that goes this long without a :func:`beat` (``"idle"``).
    start_method : str, optional
        ``"fork"``, ``"spawn"`` or ``"forkserver"``; default :func:`default_start_method`.
    on_outcome : callable, optional
        Called in the calling thread with every outcome as it is known (not with the
        ``"cancelled"`` ones), before the next case goes to that worker's replacement or
        to it. A true return value stops the call: no further case starts, the cases
        running are killed, and the unfinished ones are ``"cancelled"``. An exception it
        raises kills every worker and goes on.
    stop : threading.Event, optional
        Set from another thread, stops the call the same way (within 0.1 s).
    initializer : callable, optional
        Called once in every worker before its first case.

    Returns
    -------
    list of Outcome, PoolStats
    """
    t_start = time.perf_counter()
    ctx = mp.get_context(start_method or default_start_method())
    n = len(specs)
    pending: deque[int] = deque(range(n))
    outcomes: list[Outcome | None] = [None] * n
    counts = dict.fromkeys(STATUSES, 0)
    started = 0
    pool: list[_Worker] = []  # the current workers
    every: list[_Worker] = []  # every worker started, closed or not

    def allowance(spec: Any) -> float:
        t = timeout_s(spec) if callable(timeout_s) else timeout_s
        return math.inf if t is None else float(t)

    def start() -> _Worker:
        nonlocal started
        started += 1
        return _Worker(ctx, func, quiet, per_case, initializer, every)

    def feed(w: _Worker) -> None:
        if pending:
            i = pending.popleft()
            w.give(i, specs[i], allowance(specs[i]))

    def finish(o: Outcome) -> bool:
        """Record ``o``; True when the caller wants to stop."""
        outcomes[o.index] = o
        counts[o.status] += 1
        return bool(on_outcome(o)) if on_outcome is not None else False

    clean = False
    try:
        stopping = False
        for _ in range(max(1, min(workers, n)) if n else 0):
            w = start()
            pool.append(w)
            feed(w)
        while not stopping and any(w.job is not None for w in pool):
            if stop is not None and stop.is_set():
                break
            busy = [w for w in pool if w.job is not None]
            now = time.perf_counter()
            wait_s = min(w.deadline(idle_s) for w in busy) - now
            if idle_s is not None:
                wait_s = min(wait_s, _POLL, idle_s / 4)
            if stop is not None:
                wait_s = min(wait_s, _STOP_POLL)
            timeout = None if math.isinf(wait_s) else max(0.0, wait_s)
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout))
            now = time.perf_counter()
            for k, w in enumerate(pool):
                if w.job is None:
                    continue
                index = w.job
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
                    i, status, value, error, seconds = got
                    o = Outcome(i, specs[i], status, value, None, seconds, error, w.marker())
                    w.job = None
                    if per_case:
                        code = w.close()
                        if code not in (0, None):  # died on its way out: the case crashed
                            o = Outcome(i, specs[i], "crash", None, code, seconds, None, o.marker)
                    if finish(o):
                        stopping = True
                        break
                    if not per_case:
                        feed(w)
                    elif pending:
                        pool[k] = start()
                        feed(pool[k])
                    continue
                w.observe(now)
                if dead:
                    status = "crash"
                elif now - w.t0 > w.allowance:
                    status = "timeout"
                elif idle_s is not None and now - w.beat_t > idle_s:
                    status = "idle"
                else:
                    continue
                marker = w.marker()
                code = w.close(kill=not dead)
                w.job = None
                o = Outcome(index, specs[index], status, None, code, now - w.t0, None, marker)
                if finish(o):
                    stopping = True
                    break
                if pending or not per_case:  # a fresh worker replaces the dead one
                    pool[k] = start()
                    feed(pool[k])
        # stopped: the cases running and those not started are cancelled
        now = time.perf_counter()
        for w in pool:
            if w.job is not None:
                marker = w.marker()
                code = w.close(kill=True)
                o = Outcome(w.job, specs[w.job], "cancelled", None, code, now - w.t0, None, marker)
                outcomes[w.job] = o
                counts["cancelled"] += 1
                w.job = None
        for i in pending:
            outcomes[i] = Outcome(i, specs[i], "cancelled")
            counts["cancelled"] += 1
        clean = True
    finally:
        for w in every:
            w.close(kill=not clean or w.job is not None)
    done = [o for o in outcomes if o is not None]
    assert len(done) == n
    stats = PoolStats(
        n,
        started,
        counts["crash"],
        counts["timeout"],
        time.perf_counter() - t_start,
        idle=counts["idle"],
        errors=counts["error"],
        cancelled=counts["cancelled"],
    )
    return done, stats


__all__ = [
    "STATUSES",
    "CaseFunction",
    "Outcome",
    "PoolStats",
    "beat",
    "default_start_method",
    "run_isolated",
]
