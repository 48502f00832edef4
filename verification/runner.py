"""``contopt verify``: run the property suite and write its report (Markdown and JSON)."""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import contopt
from contopt.verification.suite import PROFILES, CaseResult, active_profile, cases, run_case

#: Each place where the code departs from the printed equation, with the reason and the
#: (property, printed operator, corrected operator) cases that show it.
DEPARTURES: list[tuple[str, str, tuple[str, str, str] | str]] = [
    (
        "(12)-(13)",
        "the trailing factor is U^T, not U: (WQ)^+W = (SQ_u)^+ S U^T with Q_u = U^T Q",
        ("left_at_projector", "printed (12)-(13) (U for U^T)", "continuous_inverse_left"),
    ),
    (
        "(16)",
        "the projector recursion P^i = P^{i-1} - J_i^{P(+)} J_i is neither symmetric nor the "
        "null-space projector of the stacked Jacobian; implemented: the mixture "
        "U(S - sum_S w_S (J U D_S)^+(J U D_S))U^T, equal to P - (JP)^+JP at binary values",
        ("hierarchy_binary", "printed (16) recursion", "continuous"),
    ),
    (
        "(16)",
        "same recursion at continuous activations: the printed form leaves the symmetric "
        "matrices with spectrum in [0, 1] that the next level's inverse needs",
        ("hierarchy_projectors", "printed (16) recursion", "continuous"),
    ),
    (
        "(21)",
        "the torque of level i must be projected, N_{i-1}^T J_i^T Lambda_{i|i-1}, and "
        "Omega_{i|i-1} = J_i A^-1 N_{i-1}^T J_i^T (printed without N^T and without the last "
        "transpose); b is the level's own b_i",
        ("dynamic_consistency", "printed (21)", "continuous"),
    ),
    (
        "(22)-(24)",
        "with eq. (17), e'' + b = J A^-1 tau, the law maps (e''* + b), not (e''* - b)",
        ("task_acceleration", "printed (22)-(24): -b", "corrected (24): +b"),
    ),
    ("(25)", "J^T N_(+) is J^T Lambda_(+) of eq. (24)", "typesetting"),
    (
        "(30)-(31)",
        "the continuous inverse sign is lost in print: tau_i = tau_{i-1} + sqrt(A) "
        "(J_i A^-1/2)^{N_(+)(+)} (e''_i* + b_i - J_i A^-1 tau_{i-1}); implemented with "
        "the Cholesky factor of A (same torque: the inverse is covariant under "
        "orthogonal changes of coordinates)",
        ("osc_agreement", "printed (21)", "continuous"),
    ),
    (
        "(5), (15), (16)",
        "(5) has J_1 for J_1^+; (15)-(16) write e* for the task velocity e'*",
        "typesetting",
    ),
    (
        "(3)/(7) assumption",
        "each subset matrix must keep a constant rank: where J_2 u_j crosses 0 "
        "for an eigen-direction u_j of P with a fractional eigenvalue, the "
        "undamped law has a pole; the damped option removes the pole, but the exact "
        "projectors it keeps (departure 8) still jump where a subset matrix changes rank "
        "(a bounded jump, 0.11 rad/s on the suite's path over rank-deficient levels: "
        "`stack_continuity [continuous(damping=0.05), rank change]`, expected to fail; "
        "the damped case that passes is over well-conditioned levels)",
        ("stack_continuity", "continuous", "continuous(damping=0.05)"),
    ),
    (
        "damping (not in the paper)",
        "with damping lam > 0 the command uses the damped subset inverses but the "
        "projectors the undamped ones: a damped I - J#J is not a projector and the levels "
        "below leak into the ones above (force scenario: visual error stalled at 1.2e-4 "
        "under the posture, 1e-9 with exact projectors); at binary values the damped law "
        "is then the damped pinv and the HQP's damped cascade",
        (
            "strict_priority_damped",
            "projectors from the damped inverse",
            "continuous(damping=0.05)",
        ),
    ),
    (
        "(13) definition",
        "with a repeated eigenvalue of W inside (0, 1) the sum depends on the "
        "eigenbasis chosen in that eigenspace; diagonal W uses the canonical basis",
        "tests/test_operators.py::test_repeated_eigenvalue_depends_on_basis",
    ),
    (
        "gravity",
        "bias forces compensated outside the hierarchy (tau = A qdd + b) instead of inside "
        "every b_i; equal when the stack constrains all joints",
        "tests/test_stack.py::test_gravity_compensated_outside_hierarchy",
    ),
]


def _progress(i: int, n: int, label: str) -> None:
    width = 30
    done = int(width * i / max(n, 1))
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} {label[:60]:<60}")
    sys.stderr.flush()


def run_verify(
    out: str | Path = "reports/verify", profile: str | None = None, robustness: bool = False
) -> int:
    """Run every case, write ``report.md`` and ``report.json`` in ``out``; return 0 when
    every case behaved as expected (library forms pass, known-bad operators caught)."""
    name = active_profile(profile)
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    all_cases = cases()
    results: list[CaseResult] = []
    t0 = time.perf_counter()
    for i, case in enumerate(all_cases):
        _progress(i, len(all_cases), f"{case.prop} [{case.operator}]")
        results.append(run_case(case, name))
    _progress(len(all_cases), len(all_cases), "done")
    sys.stderr.write("\n")
    elapsed = time.perf_counter() - t0
    extra: dict = {}
    if robustness:
        try:
            from contopt.verification.robustness import run_robustness  # type: ignore[import-not-found]

            extra["robustness"] = run_robustness(outdir)
        except ImportError:
            extra["robustness"] = "not available in this version"
    meta = {
        "contopt": contopt.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "profile": name,
        "hypothesis_settings": {k: v for k, v in PROFILES[name].items()},
        "seconds": elapsed,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    payload = {"meta": meta, "results": [r.to_dict() for r in results], **extra}
    (outdir / "report.json").write_text(json.dumps(payload, indent=2, default=str))
    md = render_markdown(results, meta)
    rob = extra.get("robustness")
    if isinstance(rob, dict):
        from contopt.verification.robustness.report import markdown_section

        md += "\n" + markdown_section(rob)
    (outdir / "report.md").write_text(md)
    bad = [r for r in results if not r.as_expected]
    print(f"verification report written to {outdir.resolve()}")
    print(
        f"{len(results)} cases, {len(results) - len(bad)} as expected, {len(bad)} not "
        f"({elapsed:.0f} s, profile {name})"
    )
    for r in bad:
        print(f"  UNEXPECTED: {r.prop} [{r.operator}] expected {r.expect}: {r.message}")
    rob_bad = isinstance(rob, dict) and not rob["ok"]
    if isinstance(rob, dict):
        failed = [k for k, v in rob.items() if isinstance(v, dict) and v.get("ok") is False]
        print(f"robustness: {'FAIL in ' + ', '.join(failed) if rob_bad else 'pass'}")
    return 0 if not (bad or rob_bad) else 1


def _cell(r: CaseResult) -> str:
    verdict = "pass" if r.held else "FAIL"
    mark = "" if r.as_expected else " (unexpected)"
    return f"{verdict}{mark}"


def render_markdown(results: list[CaseResult], meta: dict) -> str:
    """The report as Markdown: summary table, departures, counterexamples."""
    lines = [
        "# contopt verification report",
        "",
        f"contopt {meta['contopt']}, Python {meta['python']}, numpy {meta['numpy']}, "
        f"profile `{meta['profile']}`, {meta['date']}, {meta['seconds']:.0f} s.",
        "",
        "Each property is run by hypothesis on each operator listed. `expected` is `pass` for "
        "the library's forms and `fail` for the known-bad operators (the plain "
        "pseudo-inverse `pinv(HJ)H`, the printed equations): the suite must catch them, "
        "which shows its properties can fail.",
        "",
        "| property | operator | expected | result | examples | time [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r.prop} | {r.operator} | {r.expect} | {_cell(r)} | {r.examples} | "
            f"{r.seconds:.2f} |"
        )
    n_ok = sum(r.as_expected for r in results)
    lines += [
        "",
        f"**{n_ok} / {len(results)} cases as expected.**",
        "",
        "## Departures from the printed equations",
        "",
        "| equation | what the code does instead, and why | printed form | corrected form |",
        "|---|---|---|---|",
    ]
    by_key = {(r.prop, r.operator): r for r in results}
    for eq, why, pair in DEPARTURES:
        if isinstance(pair, str):
            lines.append(f"| {eq} | {why} | ({pair}) | |")
            continue
        prop, bad, good = pair
        rb, rg = by_key.get((prop, bad)), by_key.get((prop, good))
        fb = "FAILS" if rb is not None and not rb.held else ("passes?" if rb else "not run")
        fg = "passes" if rg is not None and rg.held else ("FAILS" if rg else "not run")
        lines.append(f"| {eq} | {why} | `{bad}`: {fb} `{prop}` | `{good}`: {fg} |")
    lines += [
        "",
        "## Counterexamples (the first found; the thorough profile shrinks them)",
        "",
    ]
    for r in results:
        if r.held:
            continue
        lines += [
            f"### {r.prop} on `{r.operator}` (expected {r.expect})",
            "",
            f"{r.message}",
            "",
            "```",
            f"{r.counterexample}",
            "```",
            "",
        ]
    lines += [
        "## Measured figures (largest over the examples of each passing case)",
        "",
        "| property | operator | figures |",
        "|---|---|---|",
    ]
    for r in results:
        if r.held and r.figures:
            figs = ", ".join(f"{k}={v:.3g}" for k, v in sorted(r.figures.items()))
            lines.append(f"| {r.prop} | {r.operator} | {figs} |")
    return "\n".join(lines) + "\n"
