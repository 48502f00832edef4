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

import contextlib
import csv
import json
import shutil
import zipfile
import zlib
from collections.abc import Iterator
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


#: The arrays a figure reads from a trace, and their number of dimensions (every one
#: has a row per step, as ``t``); ``obstacle_distance`` may be absent.
TRACE_ARRAYS = {"t": 1, "q": 2, "command": 2, "task_error": 2, "activations": 2}
OPTIONAL_ARRAYS = {"obstacle_distance": 2}
#: The fields of ``trace_meta.json`` a figure reads: required ones, then optional ones
#: with their JSON type.
META_REQUIRED = ("q_min", "q_max")
META_TYPES: dict[str, type | tuple[type, ...]] = {
    "joint_names": list,
    "level_names": list,
    "row_names": list,
    "events": dict,
    "buffer": (dict, type(None)),
    "obstacle_pairs": (list, type(None)),
    "command_unit": str,
    "scenario_text": str,
}
#: The columns of ``metrics.csv`` that name a run.
CSV_COLUMNS = ("scenario", "solver", "level")


def load_records(report: Path) -> list[RunRecord]:
    """The runs of a written report, from its ``metrics.csv``, each pointing at its kept
    trace (``traces/``; else at its run folder when the cache is still there).

    Raises
    ------
    InputError
        No ``metrics.csv``, or one that is not the report's table (not UTF-8 text, no
        rows, a column missing, a number that is not one): the message names the file.
    """
    csv_path = report / "metrics.csv"
    if not csv_path.is_file():
        raise InputError("--from", "a report folder (with metrics.csv)", str(report))
    try:
        text = csv_path.read_bytes().decode("utf-8")
        rows = list(csv.DictReader(text.splitlines()))
    except UnicodeDecodeError as exc:
        raise InputError(
            str(csv_path), "a UTF-8 CSV file", f"bytes that are not ({exc.reason})"
        ) from exc
    except csv.Error as exc:
        raise InputError(str(csv_path), "a CSV file", f"unreadable ({exc})") from exc
    if not rows:
        raise InputError(str(csv_path), "a header line and one row per run", "no run")
    missing = [c for c in CSV_COLUMNS if c not in rows[0]]
    if missing:
        raise InputError(
            str(csv_path),
            f"the columns {', '.join(CSV_COLUMNS)}",
            f"none named {', '.join(missing)}",
        )
    records = []
    for i, row in enumerate(rows, start=2):
        if None in row or any(row[c] in ("", None) for c in CSV_COLUMNS):
            raise InputError(
                f"{csv_path}: line {i}",
                f"a value in each of the {len(rows[0])} columns",
                "a row of another length",
            )
        metrics: dict[str, Any] = {k: _value(v) for k, v in row.items()}
        try:
            duration = float(row.get("duration") or 0.0)
            scale = float(row.get("time_scale") or 1.0)
        except ValueError as exc:
            raise InputError(
                f"{csv_path}: line {i}",
                "numbers in duration and time_scale",
                f"{row.get('duration')!r}, {row.get('time_scale')!r}",
            ) from exc
        spec = RunSpec(
            scenario=row["scenario"],
            source=row["scenario"],
            solver=row["solver"],
            level=row["level"],
            duration=duration,
            duration_scale=scale,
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


def read_trace(folder: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A kept trace, ``(arrays of trace.npz, trace_meta.json)``, checked as far as the
    figures read it (:data:`TRACE_ARRAYS`, :data:`META_REQUIRED`, :data:`META_TYPES`).

    Raises
    ------
    InputError
        A file that cannot be read (truncated, not a NumPy archive, not JSON), a field
        missing, or an array of the wrong type or shape: the message names the file.
    """
    npz, mj = folder / "trace.npz", folder / "trace_meta.json"
    expected = "a NumPy .npz archive of the run's trace"
    try:
        z = np.load(npz, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise InputError(str(npz), expected, f"a single array ({type(z).__name__})")
        with z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        if isinstance(exc, InputError):
            raise
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(str(npz), expected, f"unreadable ({why[:120]})") from exc
    for key, ndim in {**TRACE_ARRAYS, **OPTIONAL_ARRAYS}.items():
        a = arrays.get(key)
        if a is None:
            if key in OPTIONAL_ARRAYS:
                continue
            raise InputError(
                str(npz),
                f"an array {key!r} (one of {', '.join(TRACE_ARRAYS)})",
                f"arrays {sorted(arrays)}",
            )
        if a.dtype.kind not in "fiu" or a.ndim != ndim:
            raise InputError(
                f"{npz}: {key}", f"a {ndim}-D array of real numbers", f"{a.ndim}-D {a.dtype}"
            )
    steps = arrays["t"].shape[0]
    for key in [*TRACE_ARRAYS, *OPTIONAL_ARRAYS]:
        if key in arrays and arrays[key].shape[0] != steps:
            raise InputError(
                f"{npz}: {key}", f"{steps} rows (one per step, as t)", str(arrays[key].shape[0])
            )
    try:
        meta = json.loads(mj.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(str(mj), "the run's JSON description", f"unreadable ({why})") from exc
    if not isinstance(meta, dict):
        raise InputError(str(mj), "a JSON object", type(meta).__name__)
    n = arrays["q"].shape[1]
    for key in META_REQUIRED:
        v = meta.get(key)
        ok = (
            isinstance(v, list)
            and len(v) == n
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        )
        if not ok:
            raise InputError(
                f"{mj}: {key}", f"a list of {n} numbers (one per joint of q)", _short(v)
            )
    for key, typ in META_TYPES.items():
        if key in meta and not isinstance(meta[key], typ):
            raise InputError(f"{mj}: {key}", _type_name(typ), type(meta[key]).__name__)
    sizes = {
        "joint_names": n,
        "level_names": arrays["task_error"].shape[1],
        "row_names": arrays["activations"].shape[1],
    }
    for key, size in sizes.items():
        if key in meta and len(meta[key]) != size:
            raise InputError(f"{mj}: {key}", f"{size} names (as in trace.npz)", str(len(meta[key])))
    return arrays, meta


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _type_name(typ: type | tuple[type, ...]) -> str:
    names = {list: "a list", dict: "an object", str: "a string", type(None): "null"}
    types = typ if isinstance(typ, tuple) else (typ,)
    return " or ".join(names.get(t, t.__name__) for t in types)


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


#: Where ``contopt figure`` writes without ``--out``, inside the report folder.
REDRAWN = "redrawn"


def rebuild_figure(name: str, report: Path, out: Path | None = None, dpi: int = 150) -> Path:
    """Draw the figure ``name`` (a file stem of ``figures/``: ``paper-fig2-3``,
    ``exp1-velocity-joints``, ...) again from the report's kept traces, into ``out``
    (default: the report's :data:`REDRAWN` folder: a redrawn figure never overwrites the
    report's own ``figures/``). Returns the PNG written (a PDF beside it)."""
    from contopt.report import figures as figs
    from contopt.report import paper
    from contopt.report.page import stem

    records = load_records(report)
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        groups.setdefault((r.spec.scenario, r.spec.level), []).append(r)
    dest = report / REDRAWN if out is None else out
    dest.mkdir(parents=True, exist_ok=True)
    if name.startswith("paper-"):
        key = name[len("paper-") :]
        spec = next((s for s in paper.PAPER_FIGURES if s.key == key), None)
        recs = paper.runs_of(spec, groups) if spec is not None else None
        path = None
        if recs is not None and spec is not None:
            _checked(recs)
            with _drawing(recs):
                path = paper.paper_figure(spec, recs, dest / f"{name}.png", dpi)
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
        traces = _checked(recs)
        panels = []
        for r in recs:
            arrays, meta = traces.get(id(r), (None, None))
            panels.append(
                figs.Panel(r.spec.solver, arrays, meta, status_of(r.metrics).split(":")[0])
            )
        title, target = f"{sc}, {lv} level", dest / f"{name}.png"
        made: Path | None
        with _drawing(recs):
            if kind == "task-error":
                made = figs.task_error_figure(panels, title, target, colours, dpi)
            else:
                made = kinds[kind](panels, title, target, dpi)  # type: ignore[operator]
        if made is not None:
            return made
    raise InputError("figure", f"one of {figure_names(report)}", repr(name))


def _checked(
    records: list[RunRecord],
) -> dict[int, tuple[dict[str, np.ndarray], dict[str, Any]]]:
    """The kept traces of ``records`` (by ``id``), each read and checked
    (:func:`read_trace`); a run without a trace folder has none."""
    return {id(r): read_trace(r.folder) for r in records if r.folder is not None}


@contextlib.contextmanager
def _drawing(records: list[RunRecord]) -> Iterator[None]:
    """Drawing from traces that :func:`read_trace` passed: what its checks do not cover
    (an event without its time, a buffer without its joints) still ends as an
    InputError naming the traces, not as a traceback of matplotlib's."""
    try:
        yield
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        where = ", ".join(str(r.folder / "trace_meta.json") for r in records if r.folder)
        why = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise InputError(
            where or "figure", "traces the figure can be drawn from", f"{why[:200]}"
        ) from exc
