"""How long a sweep takes and what it needs: the figures measured by its sessions, and
the projection of a larger sweep (``--plan``, and the page's Scale section).

Measured per session (``DIR/sessions.jsonl``, :class:`~contopt.sweep.run.Session`): the
workers and threads, the runs made and the wall time (throughput = runs / wall time),
each worker's peak resident memory, the scheduler's per-task overhead (no-op tasks
end to end) and the load average of the machine at its start and end. Measured per run
(the rows): ``run_wall_s``, the run's time on its worker.

The projection of ``N`` runs on ``W`` worker threads, each on a core of its own: a run
costs ``c``, the mean ``run_wall_s`` of the session whose runs were the fastest (the
least contended measurement: on a shared machine a worker that gets half a core takes
twice as long; this sweep's mix of solvers and durations); that session's workers were
busy a fraction ``e = throughput * c / threads`` of its wall time; the scheduler handles
at most ``1 / overhead`` tasks per second::

    time(N, W) = N * max(c / (W * e), overhead)

This is a projection on paper beyond the threads measured: across machines the network
adds little to a run of seconds that sends a few kB each way, but that is not measured
here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contopt.sweep.plan import RunTask
from contopt.sweep.progress import duration
from contopt.sweep.spec import SweepSpec

PROJECTED_RUNS = 10_000
PROJECTED_WORKERS = (1, 2, 8, 32, 128)


def _measured(sessions: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Sessions that measured something: complete, >= 4 runs per thread, a run cost."""
    return [
        s
        for s in sessions
        if not s.get("interrupted")
        and s.get("wall_s")
        and s.get("threads")
        and s.get("run_cost_s")
        and s["done"] >= 4 * s["threads"]
    ]


def best_session(sessions: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The measured session whose runs were the fastest (None: none measured)."""
    m = _measured(sessions)
    return min(m, key=lambda s: s["run_cost_s"]) if m else None


def run_cost(
    rows: Sequence[dict[str, Any]], sessions: Sequence[dict[str, Any]] = ()
) -> float | None:
    """Time of a run on its worker [s]: the best session's mean, else the rows' mean."""
    best = best_session(sessions)
    if best is not None:
        return float(best["run_cost_s"])
    w = [float(r["run_wall_s"]) for r in rows if isinstance(r.get("run_wall_s"), int | float)]
    return float(np.mean(w)) if w else None


def efficiency(sessions: Sequence[dict[str, Any]]) -> float | None:
    """How busy the best session kept its workers (throughput * run cost / threads)."""
    s = best_session(sessions)
    if s is None:
        return None
    return float(s["done"] / s["wall_s"] * s["run_cost_s"] / s["threads"])


def overhead(sessions: Sequence[dict[str, Any]]) -> float | None:
    """The median measured per-task overhead of the scheduler [s]."""
    o = [s["overhead_s"] for s in sessions if s.get("overhead_s")]
    return float(np.median(o)) if o else None


def projection(
    rows: Sequence[dict[str, Any]],
    sessions: Sequence[dict[str, Any]],
    runs: int = PROJECTED_RUNS,
    workers: Sequence[int] = PROJECTED_WORKERS,
) -> list[tuple[int, float]] | None:
    """``(W, seconds)`` for ``runs`` runs on ``W`` worker threads (None: nothing measured)."""
    c = run_cost(rows, sessions)
    if c is None:
        return None
    e = efficiency(sessions) or 1.0
    o = overhead(sessions) or 0.0
    return [(w, runs * max(c / (w * e), o)) for w in workers]


def dataset_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in (folder / "results").glob("part-*.parquet"))


def session_lines(sessions: Sequence[dict[str, Any]]) -> list[str]:
    out = []
    for s in sessions:
        by = f" by {s['interrupted_by']}" if s.get("interrupted_by") else ""
        if s.get("stage") == "starting the cluster":
            out.append(f"interrupted{by} while starting the cluster at {s.get('scheduler')}")
            continue
        rss = list(s.get("peak_rss_mb", {}).values())
        thr = s["done"] / s["wall_s"] if s.get("wall_s") and s.get("done") else 0.0
        load = ", ".join(
            f"{x:.2f}" for x in s.get("load_start", ())[:1] + s.get("load_end", ())[:1]
        )
        out.append(
            f"{s['workers']} workers ({s['threads']} threads) at {s['scheduler']}: "
            f"{s['done']} runs in {s['wall_s']:.1f} s, {thr:.2f} runs/s"
            + (f", peak memory per worker {min(rss):.0f}-{max(rss):.0f} MB" if rss else "")
            + (f", {s['run_cost_s']:.2f} s per run" if s.get("run_cost_s") else "")
            + (f", per-task overhead {1e3 * s['overhead_s']:.2f} ms" if s.get("overhead_s") else "")
            + f", load average (start, end) {load}"
            + (f" (interrupted{by})" if s.get("interrupted") else "")
        )
    return out


def plan_text(
    spec: SweepSpec,
    tasks: Sequence[RunTask],
    todo: Sequence[RunTask],
    rows: Sequence[dict[str, Any]],
    sessions: Sequence[dict[str, Any]],
    folder: Path,
) -> str:
    """What ``--plan`` prints."""
    cells = len(spec.cells())
    lines = [
        f"sweep {spec.name}: base scenario {spec.base.name} time-scaled by "
        f"{spec.duration_scale:g}, {spec.samples} samples x {cells} grid cells x "
        f"{len(spec.solvers)} solvers = {len(tasks)} runs; {len(tasks) - len(todo)} in "
        f"{folder / 'results'}, {len(todo)} to run",
    ]
    lines += [f"  session: {x}" for x in session_lines(sessions)]
    c = run_cost(rows, sessions)
    if c is None:
        lines.append("  projection: no run measured yet (run a few samples first)")
        return "\n".join(lines)
    n_rows = len(rows)
    size = dataset_bytes(folder)
    lines.append(
        f"  measured: {c:.2f} s per run on a worker (the fastest session's mean), dataset "
        f"{size / max(n_rows, 1) / 1024:.1f} kB per row"
    )
    o = overhead(sessions)
    e = efficiency(sessions)
    if o is not None:
        lines.append(
            f"  scheduler: {1e3 * o:.2f} ms per task (at most {1 / o:.0f} tasks/s; "
            f"{c / o:.0f} worker threads before it is the bottleneck)"
        )
    if e is not None:
        lines.append(f"  that session kept its workers busy {100 * e:.0f} % of its wall time")
    for n_runs in [n for n in (len(todo), PROJECTED_RUNS) if n]:
        proj = projection(rows, sessions, runs=n_runs) or []
        shown = "; ".join(f"{w} workers: {duration(t)}" for w, t in proj)
        lines.append(f"  {n_runs} runs: {shown}")
    lines.append(
        f"  {PROJECTED_RUNS} rows: about {PROJECTED_RUNS * size / max(n_rows, 1) / 2**20:.1f} "
        "MB of Parquet"
    )
    return "\n".join(lines)
