"""Writers of the report: ``metrics.csv``, the summary tables, ``report.md`` and ``index.html``.

The page is built once as a list of blocks (:class:`Heading`, :class:`Para`,
:class:`Table`, :class:`Image`, :class:`Pre`, :class:`Bullets`) and written twice, as
Markdown and as a self-contained HTML page (inline style, figures as PNG files beside
it, relative links), so that both always hold the same content. Inline text may use
``code`` in backticks, ``**bold**`` and ``[links](href)``.

Table cells carry the metric they show (:class:`Cell` ``key`` and raw ``value``); the
HTML writes them as ``data-key`` / ``data-value`` attributes, which the tests compare
with ``metrics.csv``.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contopt.report.runs import MAIN_KEYS, RunRecord

# ---------------------------------------------------------------------- ranking columns


@dataclass(frozen=True)
class Column:
    """A ranked column of the summary tables: the metric, its header, its display scale."""

    key: str
    header: str
    criterion: str
    scale: float = 1.0  # displayed = value * scale
    integer: bool = False


#: The columns of each scenario's table of numbers (what the claims are tested on; the
#: compute times are apart, in :data:`TIMING_COLUMNS`: they are the machine's, not the law's).
COLUMNS = (
    Column("max_command_jump", "max command jump", "smoothness"),
    # the part of a step's change no smooth command makes (sim.metrics.command_discontinuity)
    Column("max_command_discontinuity_outside_events", "max command discontinuity", "smoothness"),
    Column("activation_switches", "activation switches", "smoothness", integer=True),
    Column("max_limit_violation", "max limit violation [rad]", "safety"),
    Column("min_limit_distance", "closest to a limit [range]", "use of the domain"),
    Column("final_task_error", "final task error", "task"),
)
#: Compute times, measured on this machine (the Compute time section).
TIMING_COLUMNS = (
    Column("step_time_median_s", "median step time [ms]", "compute", scale=1e3),
    Column("step_time_p99_s", "99th percentile step time [ms]", "compute", scale=1e3),
    Column("realtime_factor", "real-time factor", "compute"),
)


def fmt(x: Any, integer: bool = False) -> str:
    """A number as shown in the tables: 3 significant digits, ``-`` for none."""
    if x is None or x == "":
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int) or integer:
        return str(int(x))
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        if x == 0:
            return "0"
        return f"{x:.3g}"
    return str(x)


def status_of(m: dict[str, Any]) -> str:
    """``""`` for a complete run, else ``error: reason`` (the run could not be made),
    ``failed: reason`` (its law failed during it) or ``diverged at t = ...``."""
    if m.get("run_error"):
        return f"error: {m['run_error']}"
    if m.get("failed"):
        return f"failed: {m['failed']}"
    if m.get("diverged"):
        t = m.get("diverged_time")
        when = f" at t = {t:.3g} s" if isinstance(t, int | float) else ""
        return f"diverged{when}: {m.get('diverged_cause') or ''}".rstrip(": ")
    return ""


#: What each ``failure_cause`` means, on the page.
FAILURE_CAUSES = {
    "backend": "the backend's own failure: replayed alone on it, it fails with contopt's "
    "settings and with its own defaults",
    "contopt settings": "contopt's settings: replayed alone, the backend fails with them "
    "and solves the QP with its own defaults",
    "contopt": "contopt's: replayed alone with contopt's settings, the backend solves the QP",
}


def failure_note(m: dict[str, Any], folder: Path | None) -> str:
    """Why a failed run failed (``failure_cause``, :mod:`contopt.solvers.replay`): the
    cause, both replays' statuses and the command that replays the saved QP; ``""``
    when the run did not fail or carries no cause."""
    cause = m.get("failure_cause")
    if not m.get("failed") or not cause:
        return ""
    out = f"cause **{cause}**: {FAILURE_CAUSES.get(cause, cause)}"
    if m.get("failure_replay"):
        out += f" (contopt's settings: {m['failure_replay']}"
        out += f"; its own defaults: {m.get('failure_defaults')})"
    if folder is not None and (folder / "failed_qp.npz").is_file():
        out += f"; replay: `python -m contopt.solvers.replay {folder.parent.name}/"
        out += f"{folder.name}/failed_qp.npz` (add `--defaults` for the backend's own)"
    return out


def _value(m: dict[str, Any], key: str) -> float | None:
    v = m.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


# ---------------------------------------------------------------------- blocks
@dataclass
class Cell:
    """A table cell: its text, and for a metric the key and raw value it shows."""

    text: str
    bold: bool = False
    key: str | None = None
    value: Any = None


@dataclass
class Heading:
    """A section heading (``level`` 1-3), with an optional anchor id."""

    level: int
    text: str
    anchor: str | None = None


@dataclass
class Para:
    """A paragraph of inline text."""

    text: str


@dataclass
class Bullets:
    """A bulleted list of inline texts."""

    items: list[str]


@dataclass
class Table:
    """A table of :class:`Cell` rows; ``attrs`` become HTML attributes of ``<table>``."""

    headers: list[str]
    rows: list[list[Cell]]
    caption: str = ""
    attrs: dict[str, str] = field(default_factory=dict)


@dataclass
class Image:
    """A figure, linked relatively to the report folder."""

    src: str  # relative to the report folder
    alt: str
    width: int | None = None


@dataclass
class Pre:
    """Preformatted text (counterexamples)."""

    text: str
    summary: str | None = None  # HTML: a collapsed <details> with this summary


Block = Heading | Para | Bullets | Table | Image | Pre


def anchor(text: str) -> str:
    """A stable anchor id for a heading text."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def summary_table(
    records: Sequence[RunRecord], unit: str, scenario: str = "", level: str = ""
) -> Table:
    """One scenario at one level: every solver's numbers (no ranking: the claims table
    says what they mean), in the order of the solvers, with the run's status."""
    headers = ["solver"]
    for col in COLUMNS:
        h = col.header
        if col.key.startswith("max_command_") and unit:
            h = f"{h} [{unit}]"
        headers.append(f"{h} ({col.criterion})")
    obstacles = any(_value(r.metrics, "min_obstacle_distance") is not None for r in records)
    if obstacles:
        headers.append("min obstacle distance [m] (margin)")
    headers.append("status")
    rows = []
    for r in records:
        m = r.metrics
        row = [Cell(r.spec.solver, key="solver", value=r.spec.solver)]
        for col in COLUMNS:
            v = _value(m, col.key)
            text = fmt(None if v is None else v * col.scale, col.integer)
            row.append(Cell(text, key=col.key, value=m.get(col.key)))
        if obstacles:
            d, margin = _value(m, "min_obstacle_distance"), _value(m, "obstacle_margin")
            text = fmt(d) + (f" ({fmt(margin)})" if margin is not None and d is not None else "")
            row.append(
                Cell(text, key="min_obstacle_distance", value=m.get("min_obstacle_distance"))
            )
        row.append(Cell(_short(status_of(m), 90)))
        rows.append(row)
    attrs = {"class": "summary", "data-scenario": scenario, "data-level": level}
    return Table(headers, rows, attrs=attrs)


def timing_table(records: Sequence[RunRecord], solvers: Sequence[str], level: str) -> Table:
    """Compute time of the runs at one control level, per solver: the median over its
    runs of each run's median (and 99th percentile) step time, and the real-time factor.
    Measured on this machine: compare within one report, not across machines."""
    rows = []
    for s in solvers:
        mine = [r for r in records if r.spec.solver == s and r.spec.level == level]
        row = [Cell(s), Cell(str(sum(bool(_value(r.metrics, "steps")) for r in mine)))]
        for col in TIMING_COLUMNS:
            vals = [v for r in mine if (v := _value(r.metrics, col.key)) is not None]
            row.append(Cell(fmt(_median(vals) * col.scale) if vals else "-"))
        rows.append(row)
    headers = ["solver", "runs"] + [c.header for c in TIMING_COLUMNS]
    return Table(headers, rows, attrs={"class": "timing", "data-level": level})


def _median(x: list[float]) -> float:
    s = sorted(x)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def _short(s: str, n: int) -> str:
    return s if len(s) <= n else s[: n - 1] + "…"


# ---------------------------------------------------------------------- metrics.csv
def csv_columns(records: Iterable[RunRecord]) -> list[str]:
    """``scenario, level, solver``, the contract's keys, every other metric, then ours."""
    cols = ["scenario", "level", "solver"]
    cols += [k for k in MAIN_KEYS if k not in cols]
    try:
        from contopt.sim.metrics import METRIC_KEYS

        extra = list(METRIC_KEYS)
    except ImportError:  # pragma: no cover
        extra = []
    for r in records:
        extra += list(r.metrics)
    cols += [k for k in dict.fromkeys(extra) if k not in cols]
    return cols + ["cached", "run_folder"]


def csv_value(v: Any) -> str:
    """A metric as written to ``metrics.csv`` (lists and dicts as JSON, None empty)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list | dict | tuple):
        return json.dumps(v, default=str)
    return str(v)


def write_csv(records: Sequence[RunRecord], path: Path, base: Path) -> Path:
    """One row per scenario, level and solver, with every metric."""
    cols = csv_columns(records)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in records:
            m = {
                **r.metrics,
                "scenario": r.spec.scenario,
                "level": r.spec.level,
                "solver": r.spec.solver,
            }
            m["cached"] = r.cached
            m["run_folder"] = "" if r.folder is None else os.path.relpath(r.folder, base)
            w.writerow([csv_value(m.get(c)) for c in cols])
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------- Markdown
def _md_inline(s: str) -> str:
    """Inline text is written in Markdown's own syntax already."""
    return s


def _md_cell(c: Cell) -> str:
    t = c.text.replace("|", "\\|").replace("\n", " ")
    return f"**{t}**" if c.bold and t else t


def to_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out += [f"{'#' * b.level} {b.text}", ""]
        elif isinstance(b, Para):
            out += [_md_inline(b.text), ""]
        elif isinstance(b, Bullets):
            out += [f"- {_md_inline(i)}" for i in b.items] + [""]
        elif isinstance(b, Table):
            if b.caption:
                out += [f"*{b.caption}*", ""]
            out.append("| " + " | ".join(h.replace("|", "\\|") for h in b.headers) + " |")
            out.append("|" + "---|" * len(b.headers))
            for row in b.rows:
                out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
            out.append("")
        elif isinstance(b, Image):
            out += [f"![{b.alt}]({b.src})", ""]
        elif isinstance(b, Pre):
            if b.summary:
                out += [f"*{b.summary}*", ""]
            out += ["```", b.text.rstrip(), "```", ""]
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------------- HTML
_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:1.5em auto;
max-width:1180px;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.6em}h2{font-size:1.3em;border-bottom:1px solid #ddd;padding-bottom:.2em;
margin-top:1.8em}h3{font-size:1.1em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:.85em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f2f2f2}
td.num{text-align:right;font-variant-numeric:tabular-nums}
td.bold{font-weight:bold;background:#eef7ee}
img{max-width:100%;height:auto;border:1px solid #eee;margin:.3em 0}
pre{background:#f7f7f7;padding:.6em;overflow-x:auto;font-size:.8em}
code{background:#f3f3f3;padding:0 .2em}
.caption{font-style:italic;color:#555}
"""

#: A cell that holds a number alone (right-aligned; prose is left-aligned).
_NUMBER = re.compile(
    r"^\s*(?:[-+]?(?:\d[\d,]*\.?\d*|\.\d+)(?:e[-+]?\d+)?%?|-|[-+]?inf|nan)\s*$", re.I
)
_LINK = re.compile(r"\[([^\]]+)\]\(([^)]+)\)")
_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def _html_inline(s: str) -> str:
    codes: list[str] = []

    def keep(m: re.Match[str]) -> str:
        codes.append(f"<code>{html.escape(m.group(1))}</code>")
        return f"\x00{len(codes) - 1}\x00"

    s = _CODE.sub(keep, s)
    s = html.escape(s, quote=False)
    s = _LINK.sub(lambda m: f'<a href="{html.escape(m.group(2))}">{m.group(1)}</a>', s)
    s = _BOLD.sub(r"<strong>\1</strong>", s)
    return re.sub("\x00(\\d+)\x00", lambda m: codes[int(m.group(1))], s)


def _attrs(d: dict[str, str]) -> str:
    return "".join(f' {k}="{html.escape(v)}"' for k, v in d.items())


def to_html(blocks: Sequence[Block], title: str) -> str:
    """The blocks as one self-contained HTML page (images referenced relatively)."""
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
    ]
    for b in blocks:
        if isinstance(b, Heading):
            aid = f' id="{b.anchor}"' if b.anchor else ""
            out.append(f"<h{b.level}{aid}>{_html_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_html_inline(b.text)}</p>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{_html_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Table):
            if b.caption:
                out.append(f'<p class="caption">{_html_inline(b.caption)}</p>')
            out.append(f"<table{_attrs(b.attrs)}><thead><tr>")
            out.append("".join(f"<th>{html.escape(h)}</th>" for h in b.headers))
            out.append("</tr></thead><tbody>")
            for row in b.rows:
                cells = []
                for c in row:
                    a: dict[str, str] = {}
                    if c.bold:
                        a["class"] = "bold"
                    if c.key is not None:
                        a["data-key"] = c.key
                        a["data-value"] = csv_value(c.value)
                    if _NUMBER.match(c.text):
                        a["class"] = f"{a['class']} num" if "class" in a else "num"
                    text = _html_inline(c.text)
                    cells.append(f"<td{_attrs(a)}>{'<b>' + text + '</b>' if c.bold else text}</td>")
                out.append("<tr>" + "".join(cells) + "</tr>")
            out.append("</tbody></table>")
        elif isinstance(b, Image):
            w = f' width="{b.width}"' if b.width else ""
            out.append(
                f'<p><a href="{html.escape(b.src)}"><img src="{html.escape(b.src)}" '
                f'alt="{html.escape(b.alt)}"{w} loading="eager"></a></p>'
            )
        elif isinstance(b, Pre):
            pre = f"<pre>{html.escape(b.text)}</pre>"
            if b.summary:
                pre = f"<details><summary>{_html_inline(b.summary)}</summary>{pre}</details>"
            out.append(pre)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path
