"""Benchmark ``runs``: whole simulated runs, per scenario and solver.

It drives :mod:`contopt.sim.runner` through the entry point of ``contopt run``,
``simulation.main_run(args)`` (scenario, solver, level, out, duration), and reads the
``metrics.json`` that command writes (``step_time_median_s``: building the stack and
solving it, per control step; ``realtime_factor``; ``diverged``, ``failed``), so it
depends on the documented outputs only. Scenarios are ``simulation.list_scenarios()``
(else the TOML files in ``contopt/scenarios``); each run uses the scenario's level.
Runs go through :mod:`contopt.bench.guard`: a run that raises or never ends is recorded
as an error.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import tempfile
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import contopt
from contopt.bench.common import BenchConfig, BenchResult, Cell, Footnotes, Table, new_figure
from contopt.bench.guard import Case, run_cases


def load_simulation() -> tuple[ModuleType | None, str]:
    """``(module, "")`` or ``(None, reason)`` when there is no usable simulation module."""
    try:
        simulation = importlib.import_module("contopt.sim.runner")
    except ModuleNotFoundError as exc:
        if exc.name == "contopt.sim.runner":
            return None, "no simulation module"
        return None, f"contopt.sim.runner needs {exc.name} ({exc})"
    except ImportError as exc:
        return None, f"contopt.sim.runner failed to import ({exc})"
    if not callable(getattr(simulation, "main_run", None)):
        return None, "contopt.sim.runner has no main_run"
    return simulation, ""


def scenario_names(simulation: ModuleType) -> list[str]:
    lister = getattr(simulation, "list_scenarios", None)
    if callable(lister):
        return [str(s) for s in lister()]
    folder = Path(contopt.__file__).resolve().parent / "scenarios"
    return sorted(p.stem for p in folder.glob("*.toml"))


def _out_dir(tmp: str, scen: str, solver: str, rep: int) -> Path:
    return Path(tmp) / f"{scen}--{solver}--{rep}"


def _run_once(
    solver: str, simulation: ModuleType, scen: str, rep: int, tmp: str, duration: float | None
) -> None:
    """One ``contopt run`` (its progress lines on stderr swallowed); raises on failure."""
    args = argparse.Namespace(
        scenario=scen,
        solver=solver,
        level=None,
        out=str(_out_dir(tmp, scen, solver, rep)),
        duration=duration,
    )
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        rc = simulation.main_run(args)
    if rc:
        raise RuntimeError(f"contopt run exited with status {rc}")


def _metrics(tmp: str, scen: str, solver: str, reps: int) -> list[dict[str, Any]]:
    out = []
    for r in range(reps):
        path = _out_dir(tmp, scen, solver, r) / "metrics.json"
        if path.exists():
            out.append(json.loads(path.read_text()))
    return out


def _median(ms: list[dict[str, Any]], key: str) -> float:
    vals = [float(m[key]) for m in ms if isinstance(m.get(key), int | float)]
    return float(np.median(vals)) if vals else float("nan")


def _fmt_step(cell: Cell, us: float) -> str:
    return f"{us:.0f}"


def _fmt_wall(cell: Cell, rt: float) -> str:
    return f"{cell.median_us / 1e6:.2f} (x{rt:.2f})"


def run_runs(config: BenchConfig, repeat: int | None, simulation: ModuleType) -> BenchResult:
    """Median control-step time and wall-clock time of ``contopt run`` per scenario/solver."""
    reps = repeat or config.runs_repeat
    names = list(config.solvers or contopt.available_solvers())
    scenarios = scenario_names(simulation)
    foot = Footnotes()
    step = Table(["solver"] + scenarios)
    wall = Table(["solver"] + scenarios)
    records: list[dict[str, Any]] = []
    step_us: dict[str, dict[str, float]] = {n: {} for n in names}
    with tempfile.TemporaryDirectory(prefix="contopt-bench-runs-") as tmp:
        cases = [
            Case(
                f"{scen}",
                scen,
                "run",
                [
                    partial(
                        _run_once,
                        simulation=simulation,
                        scen=scen,
                        rep=r,
                        tmp=tmp,
                        duration=config.runs_duration,
                    )
                    for r in range(reps)
                ],
                build=str,
            )
            for scen in scenarios
        ]
        timed = run_cases(cases, names, 0, "bench runs", config.runs_stall_timeout)
        table: dict[str, dict[str, Cell]] = dict(zip(scenarios, timed, strict=True))
        for name in names:
            srow, wrow = [name], [name]
            for scen in scenarios:
                cell = table[scen][name]
                ms = _metrics(tmp, scen, name, reps) if cell.status == "ok" else []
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
            "in process (a watched child), simulation.main_run(args) as `contopt run`; "
            "step time = metrics.json step_time_median_s (stack build + solve per step)",
        ],
        tables=[
            ("### median control step [us] (metrics step_time_median_s)", step),
            ("### wall-clock per run [s] (realtime factor)", wall),
        ],
        notes=foot.notes(),
        records=records,
        figure=fig,
    )
