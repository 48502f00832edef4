"""Figures of the report (matplotlib, Agg backend), in the manner of the paper's Figs. 2-7.

For one scenario at one control level (a *group* of runs, one per solver):

* :func:`joints_figure`: joint positions normalised to their range,
  :math:`(q - q_{min}) / (q_{max} - q_{min})`, with the limits (0 and 1) and the
  buffer bands of eq. (33) shaded, one panel per solver;
* :func:`command_figure`: the command (joint velocities or torques), one panel per solver;
* :func:`task_error_figure`: the error of each level of the stack, one panel per level,
  one line per solver (log scale);
* :func:`activation_figure`: the activations of the constraint level's rows as each
  solver used them, one panel per solver.

And across the report, :func:`timing_figure`: the distribution of the per-step compute
time of each solver (box plots on a log scale), one panel per control level.

Long traces are reduced for drawing by a min/max envelope (:func:`envelope`), which
keeps step-to-step chattering visible as a filled band instead of aliasing it away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.text  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

#: Buckets of the min/max envelope (at most twice as many points are drawn per line).
MAX_BUCKETS = 1500
#: Size [pt] of every text of the figures (9 pt: readable at the printed size).
FONT = 9
#: Smallest resolution [dpi] of the PNG files (each figure also goes to a PDF beside it).
MIN_DPI = 150
plt.rcParams.update(
    {
        "font.size": FONT,
        "axes.titlesize": FONT,
        "axes.labelsize": FONT,
        "xtick.labelsize": FONT,
        "ytick.labelsize": FONT,
        "legend.fontsize": FONT,
        "figure.titlesize": FONT + 1,
        "pdf.fonttype": 42,  # TrueType in the PDF: editable, searchable text
    }
)
#: With ``CHECK_LAYOUT``, :func:`_save` draws each figure once more at its own
#: resolution and records its overlapping texts in :data:`LAYOUT`, by file name (the
#: tests do; a report does not pay the extra draw).
CHECK_LAYOUT = False
LAYOUT: dict[str, list[tuple[str, str]]] = {}


@dataclass
class Panel:
    """One solver's run as the figures need it."""

    solver: str
    arrays: dict[str, np.ndarray] | None
    meta: dict[str, Any] | None
    status: str  # "" when the run completed, else a short reason

    @property
    def has_trace(self) -> bool:
        """True when there is at least one recorded step."""
        return self.arrays is not None and self.arrays["t"].size > 0


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = MAX_BUCKETS) -> tuple[Any, Any]:
    """Reduce ``(t, y)`` (T,) or (T, k) to a min/max envelope of ``buckets`` buckets.

    Each bucket contributes its minimum and its maximum in time order, so that a
    signal that alternates at every step is drawn as the band it covers.
    """
    T = t.shape[0]
    if T <= 2 * buckets:
        return t, y
    edges = np.linspace(0, T, buckets + 1).astype(int)
    y2 = y.reshape(T, -1)
    idx = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg = y2[a:b]
        idx.append((a + np.argmin(seg, axis=0), a + np.argmax(seg, axis=0)))
    lo = np.array([i[0] for i in idx])  # (buckets, k)
    hi = np.array([i[1] for i in idx])
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    order = np.stack([first, second], axis=1).reshape(-1, y2.shape[1])  # (2 buckets, k)
    cols = np.arange(y2.shape[1])
    yy = y2[order, cols[None, :]]
    tt = t[order[:, 0]]
    # per column the time stamps differ slightly; draw each column against its own times
    if y.ndim == 1:
        return tt, yy[:, 0]
    return t[order], yy


def _plot(ax: Any, t: np.ndarray, y: np.ndarray, **kw: Any) -> list[Any]:
    tt, yy = envelope(t, y)
    if yy.ndim == 1:
        return ax.plot(tt, yy, **kw)
    lines = []
    cycle = kw.pop("colors", None)
    for j in range(yy.shape[1]):
        tj = tt[:, j] if tt.ndim == 2 else tt
        c = None if cycle is None else cycle[j % len(cycle)]
        lines += ax.plot(tj, yy[:, j], color=c, **kw)
    return lines


def _grid(n: int) -> tuple[int, int]:
    ncols = 1 if n == 1 else 2 if n <= 4 else 3 if n <= 9 else 4
    return math.ceil(n / ncols), ncols


def _panels_figure(n: int, height: float = 2.2, width: float = 3.7) -> tuple[Figure, list[Any]]:
    rows, cols = _grid(n)
    fig, axes = plt.subplots(
        rows, cols, figsize=(width * cols, height * rows + 0.9), squeeze=False, sharex=True
    )
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in flat[:n]:
        ax.xaxis.set_tick_params(labelbottom=True)
    return fig, flat[:n]


def _events(ax: Any, meta: dict[str, Any] | None) -> None:
    if not meta:
        return
    ev = meta.get("events") or {}
    for mv in ev.get("move_target", []):
        ax.axvline(mv["at"], color="0.4", lw=0.8, ls=":")
    for f in ev.get("force", []):
        ax.axvspan(f["start"], f["stop"], color="tab:purple", alpha=0.08, lw=0)


def _empty(ax: Any, p: Panel) -> None:
    ax.text(
        0.5,
        0.5,
        f"no trace\n{p.status}"[:160],
        ha="center",
        va="center",
        transform=ax.transAxes,
        fontsize=FONT,
        wrap=True,
    )
    ax.set_axis_off()


def _title(ax: Any, p: Panel) -> None:
    colour = "black" if not p.status else "tab:red"
    ax.set_title(
        p.solver + (f"  [{p.status[:40]}]" if p.status else ""), fontsize=FONT, color=colour
    )


def _joint_colours(n: int) -> list[Any]:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _drawn_texts(fig: Figure) -> list[Any]:
    """The texts a draw of ``fig`` shows: titles, labels, annotations, legends, and the
    tick labels inside each axis's view (matplotlib keeps others, not drawn)."""
    texts: list[Any] = list(fig.texts)
    if fig._suptitle is not None:  # type: ignore[attr-defined]
        texts.append(fig._suptitle)  # type: ignore[attr-defined]
    for leg in fig.legends:
        texts += leg.get_texts()
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison and not ax.texts:
            continue
        texts += [ax.title, ax._left_title, ax._right_title]  # type: ignore[attr-defined]
        texts += list(ax.texts)
        legend = ax.get_legend()
        if legend is not None:
            texts += legend.get_texts()
        if not ax.axison:
            continue
        for axis in (ax.xaxis, ax.yaxis):
            texts.append(axis.label)
            lo, hi = sorted(axis.get_view_interval())
            span = hi - lo
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                loc = tick.get_loc()
                if lo - 1e-9 * span <= loc <= hi + 1e-9 * span:
                    texts += [tick.label1, tick.label2]
            texts.append(axis.get_offset_text())
    return list({id(x): x for x in texts}.values())


def text_overlaps(fig: Figure) -> list[tuple[str, str]]:
    """Pairs of drawn, non-empty texts of ``fig`` whose boxes overlap (after a draw)."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    boxes = []
    for text in _drawn_texts(fig):
        if not text.get_visible() or not text.get_text().strip():
            continue
        bb = text.get_window_extent(renderer)
        if bb.width > 0 and bb.height > 0:
            # the boxes hold the line's ascent and descent: touching lines are not overlapping text
            boxes.append((text.get_text(), bb.shrunk(0.95, 0.8)))
    out = []
    for i, (a, ba) in enumerate(boxes):
        for b, bb in boxes[i + 1 :]:
            if ba.overlaps(bb):
                out.append((a, b))
    return out


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    """``path`` (a PNG of at least :data:`MIN_DPI`) and a PDF beside it, written through
    temporary names (and, with :data:`CHECK_LAYOUT`, the overlapping texts to
    :data:`LAYOUT`)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if CHECK_LAYOUT:
        fig.canvas.draw()
        LAYOUT[path.name] = text_overlaps(fig)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=max(dpi, MIN_DPI))
    pdf = path.with_suffix(".pdf")
    tmp_pdf = path.with_name(path.stem + ".tmp.pdf")
    fig.savefig(tmp_pdf)
    plt.close(fig)
    tmp.replace(path)
    tmp_pdf.replace(pdf)
    return path


def _layout(
    fig: Figure,
    rows: int,
    cols: int,
    top: float,
    left: float = 0.55,
    right: float = 0.15,
    bottom: float = 0.42,
    hgap: float = 0.72,
    wgap: float = 0.55,
) -> None:
    """Place the panels with margins and gaps given in inches.

    (``tight_layout`` measures every tick label and costs more than the drawing.)
    """
    w, h = fig.get_figwidth(), fig.get_figheight()
    ah = max((h - top - bottom - (rows - 1) * hgap) / rows, 0.2)
    aw = max((w - left - right - (cols - 1) * wgap) / cols, 0.2)
    fig.subplots_adjust(
        left=left / w,
        right=1 - right / w,
        bottom=bottom / h,
        top=1 - top / h,
        hspace=hgap / ah,
        wspace=wgap / aw,
    )


def _top(fig: Figure, title: str, legend: bool = True) -> None:
    """Title on the first line, room for a legend below it, then the panels."""
    h = fig.get_figheight()
    fig.suptitle(title, fontsize=9, y=1 - 0.06 / h, va="top")
    gs = fig.axes[0].get_gridspec() if fig.axes else None
    rows, cols = (gs.nrows, gs.ncols) if gs is not None else (1, 1)
    _layout(fig, rows, cols, top=0.72 if legend else 0.45)


def _joint_legend(fig: Figure, names: Sequence[str], extra: list[Any] | None = None) -> None:
    colours = _joint_colours(len(names))
    handles = [plt.Line2D([], [], color=c, lw=1.5) for c in colours]
    labels = list(names)
    for h, lab in extra or []:
        handles.append(h)
        labels.append(lab)
    fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 1 - 0.26 / fig.get_figheight()),
        ncol=min(len(labels), 10),
        fontsize=FONT,
        frameon=False,
    )


def joints_figure(panels: list[Panel], title: str, path: Path, dpi: int = 80) -> Path:
    """Normalised joint positions with limits and buffer bands, one panel per solver."""
    fig, axes = _panels_figure(len(panels))
    names: list[str] = []
    for ax, p in zip(axes, panels, strict=True):
        _title(ax, p)
        if not p.has_trace or p.meta is None or p.arrays is None:
            _empty(ax, p)
            continue
        q = p.arrays["q"]
        qmin = np.asarray(p.meta["q_min"], dtype=float)
        qmax = np.asarray(p.meta["q_max"], dtype=float)
        rng = np.where(np.isfinite(qmax - qmin) & (qmax > qmin), qmax - qmin, np.nan)
        qn = (q - qmin) / rng
        names = p.meta.get("joint_names") or [f"q{j + 1}" for j in range(q.shape[1])]
        buf = p.meta.get("buffer")
        if buf:
            idx = [names.index(j) for j in buf["joints"] if j in names]
            lo = (np.asarray(buf["inner_min"]) - qmin[idx]) / rng[idx]
            hi = (np.asarray(buf["inner_max"]) - qmin[idx]) / rng[idx]
            for a in np.unique(np.round(lo, 4)):
                ax.axhspan(0.0, a, color="tab:orange", alpha=0.10, lw=0)
            for b in np.unique(np.round(hi, 4)):
                ax.axhspan(b, 1.0, color="tab:orange", alpha=0.10, lw=0)
        ax.axhline(0.0, color="black", lw=1.2)
        ax.axhline(1.0, color="black", lw=1.2)
        _events(ax, p.meta)
        _plot(ax, p.arrays["t"], qn, colors=_joint_colours(qn.shape[1]), lw=0.8)
        lo_y = min(-0.05, float(np.nanmin(qn)) - 0.03)
        hi_y = max(1.05, float(np.nanmax(qn)) + 0.03)
        ax.set_ylim(lo_y, hi_y)
        ax.tick_params(labelsize=FONT)
    for ax in axes:
        ax.set_xlabel("t [s]", fontsize=FONT)
    band = plt.Rectangle((0, 0), 1, 1, color="tab:orange", alpha=0.25)
    limit = plt.Line2D([], [], color="black", lw=1.2)
    _joint_legend(fig, names, [(limit, "limit"), (band, "buffer")])
    _top(fig, f"{title}: joint positions / range")
    return _save(fig, path, dpi)


def command_figure(panels: list[Panel], title: str, path: Path, dpi: int = 80) -> Path:
    """The command sent to the robot, one panel per solver."""
    fig, axes = _panels_figure(len(panels))
    names: list[str] = []
    unit = ""
    for ax, p in zip(axes, panels, strict=True):
        _title(ax, p)
        if not p.has_trace or p.meta is None or p.arrays is None:
            _empty(ax, p)
            continue
        names = p.meta.get("joint_names", [])
        unit = p.meta.get("command_unit", "")
        u = p.arrays["command"]
        _events(ax, p.meta)
        _plot(ax, p.arrays["t"], u, colors=_joint_colours(u.shape[1]), lw=0.7)
        ax.tick_params(labelsize=FONT)
    for ax in axes:
        ax.set_xlabel("t [s]", fontsize=FONT)
    _joint_legend(fig, names)
    _top(fig, f"{title}: command [{unit}]")
    return _save(fig, path, dpi)


def solver_colours(solvers: Sequence[str]) -> dict[str, Any]:
    """One colour per solver, stable across the report's figures.

    ``continuous`` black, ``pinv`` red, then one colour per QP backend shared by its
    ``hqp-`` and ``wqp-`` solvers (drawn solid and dashed, :func:`solver_dash`).
    """
    fixed = {"continuous": "black", "pinv": "tab:red"}
    tab10, dark2 = plt.get_cmap("tab10"), plt.get_cmap("Dark2")
    palette = [tab10(i) for i in range(10) if i != 3]  # 3 is pinv's red
    palette += [dark2(i) for i in range(8)]
    backends: dict[str, Any] = {}
    out: dict[str, Any] = {}
    for s in solvers:
        if s in fixed:
            out[s] = fixed[s]
            continue
        backend = s.split("-", 1)[1] if "-" in s else s
        if backend not in backends:
            backends[backend] = palette[len(backends) % len(palette)]
        out[s] = backends[backend]
    return out


def solver_dash(solver: str) -> str:
    """Line style of a solver: dashed for the weighted QPs, solid otherwise."""
    return "--" if solver.startswith("wqp") else "-"


def task_error_figure(
    panels: list[Panel], title: str, path: Path, colours: dict[str, Any], dpi: int = 80
) -> Path:
    """The error of each level of the stack, one panel per level, one line per solver."""
    with_trace = [p for p in panels if p.has_trace and p.meta is not None]
    levels: list[str] = []
    if with_trace and with_trace[0].meta is not None:
        levels = list(with_trace[0].meta.get("level_names", []))
    n = max(len(levels), 1)
    width = 3.9 * n + 1.6
    fig, axes = plt.subplots(1, n, figsize=(width, 3.2), squeeze=False)
    floor = 1e-9
    for k, ax in enumerate(axes[0]):
        ax.set_title(levels[k] if levels else "no trace", fontsize=FONT)
        for p in with_trace:
            assert p.arrays is not None
            e = p.arrays["task_error"]
            if e.ndim != 2 or e.shape[1] <= k:
                continue
            style = solver_dash(p.solver)
            _plot(
                ax,
                p.arrays["t"],
                np.maximum(e[:, k], floor),
                color=colours[p.solver],
                lw=0.9,
                ls=style,
            )
        if with_trace:
            _events(ax, with_trace[0].meta)
        ax.set_yscale("log")
        ax.set_xlabel("t [s]", fontsize=FONT)
        ax.tick_params(labelsize=FONT)
    handles = [
        plt.Line2D([], [], color=colours[p.solver], ls=solver_dash(p.solver)) for p in with_trace
    ]
    fig.legend(
        handles, [p.solver for p in with_trace], loc="center right", fontsize=FONT, frameon=False
    )
    fig.suptitle(f"{title}: error of each level (norm; clipped at {floor:g})", fontsize=9)
    _layout(fig, 1, n, top=0.45, right=1.7, wgap=0.6)
    return _save(fig, path, dpi)


def activation_figure(panels: list[Panel], title: str, path: Path, dpi: int = 80) -> Path:
    """Activations of the constraint level's rows, one panel per solver.

    Rows never active in any run are left out (their names are in ``trace_meta.json``).
    """
    fig, axes = _panels_figure(len(panels), height=1.9)
    used: dict[str, int] = {}
    for p in panels:
        if p.has_trace and p.meta is not None and p.arrays is not None:
            a = np.nan_to_num(p.arrays["activations"], nan=0.0)
            for j, name in enumerate(p.meta.get("row_names", [])):
                if j < a.shape[1] and np.any(a[:, j] > 0):
                    used.setdefault(name, len(used))
    cmap = plt.get_cmap("tab10")
    for ax, p in zip(axes, panels, strict=True):
        _title(ax, p)
        if not p.has_trace or p.meta is None or p.arrays is None:
            _empty(ax, p)
            continue
        a = p.arrays["activations"]
        if a.size and np.all(np.isnan(a)):
            ax.text(
                0.5,
                0.5,
                "activations not reported by this solver",
                ha="center",
                va="center",
                transform=ax.transAxes,
                fontsize=FONT,
            )
        rows = p.meta.get("row_names", [])
        _events(ax, p.meta)
        for j, name in enumerate(rows):
            if name in used and j < a.shape[1]:
                _plot(ax, p.arrays["t"], a[:, j], color=cmap(used[name] % 10), lw=0.8)
        ax.set_ylim(-0.05, 1.08)
        ax.tick_params(labelsize=FONT)
    for ax in axes:
        ax.set_xlabel("t [s]", fontsize=FONT)
    handles = [plt.Line2D([], [], color=cmap(i % 10)) for i in used.values()]
    if handles:
        fig.legend(
            handles,
            list(used),
            loc="upper center",
            bbox_to_anchor=(0.5, 1 - 0.26 / fig.get_figheight()),
            ncol=min(len(used), 8),
            fontsize=FONT,
            frameon=False,
        )
    else:
        fig.text(
            0.5,
            1 - 0.3 / fig.get_figheight(),
            "no row of the constraint level became active",
            ha="center",
            va="top",
            fontsize=FONT,
        )
    _top(fig, f"{title}: activations of the constraint rows")
    return _save(fig, path, dpi)


def _obstacle_band(meta: dict[str, Any]) -> tuple[float, float] | None:
    """(margin, buffer) [m] of the scenario's first obstacle task, from its text."""
    from contopt.sim.scenario import parse_scenario

    try:
        sc = parse_scenario(meta.get("scenario_text", ""))
    except Exception:  # noqa: BLE001 - a figure without the band
        return None
    for lv in sc.levels:
        for t in lv:
            if t.kind == "obstacle":
                return float(t.params["margin"]), float(t.params["buffer"])
    return None


def obstacle_figure(panels: list[Panel], title: str, path: Path, dpi: int = 80) -> Path | None:
    """Distance of each robot capsule to the obstacles, with the margin and the band.

    None (no figure) when no run has obstacle distances.
    """
    has = [
        p
        for p in panels
        if p.has_trace
        and p.arrays is not None
        and p.arrays.get("obstacle_distance", np.zeros((0, 0))).shape[1] > 0
    ]
    if not has:
        return None
    fig, axes = _panels_figure(len(panels))
    names: list[str] = []
    for ax, p in zip(axes, panels, strict=True):
        _title(ax, p)
        if p not in has or p.arrays is None or p.meta is None:
            _empty(ax, p)
            continue
        dist = p.arrays["obstacle_distance"]
        pairs = p.meta.get("obstacle_pairs") or [[f"pair {j}", 0] for j in range(dist.shape[1])]
        names = [f"{a}/{b}" for a, b in pairs]
        band = _obstacle_band(p.meta)
        if band is not None:
            margin, buf = band
            ax.axhspan(margin, margin + buf, color="tab:orange", alpha=0.12, lw=0)
            ax.axhline(margin, color="black", lw=1.2)
            top = margin + 3 * buf
            ax.set_ylim(min(0.0, float(dist.min()) - 0.01), min(float(dist.max()) + 0.02, top))
        _events(ax, p.meta)
        _plot(ax, p.arrays["t"], dist, colors=_joint_colours(dist.shape[1]), lw=0.8)
        ax.tick_params(labelsize=FONT)
    for ax in axes:
        ax.set_xlabel("t [s]", fontsize=FONT)
    band_patch = plt.Rectangle((0, 0), 1, 1, color="tab:orange", alpha=0.3)
    limit = plt.Line2D([], [], color="black", lw=1.2)
    _joint_legend(fig, names, [(limit, "margin"), (band_patch, "activation band")])
    _top(fig, f"{title}: distance of each body to the obstacle [m]")
    return _save(fig, path, dpi)


def timing_figure(
    data: dict[str, dict[str, np.ndarray]], path: Path, colours: dict[str, Any], dpi: int = 80
) -> Path:
    """Per-step compute time of each solver: ``data[level][solver]`` = pooled step times.

    Box from the first to the third quartile, the median marked, whiskers at the 1st and
    99th percentiles, log scale.
    """
    levels = [lv for lv in data if data[lv]]
    n = max(len(levels), 1)
    n_solvers = max((len(data[lv]) for lv in levels), default=1)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 0.8 + 0.32 * n_solvers), squeeze=False)
    for ax, lv in zip(axes[0], levels or ["none"], strict=False):
        d = data.get(lv, {})
        names = list(d)
        vals = [np.maximum(d[s], 1e-7) * 1e3 for s in names]  # [ms]
        if vals:
            bp = ax.boxplot(
                vals,
                orientation="horizontal",
                whis=(1, 99),
                showfliers=False,
                patch_artist=True,
                widths=0.6,
                medianprops={"color": "white", "lw": 1.8},
            )
            for patch, s in zip(bp["boxes"], names, strict=True):
                patch.set_facecolor(colours.get(s, "0.7"))
                patch.set_alpha(0.45 if s.startswith("wqp") else 0.85)
            ax.set_yticks(range(1, len(names) + 1), names, fontsize=FONT)
            ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("compute time per control step [ms] (log)", fontsize=FONT)
        ax.set_title(f"{lv} level", fontsize=FONT)
        ax.tick_params(axis="x", labelsize=7)
        ax.grid(True, axis="x", which="both", alpha=0.3)
    fig.suptitle(
        "controller compute time per step (stack + solve), all scenarios pooled", fontsize=9
    )
    _layout(fig, 1, n, top=0.5, left=1.05, bottom=0.45, wgap=1.25)
    return _save(fig, path, dpi)


def load_panel(solver: str, folder: str | None, status: str) -> Panel:
    """A solver's panel from its run folder (``trace.npz``, ``trace_meta.json``)."""
    import json

    arrays = meta = None
    if folder is not None:
        npz, mj = Path(folder) / "trace.npz", Path(folder) / "trace_meta.json"
        if npz.is_file() and mj.is_file():
            with np.load(npz) as z:
                arrays = {k: z[k] for k in z.files}
            meta = json.loads(mj.read_text())
    return Panel(solver, arrays, meta, status)


def group_figures(
    title: str,
    stem: str,
    items: list[tuple[str, str | None, str]],
    colours: dict[str, Any],
    figdir: str,
    dpi: int,
) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    """The four figures of one scenario at one level (may run in a worker process).

    ``items`` are ``(solver, run folder or None, short status)``. Returns the file names
    by kind and each solver's per-step compute times (for :func:`timing_figure`).
    """
    panels = [load_panel(*it) for it in items]
    d = Path(figdir)
    made = {
        "joints": joints_figure(panels, title, d / f"{stem}-joints.png", dpi).name,
        "command": command_figure(panels, title, d / f"{stem}-command.png", dpi).name,
        "task_error": task_error_figure(
            panels, title, d / f"{stem}-task-error.png", colours, dpi
        ).name,
        "activations": activation_figure(panels, title, d / f"{stem}-activations.png", dpi).name,
    }
    obstacle = obstacle_figure(panels, title, d / f"{stem}-obstacle.png", dpi)
    if obstacle is not None:
        made["obstacle"] = obstacle.name
    times = {
        p.solver: p.arrays["step_time"] for p in panels if p.has_trace and p.arrays is not None
    }
    return made, times
