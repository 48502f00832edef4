"""Running a sweep's missing runs on a Dask cluster, and recording each as it finishes.

The client keeps at most ``window`` runs submitted at a time (four per worker thread:
enough to keep every worker busy, few enough that an interrupted sweep has little in
flight and that 10,000 runs never sit in the scheduler at once); each finished run's
row goes to the store's :class:`~contopt.sweep.store.PartWriter`. What Dask does and
this module does not: placing runs on workers, retrying a run whose function raised
(``retries``, the sweep file's), re-running elsewhere a run whose worker died (up to
the scheduler's ``distributed.scheduler.allowed-failures``, set to ``retries`` on the
default LocalCluster; an existing cluster keeps its own), after which the run's future
raises ``KilledWorker`` and its row is recorded ``lost``, with the cause. A run whose
function raised on every attempt is recorded ``error`` with the exception. Interrupted
(Ctrl-C, SIGTERM), the client writes the rows it holds, cancels the runs in flight
(they are missing, not failed: the next sweep makes them) and re-raises. Whatever the
ending, the session is appended to ``DIR/sessions.jsonl`` (:func:`record_session`),
an interrupted one with ``interrupted = true`` and what stopped it (``interrupted_by``:
``KeyboardInterrupt`` for Ctrl-C, ``Terminated`` for SIGTERM).
"""

from __future__ import annotations

import json
import os
import sys
import time
import uuid
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from contopt.sweep.plan import RunTask
from contopt.sweep.progress import Progress
from contopt.sweep.spec import SweepSpec
from contopt.sweep.store import PartWriter
from contopt.sweep.worker import lost_row, run_one


@dataclass
class Session:
    """What one execution of a sweep did (``DIR/sessions.jsonl``, the page's Scale section)."""

    started: float
    scheduler: str
    workers: int
    threads: int
    submitted: int = 0
    done: int = 0
    failed: int = 0
    wall_s: float = 0.0
    overhead_s: float | None = None
    run_cost_s: float | None = None  # mean time of its runs on their workers
    peak_rss_mb: dict[str, float] = field(default_factory=dict)
    load_start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_end: tuple[float, float, float] = (0.0, 0.0, 0.0)
    interrupted: bool = False
    interrupted_by: str | None = None  # the exception's class: KeyboardInterrupt, Terminated
    stage: str = "running"  # where it ended: "starting the cluster" or "running"
    ended: float = 0.0
    code_revision: str = ""
    code_fingerprint: str = ""

    @property
    def throughput(self) -> float | None:
        return self.done / self.wall_s if self.wall_s > 0 and self.done else None


def record_session(folder: Path, session: Session) -> None:
    """Append ``session`` to ``folder/sessions.jsonl`` (one JSON object a line)."""
    from contopt.sweep.provenance import current

    if not session.ended:
        session.ended = time.time()
    if not session.code_fingerprint:
        now = current(folder)
        session.code_revision = now["code_revision"]
        session.code_fingerprint = now["code_fingerprint"]
    with (folder / "sessions.jsonl").open("a") as fh:
        fh.write(json.dumps(asdict(session)) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _noop(i: int) -> int:
    return i


def _peak_rss_mb() -> float:
    """This process's peak resident memory [MB] (Linux ``ru_maxrss`` is in kB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _warm() -> int:
    """Import what a run needs, once per worker, before the runs (so that the first
    runs' times and the progress line's rate are those of runs, not of imports)."""
    import contopt.report.claims  # noqa: F401
    import contopt.sim.runner  # noqa: F401

    return os.getpid()


def measure_overhead(client: Any, n: int = 200) -> float:
    """The scheduler's cost per task [s]: ``n`` no-op tasks submitted and gathered,
    end to end (client to scheduler to workers and back), over ``n``."""
    t0 = time.perf_counter()
    futures = client.map(_noop, range(n), key=[f"noop-{uuid.uuid4().hex}" for _ in range(n)])
    client.gather(futures)
    dt = time.perf_counter() - t0
    client.cancel(futures)
    return dt / n


def cluster_size(client: Any) -> tuple[int, int]:
    """(workers, threads) of the cluster now."""
    info = client.scheduler_info()["workers"]
    return len(info), sum(int(w.get("nthreads", 1)) for w in info.values())


def execute(
    spec: SweepSpec,
    tasks: Sequence[RunTask],
    folder: Path,
    client: Any,
    *,
    earlier: int,
    total: int,
    flush_seconds: float = 1.0,
    window: int | None = None,
) -> Session:
    """Run ``tasks`` on ``client``'s cluster, writing each row to ``folder``'s dataset."""
    from distributed import wait

    workers, threads = cluster_size(client)
    session = Session(time.time(), str(client.scheduler.address), workers, threads)
    session.load_start = os.getloadavg()
    writer = PartWriter(folder, seconds=flush_seconds)
    progress = Progress(spec.name, total, earlier)
    todo = list(reversed(tasks))  # popped from the end: in plan order
    width = window or max(4 * max(threads, 1), 4)
    nonce = uuid.uuid4().hex[:8]
    running: dict[Any, RunTask] = {}
    costs: list[float] = []
    t0 = time.perf_counter()

    def submit() -> None:
        while todo and len(running) < width:
            t = todo.pop()
            f = client.submit(
                run_one,
                t.payload(spec, str(folder)),
                key=f"run-{t.run_id}-{nonce}",
                retries=spec.retries,
                pure=False,
            )
            running[f] = t
            session.submitted += 1

    try:
        client.run(_warm)
        session.overhead_s = measure_overhead(client)
        t0 = time.perf_counter()
        submit()
        while running:
            try:
                done, _ = wait(list(running), timeout=0.5, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            for f in done:
                t = running.pop(f)
                row = _row(f, t, spec, folder)
                f.release()
                if row is None:  # cancelled from elsewhere: missing, made next time
                    continue
                bad = row["status"] in ("error", "lost")
                if isinstance(row.get("run_wall_s"), float):
                    costs.append(row["run_wall_s"])
                writer.add([row])
                session.done += 1
                session.failed += bad
                progress.update(ok=0 if bad else 1, failed=1 if bad else 0)
            if writer.due():
                writer.flush()
            submit()
        writer.flush()
    except BaseException as exc:
        session.interrupted = True
        session.interrupted_by = type(exc).__name__
        try:
            writer.flush()
        finally:
            client.cancel(list(running))
        raise
    finally:
        session.wall_s = time.perf_counter() - t0
        session.load_end = os.getloadavg()
        session.run_cost_s = sum(costs) / len(costs) if costs else None
        progress.close()
        if not session.interrupted:
            try:
                session.peak_rss_mb = {
                    str(k): float(v) for k, v in client.run(_peak_rss_mb).items()
                }
            except Exception:  # noqa: BLE001 - a measurement, not the sweep's result
                session.peak_rss_mb = {}
        try:
            record_session(folder, session)
        except OSError as exc:  # not to hide the exception that ends the sweep, if one
            if not session.interrupted:
                raise
            print(f"contopt sweep: warning: session not recorded ({exc})", file=sys.stderr)
    return session


def _row(f: Any, t: RunTask, spec: SweepSpec, folder: Path) -> dict[str, Any] | None:
    """The row of a finished future: the worker's, or the failure's (None: cancelled)."""
    from distributed.scheduler import KilledWorker

    payload = t.payload(spec, str(folder))
    if f.status == "finished":
        return dict(f.result())
    if f.status == "cancelled":
        return None
    exc = f.exception()
    cause = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500]
    if isinstance(exc, KilledWorker):
        return lost_row(payload, "lost", f"its worker died on every attempt ({cause})")
    return lost_row(payload, "error", f"{cause} (after {spec.retries} retries)")
