"""The sweep's page: ``DIR/index.html`` and ``DIR/report.md``, in the main report's style.

Built from the blocks of :mod:`contopt.report.write` (written as HTML and Markdown with
the same content) and :func:`contopt.report.figures.solver_colours`. Sections:

* the runs that could not be made, at the top, each with its ``contopt run`` command;
* what was drawn;
* where the rows come from (code revision, fingerprint, package versions: every
  provenance of the rows, marked when there is more than one);
* the paper's claims as rates over the samples, with Wilson score intervals
  (:mod:`contopt.sweep.stats`), in a table and a figure (``figures/claims.png``) and
  written as ``DIR/rates.csv`` and ``DIR/rates.json`` (:func:`rate_records`, the same
  numbers as the table): every claim of :data:`contopt.report.claims.CLAIMS`
  written for the base scenario at the sample's level, measured on the worker from the
  run's trace (the claims that need it too) with the report's rules (a run that
  stopped tests only the claims about smoothness; a divergence counts as "jerky");
* per solver, the distributions of the smoothness metrics, the violations, the task
  error (quantiles, a box plot) and the divergence and failure rates;
* paired differences between the continuous law and each other law, sample by sample;
* every run that did not end ``ok``, with its parameters and its command;
* the Scale section (:mod:`contopt.sweep.scale`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contopt.report.write import (
    Bullets,
    Cell,
    Heading,
    Image,
    Para,
    Table,
    fmt,
    to_html,
    to_markdown,
    write_atomic,
)
from contopt.sweep import provenance, scale, stats
from contopt.sweep.plan import RunTask
from contopt.sweep.spec import SweepSpec

#: The metrics whose distributions the page shows: (key, header, what it tells).
METRICS = (
    ("max_command_jump_outside_events", "max command jump outside events", "smoothness"),
    (
        "max_command_discontinuity_outside_events",
        "max command discontinuity outside events",
        "smoothness",
    ),
    ("command_total_variation", "command total variation", "smoothness"),
    ("activation_switches", "activation switches", "smoothness"),
    ("max_limit_violation", "max limit violation [rad]", "violations"),
    ("min_limit_distance", "closest to a limit [range]", "use of the domain"),
    ("final_task_error", "final task error", "task"),
)
#: The metrics compared sample by sample between laws.
PAIRED = (
    "max_command_jump_outside_events",
    "activation_switches",
    "max_limit_violation",
    "final_task_error",
)
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _ran(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of runs that were made (a law that diverged or failed included)."""
    return [r for r in rows if r.get("status") in ("ok", "diverged", "failed")]


def drawn_table(spec: SweepSpec) -> Table:
    rows = []
    for d in spec.draws:
        args = ", ".join(f"{k} = {_show(v)}" for k, v in d.args.items())
        rows.append([Cell(f"`{d.field}`"), Cell(d.name), Cell(d.kind), Cell(args)])
    return Table(["field", "parameter", "distribution", "arguments"], rows)


def _show(v: Any) -> str:
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return fmt(v) if isinstance(v, float) else str(v)


#: The columns of ``rates.csv`` (and of each record of ``rates.json``).
RATE_COLUMNS = (
    "kind", "key", "cell", "solver", "k", "n", "untested", "rate", "low", "high",
    "interval", "level",
)  # fmt: skip
#: Statuses whose shares per solver the page shows (and ``rates.csv`` holds).
STATUS_RATES = ("diverged", "failed", "error", "lost")


def _record(kind: str, key: str, cell: str, solver: str, e: stats.Estimate) -> dict[str, Any]:
    def num(x: float) -> float | None:
        return None if math.isnan(x) else x

    return {
        "kind": kind, "key": key, "cell": cell, "solver": solver, "k": e.k, "n": e.n,
        "untested": None, "rate": num(e.value), "low": num(e.low), "high": num(e.high),
        "interval": "wilson", "level": stats.LEVEL,
    }  # fmt: skip


def claim_order(rows: Sequence[dict[str, Any]]) -> list[Any]:
    """The claims (:data:`contopt.report.claims.CLAIMS`) that ``rows`` test, in order."""
    from contopt.report.claims import CLAIMS

    keys = {k.split(".")[1] for r in rows for k in r if k.startswith("claim.")}
    return [c for c in CLAIMS if c.key in keys]


def claim_records(
    rows: Sequence[dict[str, Any]], solvers: Sequence[str], cell: str = "all"
) -> list[dict[str, Any]]:
    """Per claim and solver: the samples where it holds (``k``) of those that test it
    (``n``), the untested ones, the rate and its Wilson score interval."""
    out = []
    for c in claim_order(rows):
        col = f"claim.{c.key}.holds"
        for s in solvers:
            mine = [r for r in rows if r.get("solver") == s]
            flags = [bool(r[col]) for r in mine if r.get(col) is not None]
            rec = _record("claim", c.key, cell, s, stats.rate(np.array(flags, dtype=bool)))
            rec["untested"] = len(mine) - len(flags)
            out.append(rec)
    return out


def status_records(
    rows: Sequence[dict[str, Any]], solvers: Sequence[str], cell: str = "all"
) -> list[dict[str, Any]]:
    """Per solver and status of :data:`STATUS_RATES`: its share of the solver's runs."""
    out = []
    for s in solvers:
        mine = [r for r in rows if r.get("solver") == s]
        for status in STATUS_RATES:
            flags = np.array([r.get("status") == status for r in mine], dtype=bool)
            out.append(_record("status", status, cell, s, stats.rate(flags)))
    return out


def rate_records(
    rows: Sequence[dict[str, Any]], spec: SweepSpec, ran: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Every rate of the page: the claims over the runs made (``ran``), pooled and per
    cell of the grid when there are several, and the statuses over every row."""
    solvers = list(spec.solvers)
    out = claim_records(ran, solvers)
    cells = spec.cells()
    if len(cells) > 1:
        for c in range(len(cells)):
            out += claim_records([r for r in ran if r.get("cell") == c], solvers, str(c))
    return out + status_records(rows, solvers)


def _estimate(rec: dict[str, Any]) -> stats.Estimate:
    nan = float("nan")
    return stats.Estimate(
        nan if rec["rate"] is None else rec["rate"],
        nan if rec["low"] is None else rec["low"],
        nan if rec["high"] is None else rec["high"],
        rec["n"],
        rec["k"],
    )


def claims_table(records: Sequence[dict[str, Any]], solvers: Sequence[str], scale_: float) -> Table:
    """The claims' rates of ``records`` (:func:`claim_records`, one cell of the grid)."""
    from contopt.report.claims import CLAIMS

    by = {(r["key"], r["solver"]): r for r in records if r["kind"] == "claim"}
    out = []
    for c in [c for c in CLAIMS if any(k == c.key for k, _ in by)]:
        col = f"claim.{c.key}.holds"
        paper = ", ".join(f"{law}: {'yes' if v else 'no'}" for law, v in c.paper.items())
        cells = [
            Cell(f"{c.text} ({c.figure}, `{c.key}`)"),
            Cell(f"{c.metric} {c.condition(scale_)}"),
            Cell(paper),
        ]
        for s in solvers:
            rec = by[(c.key, s)]
            e = _estimate(rec)
            untested = rec["untested"]
            text = e.percent() + (f" ({untested} untested)" if untested else "")
            cells.append(Cell(text, key=col, value=e.value if e.n else None))
        out.append(cells)
    return Table(
        ["claim (figure, key)", "metric and threshold", "paper", *solvers],
        out,
        caption="share of the samples where the claim holds, 95 % Wilson score interval, count",
        attrs={"class": "claims"},
    )


def write_rates(
    folder: Path, spec: SweepSpec, rows: Sequence[dict[str, Any]], records: list[dict[str, Any]]
) -> tuple[Path, Path]:
    """``folder/rates.csv`` and ``folder/rates.json``: ``records`` (:func:`rate_records`)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=RATE_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow({k: "" if r[k] is None else r[k] for k in RATE_COLUMNS})
    doc = {
        "sweep": spec.name,
        "seed": spec.seed,
        "level": stats.LEVEL,
        "interval": "Wilson score interval of k successes in n (contopt.sweep.stats.wilson)",
        "provenance": provenance.of_rows(rows),
        "rates": records,
    }
    return (
        write_atomic(folder / "rates.csv", buf.getvalue()),
        write_atomic(folder / "rates.json", json.dumps(doc, indent=1) + "\n"),
    )


def claims_figure(
    records: Sequence[dict[str, Any]], solvers: Sequence[str], path: Path
) -> Path | None:
    """The claims' rates of ``records`` per law, each with its Wilson interval: one row
    per claim, one marker and bar per law."""
    import matplotlib.pyplot as plt

    from contopt.report.figures import FONT, solver_colours

    recs = [r for r in records if r["kind"] == "claim" and r["n"]]
    keys = list(dict.fromkeys(r["key"] for r in records if r["kind"] == "claim"))
    if not recs:
        return None
    colours = solver_colours(solvers)
    fig, ax = plt.subplots(figsize=(7.0, 1.0 + 0.42 * len(keys) * max(1, len(solvers)) / 2))
    step = 0.8 / max(len(solvers), 1)
    for j, s in enumerate(solvers):
        mine = [r for r in recs if r["solver"] == s]
        if not mine:
            continue
        y = [keys.index(r["key"]) - 0.4 + step * (j + 0.5) for r in mine]
        x = [100 * r["rate"] for r in mine]
        err = [
            [100 * (r["rate"] - r["low"]) for r in mine],
            [100 * (r["high"] - r["rate"]) for r in mine],
        ]
        ax.errorbar(
            x, y, xerr=err, fmt="o", ms=3.5, capsize=2, lw=1, color=colours.get(s, "0.4"), label=s
        )
    ax.set_yticks(range(len(keys)), keys, fontsize=FONT - 1)
    ax.invert_yaxis()
    ax.set_xlim(-3, 103)
    ax.set_xlabel("samples where the claim holds [%] (95 % Wilson score interval)", fontsize=FONT)
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(
        fontsize=FONT - 1,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.12 - 0.6 / len(keys)),
        ncol=len(solvers),
        frameon=False,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=300, bbox_inches="tight")
    plt.close(fig)
    return path


def provenance_blocks(rows: Sequence[dict[str, Any]]) -> list[Any]:
    """Where the rows come from; more than one provenance is marked with its rows."""
    kinds = provenance.of_rows(rows)
    if not kinds:
        return []

    def one(p: dict[str, Any]) -> str:
        if p["code_fingerprint"] is None:
            return "no provenance recorded (rows written before contopt recorded it)"
        try:
            pk = ", ".join(f"{k} {v}" for k, v in json.loads(p["package_versions"]).items())
        except (TypeError, ValueError):
            pk = "unknown"
        return f"revision `{p['code_revision']}`, code `{p['code_fingerprint']}`; {pk}"

    if len(kinds) == 1 and kinds[0]["code_fingerprint"] is None:
        return [
            Para(
                "The rows record no provenance (written before contopt recorded it): "
                "nothing says which code made them, and a sweep refuses to add rows here."
            )
        ]
    if len(kinds) == 1:
        return [Para(f"Every row was made by {one(kinds[0])}.")]
    count = [
        sum(1 for r in rows if all(r.get(c) == p[c] for c in provenance.COLUMNS)) for p in kinds
    ]
    same = len({(p["code_fingerprint"], p["package_versions"]) for p in kinds}) == 1
    return [
        Heading(2, "Rows from more than one revision", "provenance"),
        Para(
            "The rows pooled below were made by "
            + ("the same code under different revisions" if same else "**different code**")
            + " (a sweep refuses to resume across code; these rows were put together "
            "otherwise, e.g. by workers of another installation):"
        ),
        Bullets([f"{n} rows: {one(p)}" for p, n in zip(kinds, count, strict=True)]),
    ]


def distribution_table(rows: Sequence[dict[str, Any]], solvers: Sequence[str]) -> list[Any]:
    blocks: list[Any] = []
    for key, header, what in METRICS:
        out = []
        for s in solvers:
            x = np.array(
                [v for r in rows if r.get("solver") == s and (v := _num(r.get(key))) is not None]
            )
            if x.size == 0:
                out.append([Cell(s), Cell("0")] + [Cell("-")] * (len(QUANTILES) + 2))
                continue
            q = np.quantile(x, QUANTILES)
            m = stats.mean(x)
            out.append(
                [Cell(s), Cell(str(x.size)), Cell(f"{fmt(m.value)} ({fmt(m.low)}-{fmt(m.high)})")]
                + [
                    Cell(fmt(float(v)), key=f"{key}.q{int(100 * p)}", value=float(v))
                    for p, v in zip(QUANTILES, q, strict=True)
                ]
                + [Cell(fmt(float(x.max())))]
            )
        blocks.append(Heading(3, f"{header} ({what})"))
        blocks.append(
            Table(
                [
                    "solver",
                    "runs",
                    "mean (95 % CI)",
                    *[f"p{int(100 * p)}" for p in QUANTILES],
                    "max",
                ],
                out,
                attrs={"class": "distribution", "data-metric": key},
            )
        )
    return blocks


def status_table(records: Sequence[dict[str, Any]], solvers: Sequence[str]) -> Table:
    by = {(r["key"], r["solver"]): r for r in records if r["kind"] == "status"}
    out = []
    for s in solvers:
        cells = [Cell(s), Cell(str(by[(STATUS_RATES[0], s)]["n"]))]
        for status in STATUS_RATES:
            e = _estimate(by[(status, s)])
            cells.append(Cell(e.percent(), key=f"rate.{status}", value=e.value if e.n else None))
        out.append(cells)
    return Table(
        ["solver", "runs", "diverged", "law failed", "error (not made)", "lost (worker died)"],
        out,
        caption="share of the runs, 95 % Wilson score interval, count",
    )


def paired_table(rows: Sequence[dict[str, Any]], solvers: Sequence[str], ref: str) -> Table | None:
    if ref not in solvers or len(solvers) < 2:
        return None
    by: dict[tuple[str, str], dict[str, Any]] = {
        (r["sample_id"], r["solver"]): r for r in _ran(rows)
    }
    samples = sorted({k[0] for k in by})
    out = []
    for key in PAIRED:
        for other in solvers:
            if other == ref:
                continue
            d = []
            for sid in samples:
                a, b = by.get((sid, ref)), by.get((sid, other))
                if a is None or b is None:
                    continue
                x, y = _num(a.get(key)), _num(b.get(key))
                if x is not None and y is not None:
                    d.append(x - y)
            arr = np.array(d)
            if arr.size == 0:
                continue
            m, med = stats.mean(arr), stats.median(arr)
            less = stats.rate((arr < 0).astype(float))
            out.append(
                [
                    Cell(f"`{key}`"),
                    Cell(f"{ref} - {other}"),
                    Cell(str(arr.size)),
                    Cell(
                        f"{fmt(m.value)} ({fmt(m.low)} to {fmt(m.high)})",
                        key=f"paired.{key}",
                        value=m.value,
                    ),
                    Cell(f"{fmt(med.value)} ({fmt(med.low)} to {fmt(med.high)})"),
                    Cell(less.percent()),
                ]
            )
    return Table(
        [
            "metric",
            "difference",
            "pairs",
            "mean (95 % CI)",
            "median (95 % CI)",
            f"samples where {ref} is lower",
        ],
        out,
        attrs={"class": "paired"},
    )


def failures_table(
    rows: Sequence[dict[str, Any]], tasks: dict[str, RunTask], folder: Path
) -> Table | None:
    bad = [r for r in rows if r.get("status") != "ok"]
    if not bad:
        return None
    order = {"error": 0, "lost": 1, "failed": 2, "diverged": 3}
    bad.sort(key=lambda r: (order.get(r["status"], 9), r["solver"], r["cell"], r["sample"]))
    out = []
    for r in bad:
        t = tasks[r["run_id"]]
        params = ", ".join(f"{k} = {_show(v)}" for k, v in t.sample.values.items())
        out.append(
            [
                Cell(r["status"]),
                Cell(r["solver"]),
                Cell(t.sample.number),
                Cell(params),
                Cell(str(r.get("cause") or "")[:160]),
                Cell(f"`{t.command(str(folder))}`"),
            ]
        )
    return Table(
        ["status", "solver", "sample", "parameters drawn", "cause", "run it alone"],
        out,
        attrs={"class": "failures"},
    )


def box_figure(rows: Sequence[dict[str, Any]], solvers: Sequence[str], path: Path) -> Path | None:
    """One panel per metric of :data:`METRICS`: a box per solver (quartiles, whiskers at
    the 5th and 95th percentiles, the other runs as points), log scale where positive."""
    import matplotlib.pyplot as plt

    from contopt.report.figures import FONT, solver_colours

    colours = solver_colours(solvers)
    cols = (len(METRICS) + 1) // 2
    fig, axes = plt.subplots(2, cols, figsize=(3.7 * cols, 5.6))
    for ax in axes.flat[len(METRICS) :]:
        ax.set_axis_off()
    drawn = False
    for ax, (key, header, _) in zip(axes.flat, METRICS, strict=False):
        data, names = [], []
        for s in solvers:
            x = [v for r in _ran(rows) if r["solver"] == s and (v := _num(r.get(key))) is not None]
            if x:
                data.append(np.array(x))
                names.append(s)
        ax.set_title(header, fontsize=FONT)
        if not data:
            ax.set_axis_off()
            continue
        drawn = True
        bp = ax.boxplot(
            data, whis=(5, 95), patch_artist=True, widths=0.6, flierprops={"markersize": 2}
        )
        for patch, s in zip(bp["boxes"], names, strict=True):
            patch.set_facecolor(colours.get(s, "0.7"))
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=FONT - 1, rotation=20)
        positive = all(float(d.min()) > 0 for d in data)
        if positive and max(float(d.max()) for d in data) > 20 * min(float(d.min()) for d in data):
            ax.set_yscale("log")
        ax.grid(True, axis="y", alpha=0.3)
    if not drawn:
        plt.close(fig)
        return None
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


def scale_blocks(
    rows: Sequence[dict[str, Any]], sessions: Sequence[dict[str, Any]], folder: Path
) -> list[Any]:
    blocks: list[Any] = [Heading(2, "Scale", "scale")]
    lines = scale.session_lines(sessions)
    blocks.append(Bullets(lines) if lines else Para("No session recorded."))
    c = scale.run_cost(rows, sessions)
    proj = scale.projection(rows, sessions)
    if c is None or proj is None:
        return blocks
    o = scale.overhead(sessions)
    e = scale.efficiency(sessions)
    n = len(rows)
    size = scale.dataset_bytes(folder)
    text = (
        f"A run of this sweep takes {c:.2f} s on its worker (the fastest session's mean); "
        f"that session kept its workers busy {'-' if e is None else f'{100 * e:.0f} %'} of "
        "its wall time"
        + (f"; the scheduler costs {1e3 * o:.2f} ms per task" if o else "")
        + f"; the dataset holds {size / max(n, 1) / 1024:.1f} kB per row. "
        f"Projected wall time of {scale.PROJECTED_RUNS} such runs (measured on this machine, "
        "extrapolated on paper to more worker threads; see `contopt.sweep.scale`):"
    )
    blocks.append(Para(text))
    blocks.append(
        Table(
            ["worker threads", f"{scale.PROJECTED_RUNS} runs"],
            [[Cell(str(w)), Cell(scale.duration(t))] for w, t in proj],
        )
    )
    return blocks


def write_page(
    spec: SweepSpec,
    tasks: Sequence[RunTask],
    rows: Sequence[dict[str, Any]],
    sessions: Sequence[dict[str, Any]],
    folder: Path,
) -> Path:
    """Write ``folder/index.html`` and ``folder/report.md``; return the HTML's path."""
    by_id = {t.run_id: t for t in tasks}
    solvers = list(spec.solvers)
    ran = _ran(rows)
    n_samples = len({t.sample.sample_id for t in tasks})
    blocks: list[Any] = [
        Heading(
            1, f"Sweep {spec.name}: {spec.base.name}, {n_samples} samples x {len(solvers)} solvers"
        ),
        Para(
            f"Base scenario `{spec.base.name}` time-scaled by {spec.duration_scale:g}"
            + (f", {spec.duration:g} s simulated" if spec.duration else "")
            + f"; seed {spec.seed}; {len(rows)} of {len(tasks)} runs recorded "
            f"({len(ran)} made). Every sample runs with every solver on the same draw. "
            f"Sweep file `{spec.source}`; the rows are in `results/` (Parquet)."
        ),
    ]
    unmade = [r for r in rows if r.get("status") in ("error", "lost")]
    if unmade or len(rows) < len(tasks):
        items = [f"{len(tasks) - len(rows)} runs have no row yet (run the command again)"]
        items = items if len(rows) < len(tasks) else []
        items += [
            f"{r['status']}: `{by_id[r['run_id']].command(str(folder))}` ({r.get('cause')})"
            for r in unmade
        ]
        blocks += [Heading(2, "Runs not made", "not-made"), Bullets(items)]
    blocks += provenance_blocks(rows)
    if spec.draws:
        blocks += [Heading(2, "Drawn", "drawn"), drawn_table(spec)]
    records = rate_records(rows, spec, ran)
    write_rates(folder, spec, rows, records)
    pooled = [r for r in records if r["kind"] == "claim" and r["cell"] == "all"]
    blocks += [
        Heading(2, "The paper's claims, over the samples", "claims"),
        Para(
            "Each claim of the main report written for this scenario and level, tested on "
            "every run (thresholds on command jumps divided by the time scale), as a rate "
            "k/n with its 95 % Wilson score interval, which is not of zero width at 0/n "
            "nor at n/n (at 0/n its upper bound is 3.84/(n + 3.84), near the rule of "
            "three's 3/n). The claims that need the trace are measured on the worker, "
            "which has it. Untested: a run that stopped (diverged, failed) tests only the "
            "claims about smoothness. Every rate of this page is in "
            "[rates.csv](rates.csv) and [rates.json](rates.json)."
        ),
        claims_table(pooled, solvers, spec.duration_scale),
    ]
    if claims_figure(pooled, solvers, folder / "figures" / "claims.png") is not None:
        blocks.append(Image("figures/claims.png", "the claims' rates per law, with intervals"))
    cells = spec.cells()
    if len(cells) > 1:  # the grid's cells apart, then (above) pooled
        for c, cell in enumerate(cells):
            mine = [r for r in records if r["kind"] == "claim" and r["cell"] == str(c)]
            where = ", ".join(f"{k} = {_show(v)}" for k, v in cell.items())
            blocks += [
                Heading(3, f"Cell {c}: {where}"),
                claims_table(mine, solvers, spec.duration_scale),
            ]
        blocks.append(Para("The first table pools the cells of the grid; the others are per cell."))
    blocks += [
        Heading(2, "Distributions per solver", "distributions"),
        status_table(records, solvers),
    ]
    fig = box_figure(rows, solvers, folder / "figures" / "distributions.png")
    if fig is not None:
        blocks.append(Image("figures/distributions.png", "distributions of the metrics"))
    blocks += distribution_table(ran, solvers)
    paired = paired_table(rows, solvers, "continuous" if "continuous" in solvers else solvers[0])
    if paired is not None:
        blocks += [
            Heading(2, "Paired differences", "paired"),
            Para(
                "Per sample, the first law's value minus the other's on the same draw (runs "
                "that were made, a divergence included); mean and median with 95 % "
                "bootstrap intervals over the samples."
            ),
            paired,
        ]
    failures = failures_table(rows, by_id, folder)
    if failures is not None:
        blocks += [
            Heading(2, "Runs that did not end ok", "failures"),
            Para(
                "Each with the parameters drawn and the command that runs it alone (its "
                "scenario file is in `samples/`)."
            ),
            failures,
        ]
    blocks += scale_blocks(rows, sessions, folder)
    write_atomic(folder / "report.md", to_markdown(blocks))
    return write_atomic(folder / "index.html", to_html(blocks, f"contopt sweep {spec.name}"))
