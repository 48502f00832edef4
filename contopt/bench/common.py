"""Shared pieces of the benchmarks: configuration, timing, tables, files, machine notes.

Every benchmark returns a :class:`BenchResult` (tables, notes, long-format records and
a figure); :func:`write_result` prints it and writes ``<name>.csv``, ``<name>.md`` and
``<name>.png``. Times are taken with :func:`time.perf_counter` around each call, the
garbage collector paused while timing (as :mod:`timeit` does), and reported as medians
in microseconds after warm-up calls that are not timed.
"""

from __future__ import annotations

import csv
import gc
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Base seed of every benchmark (each derives its generators from it).
SEED = 20080519


@dataclass(frozen=True)
class BenchConfig:
    """Sizes and repetition counts of the benchmarks (defaults: the full benchmark).

    ``repeat`` given to :func:`contopt.bench.main.main` overrides the ``*_repeat`` and
    ``*_steps`` counts; the literal 2^m form then takes a fraction of it (see
    :func:`contopt.bench.inverse.literal_repeats`).
    """

    seed: int = SEED
    inverse_ms: tuple[int, ...] = (7, 14)
    inverse_n: int = 7
    inverse_kmax: int = 8
    inverse_repeat: int = 200
    stack_ks: tuple[int, ...] = (0, 1, 2, 3, 4)
    stack_steps: int = 300
    scaling_ns: tuple[int, ...] = (7, 14, 28, 56)
    scaling_in_band: int = 2
    scaling_steps: int = 100
    transition_ns: tuple[int, ...] = (7, 14, 28)
    transition_ks: tuple[int, ...] = tuple(range(13))
    transition_steps: int = 40
    warmup: int = 20
    runs_duration: float | None = 1.0
    runs_repeat: int = 1
    solvers: tuple[str, ...] | None = None
    blas_threads: int | None = 1
    stall_timeout: float = 30.0
    runs_stall_timeout: float = 120.0
    #: Measure the compiled path's one-time cost in fresh interpreters (about 15 s).
    compile_cost: bool = True

    @classmethod
    def tiny(cls) -> BenchConfig:
        """A configuration that runs every benchmark in a second or two (for tests)."""
        return cls(
            inverse_ms=(4,),
            inverse_n=3,
            inverse_kmax=2,
            inverse_repeat=2,
            stack_ks=(0, 1),
            stack_steps=3,
            scaling_ns=(4, 7),
            scaling_steps=3,
            transition_ns=(4,),
            transition_ks=(0, 1, 2),
            transition_steps=3,
            warmup=1,
            runs_duration=0.05,
            stall_timeout=5.0,
            runs_stall_timeout=5.0,
            compile_cost=False,
        )


@dataclass
class Table:
    """A plain table of strings, rendered as aligned Markdown."""

    headers: list[str]
    rows: list[list[str]] = field(default_factory=list)

    def markdown(self) -> str:
        cells = [self.headers] + [[c.replace("|", "/") for c in r] for r in self.rows]
        widths = [max(len(r[j]) for r in cells) for j in range(len(self.headers))]

        def line(r: list[str]) -> str:
            return "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"

        sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
        return "\n".join([line(cells[0]), sep] + [line(r) for r in cells[1:]])


@dataclass
class BenchResult:
    """What one benchmark measured, ready to be printed and written."""

    name: str
    title: str
    setup: list[str]
    tables: list[tuple[str, Table]]
    notes: list[str]
    records: list[dict[str, Any]]
    figure: Any = None  # matplotlib.figure.Figure or None


@dataclass(frozen=True)
class Cell:
    """One timed case: ``status`` is ``ok``, ``n/a`` or ``error``."""

    status: str
    median_us: float = float("nan")
    q25_us: float = float("nan")
    q75_us: float = float("nan")
    repeats: int = 0
    message: str = ""

    @classmethod
    def of(cls, seconds: Sequence[float] | np.ndarray) -> Cell:
        us = np.asarray(seconds, dtype=float) * 1e6
        if us.size == 0:
            return cls("error", message="no timed repetition")
        q25, med, q75 = np.percentile(us, [25, 50, 75])
        return cls("ok", float(med), float(q25), float(q75), int(us.size))

    def text(self, width: int = 48) -> str:
        if self.status == "ok":
            return fmt_us(self.median_us)
        if self.status == "n/a":
            return "n/a"
        msg = " ".join(self.message.split())
        return msg if len(msg) <= width else msg[: width - 3] + "..."


class Footnotes:
    """Error cells shown as ``error [i]``, their messages listed once under the tables."""

    def __init__(self) -> None:
        self.items: dict[tuple[str, str], int] = {}

    def cell(self, solver: str, cell: Cell, ok: Callable[[Cell], str] | None = None) -> str:
        if cell.status == "ok":
            return ok(cell) if ok is not None else cell.text()
        if cell.status != "error":
            return cell.text()
        msg = " ".join(cell.message.split())
        return f"error [{self.items.setdefault((solver, msg), len(self.items) + 1)}]"

    def notes(self, width: int = 400) -> list[str]:
        return [
            f"[{i}] {solver}: {msg if len(msg) <= width else msg[: width - 3] + '...'}"
            for (solver, msg), i in self.items.items()
        ]


def fmt_us(x: float) -> str:
    """A time in microseconds with three significant figures or so."""
    if not np.isfinite(x):
        return "-"
    if x < 10:
        return f"{x:.2f}"
    if x < 100:
        return f"{x:.1f}"
    return f"{x:.0f}"


def fmt_ratio(a: Cell, b: Cell) -> str:
    """``a / b`` of two medians, or ``-`` when either case did not run."""
    if a.status != "ok" or b.status != "ok":
        return "-"
    return f"{a.median_us / b.median_us:.2f}"


def error_text(exc: BaseException) -> str:
    """One-line description of an exception for a table cell."""
    return f"error: {type(exc).__name__}: {' '.join(str(exc).split())}"


def time_calls(fn: Callable[[], object], repeats: int, warmup: int) -> Cell:
    """Median time of ``fn()`` over ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(repeats):
            t0 = time.perf_counter()
            fn()
            out[i] = time.perf_counter() - t0
    finally:
        if enabled:
            gc.enable()
    return Cell.of(out)


class Progress:
    """Progress of a long loop on stderr (one updating line on a terminal)."""

    def __init__(self, label: str, total: int) -> None:
        self.label, self.total, self.done = label, max(total, 1), 0
        self.tty = sys.stderr.isatty()
        self.last = 0.0
        self.t0 = time.perf_counter()
        if not self.tty:
            print(f"{label} ...", file=sys.stderr, flush=True)

    def step(self, n: int = 1) -> None:
        self.done += n
        now = time.perf_counter()
        if self.tty and (now - self.last > 0.2 or self.done >= self.total):
            self.last = now
            pct = 100.0 * self.done / self.total
            print(f"\r{self.label}: {pct:5.1f}%", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        dt = time.perf_counter() - self.t0
        end = "\r" if self.tty else ""
        print(f"{end}{self.label}: done in {dt:.1f} s   ", file=sys.stderr, flush=True)


# ------------------------------------------------------------------ machine and files


def write_result(res: BenchResult, out: Path, header: list[str]) -> list[Path]:
    """Print ``res`` to stdout and write its CSV, Markdown and PNG into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{res.name}.csv", out / f"{res.name}.md"]
    keys: list[str] = []
    for r in res.records:
        keys += [k for k in r if k not in keys]
    with paths[0].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(res.records)
    body = []
    for caption, table in res.tables:
        if caption:
            body += [caption, ""]
        body += [table.markdown(), ""]
    body += [f"- {n}" for n in res.notes]
    md = [f"# {res.title}", ""] + [f"- {h}" for h in header] + [""]
    md += ["## Setup", ""] + [f"- {s}" for s in res.setup] + ["", "## Results", ""] + body
    if res.figure is not None:
        png = out / f"{res.name}.png"
        res.figure.savefig(png, dpi=110)
        paths.append(png)
        md += ["", f"![{res.name}]({png.name})"]
    paths[1].write_text("\n".join(md) + "\n")
    print(f"\n## {res.title}\n")
    print("\n".join(body))
    print(f"(written: {', '.join(str(p) for p in paths)})")
    return paths


def new_figure(ncols: int, width: float = 5.5, height: float = 4.2) -> tuple[Any, list[Any]]:
    """A matplotlib figure on the Agg canvas (no pyplot, no global backend state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes
