"""Benchmark ``runs``: wall-clock time of whole simulated runs, per scenario and solver.

It drives :mod:`contopt.simulation` only through the entry point the command line uses,
``simulation.main_run(args)`` with the arguments of ``contopt run`` (scenario, solver,
level, out, duration), so it does not depend on the module's internals. Scenarios are
``simulation.list_scenarios()`` when the module has it, else the TOML files shipped in
``contopt/scenarios``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import contopt

from .bench_common import (
    BenchConfig,
    BenchResult,
    Cell,
    Footnotes,
    Progress,
    Table,
    error_text,
    new_figure,
)


def load_simulation() -> tuple[ModuleType | None, str]:
    """``(module, "")`` or ``(None, reason)`` when there is no usable simulation module."""
    try:
        simulation = importlib.import_module("contopt.simulation")
    except ModuleNotFoundError as exc:
        if exc.name == "contopt.simulation":
            return None, "no simulation module"
        return None, f"contopt.simulation needs {exc.name} ({exc})"
    except ImportError as exc:
        return None, f"contopt.simulation failed to import ({exc})"
    if not callable(getattr(simulation, "main_run", None)):
        return None, "contopt.simulation has no main_run"
    return simulation, ""


def scenario_names(simulation: ModuleType) -> list[str]:
    lister = getattr(simulation, "list_scenarios", None)
    if callable(lister):
        return [str(s) for s in lister()]
    folder = Path(contopt.__file__).resolve().parent / "scenarios"
    return sorted(p.stem for p in folder.glob("*.toml"))


def run_runs(config: BenchConfig, repeat: int | None, simulation: ModuleType) -> BenchResult:
    """Median wall-clock time of ``contopt run <scenario> --solver <name>`` (in process)."""
    reps = repeat or config.runs_repeat
    names = list(config.solvers or contopt.available_solvers())
    scenarios = scenario_names(simulation)
    cells: dict[str, dict[str, Cell]] = {s: {} for s in scenarios}
    prog = Progress("bench runs", len(scenarios) * len(names) * reps)
    with tempfile.TemporaryDirectory(prefix="contopt-bench-runs-") as tmp:
        for scen in scenarios:
            for name in names:
                times: list[float] = []
                for r in range(reps):
                    args = argparse.Namespace(
                        scenario=scen,
                        solver=name,
                        level=None,
                        out=str(Path(tmp) / f"{scen}-{name}-{r}"),
                        duration=config.runs_duration,
                    )
                    t0 = time.perf_counter()
                    try:
                        with contextlib.redirect_stdout(io.StringIO()):
                            rc = simulation.main_run(args)
                    except Exception as exc:  # noqa: BLE001  (recorded in the table)
                        cells[scen][name] = Cell("error", message=error_text(exc))
                        break
                    if rc:
                        cells[scen][name] = Cell("error", message=f"error: exit status {rc}")
                        break
                    times.append(time.perf_counter() - t0)
                    prog.step()
                else:
                    cells[scen][name] = Cell.of(times)
    prog.close()
    table = Table(["scenario"] + names)
    foot = Footnotes()
    for scen in scenarios:
        table.rows.append(
            [scen]
            + [foot.cell(n, cells[scen][n], lambda c: f"{c.median_us / 1e3:.0f}") for n in names]
        )
    fig, axes = new_figure(1, width=8.0, height=4.5)
    ax = axes[0]
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        y = [
            cells[s][name].median_us / 1e6 if cells[s][name].status == "ok" else np.nan
            for s in scenarios
        ]
        ax.bar(np.arange(len(scenarios)) + i * width, y, width, label=name)
    ax.set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2, scenarios, rotation=20)
    ax.set_ylabel("wall-clock time [s]")
    ax.legend(fontsize=7, ncol=2)
    records: list[dict[str, Any]] = [
        {
            "scenario": s,
            "solver": n,
            "status": c.status,
            "repeats": c.repeats,
            "median_ms": c.median_us / 1e3,
            "message": c.message,
        }
        for s in scenarios
        for n, c in cells[s].items()
    ]
    dur = "the scenario's own" if config.runs_duration is None else f"{config.runs_duration} s"
    return BenchResult(
        name="runs",
        title="Runs: wall-clock time of whole simulated runs",
        setup=[
            f"scenarios: {', '.join(scenarios) or '(none found)'}",
            f"duration {dur} per run, default level; median of {reps} run(s)",
            "in process: simulation.main_run(args) with stdout captured",
        ],
        tables=[("### median wall-clock time per run [ms]", table)],
        notes=foot.notes(),
        records=records,
        figure=fig,
    )
