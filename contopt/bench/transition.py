"""Benchmark ``transition``: a ``continuous`` step against the number of rows in
transition (joints inside their activation bands, ``0 < h < 1``).

The continuous inverse of the paper sums over the subsets of the rows in transition
(eq. (14): :math:`2^k` terms for ``k`` rows); the library never forms them all
(:mod:`contopt.inverse`), and this benchmark measures what that costs as ``k`` grows: the
standard stack of :mod:`contopt.bench.stack` (joint limits on top, one random 3-row task,
a posture) on chains of ``n`` joints with ``k`` of them in their bands at every step,
velocity and torque level, ``continuous`` alone timed. The notes give the growth factor
per added row (median of t(k+1) / t(k)) and the step time at k = 8 on the largest chain.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.bench.common import BenchConfig, BenchResult, Cell, Footnotes, Table, new_figure
from contopt.bench.guard import Case, run_cases
from contopt.bench.stack import MidTask, _calls, inertia, joint_setup, make_stack

LAW = "continuous"
LEVELS = ("velocity", "torque")
#: The issue's target: one step with 8 rows in transition on the largest chain [us].
TARGET_K, TARGET_US = 8, 1000.0


def _cases(n: int, ks: list[int], level: str, config: BenchConfig, steps: int) -> list[Case]:
    cases = []
    for k in ks:
        rng = np.random.default_rng([config.seed, 6, n, k])
        mids = [MidTask.random(3, n, rng)]
        joints = joint_setup(n, k, rng)
        stacks = [make_stack(joints, mids, t, level) for t in range(config.warmup + steps)]
        A, b = inertia(n, rng) if level == "torque" else (np.eye(n), np.zeros(n))
        cases.append(Case(f"{level} n={n} k={k}", (level, n), level, _calls(stacks, level, A, b)))
    return cases


def growth(cells: dict[int, Cell]) -> float | None:
    """Median factor of the step time per added row in transition (None: too few)."""
    ks = sorted(k for k, c in cells.items() if c.status == "ok")
    f = [cells[b].median_us / cells[a].median_us for a, b in zip(ks, ks[1:], strict=False)]
    return float(np.median(f)) if f else None


def run_transition(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """``continuous`` step time for k rows in transition, chains of n joints, both levels."""
    steps = repeat or config.transition_steps
    ns = list(config.transition_ns)
    fig, axes = new_figure(2, width=5.5, height=4.2)
    tables: list[tuple[str, Table]] = []
    notes: list[str] = []
    records: list[dict[str, Any]] = []
    foot = Footnotes()
    for ax, level in zip(axes, LEVELS, strict=True):
        table = Table(["n \\ k", *(str(k) for k in config.transition_ks)])
        for n in ns:
            ks = [k for k in config.transition_ks if k <= n]
            cases = _cases(n, ks, level, config, steps)
            label = f"bench transition ({level}, n={n})"
            timed = run_cases(cases, [LAW], config.warmup, label, config.stall_timeout)
            cells = {k: t[LAW] for k, t in zip(ks, timed, strict=True)}
            row = [f"n={n}"]
            for k in config.transition_ks:
                row.append(foot.cell(LAW, cells[k]) if k in cells else "-")
            table.rows.append(row)
            ok = [k for k in ks if cells[k].status == "ok"]
            ax.semilogy(ok, [cells[k].median_us for k in ok], marker="o", label=f"n = {n}")
            g = growth(cells)
            if g is not None:
                notes.append(
                    f"{level}, n={n}: step time x{g:.2f} per added row in transition (median "
                    f"over k = {ks[0]}..{ks[-1]}); k={ks[0]}: {cells[ks[0]].text()} us, "
                    f"k={ks[-1]}: {cells[ks[-1]].text()} us"
                )
            for k, c in cells.items():
                records.append(
                    {
                        "benchmark": "transition",
                        "level": level,
                        "n": n,
                        "k": k,
                        "solver": LAW,
                        "status": c.status,
                        "repeats": c.repeats,
                        "median_us": c.median_us,
                        "q25_us": c.q25_us,
                        "q75_us": c.q75_us,
                    }
                )
            if n == max(ns) and TARGET_K in cells and cells[TARGET_K].status == "ok":
                t = cells[TARGET_K].median_us
                verdict = "meets" if t < TARGET_US else "misses"
                notes.append(
                    f"{level}, n={n}, k={TARGET_K}: {t:.0f} us per step ({verdict} the "
                    f"{TARGET_US:.0f} us target)"
                )
        tables.append((f"### {level} level: median step of {LAW} [us]", table))
        ax.set_title(f"{LAW}, {level} level")
        ax.set_xlabel("k (rows in transition)")
        ax.set_ylabel("median step [us]")
        ax.legend(frameon=False)
        ax.grid(True, which="both", lw=0.3, color="0.85")
    notes += foot.notes()
    setup = [
        f"n in {ns}, k in {list(config.transition_ks)} (k <= n); stack: [Inequality(I_n, "
        "q, ...) (2n rows, k joints inside their bands at every step), Task 3 x n (random "
        "N(0,1) J), posture Task I_n]; q moving as in `stack`",
        f"per (level, n, k): {config.warmup} warm-up steps then {steps} timed steps of "
        f"{LAW} alone; torque level with a fixed SPD inertia M M^T / n + 0.5 I",
        f"seed {config.seed} (default_rng([seed, 6, n, k]))",
    ]
    return BenchResult(
        name="transition",
        title="Transition: a continuous step against the rows in transition",
        setup=setup,
        tables=tables,
        notes=notes,
        records=records,
        figure=fig,
    )
