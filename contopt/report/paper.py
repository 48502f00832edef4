"""The paper's figures, one for one: Figs. 1-7 of Mansard & Khatib (ICRA 2008) from the
report's runs.

Each figure shows the quantity of the paper's panels for the runs that carry its claim,
the continuous law, the pseudo-inverse and one hierarchical QP overlaid on shared axes
(solid, dashed and dotted, with markers: readable without colour), zoomed where the
claim lives (the activation band of the joint that enters it), with the scheduled
events marked and labelled with the times and forces actually applied in the run (a
time-scaled run moves them); a run that stopped is labelled with why and when. Each
is written as a PNG at 300 dpi and a PDF (:func:`contopt.report.figures._save`), two
columns wide (6.6 in) and one column wide (3.5 in, ``-1col``), and
:data:`PAPER_FIGURES` names the claim rows (:mod:`contopt.report.claims`) that each one
illustrates.

* Fig. 1: exp1 without the joint-limit level: a joint goes beyond its limit;
* Figs. 2-3: exp1, the joint that reaches its band: the pseudo-inverse chatters at the
  band's entrance and stays there; the continuous law goes smoothly into the band;
* Fig. 4: the push (force scenario, torque level): the pushed joint moves, a joint
  enters its band, the pushed joint stops;
* Fig. 5: exp2 with the limits under the task: the limit is violated;
* Fig. 8: the PUMA 560 pushed on joint 3 (puma_force, torque level): J3 moves, the
  continuous law's activations of J6, J4 and J3 in the order they enter their bands;
* Figs. 6-7: exp2: the command of the pseudo-inverse against the continuous law's, and
  the task error, stopped at the limit then reaching the target when it comes back.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contopt.report import figures as figs
from contopt.report.claims import band_entry_in_push, base_name
from contopt.report.push import activation_of
from contopt.report.runs import RunRecord
from contopt.report.write import status_of

plt = figs.plt

#: Line style and marker per law: the figures read in black and white too.
STYLES = {
    "continuous": {"color": "black", "ls": "-", "marker": "o"},
    "pinv": {"color": "tab:red", "ls": "--", "marker": "s"},
    "hqp": {"color": "tab:blue", "ls": ":", "marker": "^"},
}


@dataclass(frozen=True)
class PaperFigure:
    """One figure of the paper: where its runs are and what it shows."""

    key: str
    paper: str
    scenario: str  # base scenario name (claims.base_name)
    level: str
    kind: str  # "joint", "joint+command", "push", "error+command"
    title: str
    claims: tuple[str, ...]
    pushed: str = "E1"  # "push": the joint the force moves
    story: tuple[str, ...] = ()  # "push": joints whose bands the continuous law's panel shows


PAPER_FIGURES: tuple[PaperFigure, ...] = (
    PaperFigure(
        "fig1",
        "Fig. 1",
        "exp1:limits_priority=none",
        "velocity",
        "joint",
        "exp1 without the joint-limit level: the task drives a joint beyond its limit",
        ("exp1-without-limits",),
    ),
    PaperFigure(
        "fig2-3",
        "Figs. 2-3",
        "exp1",
        "velocity",
        "joint+command",
        "exp1 with the limits on top: the joint that reaches its band, and its command",
        ("exp1-chatter", "exp1-jumps", "exp1-stuck", "exp1-limits"),
    ),
    PaperFigure(
        "fig4",
        "Fig. 4",
        "force",
        "torque",
        "push",
        "a push on the forearm: the pushed joint, the joint that enters its band",
        (
            "force-free",
            "force-jumps",
            "force-band",
            "force-locked",
            "force-task-kept",
            "force-band-left",
            "force-recovers",
        ),
    ),
    PaperFigure(
        "fig8",
        "Fig. 8",
        "puma_force",
        "torque",
        "push",
        "the PUMA 560 pushed on its third joint: J3, and the bands of J6, J4 and J3",
        (
            "puma-free",
            "puma-wrist",
            "puma-wrist-limit",
            "puma-takeover",
            "puma-resists",
            "puma-task-kept",
            "puma-resists-after-j6",
            "puma-recovers",
        ),
        pushed="J3",
        story=("J6", "J4", "J3"),
    ),
    PaperFigure(
        "fig5",
        "Fig. 5",
        "exp2:limits_priority=bottom",
        "velocity",
        "joint",
        "exp2 with the limits under the task: the limit is violated",
        ("exp2-bottom-violated",),
    ),
    PaperFigure(
        "fig6-7",
        "Figs. 6-7",
        "exp2",
        "velocity",
        "error+command",
        "exp2: an infeasible target from the first move, a reachable one from the second",
        (
            "exp2-jerky",
            "exp2-chatter",
            "exp2-stops",
            "exp2-closest",
            "exp2-at-limit",
            "exp2-leaves-limits",
            "exp2-returns",
        ),
    ),
    # the paper draws Figs. 3 and 7 with its torque-level law (31): the same runs at
    # torque level (the default report runs exp1 and exp2 at both levels)
    PaperFigure(
        "fig3-torque",
        "Fig. 3 (torque level)",
        "exp1",
        "torque",
        "joint+command",
        "exp1 at torque level, law (31): the joint that reaches its band, and its torque",
        (
            "exp1-chatter-torque",
            "exp1-jumps-torque",
            "exp1-stuck-torque",
            "exp1-task-torque",
            "exp1-limits-torque",
        ),
    ),
    PaperFigure(
        "fig7-torque",
        "Fig. 7 (torque level)",
        "exp2",
        "torque",
        "error+command",
        "exp2 at torque level, law (31): the task error and the torque",
        (
            "exp2-jerky-torque",
            "exp2-chatter-torque",
            "exp2-stops-torque",
            "exp2-closest-torque",
            "exp2-at-limit-torque",
            "exp2-leaves-limits-torque",
            "exp2-returns-torque",
        ),
    ),
)


def _law(solver: str) -> str | None:
    if solver in ("continuous", "pinv"):
        return solver
    return "hqp" if solver.startswith("hqp-") else None


def pick_runs(recs: Sequence[RunRecord]) -> list[tuple[str, RunRecord]]:
    """``(law, record)`` of the continuous law, pinv and the first hqp with a trace."""
    out: dict[str, RunRecord] = {}
    for r in recs:
        law = _law(r.spec.solver)
        if law is not None and law not in out and r.folder is not None:
            out[law] = r
    return [(law, out[law]) for law in ("continuous", "pinv", "hqp") if law in out]


def _style(law: str, n: int) -> dict[str, Any]:
    s = dict(STYLES[law])
    return {**s, "lw": 1.1, "ms": 4, "markevery": max(1, n // 12), "mfc": "none"}


def _events(ax: Any, meta: dict[str, Any]) -> None:
    """The scheduled events: dash-dot lines where the target moves, a shaded push."""
    ev = meta.get("events") or {}
    for mv in ev.get("move_target", []):
        ax.axvline(mv["at"], color="0.35", lw=0.9, ls="-.")
    for f in ev.get("force", []):
        ax.axvspan(f["start"], f["stop"], color="tab:purple", alpha=0.12, lw=0)


def event_text(meta: dict[str, Any]) -> str:
    """The events as applied in the run (times and forces after its time scale)."""
    ev = meta.get("events") or {}
    parts = [f"target moves at t = {mv['at']:.2f} s (dash-dot)" for mv in ev.get("move_target", [])]
    for f in ev.get("force", []):
        size = float(np.linalg.norm(f["force"]))
        parts.append(f"push of {size:.0f} N from {f['start']:.2f} to {f['stop']:.2f} s (shaded)")
    return "; ".join(parts)


def _normalised(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> np.ndarray:
    qmin = np.asarray(meta["q_min"], dtype=float)
    qmax = np.asarray(meta["q_max"], dtype=float)
    return (arrays["q"] - qmin) / (qmax - qmin)


def _band(meta: dict[str, Any]) -> float:
    buf = meta.get("buffer")
    return 0.5 * float(buf["beta"]) if buf else 0.05


Run = tuple[str, str, dict[str, np.ndarray], dict[str, Any]]  # law, solver, arrays, meta


def _critical_joint(runs: list[Run]) -> int:
    """The joint that comes closest to (or goes beyond) a limit in the first run."""
    _, _, arrays, meta = runs[0]
    qn = _normalised(arrays, meta)
    d = np.minimum(qn, 1.0 - qn)
    return int(np.nanargmin(np.nanmin(d, axis=0)))


def _joint_axes(ax: Any, runs: list[Run], j: int) -> None:
    """Normalised position of joint ``j``, zoomed on the limit it approaches."""
    meta0 = runs[0][3]
    band = _band(meta0)
    ys = []
    for law, label, arrays, meta in runs:
        y = _normalised(arrays, meta)[:, j]
        t = arrays["t"]
        ax.plot(*figs.envelope(t, y), label=label, **_style(law, t.size))
        ys.append(y)
    allv = np.concatenate(ys)
    upper = np.nanmean(allv) > 0.5
    edge = 1.0 if upper else 0.0
    inner = 1.0 - band if upper else band
    vmin, vmax = float(np.nanmin(allv)), float(np.nanmax(allv))
    if upper:  # from a band's width below the band to a little above the limit
        lo, hi = max(min(vmin, inner - band), inner - 4 * band), max(vmax, edge + 0.3 * band)
    else:
        lo, hi = min(vmin, edge - 0.3 * band), min(max(vmax, inner + band), inner + 4 * band)
    pad = 0.05 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)
    # the band and the limit in the legend, not as text over the curves (a chattering
    # law's lines fill the band)
    ax.axhspan(
        min(edge, inner),
        max(edge, inner),
        color="tab:orange",
        alpha=0.15,
        lw=0,
        label="activation band",
    )
    ax.axhline(edge, color="black", lw=1.4, label="the limit")
    name = meta0["joint_names"][j]
    ax.set_ylabel(f"{name} / range")


def _lock_marks(axs: list[Any], runs: list[Run]) -> list[str]:
    """Where the first limit row enters its band during the push, for each law (the
    event that locks the pushed joint): a dotted line in the law's colour on every
    panel; the row and the time are returned for the figure's header (text over the
    curves would be overprinted by them)."""
    notes = []
    for law, _, arrays, meta in runs:
        hit = band_entry_in_push(arrays, meta)
        if hit is None:
            continue
        row, t = hit
        color = _style(law, arrays["t"].size).get("color", "0.2")
        for ax in axs:
            ax.axvline(t, color=color, lw=0.9, ls=":")
        notes.append(f"{law}: {row} enters its band at t = {t:.2f} s (dotted)")
    return notes


_STORY_STYLES = (
    {"ls": "-", "color": "black"},
    {"ls": "--", "color": "tab:green"},
    {"ls": ":", "color": "tab:purple"},
)


def _story_axes(ax: Any, runs: list[Run], joints: tuple[str, ...]) -> Any:
    """The continuous law's activation of each joint of ``joints`` (the larger of its
    two limit rows): the order in which they enter their bands."""
    law, _, arrays, meta = next((r for r in runs if r[0] == "continuous"), runs[0])
    t = arrays["t"]
    for k, joint in enumerate(joints):
        h = activation_of((arrays, meta), joint)
        if h is None:
            continue
        style = dict(_STORY_STYLES[k % len(_STORY_STYLES)])
        ax.plot(*figs.envelope(t, h), label=f"h of {joint}", lw=1.4, **style)
    ax.set_ylabel(f"h, {law}")
    ax.set_ylim(-0.05, 1.1)
    ax.legend(loc="upper left", ncol=len(joints), frameon=False, fontsize=figs.FONT)
    return ax


def _command_axes(ax: Any, runs: list[Run], j: int | None) -> None:
    """The command of joint ``j`` (or its largest joint, inf-norm) [rad/s or N m]."""
    for law, label, arrays, _ in runs:
        u = arrays["command"]
        y = np.abs(u).max(axis=1) if j is None else u[:, j]
        t = arrays["t"]
        ax.plot(*figs.envelope(t, y), label=label, **_style(law, t.size))
    meta0 = runs[0][3]
    unit = meta0.get("command_unit", "")
    what = "max |command|" if j is None else f"{meta0['joint_names'][j]} command"
    ax.set_ylabel(f"{what} [{unit}]")


def _error_axes(ax: Any, runs: list[Run], level: int) -> None:
    for law, label, arrays, _ in runs:
        e = np.maximum(arrays["task_error"][:, level], 1e-9)
        t = arrays["t"]
        ax.plot(*figs.envelope(t, e), label=label, **_style(law, t.size))
    ax.set_yscale("log")
    ax.set_ylabel("task error")


#: Width of a paper figure [in] (two columns), and of its one-column variant.
WIDTH = 6.6
COLUMN = 3.5
#: Resolution of the paper figures' PNG files [dpi] (print: 9 pt text stays 9 pt).
PAPER_DPI = 300


def paper_figure(
    spec: PaperFigure,
    recs: Sequence[RunRecord],
    path: Path,
    dpi: int,
    width: float = WIDTH,
) -> Path | None:
    """Draw ``spec`` from the runs ``recs`` of its scenario and level (None: no trace),
    ``width`` inches wide (:data:`WIDTH`; :data:`COLUMN` for a one-column variant)."""
    runs: list[Run] = []
    for law, rec in pick_runs(recs):
        tr = rec.load_trace()
        if tr is not None and tr[0]["t"].size > 1:
            runs.append((law, run_label(rec), tr[0], tr[1]))
    if not runs:
        return None
    meta0 = runs[0][3]
    marks: list[str] = []
    k = width / WIDTH  # a one-column variant: the same panels, 9 pt text, less height
    hk = 1.0 if k >= 1.0 else 0.8
    if spec.kind == "joint":
        fig, axes = plt.subplots(1, 1, figsize=(width, 3.2 * hk), squeeze=False)
        _joint_axes(axes[0][0], runs, _critical_joint(runs))
        axs = [axes[0][0]]
    elif spec.kind == "joint+command":
        fig, axes = plt.subplots(2, 1, figsize=(width, 5.0 * hk), squeeze=False, sharex=True)
        j = _critical_joint(runs)
        _joint_axes(axes[0][0], runs, j)
        _command_axes(axes[1][0], runs, j)
        axs = [axes[0][0], axes[1][0]]
    elif spec.kind == "push":
        rows = 3 if spec.story else 2
        fig, axes = plt.subplots(
            rows, 1, figsize=(width, 2.5 * rows * hk), squeeze=False, sharex=True
        )
        names = meta0["joint_names"]
        pushed = names.index(spec.pushed) if spec.pushed in names else min(3, len(names) - 1)
        ax = axes[0][0]
        for law, label, arrays, _ in runs:
            t = arrays["t"]
            y = np.degrees(arrays["q"][:, pushed])
            ax.plot(*figs.envelope(t, y), label=label, **_style(law, t.size))
        ax.set_ylabel(f"{names[pushed]} (pushed) [deg]")
        ax2 = axes[1][0]
        for law, label, arrays, _ in runs:
            t = arrays["t"]
            a = np.nan_to_num(arrays["activations"], nan=0.0)
            y = a.max(axis=1) if a.size else np.zeros_like(t)
            ax2.plot(*figs.envelope(t, y), label=label, **_style(law, t.size))
        ax2.set_ylabel("largest h (limits)")
        ax2.set_ylim(-0.05, 1.1)
        axs = [ax, ax2]
        marks = _lock_marks(axs, runs)
        if spec.story:
            axs.append(_story_axes(axes[2][0], runs, spec.story))
    else:  # error+command
        fig, axes = plt.subplots(2, 1, figsize=(width, 5.0 * hk), squeeze=False, sharex=True)
        level = int(next((i for i, k in enumerate(meta0["level_kinds"]) if "visual" in k), 1))
        _error_axes(axes[0][0], runs, level)
        _command_axes(axes[1][0], runs, None)
        axes[1][0].set_yscale("log")
        axs = [axes[0][0], axes[1][0]]
    for ax in axs:
        _events(ax, meta0)
        ax.grid(True, lw=0.3, color="0.85")
    axs[-1].set_xlabel("t [s]")
    ncol = 3 if k >= 1.0 else 1 if any("(" in r[1] for r in runs) else 2
    chars = int(80 * k)  # characters per line of the title across the figure
    head = textwrap.wrap(f"{spec.paper}: {spec.title}", chars)
    events = textwrap.wrap("; ".join([event_text(meta0), *marks]).strip("; "), int(86 * k))
    height = fig.get_size_inches()[1]
    line = 1.45 * figs.FONT / 72 / height  # one line of text, in figure fraction
    fig.suptitle("\n".join(head), x=0.01, ha="left", y=0.995, va="top")
    if events:
        y = 0.995 - len(head) * line * 1.1
        fig.text(0.01, y, "\n".join(events), ha="left", va="top", fontsize=figs.FONT, color="0.25")
    entries = len(axs[0].get_legend_handles_labels()[1])
    legend_rows = -(-entries // ncol)
    top = 0.99 - (len(head) * 1.1 + len(events) + legend_rows + 0.6) * line
    axs[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=ncol, frameon=False)
    fig.subplots_adjust(
        left=0.13 / k if k < 1.0 else 0.13,
        right=0.98,
        bottom=(0.1 if len(axs) > 1 else 0.16) / hk,
        top=top,
        hspace=0.12 / hk,
    )
    return figs._save(fig, path, dpi)


def run_label(rec: RunRecord) -> str:
    """A run's name in a figure's legend: its solver, and for a run that stopped
    (failed, diverged) why and when, so a short line is not read as a result."""
    m = rec.metrics
    st = status_of(m)
    if not st:
        return rec.spec.solver
    word = st.split(":")[0].split(" at ")[0]
    t = m.get("failed_time") if word == "failed" else m.get("diverged_time")
    when = f" at {t:.2f} s" if isinstance(t, int | float) else ""
    return f"{rec.spec.solver} ({word}{when})"


def runs_of(
    spec: PaperFigure, groups: dict[tuple[str, str], list[RunRecord]]
) -> list[RunRecord] | None:
    """The runs of the report that ``spec`` is drawn from (its scenario as the file has
    it, with its own damping), or None."""
    return next(
        (
            rs
            for (sc, lv), rs in groups.items()
            if lv == spec.level and base_name(sc) == spec.scenario and sc == base_name(sc)
        ),
        None,
    )


def draw_paper_figures(
    groups: dict[tuple[str, str], list[RunRecord]], figdir: Path, dpi: int
) -> dict[str, str]:
    """Every figure of :data:`PAPER_FIGURES` whose runs the report has: ``{key: file}``."""
    made: dict[str, str] = {}
    for spec in PAPER_FIGURES:
        recs = runs_of(spec, groups)
        if recs is None:
            continue
        dpi_ = max(dpi, PAPER_DPI)
        path = paper_figure(spec, recs, figdir / f"paper-{spec.key}.png", dpi_)
        if path is not None:
            made[spec.key] = path.name
            paper_figure(spec, recs, figdir / f"paper-{spec.key}-1col.png", dpi_, COLUMN)
    return made
