"""Benchmark ``runs``: whole simulated runs, per scenario and solver.

Every run is a call of :func:`contopt.sim.simulate` (scenario, solver, duration; the
scenario's own level), and the benchmark reads its :attr:`RunResult.metrics
<contopt.sim.runner.RunResult>` (``step_time_median_s``: building the stack and solving
it, per control step; ``realtime_factor``; ``diverged``, ``failed``). Scenarios are
:func:`contopt.sim.list_scenarios`. Runs go through :mod:`contopt.bench.guard` (timed in
a watched child process, the metrics sent back with the timings): a run that raises or
never ends is recorded as an error.
"""

from __future__ import annotations

import contextlib
import io
from functools import partial
from typing import Any

import numpy as np

import contopt
from contopt.bench.common import BenchConfig, BenchResult, Cell, Footnotes, Table, new_figure
from contopt.bench.guard import Case, run_cases
from contopt.sim import list_scenarios, simulate


def _run_once(
    solver: str, scen: str, duration: float | None, outputs: dict[str, list[dict[str, Any]]]
) -> None:
    """One simulated run (anything it prints swallowed); its metrics go to
    ``outputs[solver]``. Raises what :func:`~contopt.sim.simulate` raises."""
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        res = simulate(scen, solver, duration=duration)
    outputs.setdefault(solver, []).append(res.metrics)


def _median(ms: list[dict[str, Any]], key: str) -> float:
    vals = [float(m[key]) for m in ms if isinstance(m.get(key), int | float)]
    return float(np.median(vals)) if vals else float("nan")


def _fmt_step(cell: Cell, us: float) -> str:
    return f"{us:.0f}"


def _fmt_wall(cell: Cell, rt: float) -> str:
    return f"{cell.median_us / 1e6:.2f} (x{rt:.2f})"


def run_runs(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """Median control-step time and wall-clock time of a simulated run per scenario/solver."""
    reps = repeat or config.runs_repeat
    names = list(config.solvers or contopt.available_solvers())
    scenarios = [str(s) for s in list_scenarios()]
    foot = Footnotes()
    step = Table(["solver"] + scenarios)
    wall = Table(["solver"] + scenarios)
    records: list[dict[str, Any]] = []
    step_us: dict[str, dict[str, float]] = {n: {} for n in names}
    outputs: dict[str, dict[str, list[dict[str, Any]]]] = {scen: {} for scen in scenarios}
    cases = [
        Case(
            f"{scen}",
            scen,
            "run",
            [
                partial(_run_once, scen=scen, duration=config.runs_duration, outputs=outputs[scen])
                for _ in range(reps)
            ],
            build=str,
            outputs=outputs[scen],
        )
        for scen in scenarios
    ]
    timed = run_cases(cases, names, 0, "bench runs", config.runs_stall_timeout)
    table: dict[str, dict[str, Cell]] = dict(zip(scenarios, timed, strict=True))
    for name in names:
        srow, wrow = [name], [name]
        for scen in scenarios:
            cell = table[scen][name]
            ms = outputs[scen].get(name, []) if cell.status == "ok" else []
            us = _median(ms, "step_time_median_s") * 1e6
            rt = _median(ms, "realtime_factor")
            step_us[name][scen] = us
            flags = sorted(
                {f"diverged: {m.get('diverged_cause')}" for m in ms if m.get("diverged")}
                | {f"failed: {m.get('failed')}" for m in ms if m.get("failed")}
            )
            mark = ""
            if flags:
                i = foot.items.setdefault((name, "; ".join(flags)), len(foot.items) + 1)
                mark = f" [{i}]"
            srow.append(foot.cell(name, cell, partial(_fmt_step, us=us)) + mark)
            wrow.append(foot.cell(name, cell, partial(_fmt_wall, rt=rt)))
            records.append(
                {
                    "scenario": scen,
                    "solver": name,
                    "status": cell.status,
                    "repeats": cell.repeats,
                    "wall_s": cell.median_us / 1e6,
                    "step_time_median_us": us,
                    "realtime_factor": rt,
                    "flags": "; ".join(flags),
                    "message": cell.message,
                }
            )
        step.rows.append(srow)
        wall.rows.append(wrow)
    fig, axes = new_figure(1, width=8.0, height=4.5)
    ax = axes[0]
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        y = [step_us[name][s] for s in scenarios]
        ax.bar(np.arange(len(scenarios)) + i * width, y, width, label=name)
    ax.set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2, scenarios)
    ax.set_yscale("log")
    ax.set_ylabel("median control step [us]")
    ax.legend(fontsize=6, ncol=3)
    dur = "the scenario's own" if config.runs_duration is None else f"{config.runs_duration} s"
    return BenchResult(
        name="runs",
        title="Runs: control step and wall-clock time of whole simulated runs",
        setup=[
            f"scenarios: {', '.join(scenarios) or '(none found)'}; each at its own level",
            f"duration {dur} of simulated time per run; median over {reps} run(s)",
            "in a watched child process, contopt.sim.simulate(scenario, solver, duration=...); "
            "step time = its metrics' step_time_median_s (stack build + solve per step)",
        ],
        tables=[
            ("### median control step [us] (metrics step_time_median_s)", step),
            ("### wall-clock per run [s] (realtime factor)", wall),
        ],
        notes=foot.notes(),
        records=records,
        figure=fig,
    )
