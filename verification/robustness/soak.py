"""The soak campaign: one solver instance per law for many control steps, and long runs.

Two parts, each per law (``continuous``, ``pinv``, ``hqp-daqp``, ``wqp-daqp`` by default):

1. **Steps** (:func:`soak_steps`). One solver instance and one
   :class:`~contopt.PreparedStack` -- joint limits on 7 joints (buffer 0.2 rad, gain 10),
   a 3-row task, a posture -- driven for ``steps`` control steps while ``q`` sweeps
   sinusoids of 1.1 times the joint range around its middle, so that rows enter and
   leave their bands all the time (counted). Every ``check_every`` steps the answer is
   re-checked against a fresh instance of the law's NumPy reference on a plain stack of
   the same numbers (relative difference of ``dq``, within :func:`recheck_tol`). The
   resident memory (Linux ``/proc/self/statm``) is read after the first ``check_every``
   steps and at the end: its growth must stay below :data:`MAX_GROWTH_MB`.
2. **Simulation** (:func:`soak_simulation`). exp1 for ``sim_seconds`` of simulated time,
   the target moved back and forth every :data:`PERIOD` s (the scenario's own move and
   its opposite), so that the joint limits' rows enter and leave their bands in every
   cycle. No drift: the cycles' metrics (largest limit violation, task error at the end
   of the cycle) must repeat, the last cycle's within :data:`DRIFT_TOL` of the first
   complete one, and the run must complete.

Both are seeded and deterministic (the step times and memory aside). ``contopt verify
--robustness`` runs the full sizes (10^6 steps, 600 s per law); the tests a short one.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

import contopt
from contopt import Inequality, PreparedStack, Task

#: Largest growth of the resident memory over a soak [MB] (a leak of 100 bytes per step
#: would exceed it in 10^6 steps).
MAX_GROWTH_MB = 50.0
#: Largest relative difference of a re-checked answer from the NumPy reference, for the
#: projection laws; a QP law's is its backend's declared agreement (the reference is
#: another law's answer, and a backend meets the QP only to its own tolerance; every QP
#: starts cold, so the soaked instance answers as a fresh one).
RECHECK_TOL = 1e-9


def recheck_tol(law: str) -> float:
    """The re-check tolerance of ``law`` (see :data:`RECHECK_TOL`)."""
    from contopt.solvers.backends import AGREEMENT

    backend = law.split("-", 1)[1] if "-" in law else ""
    return max(RECHECK_TOL, AGREEMENT.get(backend, RECHECK_TOL))


#: Half-period of the target's back and forth motion in the simulation [s].
PERIOD = 10.0
#: Largest change of a cycle's metrics between the first complete and the last cycle
#: (task error [feature units], limit violation [rad]).
DRIFT_TOL = 1e-6

LAWS = ("continuous", "pinv", "hqp-daqp", "wqp-daqp")


def _rss_mb() -> float:
    """Resident memory of this process [MB] (Linux; NaN elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return float("nan")
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _reference(law: str) -> Any:
    """A fresh instance of the law on its NumPy reference path."""
    return contopt.make_solver(law, path="numpy")


def soak_steps(law: str, steps: int, check_every: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Drive one instance of ``law`` for ``steps`` steps (see the module docstring)."""
    rng = np.random.default_rng([seed, 31])
    n = 7
    lo, up = -np.ones(n), np.ones(n)
    phase = rng.uniform(0, 2 * np.pi, n)
    freq = rng.uniform(0.5, 1.5, n) * 2 * np.pi / 2000.0  # periods of ~2000 steps
    J = rng.standard_normal((3, n))
    dx = rng.standard_normal(3)

    def q_at(k: int) -> np.ndarray:
        return np.asarray(1.1 * np.sin(freq * k + phase))

    limits = Inequality(np.eye(n), q_at(0), lo, up, buffer=0.2, gain=10.0)
    task = Task(J, dx)
    posture = Task(np.eye(n), -q_at(0))
    prepared = PreparedStack([limits, task, posture])
    solver = contopt.make_solver(law)
    worst = 0.0
    entries = exits = 0
    inside = np.zeros(n, dtype=bool)
    rss0 = float("nan")
    t0 = time.perf_counter()
    for k in range(steps):
        q = q_at(k)
        Jk = J * (1.0 + 0.1 * np.sin(1e-3 * k))
        prepared.update(0, value=q)
        prepared.update(1, J=Jk, ref=dx)
        prepared.update(2, ref=-q)
        sol = solver.solve_velocity(prepared)
        band = (q < lo + 0.2) | (q > up - 0.2)
        entries += int(np.count_nonzero(band & ~inside))
        exits += int(np.count_nonzero(~band & inside))
        inside = band
        if (k + 1) % check_every == 0:
            plain = [
                Inequality(np.eye(n), q, lo, up, buffer=0.2, gain=10.0),
                Task(Jk, dx),
                Task(np.eye(n), -q),
            ]
            ref = _reference(law).solve_velocity(plain).dq
            assert sol.dq is not None and ref is not None
            err = float(np.abs(sol.dq - ref).max()) / (1.0 + float(np.abs(ref).max()))
            worst = max(worst, err)
            if k + 1 == check_every:
                rss0 = _rss_mb()
    seconds = time.perf_counter() - t0
    rss1 = _rss_mb()
    growth = rss1 - rss0
    return {
        "law": law,
        "steps": steps,
        "seconds": seconds,
        "us_per_step": 1e6 * seconds / max(steps, 1),
        "rss_start_mb": rss0,
        "rss_end_mb": rss1,
        "growth_mb": growth,
        "max_recheck_error": worst,
        "band_entries": entries,
        "band_exits": exits,
        "recheck_tol": recheck_tol(law),
        "ok": bool(worst <= recheck_tol(law) and not growth > MAX_GROWTH_MB and entries > 0),
    }


def soak_simulation(law: str, sim_seconds: float) -> dict[str, Any]:
    """exp1 for ``sim_seconds`` with the target moved back and forth (module docstring)."""
    from contopt.sim import load_scenario, simulate
    from contopt.sim.scenario import MoveTarget

    sc = load_scenario("exp1")
    first = sc.moves[0] if sc.moves else None
    offset = first.offset if first is not None else (0.05, 0.0, 0.0)
    cycles = int(sim_seconds // PERIOD)
    moves = [
        MoveTarget(at=PERIOD * (i + 1), offset=offset if i % 2 == 0 else (0.0, 0.0, 0.0))
        for i in range(cycles)
    ]
    sc = dataclasses.replace(sc, moves=tuple(moves), duration=float(sim_seconds))
    t0 = time.perf_counter()
    run = simulate(sc, law)
    wall = time.perf_counter() - t0
    tr = run.trace
    complete = not run.metrics["failed"] and not run.metrics["diverged"]
    per_cycle: list[dict[str, float]] = []
    qmin = np.asarray(run.meta["q_min"], dtype=float)
    qmax = np.asarray(run.meta["q_max"], dtype=float)
    main = int(run.metrics.get("main_level") or 0)
    for c in range(cycles):
        sel = (tr.t >= c * PERIOD) & (tr.t < (c + 1) * PERIOD)
        if not sel.any():
            break
        q = tr.q[sel]
        viol = float(np.maximum(np.maximum(qmin - q, q - qmax), 0.0).max())
        per_cycle.append({"violation": viol, "final_error": float(tr.task_error[sel][-1, main])})
    # the cycles repeat with the same target every two cycles: compare like with like
    drift = 0.0
    for parity in (0, 1):
        same = [m for i, m in enumerate(per_cycle[1:], 1) if i % 2 == parity]
        if len(same) >= 2:
            drift = max(drift, *(abs(same[-1][k] - same[0][k]) for k in same[0]))
    return {
        "law": law,
        "sim_seconds": float(sim_seconds),
        "cycles": len(per_cycle),
        "wall_seconds": wall,
        "realtime_factor": sim_seconds / wall if wall > 0 else float("inf"),
        "complete": complete,
        "max_violation": max((m["violation"] for m in per_cycle), default=float("nan")),
        "drift": drift,
        "ok": bool(complete and drift <= DRIFT_TOL),
    }


def soak_campaign(
    steps: int, sim_seconds: float, laws: tuple[str, ...] = LAWS, seed: int = 0
) -> dict[str, Any]:
    """Both parts for every law that is available; ``ok`` when every one passes."""
    available = set(contopt.available_solvers())
    names = [law for law in laws if law in available]
    step_rows = [soak_steps(law, steps, seed=seed) for law in names]
    sim_rows = [soak_simulation(law, sim_seconds) for law in names] if sim_seconds > 0 else []
    return {
        "steps": step_rows,
        "simulation": sim_rows,
        "max_growth_mb": MAX_GROWTH_MB,
        "recheck_tol": RECHECK_TOL,
        "drift_tol": DRIFT_TOL,
        "ok": all(r["ok"] for r in step_rows + sim_rows),
    }
