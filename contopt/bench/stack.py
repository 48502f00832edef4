"""Benchmarks ``stack`` and ``scaling``: one control step of every registered solver.

The stack is the standard one: joint limits on top (an :class:`~contopt.stack.Inequality`
on q, 2n rows), random fixed task Jacobians in the middle, a posture task ``J = I`` at
the bottom. ``q`` moves a little at every step (a sinusoid of 0.01 rad, period 200
steps of 1 ms) so that the solvers see a realistic sequence, and the joints
chosen to be in their bands stay inside them (checked at every step). Each solver is
built once per level (stack) or per size (scaling) and the solvers are timed in turn at
each step (:mod:`contopt.bench.guard`, which also survives a solver that never returns).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

import contopt
from contopt.bench import anchors
from contopt.bench.common import (
    BenchConfig,
    BenchResult,
    Cell,
    Footnotes,
    Table,
    fmt_ratio,
    new_figure,
)
from contopt.bench.guard import Case, run_cases
from contopt.stack import Inequality, StackEntry, Task

BUFFER = 0.2  # [rad] band width inside each joint limit
GAIN = 10.0  # [1/s] inequality gain
POSTURE_GAIN = 1.0  # [1/s]
PERIOD = 200  # [steps] of the motion of q
DT = 1e-3  # [s] control period
AMPLITUDE = 0.01  # [rad]
#: Backend colours (matplotlib's cycle without its grey, kept for pinv).
PALETTE = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9", "navy", "darkred")
#: The denominator of a ratio to the fastest anchor that agrees with ``hqp-daqp``
#: (per column: per k or per n).
FASTEST = "fastest anchor"
#: (numerator, denominator) of the ratios in the notes; ``anchor:*`` are the external
#: anchors of :mod:`contopt.bench.anchors`.
RATIO_PAIRS = (
    ("continuous", FASTEST),
    ("continuous[prepared]", FASTEST),
    ("continuous[numpy]", FASTEST),
    ("hqp-daqp", FASTEST),
    *((name, FASTEST) for name in anchors.NAMES),
    ("continuous", "hqp-daqp"),
    ("continuous", "pinv"),
    ("continuous", "continuous[numpy]"),
)


def available_anchors() -> list[str]:
    """The anchors whose packages are installed, and the continuous law's NumPy path
    when its default is the compiled one."""
    from contopt.solvers import compiled

    out = [anchors.PREPARED] + ([anchors.REFERENCE] if compiled.available() else [])
    for name in anchors.NAMES:
        try:
            anchors.make_anchor(name)
        except ImportError:
            continue
        out.append(name)
    return out


def check_anchors(
    stacks: Sequence[list[StackEntry]], names: Sequence[str]
) -> dict[str, anchors.AnchorCheck]:
    """Each anchor of ``names`` checked against ``hqp-daqp`` on ``stacks`` (untimed): an
    anchor counts as one only if it computes the same answer (see
    :func:`contopt.bench.anchors.check`)."""
    todo = [n for n in names if n.startswith("anchor:")]
    if not todo:
        return {}
    refs = anchors.references(stacks)
    return {n: anchors.check(anchors.make_anchor(n), stacks, refs) for n in todo}


def anchor_settings(names: Sequence[str]) -> list[str]:
    """One line per anchor of ``names``: the call it times and its settings."""
    return [f"{n}: {anchors.make_anchor(n).describe()}" for n in names if n.startswith("anchor:")]


def _agreeing(checks: dict[str, anchors.AnchorCheck]) -> set[str]:
    return {n for n, c in checks.items() if c.agrees}


@dataclass(frozen=True)
class Joints:
    """Joint ranges and the motion of q; ``band`` are the joints inside their bands."""

    q_min: np.ndarray
    q_max: np.ndarray
    q0: np.ndarray
    phase: np.ndarray
    band: np.ndarray

    def state(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """``(q, dq)`` at step t."""
        w = 2.0 * np.pi / PERIOD
        q = self.q0 + AMPLITUDE * np.sin(w * t + self.phase)
        dq = AMPLITUDE * (w / DT) * np.cos(w * t + self.phase)
        return q, dq


def joint_setup(n: int, k: int, rng: np.random.Generator) -> Joints:
    """Ranges of half-width 1.5..2.9 rad; k joints at 20-80 % of the band depth from a
    random bound, the others uniform at least two band widths from both bounds."""
    half = rng.uniform(1.5, 2.9, n)
    centre = rng.uniform(-0.3, 0.3, n)
    q_min, q_max = centre - half, centre + half
    q0 = rng.uniform(q_min + 2 * BUFFER, q_max - 2 * BUFFER)
    band = np.sort(rng.choice(n, size=k, replace=False))
    depth = rng.uniform(0.2, 0.8, k) * BUFFER
    upper = rng.integers(0, 2, k).astype(bool)
    q0[band] = np.where(upper, q_max[band] - depth, q_min[band] + depth)
    return Joints(q_min, q_max, q0, rng.uniform(0.0, 2.0 * np.pi, n), band)


@dataclass(frozen=True)
class MidTask:
    """A task with a fixed random Jacobian and fixed velocity / acceleration references."""

    J: np.ndarray
    ref_velocity: np.ndarray
    ref_acceleration: np.ndarray

    @classmethod
    def random(cls, m: int, n: int, rng: np.random.Generator) -> MidTask:
        return cls(
            rng.standard_normal((m, n)), 0.5 * rng.standard_normal(m), 5.0 * rng.standard_normal(m)
        )


def make_stack(j: Joints, mids: Sequence[MidTask], t: int, level: str) -> list[StackEntry]:
    """The stack at step t: limits, the middle tasks, posture (velocity or torque refs)."""
    q, dq = j.state(t)
    n = q.size
    rest = 0.5 * (j.q_min + j.q_max)
    if level == "velocity":
        ineq = Inequality(
            np.eye(n), q, j.q_min, j.q_max, buffer=BUFFER, gain=GAIN, name="joint limits"
        )
        tasks = [Task(T.J, T.ref_velocity, name=f"task{T.J.shape[0]}") for T in mids]
        posture = Task(np.eye(n), -POSTURE_GAIN * (q - rest), name="posture")
    else:
        ineq = Inequality(
            np.eye(n),
            q,
            j.q_min,
            j.q_max,
            buffer=BUFFER,
            gain=GAIN,
            velocity=dq,
            drift=np.zeros(n),
            name="joint limits",
        )
        tasks = [Task(T.J, T.ref_acceleration, name=f"task{T.J.shape[0]}") for T in mids]
        kp = 100.0 * POSTURE_GAIN
        posture = Task(np.eye(n), -kp * (q - rest) - 2.0 * np.sqrt(kp) * dq, name="posture")
    h = np.concatenate(ineq.activations())
    n_partial = int(((h > 0) & (h < 1)).sum())
    if n_partial != j.band.size or (h >= 1).any():
        raise RuntimeError(f"bench setup: {n_partial} joints in their bands, wanted {j.band.size}")
    return [ineq, *tasks, posture]


def inertia(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A fixed SPD inertia ``M M^T / n + 0.5 I`` and a bias vector."""
    M = rng.standard_normal((n, n))
    return M @ M.T / n + 0.5 * np.eye(n), rng.standard_normal(n)


def _calls(
    stacks: list[list[StackEntry]], level: str, A: np.ndarray, b: np.ndarray
) -> list[Callable[[Any], object]]:
    return [partial(_step, stack=st, level=level, A=A, b=b) for st in stacks]


def _step(solver: Any, stack: list[StackEntry], level: str, A: np.ndarray, b: np.ndarray) -> object:
    """One control step: the call that is timed."""
    if level == "velocity":
        return solver.solve_velocity(stack)
    return solver.solve_torque(stack, A, bias=b)


def fastest_anchor(row: dict[str, Cell], agreeing: set[str]) -> str | None:
    """The anchor of ``agreeing`` with the smallest median in ``row`` (one column)."""
    ok = [n for n in agreeing if n in row and row[n].status == "ok"]
    return min(ok, key=lambda n: row[n].median_us) if ok else None


def _ratio_notes(
    label: str,
    cols: Sequence[Any],
    cells: dict[Any, dict[str, Cell]],
    names: Sequence[str],
    agreeing: dict[Any, set[str]],
) -> list[str]:
    best = {c: fastest_anchor(cells[c], agreeing[c]) for c in cols}
    notes = []
    if any(b is not None for b in best.values()):
        parts = [
            f"{c}: {b} ({cells[c][b].median_us:.1f} us)" if b else f"{c}: none"
            for c, b in best.items()
        ]
        notes.append(f"{label}: {FASTEST} (agreeing with hqp-daqp) -- " + ", ".join(parts))
    for a, b in RATIO_PAIRS:
        if a not in names or (b != FASTEST and b not in names):
            missing = a if a not in names else b
            notes.append(f"{label}: {a} / {b}: {missing} not available")
            continue
        ratios = []
        for c in cols:
            den = best[c] if b == FASTEST else b
            ratios.append("-" if den is None else fmt_ratio(cells[c][a], cells[c][den]))
        if all(r == "-" for r in ratios):  # not timed at this level (the anchors: torque)
            continue
        parts = [f"{c}: {r}" for c, r in zip(cols, ratios, strict=True)]
        bad = a.startswith("anchor:") and not all(a in agreeing[c] for c in cols)
        flag = " [flagged: disagrees with hqp-daqp]" if bad else ""
        notes.append(f"{label}: {a}{flag} / {b} (median ratio) -- " + ", ".join(parts))
    return notes


def _records(
    bench: str, key: str, cells: dict[Any, dict[str, Cell]], **extra: Any
) -> list[dict[str, Any]]:
    return [
        {
            "benchmark": bench,
            **extra,
            key: c,
            "solver": name,
            "status": cell.status,
            "repeats": cell.repeats,
            "median_us": cell.median_us,
            "q25_us": cell.q25_us,
            "q75_us": cell.q75_us,
            "message": cell.message,
        }
        for c, row in cells.items()
        for name, cell in row.items()
    ]


def _plot(
    ax: Any,
    cols: Sequence[int],
    cells: dict[Any, dict[str, Cell]],
    names: Sequence[str],
    title: str,
    xlabel: str,
    loglog: bool,
    legend: bool = True,
) -> None:
    # one colour per QP backend: hqp-<backend> solid, wqp-<backend> dashed
    backends = list(dict.fromkeys(n.split("-", 1)[-1] for n in names if "-" in n and ":" not in n))
    for name in names:
        y = [cells[c][name].median_us if cells[c][name].status == "ok" else np.nan for c in cols]
        if np.isnan(y).all():
            continue
        style = {
            "continuous": ("k", 2.5),
            "pinv": ("0.5", 2.5),
            "continuous[numpy]": ("0.25", 1.5),
            "continuous[prepared]": ("k", 1.2),
        }.get(name)
        if name.startswith("anchor:"):  # the external anchors: magenta, dotted
            style = ("m", 2.0 if name == "anchor:daqp" else 1.2)
        elif style is None and "-" in name:
            style = (PALETTE[backends.index(name.split("-", 1)[1]) % len(PALETTE)], 1.2)
        color, lw = style or ("C9", 1.2)
        styles = {"wqp": "--", "anchor:": ":", "continuous[": "-."}
        ls = next((v for k, v in styles.items() if name.startswith(k)), "-")
        ax.plot(cols, y, ls, marker="o", ms=3, color=color, lw=lw, label=name)
    ax.set_yscale("log")
    if loglog:
        ax.set_xscale("log", base=2)
    ax.set_xticks(list(cols), [str(c) for c in cols])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("median time per step [us]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))


def _table(
    cols: Sequence[Any],
    cells: dict[Any, dict[str, Cell]],
    names: Sequence[str],
    prefix: str,
    foot: Footnotes,
    flagged: Collection[str] = (),
) -> Table:
    t = Table(["solver"] + [f"{prefix}{c}" for c in cols])
    for name in names:
        label = f"{name} (flagged)" if name in flagged else name
        t.rows.append([label] + [foot.cell(name, cells[c][name]) for c in cols])
    return t


def run_stack(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """Velocity and torque step of every solver on the 7-joint stack, k = joints in band."""
    steps = repeat or config.stack_steps
    n = 7
    names = list(config.solvers or contopt.available_solvers()) + available_anchors()
    rng = np.random.default_rng([config.seed, 2])
    mid = MidTask.random(3, n, rng)
    A, b = inertia(n, rng)
    levels = ("velocity", "torque")
    cases: list[Case] = []
    checks: dict[int, dict[str, anchors.AnchorCheck]] = {}
    for k in config.stack_ks:
        joints = joint_setup(n, k, np.random.default_rng([config.seed, 2, k]))
        for lv in levels:
            stacks = [make_stack(joints, [mid], t, lv) for t in range(config.warmup + steps)]
            cases.append(Case(f"k={k} {lv}", lv, lv, _calls(stacks, lv, A, b), anchors.build))
            if lv == "velocity":
                checks[k] = check_anchors(stacks, names)
    label = f"bench stack ({len(names)} solvers)"
    timed = iter(run_cases(cases, names, config.warmup, label, config.stall_timeout))
    cells: dict[str, dict[int, dict[str, Cell]]] = {lv: {} for lv in levels}
    for k in config.stack_ks:
        for lv in levels:
            cells[lv][k] = next(timed)
    ks = list(config.stack_ks)
    agreeing = {k: _agreeing(checks[k]) for k in ks}
    flagged = {n for k in ks for n, c in checks[k].items() if not c.agrees}
    foot = Footnotes()
    tables = [
        (
            f"### {lv} level: median time per step [us]",
            _table(ks, cells[lv], names, "k=", foot, flagged),
        )
        for lv in levels
    ]
    from contopt.bench.jit import compile_note

    notes = [
        f"{len(names)} solvers (contopt.available_solvers() and the external anchors of "
        f"contopt.bench.anchors): {', '.join(names)}",
        *(f"k={k}: {c.note()}" for k in ks for c in checks[k].values()),
        *([compile_note()] if config.compile_cost else []),
    ]
    for lv in levels:
        notes += _ratio_notes(lv, ks, cells[lv], names, agreeing)
    # the same steps with only the solvers of the ratios, timed in turn: a controller
    # runs one law, and timing 19 in turn evicts each one's data and code from the caches
    trio = [n for n in dict.fromkeys(x for pair in RATIO_PAIRS for x in pair) if n in names]
    if len(names) > len(trio) >= 2:
        timed3 = iter(
            run_cases(
                cases, trio, config.warmup, f"bench stack ({', '.join(trio)})", config.stall_timeout
            )
        )
        cells3: dict[str, dict[int, dict[str, Cell]]] = {lv: {} for lv in levels}
        for k in config.stack_ks:
            for lv in levels:
                cells3[lv][k] = next(timed3)
        for lv in levels:
            tables.append(
                (
                    f"### {lv} level, only {', '.join(trio)} timed in turn: median [us]",
                    _table(ks, cells3[lv], trio, "k=", foot, flagged),
                )
            )
            label3 = f"{lv} (only {len(trio)} solvers)"
            notes += _ratio_notes(label3, ks, cells3[lv], trio, agreeing)
    notes += foot.notes()
    fig, axes = new_figure(2, width=5.5 if len(names) < 8 else 6.2)
    for ax, lv in zip(axes, levels, strict=True):
        _plot(
            ax,
            ks,
            cells[lv],
            names,
            f"{lv} level, n = {n}",
            "k (joints in their bands)",
            loglog=False,
            legend=lv == levels[-1],
        )
    setup = [
        f"n = {n} joints; stack: [Inequality(I_{n}, q, q_min, q_max, buffer={BUFFER}, "
        f"gain={GAIN}) (14 rows), Task 3 x {n} (random N(0,1) J, fixed), posture Task "
        f"I_{n} (ref -{POSTURE_GAIN} (q - q_mid))]",
        f"k = {ks[0]}..{ks[-1]} joints inside their bands (20-80 % of the band depth from a "
        "random bound), the others at least two band widths from both bounds",
        f"q moves by {AMPLITUDE} rad sinusoids (period {PERIOD} steps of {DT * 1e3:g} ms) "
        "each step; the band membership is checked at every step",
        "torque level: same stack with accelerations as refs (inequality PD kp = gain^2, "
        "kd = 2 gain; posture kp = 100, kd = 20), fixed SPD inertia M M^T/n + 0.5 I and "
        "random bias; solve_torque(stack, A, bias=b)",
        f"per (k, level): {config.warmup} warm-up steps then {steps} timed steps; the "
        "solvers are timed in turn at each step; one solver instance per level, built once "
        "with contopt.make_solver(name); time = solve_velocity / solve_torque call",
        "then the same steps again with only the solvers of the ratios timed in turn "
        "(each solver's data and code stay in the caches, as in a controller running one "
        "law): the last two tables",
        "n/a: the solver has no torque variant (SolverError); error: message of what it "
        f"raised, or that it gave no answer within {config.stall_timeout:g} s (then killed "
        "and not timed further)",
        f"seed {config.seed} (default_rng([seed, 2]) for the task and inertia, "
        "default_rng([seed, 2, k]) for the joints)",
        *anchor_settings(names),
        f"every anchor's answer is checked against hqp-daqp on every step of its case "
        f"(untimed): dq where the task rows determine it, and every level's residual norm; "
        f"an anchor beyond {anchors.AGREEMENT:g} is flagged (its row marked), and the "
        f"ratios' '{FASTEST}' is the fastest anchor that agrees",
    ]
    return BenchResult(
        name="stack",
        title="Stack: one control step of every solver (7 joints)",
        setup=setup,
        tables=tables,
        notes=notes,
        figure=fig,
        records=[r for lv in levels for r in _records("stack", "k", cells[lv], level=lv)],
    )


def run_scaling(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """Velocity step of every solver on synthetic chains of n joints."""
    steps = repeat or config.scaling_steps
    names = list(config.solvers or contopt.available_solvers()) + available_anchors()
    ns = list(config.scaling_ns)
    cases: list[Case] = []
    checks: dict[int, dict[str, anchors.AnchorCheck]] = {}
    for n in ns:
        rng = np.random.default_rng([config.seed, 3, n])
        mids = [MidTask.random(3, n, rng), MidTask.random(6, n, rng)]
        joints = joint_setup(n, min(config.scaling_in_band, n), rng)
        stacks = [make_stack(joints, mids, t, "velocity") for t in range(config.warmup + steps)]
        A, b = np.eye(n), np.zeros(n)
        cases.append(Case(f"n={n}", n, "velocity", _calls(stacks, "velocity", A, b), anchors.build))
        checks[n] = check_anchors(stacks, names)
    label = f"bench scaling ({len(names)} solvers)"
    timed = run_cases(cases, names, config.warmup, label, config.stall_timeout)
    cells: dict[int, dict[str, Cell]] = dict(zip(ns, timed, strict=True))
    fig, axes = new_figure(1, width=7.0, height=5.0)
    _plot(
        axes[0],
        ns,
        cells,
        names,
        f"velocity level, {config.scaling_in_band} joints in band",
        "n (joints)",
        loglog=True,
    )
    setup = [
        f"n in {ns}; stack: [Inequality(I_n, q, ...) (2n rows, buffer {BUFFER}, gain {GAIN}), "
        "Task 3 x n, Task 6 x n (random N(0,1) J, fixed, separate levels), posture Task I_n]",
        f"{config.scaling_in_band} joints inside their bands, q moving as in `stack`",
        f"per n: {config.warmup} warm-up steps then {steps} timed steps of solve_velocity; "
        "solvers built once per n and timed in turn at each step",
        f"seed {config.seed} (default_rng([seed, 3, n]))",
    ]
    agreeing = {n: _agreeing(checks[n]) for n in ns}
    flagged = {a for n in ns for a, c in checks[n].items() if not c.agrees}
    setup += anchor_settings(names)
    setup.append(
        "every anchor's answer is checked against hqp-daqp on every step of its case, as in "
        f"`stack` (flagged beyond {anchors.AGREEMENT:g})"
    )
    foot = Footnotes()
    tables = [("### median time per step [us]", _table(ns, cells, names, "n=", foot, flagged))]
    notes = [f"n={n}: {c.note()}" for n in ns for c in checks[n].values()]
    notes += _ratio_notes("velocity", ns, cells, names, agreeing)
    # as in run_stack: the ratios' solvers alone, timed in turn (one law's caches)
    trio = [n for n in dict.fromkeys(x for pair in RATIO_PAIRS for x in pair) if n in names]
    if len(names) > len(trio) >= 2:
        label3 = f"bench scaling ({', '.join(trio)})"
        timed3 = run_cases(cases, trio, config.warmup, label3, config.stall_timeout)
        cells3: dict[int, dict[str, Cell]] = dict(zip(ns, timed3, strict=True))
        tables.append(
            (
                f"### only {', '.join(trio)} timed in turn: median [us]",
                _table(ns, cells3, trio, "n=", foot, flagged),
            )
        )
        label3 = f"velocity (only {len(trio)} solvers)"
        notes += _ratio_notes(label3, ns, cells3, trio, agreeing)
        setup.append(
            "then the same steps again with only the solvers of the ratios timed in turn "
            "(each solver's data and code stay in the caches): the last table"
        )
    notes += foot.notes()
    return BenchResult(
        name="scaling",
        title="Scaling: velocity step against the number of joints",
        setup=setup,
        tables=tables,
        notes=notes,
        records=_records("scaling", "n", cells),
        figure=fig,
    )
