"""What a Dask worker runs: one (sample, solver) simulated, reduced to one row.

:func:`run_one` takes a :class:`~contopt.sweep.plan.RunTask` as a plain dict (it crosses
the network), simulates the sample's scenario with the solver, and returns the row: the
run's identity, the parameters drawn, every metric, the claims of the paper tested on the
run (:data:`contopt.report.claims.CLAIMS` whose scenario is the sweep's base scenario
and level; the trace is here, so the claims that need it are measured too) and the
run's status. The trace itself is not kept (a sweep keeps numbers; ``contopt run`` on
the sample's file gives the trace of any run).

A :class:`~contopt.exceptions.ContoptError` during the run (a solver not installed on
this worker, a scenario its robot refuses) is a deterministic outcome: the row says
``error`` with the cause, and Dask does not retry it. Any other exception propagates,
so that Dask retries the run (the sweep's ``retries``) before the client records it.
"""

from __future__ import annotations

import json
import os
import socket
import time
from typing import Any

from contopt.sim.metrics import WALL_CLOCK_KEYS

#: Row statuses: the run went to its end, its law diverged or failed during it (results
#: of the law), it could not be made (``error``), its worker died on every attempt
#: (``lost``), after Dask's retries.
STATUSES = ("ok", "diverged", "failed", "error", "lost")
#: Columns that depend on the machine, its load or the worker (left out when two sweeps'
#: datasets are compared row for row).
VOLATILE = (
    *WALL_CLOCK_KEYS,
    "worker",
    "host",
    "pid",
    "started",
    "finished",
    "run_wall_s",
)


def identity(task: dict[str, Any]) -> dict[str, Any]:
    """The columns that name a run and its draw, and the provenance of the process that
    writes the row (every row has them, a lost run too)."""
    from contopt.sweep import provenance

    row: dict[str, Any] = {
        "run_id": task["run_id"],
        "sample_id": task["sample_id"],
        "sweep": task["sweep"],
        "cell": task["cell"],
        "sample": task["index"],
        "solver": task["solver"],
        "base_scenario": task["base"],
        "sweep_time_scale": task["time_scale"],
        "sweep_seed": task.get("seed"),
    }
    for name, v in task["values"].items():
        if isinstance(v, list):
            for i, x in enumerate(v):
                row[f"p.{name}[{i}]"] = x
        else:
            row[f"p.{name}"] = v
    row.update(provenance.current(task.get("out")))
    return row


def column_value(v: Any) -> Any:
    """A metric as a Parquet cell: lists and dicts as JSON text, numbers as they are."""
    if isinstance(v, list | tuple | dict):
        return json.dumps(v, default=str)
    if hasattr(v, "item"):
        return v.item()
    return v


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return ""


def run_one(task: dict[str, Any]) -> dict[str, Any]:
    """Simulate one (sample, solver) and return its row (see the module docstring)."""
    from contopt.exceptions import ContoptError
    from contopt.sim.runner import simulate
    from contopt.sweep.sample import parse

    started = time.time()
    t0 = time.perf_counter()
    row = identity(task)
    import contopt

    row.update(worker=_worker_name(), host=socket.gethostname(), pid=os.getpid(), started=started)
    row["contopt_version"] = contopt.__version__
    try:
        sc = parse(task["text"], f"sample {task['sample_id']}")
        res = simulate(sc, task["solver"])
    except ContoptError as exc:
        row.update(status="error", cause=f"{type(exc).__name__}: {' '.join(str(exc).split())}")
        row.update(finished=time.time(), run_wall_s=time.perf_counter() - t0)
        return row
    m = res.metrics
    row.update({k: column_value(v) for k, v in m.items() if k not in row})
    row["status"] = "diverged" if m.get("diverged") else ("failed" if m.get("failed") else "ok")
    row["cause"] = (
        (m.get("diverged_cause") or "diverged") if m.get("diverged") else (m.get("failed") or None)
    )
    row.update(claim_columns(task, m, res))
    row.update(finished=time.time(), run_wall_s=time.perf_counter() - t0)
    return row


def applicable_claims(base: str, level: str, limits_priority: str, default_priority: str) -> list:
    """The claims of the paper tested on a sample of scenario ``base`` at ``level``: those
    written for that scenario, with the limits at the place the claim's scenario has
    them (a claim on ``exp1:limits_priority=none`` applies to samples drawn with
    ``limits_priority = "none"``; one on ``exp1`` to samples with the file's own). The
    claims read off other runs of the scenario (a counterfactual run, the hierarchical
    QPs' optimum: :attr:`~contopt.report.claims.Claim.counterfactual`, ``optimum``) are
    the report's only: a sample is one run."""
    from contopt.report.claims import CLAIMS

    out = []
    for c in CLAIMS:
        name, _, rest = c.scenario.partition(":")
        overrides = dict(p.split("=", 1) for p in rest.split(",") if "=" in p)
        wanted = overrides.pop("limits_priority", default_priority).strip("'\"")
        if name == base and c.level == level and not overrides and wanted == limits_priority:
            if c.optimum or c.counterfactual is not None:
                continue  # read off other runs of the same scenario: not one sample's
            out.append(c)
    return out


def claim_columns(task: dict[str, Any], m: dict[str, Any], res: Any) -> dict[str, Any]:
    """``claim.<key>.value`` and ``claim.<key>.holds`` of every applicable claim (as the
    report's verdicts: a stopped run tests only the claims about smoothness; a
    divergence counts as the claim holding where the claim says so)."""
    from contopt.report.claims import judge

    out: dict[str, Any] = {}
    claims = applicable_claims(
        task["base"], str(m.get("level")), str(m.get("limits_priority")), task["base_priority"]
    )
    trace = (res.trace.as_arrays(), res.meta)
    scale = float(task["time_scale"])
    for c in claims:
        v = judge(c, m, trace, scale)
        out[f"claim.{c.key}.value"] = None if v.value is None else float(v.value)
        out[f"claim.{c.key}.holds"] = v.holds
    return out


def lost_row(task: dict[str, Any], status: str, cause: str) -> dict[str, Any]:
    """The row of a run that produced nothing: its identity, ``status`` and ``cause``."""
    row = identity(task)
    row.update(status=status, cause=cause, finished=time.time())
    return row
