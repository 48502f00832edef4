"""Markdown tables and PNG figures of the robustness campaigns.

The campaigns are those of :mod:`contopt.verification.robustness`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

OUTCOMES = ("contopt", "foreign", "answer", "crash", "timeout")
LABELS = {"answer": "silent"}


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _verdict(ok: bool) -> str:
    return "**pass**" if ok else "**FAIL**"


def _non_ok(rows: list[dict[str, Any]], keys: list[str], limit: int = 40) -> list[str]:
    if not rows:
        return ["Non-OK cases: none.", ""]
    out = [f"Non-OK cases ({len(rows)}):", ""]
    out += ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows[:limit]:
        out.append("| " + " | ".join(_fmt(r.get(k)).replace("|", "/") for k in keys) + " |")
    if len(rows) > limit:
        out.append(f"| ... {len(rows) - limit} more in robustness.json |" + " |" * (len(keys) - 1))
    return out + [""]


def _malformed(d: dict[str, Any], h: str) -> list[str]:
    o = d["outcomes"]
    out = [
        f"{h} 1. Malformed inputs: {_verdict(d['ok'])}",
        "",
        f"{d['cases']} cases ({d['malformed']} malformed, {d['controls']} well-formed controls) "
        f"drawn from {d['distinct_probes']} probes ({d['probes_covered']} covered), each case in "
        f"its own forked process ({d['processes_started']} processes, {d['workers']} at a "
        "time), "
        f"{d['seconds']:.1f} s ({d['cases_per_second']:.0f} cases/s).",
        "",
        "| contopt error | foreign exception | silent answer | crash | timeout "
        "| controls answered |",
        "|---|---|---|---|---|---|",
        f"| {o['contopt']} ({100 * (d['contopt_rate'] or 0):.1f} %) | {o['foreign']} "
        f"| {o['answer']} "
        f"| {o['crash']} | {o['timeout']} | {d['controls_answered']} / {d['controls']} |",
        "",
        "| entry point | cases | " + " | ".join(LABELS.get(k, k) for k in OUTCOMES) + " |",
        "|---|---|" + "---|" * len(OUTCOMES),
    ]
    for entry, c in d["by_entry"].items():
        cells = " | ".join(str(c.get(k, 0)) for k in OUTCOMES)
        out.append(f"| `{entry}` | {sum(c.values())} | {cells} |")
    types = ", ".join(f"{k}: {v}" for k, v in sorted(d["error_types"].items()))
    out += ["", f"contopt errors by type: {types}.", ""]
    return out + _non_ok(d["non_ok"], ["entry", "argument", "defect", "outcome", "error", "where"])


def _agreement(d: dict[str, Any], h: str) -> list[str]:
    out = [
        f"{h} 2. Cross-solver agreement: {_verdict(d['ok'])}",
        "",
        f"{d['stacks']} random feasible stacks (7 joints, 3 levels; {d['equality_stacks']} of "
        f"tasks only, {d['inequality_stacks']} with inequalities), {d['seconds']:.1f} s. "
        f"Reference: {d['reference']}. An answer agrees when |x - ref|_inf <= tol (1 + "
        f"|ref|_inf), tol per backend (x{d['inequality_factor']:g} with inequalities). "
        "*re-check rejected*: QP answers the backend called solved that contopt's checks "
        "refused (the retry may have saved the step); *KKT flagged*: accepted answers the "
        "optional KKT check (`check_kkt=True`, off by default) would refuse; *errors*: steps "
        "that raised (a named SolverError).",
        "",
        "| backend | accuracy | stacks | agree | pass rate | mismatch | errors | median err "
        "| max err | tol | QP solves | re-check rejected | KKT flagged | backend failed "
        "| max time [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b, runs in d["backends"].items():
        for acc, r in runs.items():
            if "stacks" not in r:
                out.append(f"| {b} | {acc} | {r.get('note', '-')} |" + " |" * 12)
                continue
            out.append(
                f"| {b} | {acc} | {r['stacks']} | {r['agree']} "
                f"| {100 * (r['pass_rate'] or 0):.1f} % "
                f"| {r['mismatch']} | {r['errors']} | {_fmt(r['median_error'], 2)} "
                f"| {_fmt(r['max_error'], 2)} | {d['tolerances'][b]:g} | {r['qp_attempts']} "
                f"| {r['recheck_rejected']} | {r['kkt_flagged']} | {r['backend_failed']} "
                f"| {1e3 * r['max_seconds']:.0f} |"
            )
    rows = [
        {"backend": b, "accuracy": a, **w}
        for b, runs in d["backends"].items()
        for a, r in runs.items()
        for w in r.get("not_ok", [])
    ]
    keys = ["backend", "accuracy", "stack", "error", "relative_error", "message"]
    return out + [""] + _non_ok(rows, keys, limit=20)


def _solver_table(d: dict[str, Any], extra: list[tuple[str, str]]) -> list[str]:
    head = ["solver", "cases", "ok", *(t for _, t in extra), "max time [ms]", "errors"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s, t in d["solvers"].items():
        errs = ", ".join(f"{k}: {v}" for k, v in sorted(t["errors"].items())) or "-"
        cells = [s, t["cases"], t["ok"], *(t.get(k) for k, _ in extra)]
        cells += [f"{1e3 * t['max_seconds']:.0f}", errs]
        out.append("| " + " | ".join(_fmt(c) for c in cells) + " |")
    return out + [""]


def _nan(d: dict[str, Any], h: str) -> list[str]:
    out = [
        f"{h} 3. NaN injection: {_verdict(d['ok'])}",
        "",
        f"{d['cases']} cases, {d['caught']} ended in a contopt error before any command "
        f"({d['seconds']:.1f} s). NaN in a Jacobian, a reference or bound, a sensor value "
        "(an inequality's value), an inertia, entered through `trusted()`, at each of 3 "
        "levels; and NaN in each solver's own result (a backend patched to return NaN with "
        "a solved status; the continuous/pinv kernels patched).",
        "",
        "| place | outcome counts |",
        "|---|---|",
    ]
    for place, c in d["by_place"].items():
        out.append(f"| {place} | " + ", ".join(f"{k}: {v}" for k, v in sorted(c.items())) + " |")
    out.append("")
    return out + _solver_table(d, []) + _non_ok(d["non_ok"], ["spec", "why", "message"])


def _infeasible(d: dict[str, Any], h: str) -> list[str]:
    ev = ", ".join(f"{k}: {v:.6g}" for k, v in d["expected_violation"].items())
    out = [
        f"{h} 4. Infeasible level: {_verdict(d['ok'])}",
        "",
        f"{d['cases']} cases (every QP solver, velocity and torque, infeasible level 0, 1 or "
        "2, contradictory within the level or with the level above): "
        f"{d['as_documented']} as documented, slowest {1e3 * d['max_seconds']:.0f} ms. "
        "wqp-*: InfeasibleProblem with `level` = that index; hqp-*: an answer with the "
        f"level's least violation in `info['violations']` ({ev}) and the others at their "
        "optimum.",
        "",
    ]
    return out + _solver_table(d, []) + _non_ok(d["non_ok"], ["spec", "why", "message"])


def _outside(d: dict[str, Any], h: str) -> list[str]:
    out = [
        f"{h} 5. Start outside the joint limits: {_verdict(d['ok'])}",
        "",
        f"{d['cases']} cases (every solver, velocity and torque, joints 0.05 and 10 ranges "
        "beyond their limits, lower tasks pushing outwards): "
        f"{d['pulled_back']} pulled every violated joint back, {d['named_errors']} ended in "
        "a named error. *min rate ratio*: the smallest inward joint velocity over "
        "`gain * violation` (the damper's rate; velocity level).",
        "",
    ]
    extra = [
        ("pulled_back", "pulled back"),
        ("named_errors", "named errors"),
        ("min_rate_ratio", "min rate ratio"),
    ]
    return out + _solver_table(d, extra) + _non_ok(d["non_ok"], ["spec", "why", "message"])


def _command_line(d: dict[str, Any], h: str) -> list[str]:
    out = [
        f"{h} 6. The command line: {_verdict(d['ok'])}",
        "",
        f"{d['cases']} commands, each in its own subprocess through the `contopt` launcher "
        f"({d['seconds']:.0f} s): {d['passed']} gave the expected exit status with one line "
        "on stderr naming the problem (for a scenario file: the file, the field and what "
        "was expected) and no traceback; the commands interrupted half-way left no "
        "`metrics.json` / `index.html` behind; a report whose stored run was corrupted "
        "made that run again. By class: "
        + ", ".join(
            f"{k} {sum(r['ok'] for r in d['rows'] if r.get('kind') == k)}/"
            f"{sum(r.get('kind') == k for r in d['rows'])}"
            for k in dict.fromkeys(r.get("kind", "usage") for r in d["rows"])
        )
        + ".",
        "",
        "| class | case | command | status | message | ok |",
        "|---|---|---|---|---|---|",
    ]
    for r in d["rows"]:
        msg = r["message"].replace("|", "\\|")
        if len(msg) > 110:
            msg = msg[:107] + "..."
        ok = "yes" if r["ok"] else "NO: " + "; ".join(r["problems"])
        cmd = r["command"].replace("|", "\\|")
        kind = r.get("kind", "usage")
        out.append(f"| {kind} | {r['case']} | `{cmd}` | {r['status']} | {msg} | {ok} |")
    return out + [""]


def markdown_section(d: dict[str, Any], level: int = 2) -> str:
    """The robustness figures as Markdown (``level``: heading level of the title)."""
    h, hh = "#" * level, "#" * (level + 1)
    c = d["config"]
    lines = [
        f"{h} Robustness ({_verdict(d['ok'])})",
        "",
        f"`contopt verify --robustness`: seed {c['seed']}, {c['workers']} worker processes, "
        f"{d['seconds']:.0f} s in all.",
        "",
    ]
    lines += _malformed(d["malformed_inputs"], hh)
    lines += _agreement(d["agreement"], hh)
    lines += _nan(d["nan_injection"], hh)
    lines += _infeasible(d["infeasible_level"], hh)
    lines += _outside(d["outside_limits"], hh)
    if "command_line" in d:
        lines += _command_line(d["command_line"], hh)
    if "soak" in d:
        lines += _soak(d["soak"], hh)
    if "conditioning" in d:
        lines += _conditioning(d["conditioning"], hh)
    for fig in d.get("figures", []):
        lines += [f"![{Path(fig).stem}]({fig})", ""]
    return "\n".join(lines) + "\n"


def _conditioning(d: dict[str, Any], hh: str) -> list[str]:
    """Campaign 8: scales and near-singular stacks, counts per law and outcome."""
    lines = [
        f"{hh} 8. Scales and near-singular stacks ({_verdict(d['ok'])})",
        "",
        "Scales: a level's rows and target times c (the posture too for the weighted QPs, "
        "whose levels are weighted by their scale), c from 1e-300 to 1e299 (entries below "
        "the accepted 1e300) and 1e305 (must be refused); `equal` to 10x the law's "
        "tolerance, `refused` a named error beyond the accepted range, `damped` the "
        "weighted QPs' absolute damping below c = 1 (their definition). Near-singular: a "
        "consistent 4 x 7 task of smallest singular value 1e-4 to 1e-10 over a posture "
        "(free) and, for hqp-*, under a top inequality active at the task's level or the "
        "posture's; `accurate` within 1e3 eps / sigma plus 10x the accuracy the answer "
        "states (`info['accuracy']`), `listed` named in `info['inaccurate_levels']`, "
        "`error` a named error, `wrong` silent; the weighted QPs are not lexicographic "
        f"(`weighted`, recorded). {d['seconds']:.1f} s.",
        "",
        "| law | scale cases: outcomes | near-singular cases: outcomes | worst near-singular "
        "error / its bound |",
        "|---|---|---|---|",
    ]
    laws = list(dict.fromkeys(r["law"] for r in d["scale"]["rows"]))
    for law in laws:
        cells = []
        for part in ("scale", "singular"):
            rows = [r for r in d[part]["rows"] if r["law"] == law]
            counts: dict[str, int] = {}
            for r in rows:
                counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
            cells.append(", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
        ratios = [
            r["error"] / r["bound"]
            for r in d["singular"]["rows"]
            if r["law"] == law and r.get("bound") and r["outcome"] != "weighted"
        ]
        worst = f"{max(ratios):.2g}" if ratios else "-"
        lines.append(f"| {law} | {cells[0]} | {cells[1]} | {worst} |")
    bad = d["scale"]["non_ok"] + d["singular"]["non_ok"]
    for r in bad[:40]:
        lines.append(f"- failing: {r}")
    return lines + [""]


def _soak(d: dict[str, Any], hh: str) -> list[str]:
    """The soak campaign: steps per law (memory, re-checks, bands entered) and the long
    simulations (completion, drift)."""
    lines = [
        f"{hh} 7. Soak ({_verdict(d['ok'])})",
        "",
        f"One solver instance per law on a changing prepared stack; memory growth bound "
        f"{d['max_growth_mb']:g} MB, re-check tolerance {d['recheck_tol']:g} (relative, "
        f"against the law's NumPy reference; a QP law's: its backend's declared agreement), "
        f"drift tolerance {d['drift_tol']:g}.",
        "",
        "| law | steps | us/step | RSS start [MB] | growth [MB] | worst re-check | "
        "band entries / exits |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["steps"]:
        lines.append(
            f"| {r['law']} | {r['steps']} | {r['us_per_step']:.1f} | {r['rss_start_mb']:.1f} "
            f"| {r['growth_mb']:.2f} | {r['max_recheck_error']:.2g} | "
            f"{r['band_entries']} / {r['band_exits']} |"
        )
    if d["simulation"]:
        lines += [
            "",
            "| law | simulated [s] | cycles | wall [s] | x real time | complete | "
            "largest violation [rad] | drift |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in d["simulation"]:
            lines.append(
                f"| {r['law']} | {r['sim_seconds']:g} | {r['cycles']} | {r['wall_seconds']:.1f} "
                f"| {r['realtime_factor']:.1f} | {r['complete']} | {r['max_violation']:.2g} "
                f"| {r['drift']:.2g} |"
            )
    return [*lines, ""]


def plot_figures(d: dict[str, Any], folder: Path) -> list[Path]:
    """Outcomes per entry point, and the agreement errors per backend (PNG files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    paths = []
    m = d["malformed_inputs"]["by_entry"]
    entries = list(m)
    colours = {
        "contopt": "#4c9f70",
        "foreign": "#d1495b",
        "answer": "#edae49",
        "crash": "#30343f",
        "timeout": "#8d6a9f",
    }
    fig, ax = plt.subplots(figsize=(8, 0.32 * len(entries) + 1.2))
    left = np.zeros(len(entries))
    for k in OUTCOMES:
        v = np.array([m[e].get(k, 0) for e in entries], dtype=float)
        ax.barh(entries, v, left=left, color=colours[k], label=LABELS.get(k, k))
        left += v
    ax.invert_yaxis()
    ax.set_xlabel("cases")
    ax.set_title("Malformed inputs: outcome per entry point")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    paths.append(folder / "malformed_inputs.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    a = d["agreement"]
    names = list(a["backends"])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    x = np.arange(len(names))
    for off, acc, col in ((-0.2, "default", "#00798c"), (0.2, "high", "#d1495b")):
        vals = [a["backends"][b].get(acc, {}).get("max_error") for b in names]
        ax.bar(
            x[[v is not None for v in vals]] + off,
            [v for v in vals if v is not None],
            width=0.38,
            color=col,
            label=f"max error, {acc}",
        )
    tol = [a["tolerances"][b] * a["inequality_factor"] for b in names]
    ax.scatter(x, tol, marker="_", s=400, color="k", label="tolerance (with inequalities)")
    ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=30)
    ax.set_ylabel("|x - ref|_inf / (1 + |ref|_inf)")
    ax.set_title(f"hqp-* agreement on {a['stacks']} random stacks")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(folder / "agreement.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
