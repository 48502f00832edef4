"""The report's own copy of every run's trace, decimated, so that a figure can be
rebuilt from the report folder alone (:func:`rebuild_figure`, ``contopt figure``).

The run cache (``runs/``) holds the full traces (megabytes a run) and is not meant to
be kept or committed. :func:`keep_traces` writes ``traces/<run>/trace.npz`` and
``trace_meta.json`` beside the page: each array reduced to at most ``2 * BUCKETS`` rows
by a per-bucket minimum and maximum (the band a chattering signal covers stays
visible, as in the figures' own envelope), in single precision. The figures of the
report are drawn from the full traces; rebuilt from these, they look the same at the
printed size.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from contopt.exceptions import InputError
from contopt.report.runs import RunRecord, RunSpec

#: Buckets of the decimation (at most twice as many rows are kept per trace).
BUCKETS = 700


def decimate(arrays: dict[str, np.ndarray], buckets: int = BUCKETS) -> dict[str, np.ndarray]:
    """Every array of a trace (the same number T of rows) reduced to ``2 * buckets``
    rows: per bucket of consecutive steps its minimum then its maximum (per column), at
    the bucket's first and last time. Traces of at most ``2 * buckets`` steps are kept."""
    t = arrays["t"]
    T = t.shape[0]
    if T <= 2 * buckets:
        return {k: v.astype(np.float32) if v.dtype.kind == "f" else v for k, v in arrays.items()}
    edges = np.linspace(0, T, buckets + 1).astype(int)
    out: dict[str, np.ndarray] = {}
    for key, v in arrays.items():
        if v.shape[:1] != (T,):
            out[key] = v
            continue
        if key == "t":
            tt = np.empty(2 * buckets)
            tt[0::2], tt[1::2] = t[edges[:-1]], t[edges[1:] - 1]
            out[key] = tt.astype(np.float32)
            continue
        x = v.reshape(T, -1).astype(float)
        rows = np.empty((2 * buckets, x.shape[1]))
        with np.errstate(invalid="ignore"):
            rows[0::2] = np.fmin.reduceat(x, edges[:-1], axis=0)
            rows[1::2] = np.fmax.reduceat(x, edges[:-1], axis=0)
        out[key] = rows.reshape((2 * buckets, *v.shape[1:])).astype(np.float32)
    return out


def keep_traces(records: list[RunRecord], outdir: Path) -> int:
    """Write ``outdir/traces/`` for every run with a trace; returns its size [bytes]."""
    dest = outdir / "traces"
    shutil.rmtree(dest, ignore_errors=True)
    total = 0
    for r in records:
        tr = r.load_trace()
        if tr is None or r.folder is None:
            continue
        d = dest / r.folder.name
        d.mkdir(parents=True, exist_ok=True)
        small: dict[str, Any] = decimate(tr[0])
        np.savez_compressed(d / "trace.npz", **small)
        (d / "trace_meta.json").write_text(json.dumps(tr[1]) + "\n")
        total += sum(f.stat().st_size for f in d.iterdir())
    return total


def load_records(report: Path) -> list[RunRecord]:
    """The runs of a written report, from its ``metrics.csv``, each pointing at its kept
    trace (``traces/``; else at its run folder when the cache is still there)."""
    csv_path = report / "metrics.csv"
    if not csv_path.is_file():
        raise InputError("--from", "a report folder (with metrics.csv)", str(report))
    records = []
    with csv_path.open() as fh:
        for row in csv.DictReader(fh):
            metrics: dict[str, Any] = {k: _value(v) for k, v in row.items()}
            spec = RunSpec(
                scenario=row["scenario"],
                source=row["scenario"],
                solver=row["solver"],
                level=row["level"],
                duration=float(row.get("duration") or 0.0),
                duration_scale=float(row.get("time_scale") or 1.0),
                text="",
            )
            folder = None
            if row.get("run_folder"):
                name = Path(row["run_folder"]).name
                for cand in (report / "traces" / name, report / row["run_folder"]):
                    if (cand / "trace.npz").is_file():
                        folder = cand
                        break
            records.append(RunRecord(spec, metrics, folder))
    return records


def _value(v: str) -> Any:
    if v in ("", None):
        return None
    if v in ("true", "True"):
        return True
    if v in ("false", "False"):
        return False
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def figure_names(report: Path) -> list[str]:
    """The figures a report can rebuild: the file stems of its ``figures/`` PNGs (not the
    pictures of the arm, rendered, nor the compute-time figure, whose distributions need
    every step). A folder that is not a report is an error, not an empty list."""
    if not (report / "metrics.csv").is_file():
        raise InputError("--from", "a report folder (with metrics.csv)", str(report))
    return sorted(
        p.stem
        for p in (report / "figures").glob("*.png")
        if not p.stem.endswith("-arm") and p.stem != "timing"
    )


def rebuild_figure(name: str, report: Path, out: Path | None = None, dpi: int = 150) -> Path:
    """Draw the figure ``name`` (a file stem of ``figures/``: ``paper-fig2-3``,
    ``exp1-velocity-joints``, ...) again from the report's kept traces, into ``out``
    (default: the report's ``figures/``). Returns the PNG written (a PDF beside it)."""
    from contopt.report import figures as figs
    from contopt.report import paper
    from contopt.report.page import stem

    records = load_records(report)
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        groups.setdefault((r.spec.scenario, r.spec.level), []).append(r)
    dest = report / "figures" if out is None else out
    dest.mkdir(parents=True, exist_ok=True)
    if name.startswith("paper-"):
        key = name[len("paper-") :]
        spec = next((s for s in paper.PAPER_FIGURES if s.key == key), None)
        recs = paper.runs_of(spec, groups) if spec is not None else None
        path = (
            None
            if recs is None or spec is None
            else paper.paper_figure(spec, recs, dest / f"{name}.png", dpi)
        )
        if path is None:
            raise InputError("figure", f"one of {figure_names(report)}", repr(name))
        return path
    from contopt.report.write import status_of

    solvers = list(dict.fromkeys(r.spec.solver for r in records))
    colours = figs.solver_colours(solvers)
    kinds = {
        "joints": figs.joints_figure,
        "command": figs.command_figure,
        "activations": figs.activation_figure,
        "obstacle": figs.obstacle_figure,
    }
    for (sc, lv), recs in groups.items():
        prefix = stem(sc, lv)
        kind = name[len(prefix) + 1 :] if name.startswith(prefix + "-") else None
        if kind not in (*kinds, "task-error"):
            continue
        panels = [
            figs.load_panel(
                r.spec.solver,
                None if r.folder is None else str(r.folder),
                status_of(r.metrics).split(":")[0],
            )
            for r in recs
        ]
        title, target = f"{sc}, {lv} level", dest / f"{name}.png"
        made: Path | None
        if kind == "task-error":
            made = figs.task_error_figure(panels, title, target, colours, dpi)
        else:
            made = kinds[kind](panels, title, target, dpi)  # type: ignore[operator]
        if made is not None:
            return made
    raise InputError("figure", f"one of {figure_names(report)}", repr(name))
