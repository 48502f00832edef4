r"""Benchmark ``inverse``: the continuous inverse in three forms, against k partial rows.

Forms: (a) the library's :func:`contopt.continuous_inverse` (sum over the :math:`2^k`
subsets of the partially active rows, factorised over orthogonal groups); (b) the
literal sum (7) over all :math:`2^m` subsets,
:func:`contopt.verification.reference.literal_continuous_inverse`; (c) the
discontinuous ``pinv(diag(h) J) diag(h)`` of eq. (3),
:func:`contopt.verification.reference.pinv_activated`. (a) is checked against (b).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt.bench.common import BenchConfig, BenchResult, Cell, Progress, Table, fmt_us, new_figure
from contopt.bench.common import time_calls as _time
from contopt.inverse import continuous_inverse
from contopt.verification.reference import literal_continuous_inverse, pinv_activated

FORMS = ("library", "literal", "pinv")
CASES = ("coupled", "orthogonal")
#: (a) must equal (b) to this relative error (max-norm, relative to max |b|).
CHECK_TOL = 1e-8


def case_matrix(m: int, n: int, case: str, rng: np.random.Generator) -> np.ndarray:
    """The Jacobian of one case, shape (m, n).

    ``coupled``: i.i.d. standard Gaussian entries (every pair of rows coupled).
    ``orthogonal``: blocks ``diag(s_b) Q`` stacked and cut to m rows, with Q a random
    orthogonal n x n matrix and scales ``s_b`` in [0.5, 2]: like the joint-limit rows
    ``[I; I]`` rotated by Q, rows i and i + n are parallel and the groups
    ``{i, i + n, ...}`` have mutually orthogonal row spaces.
    """
    if case == "coupled":
        return rng.standard_normal((m, n))
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    blocks = [rng.uniform(0.5, 2.0, n)[:, None] * Q for _ in range(-(-m // n))]
    return np.vstack(blocks)[:m]


def case_activation(m: int, k: int, partial: np.ndarray) -> np.ndarray:
    """Activations: rows 0..k-1 take ``partial[:k]`` (in (0, 1)); of the m - k others, the
    first ``(m - k) // 2`` are at 1 and the remaining ``m - k - (m - k) // 2`` at 0."""
    h = np.zeros(m)
    h[:k] = partial[:k]
    n_one = (m - k) // 2
    h[k : k + n_one] = 1.0
    return h


def literal_repeats(m: int, repeat: int) -> int:
    """Repetitions of the literal form: it costs 2^m SVDs whatever k is."""
    return max(3, repeat // 4) if m <= 10 else max(3, repeat // 40)


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(float(np.abs(b).max()), 1e-300))


def run_inverse(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """Time the three forms on every (m, case, k) and check (a) against (b)."""
    R = repeat or config.inverse_repeat
    n = config.inverse_n
    cells: dict[tuple[int, str, int, str], Cell] = {}
    errors: dict[tuple[int, str, int], float] = {}
    records: list[dict[str, Any]] = []
    todo = [
        (m, case, k)
        for m in config.inverse_ms
        for case in CASES
        for k in range(min(config.inverse_kmax, m) + 1)
    ]
    prog = Progress("bench inverse", len(todo))
    for m in config.inverse_ms:
        for ci, case in enumerate(CASES):
            rng = np.random.default_rng([config.seed, 1, m, ci])
            J = case_matrix(m, n, case, rng)
            partial = rng.uniform(0.1, 0.9, m)
            for k in range(min(config.inverse_kmax, m) + 1):
                h = case_activation(m, k, partial)
                a = continuous_inverse(J, h)
                err = relative_error(a, literal_continuous_inverse(J, h))
                errors[m, case, k] = err
                fns = {
                    "library": lambda J=J, h=h: continuous_inverse(J, h),
                    "literal": lambda J=J, h=h: literal_continuous_inverse(J, h),
                    "pinv": lambda J=J, h=h: pinv_activated(J, h),
                }
                for form, fn in fns.items():
                    reps = literal_repeats(m, R) if form == "literal" else R
                    cell = _time(fn, reps, warmup=1 if form == "literal" else min(5, reps))
                    cells[m, case, k, form] = cell
                    records.append(
                        {
                            "m": m,
                            "n": n,
                            "case": case,
                            "k": k,
                            "form": form,
                            "repeats": cell.repeats,
                            "median_us": cell.median_us,
                            "q25_us": cell.q25_us,
                            "q75_us": cell.q75_us,
                            "rel_err_library_vs_literal": err,
                        }
                    )
                prog.step()
    prog.close()
    return _result(config, R, n, cells, errors, records)


def _result(
    config: BenchConfig,
    R: int,
    n: int,
    cells: dict[tuple[int, str, int, str], Cell],
    errors: dict[tuple[int, str, int], float],
    records: list[dict[str, Any]],
) -> BenchResult:
    tables = []
    for m in config.inverse_ms:
        headers = ["k"]
        for case in CASES:
            headers += [f"{case} {f} [us]" for f in FORMS] + [f"{case} max rel err"]
        t = Table(headers)
        for k in range(min(config.inverse_kmax, m) + 1):
            row = [str(k)]
            for case in CASES:
                row += [fmt_us(cells[m, case, k, f].median_us) for f in FORMS]
                row.append(f"{errors[m, case, k]:.1e}")
            t.rows.append(row)
        reps = ", ".join(f"{f}: {literal_repeats(m, R) if f == 'literal' else R}" for f in FORMS)
        tables.append((f"### m = {m} rows, n = {n} columns (repetitions: {reps})", t))
    worst = max(errors.values())
    ok = worst <= CHECK_TOL
    notes = [
        f"check (a) library vs (b) literal: max relative error {worst:.1e} over all cases "
        f"({'PASS' if ok else 'FAIL'}: tolerance {CHECK_TOL:g}, max-norm relative to max |b|)",
        "the literal form always enumerates 2^m subsets, so its time does not depend on k",
    ]
    setup = [
        f"n = {n} columns; m in {list(config.inverse_ms)} rows; k = 0..{config.inverse_kmax} "
        "(k <= m) partially active rows",
        "rows 0..k-1 partially active, h uniform in [0.1, 0.9] (drawn once per (m, case)); "
        "of the other m - k rows the first floor((m - k)/2) are at h = 1, the rest at h = 0",
        "coupled: J with i.i.d. N(0, 1) entries, so every partial row is coupled to the others",
        f"orthogonal: J = [diag(s_1) Q; diag(s_2) Q; ...] cut to m rows, Q a random {n}x{n} "
        "orthogonal matrix, s_b in [0.5, 2] (the [I; I] joint-limit rows, rotated): groups "
        "{i, i + n} with mutually orthogonal row spaces, so the library factorises the sum",
        "(a) library = contopt.continuous_inverse(J, h); (b) literal = "
        "verification.reference.literal_continuous_inverse(J, h) (eq. (7) over all 2^m "
        "subsets); (c) pinv = pinv(diag(h) J) diag(h)",
        f"{R} repetitions per case for (a) and (c) after 5 warm-up calls; (b) takes "
        "max(3, R/4) repetitions for m <= 10 and max(3, R/40) above, after 1 warm-up call",
        f"seed {config.seed} (numpy default_rng([seed, 1, m, case index]))",
    ]
    return BenchResult(
        name="inverse",
        title="Continuous inverse: library vs literal 2^m vs pinv",
        setup=setup,
        tables=tables,
        notes=notes,
        records=records,
        figure=_figure(config, cells),
    )


def _figure(config: BenchConfig, cells: dict[tuple[int, str, int, str], Cell]) -> Any:
    fig, axes = new_figure(len(config.inverse_ms))
    colors = {"library": "C0", "literal": "C3", "pinv": "C2"}
    styles = {"coupled": "-o", "orthogonal": "--s"}
    for ax, m in zip(axes, config.inverse_ms, strict=True):
        ks = list(range(min(config.inverse_kmax, m) + 1))
        for form in FORMS:
            for case in CASES:
                y = [cells[m, case, k, form].median_us for k in ks]
                ax.plot(ks, y, styles[case], color=colors[form], ms=4, label=f"{form}, {case}")
        ax.set_yscale("log")
        ax.set_xlabel("k (partially active rows)")
        ax.set_ylabel("median time [us]")
        ax.set_title(f"m = {m}, n = {config.inverse_n}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return fig
