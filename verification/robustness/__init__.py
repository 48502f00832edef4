"""``contopt verify --robustness``: the hardening campaigns, their figures and report.

Eight campaigns, each a function of a :class:`RobustnessConfig` returning its figures
(counts, rates, times) as a JSON-ready dict; every case runs in a worker process of
:func:`~contopt.runtime.processes.run_isolated`, so that a crash or a hang in a backend is counted
against that case only.

1. :func:`malformed_campaign`: the seeded malformed-input catalogue of
   :mod:`.inputs` against every public entry point and every registered solver.
   Target: every malformed call raises a contopt error (no foreign exception, no
   crash, no silent answer), every control answers.
2. :func:`agreement_campaign`: the ``hqp-*`` backends on random feasible stacks, at
   default and high-accuracy settings, against the exact cascade (:mod:`.agree`).
3. :func:`nan_campaign`: NaN in the data or in a solver's result is a contopt error
   before any command (:mod:`.faults`).
4. :func:`infeasible_campaign`: an infeasible level in a 3-level stack is reported with
   its index (``wqp-*``) or as the documented soft violation (``hqp-*``), in bounded time.
5. :func:`outside_campaign`: a start beyond the joint limits is pulled back (or a named
   error), never a foreign exception.
6. :func:`command_line_campaign`: bad flags, missing or malformed scenario files and
   commands killed half-way, each ``contopt`` command in a subprocess of its own
   (:mod:`.cli`).
7. :func:`soak_campaign`: one solver instance per law driven for 10^6 control steps
   (memory, re-checked answers) and a 10-minute simulation per law (no drift of its
   cycles' metrics), in this process (:mod:`.soak`).
8. :func:`conditioning_campaign`: every law at scales from 1e-300 to 1e299 (and refused
   at 1e305) and on near-singular stacks (smallest singular values 1e-4 to 1e-10, free
   and under active constraints) against the exact answers (:mod:`.conditioning`).

:func:`run_robustness` runs them all and writes ``robustness.json``, ``robustness.md``
and two PNG figures in ``<out>/robustness``.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import contopt
from contopt.runtime.processes import Outcome, PoolStats, run_isolated
from contopt.verification.robustness import agree as ra
from contopt.verification.robustness import faults as rf
from contopt.verification.robustness import inputs as ri


@dataclass(frozen=True)
class RobustnessConfig:
    """Sizes of the campaigns.

    ``solvers``/``backends`` default to every registered solver / ``hqp-*`` backend.
    """

    cases: int = 3000
    stacks: int = 300
    seed: int = 0
    workers: int = 2
    solvers: tuple[str, ...] | None = None
    backends: tuple[str, ...] | None = None
    timeout_s: float = 30.0
    #: The soak campaign (:mod:`.soak`): control steps per law, simulated seconds per
    #: law (0: no simulation).
    soak_steps: int = 1_000_000
    soak_seconds: float = 600.0
    #: The command-line campaign's whole catalogue (False: one case of each class).
    cli_full: bool = True

    def solver_names(self) -> list[str]:
        return list(self.solvers) if self.solvers is not None else contopt.available_solvers()

    def backend_names(self) -> list[str]:
        return list(self.backends) if self.backends is not None else ra.backends()


FULL = RobustnessConfig()


def warm_up(solvers: list[str]) -> None:
    """Import every backend in this process before the workers fork from it."""
    for name in solvers:
        try:
            contopt.make_solver(name)
        except contopt.ContoptError:
            pass


def _pool(
    func: Any, specs: list[Any], cfg: RobustnessConfig, per_case: bool = False
) -> tuple[list[Outcome], PoolStats]:
    return run_isolated(
        func, specs, workers=cfg.workers, timeout_s=cfg.timeout_s, per_case=per_case
    )


def _pool_figures(stats: PoolStats, workers: int, per_case: bool = False) -> dict[str, Any]:
    return {
        "seconds": stats.seconds,
        "workers": workers,
        "isolation": "one process per case" if per_case else "restartable worker processes",
        "processes_started": stats.workers_started,
        "worker_restarts": 0 if per_case else max(0, stats.workers_started - workers),
        "crashes": stats.crashes,
        "timeouts": stats.timeouts,
    }


def _failed(o: Outcome) -> dict[str, Any]:
    """A crash, a timeout or a case function that raised, as a result dict."""
    error = f"{o.status}: {o.error}" if o.error else f"{o.status} (exit code {o.exitcode})"
    return {"outcome": o.status, "error": error, "message": ""}


# ------------------------------------------------------------------ 1. malformed inputs


def malformed_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """Every probe of :func:`~.inputs.catalogue` in turn, ``cfg.cases`` cases."""
    solvers = tuple(cfg.solver_names())
    warm_up(list(solvers))
    probes = ri.catalogue(solvers)
    order = ri.case_order(cfg.seed, len(probes))
    specs = [(cfg.seed, i, solvers) for i in range(cfg.cases)]
    outcomes, stats = _pool(ri.run_case, specs, cfg, per_case=True)
    rows = []
    for o in outcomes:
        if o.status == "done":
            r = dict(o.value)
        else:
            p = probes[int(order[o.index % len(probes)])]
            r = {"probe": ri._probe_dict(p), **_failed(o)}
        r["index"] = o.index
        rows.append(r)
    malformed = [r for r in rows if not r["probe"]["control"]]
    controls = [r for r in rows if r["probe"]["control"]]
    counts = Counter(r["outcome"] for r in malformed)
    by_entry: dict[str, Counter] = {}
    for r in malformed:
        by_entry.setdefault(r["probe"]["entry"], Counter())[r["outcome"]] += 1
    non_ok = [_row(r) for r in malformed if r["outcome"] != "contopt"]
    non_ok += [_row(r) for r in controls if r["outcome"] != "answer"]
    n = len(malformed)
    figures = {
        "cases": len(rows),
        "malformed": n,
        "controls": len(controls),
        "distinct_probes": len(probes),
        "probes_covered": len({int(order[i % len(probes)]) for i in range(cfg.cases)}),
        "outcomes": {
            k: counts.get(k, 0) for k in ("contopt", "foreign", "answer", "crash", "timeout")
        },
        "contopt_rate": counts.get("contopt", 0) / n if n else None,
        "controls_answered": sum(r["outcome"] == "answer" for r in controls),
        "error_types": dict(Counter(r["error"] for r in malformed if r["outcome"] == "contopt")),
        "by_entry": {e: dict(c) for e, c in sorted(by_entry.items())},
        "non_ok": non_ok,
        **_pool_figures(stats, cfg.workers, per_case=True),
    }
    figures["cases_per_second"] = len(rows) / max(stats.seconds, 1e-9)
    figures["ok"] = not non_ok
    return figures


def _row(r: dict[str, Any]) -> dict[str, Any]:
    p = r["probe"]
    keys = ("index", "outcome", "error", "message", "where")
    return {"entry": p["entry"], "argument": p["argument"], "defect": p["defect"]} | {
        k: r.get(k) for k in keys
    }


# ------------------------------------------------------------------ 2. agreement


def agreement_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """Every ``hqp-*`` backend, default and high accuracy, on ``cfg.stacks`` stacks."""
    names = cfg.backend_names()
    warm_up([f"hqp-{b}" for b in names])
    specs = [
        (cfg.seed, i, b, a)
        for i in range(cfg.stacks)
        for b in names
        for a in ("default", "high")
        if ra.settings_of(b, a) is not None
    ]
    outcomes, stats = _pool(ra.solve_case, specs, cfg)
    results = {}
    for o in outcomes:
        _, i, b, a = o.spec
        results[(i, b, a)] = o.value if o.status == "done" else {"x": None, **_failed(o)}
    table = ra.summarise(cfg.seed, cfg.stacks, results)
    ok = all(
        r.get("mismatch", 0) == 0 and not any("foreign" in str(w.get("error")) for w in r["not_ok"])
        for d in table.values()
        for r in d.values()
        if "mismatch" in r
    )
    # the projection laws on duplicated rows against their references (issue 26)
    dup = ra.duplicated_rows(cfg.seed, min(cfg.stacks, 320))
    ok = ok and dup["ok"]
    return {
        "duplicated_rows": dup,
        "stacks": cfg.stacks,
        "equality_stacks": sum(ra.is_equality(i) for i in range(cfg.stacks)),
        "inequality_stacks": sum(not ra.is_equality(i) for i in range(cfg.stacks)),
        "reference": "pinv hierarchy on task stacks; median of the high-accuracy answers on "
        "stacks with inequalities",
        "tolerances": {b: ra.AGREEMENT[b] for b in names},
        "inequality_factor": ra.INEQUALITY_FACTOR,
        "backends": table,
        "ok": ok,
        **_pool_figures(stats, cfg.workers),
    }


# ------------------------------------------------------------------ 3-5. faults


def _per_solver(
    specs: list[Any], outcomes: list[Outcome], judge: Any
) -> tuple[dict[str, dict[str, Any]], list[dict[str, Any]]]:
    table: dict[str, dict[str, Any]] = {}
    non_ok: list[dict[str, Any]] = []
    for spec, o in zip(specs, outcomes, strict=True):
        r = o.value if o.status == "done" else _failed(o)
        good, why = judge(spec, r)
        t = table.setdefault(
            spec[0], {"cases": 0, "ok": 0, "max_seconds": 0.0, "errors": Counter()}
        )
        t["cases"] += 1
        t["ok"] += good
        t["max_seconds"] = max(t["max_seconds"], float(r.get("seconds", o.seconds)))
        if r.get("error"):
            t["errors"][r["error"]] += 1
        if not good:
            non_ok.append({"spec": list(spec), "why": why, "message": r.get("message", "")})
    for t in table.values():
        t["errors"] = dict(t["errors"])
    return table, non_ok


def _judge_nan(spec: Any, r: dict[str, Any]) -> tuple[bool, str]:
    if r.get("outcome") == "contopt":
        return True, ""
    return False, f"{r.get('outcome')}: {r.get('error') or 'a command was returned'}"


def nan_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """NaN in a Jacobian, a reference, a sensor value, an inertia, a solver's result."""
    solvers = cfg.solver_names()
    warm_up(solvers)
    specs = rf.nan_specs(solvers)
    outcomes, stats = _pool(rf.nan_case, specs, cfg)
    table, non_ok = _per_solver(specs, outcomes, _judge_nan)
    places: dict[str, Counter] = {}
    for spec, o in zip(specs, outcomes, strict=True):
        err = o.value.get("error") if o.status == "done" else o.status
        places.setdefault(spec[2], Counter())[str(err)] += 1
    return {
        "cases": len(specs),
        "caught": sum(t["ok"] for t in table.values()),
        "by_place": {k: dict(v) for k, v in places.items()},
        "solvers": table,
        "non_ok": non_ok,
        "ok": not non_ok,
        **_pool_figures(stats, cfg.workers),
    }


def infeasible_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """An infeasible level at every index of a 3-level stack, for every QP solver."""
    solvers = cfg.solver_names()
    warm_up(solvers)
    specs = rf.infeasible_specs(solvers)
    outcomes, stats = _pool(rf.infeasible_case, specs, cfg)
    table, non_ok = _per_solver(specs, outcomes, rf.judge_infeasible)
    secs = [float(o.value.get("seconds", o.seconds)) if o.value else o.seconds for o in outcomes]
    return {
        "cases": len(specs),
        "as_documented": sum(t["ok"] for t in table.values()),
        "max_seconds": max(secs, default=0.0),
        "expected_violation": rf.EXPECTED_VIOLATION,
        "solvers": table,
        "non_ok": non_ok,
        "ok": not non_ok,
        **_pool_figures(stats, cfg.workers),
    }


def _judge_outside(spec: Any, r: dict[str, Any]) -> tuple[bool, str]:
    if r.get("outcome") == "answer":
        if r.get("finite") and r.get("pulls_back"):
            return True, ""
        return False, f"command does not pull back (min rate {r.get('min_rate')})"
    if r.get("outcome") == "contopt":
        return True, ""  # a named error is a defined outcome
    return False, f"{r.get('outcome')}: {r.get('error')}"


def outside_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """A start beyond the joint limits, for every solver, at both levels."""
    solvers = cfg.solver_names()
    warm_up(solvers)
    specs = rf.outside_specs(solvers)
    outcomes, stats = _pool(rf.outside_case, specs, cfg)
    table, non_ok = _per_solver(specs, outcomes, _judge_outside)
    for spec, o in zip(specs, outcomes, strict=True):
        t = table[spec[0]]
        r = o.value if o.status == "done" else {}
        t["pulled_back"] = t.get("pulled_back", 0) + bool(r.get("pulls_back"))
        t["named_errors"] = t.get("named_errors", 0) + (r.get("outcome") == "contopt")
        ratio = r.get("min_rate_ratio")
        if ratio is not None:
            t["min_rate_ratio"] = min(t.get("min_rate_ratio", float("inf")), ratio)
    return {
        "cases": len(specs),
        "pulled_back": sum(t["pulled_back"] for t in table.values()),
        "named_errors": sum(t["named_errors"] for t in table.values()),
        "solvers": table,
        "non_ok": non_ok,
        "ok": not non_ok,
        **_pool_figures(stats, cfg.workers),
    }


# ------------------------------------------------------------------ all of them


def command_line_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """The command line in real subprocesses (:mod:`.cli`)."""
    from contopt.verification.robustness.cli import cli_campaign

    return cli_campaign(full=cfg.cli_full, timeout_s=max(cfg.timeout_s, 120.0))


def soak_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """One solver instance per law for ``cfg.soak_steps`` steps, and exp1 for
    ``cfg.soak_seconds`` of simulated time per law (:mod:`.soak`)."""
    from contopt.verification.robustness import soak

    return soak.soak_campaign(cfg.soak_steps, cfg.soak_seconds, seed=cfg.seed)


def conditioning_campaign(cfg: RobustnessConfig = FULL) -> dict[str, Any]:
    """Every law at any scale and on near-singular stacks (:mod:`.conditioning`), one
    worker case per law."""
    from contopt.verification.robustness import conditioning as rc

    names = cfg.solver_names()
    warm_up(names)
    outcomes, stats = _pool(rc.law_rows, [(n, cfg.seed) for n in names], cfg)
    per_law = []
    for name, o in zip(names, outcomes, strict=True):
        if o.status == "done":
            per_law.append(o.value)
        else:  # a crash or a timeout of a law is a failing row of each part
            why = {"law": name, "message": _failed(o)["error"]}
            per_law.append(
                {
                    "scale": [{**why, "outcome": "differs"}],
                    "singular": [{**why, "outcome": "wrong"}],
                }
            )
    out = rc.summarise(per_law, stats.seconds)
    out.update(_pool_figures(stats, cfg.workers))
    return out


CAMPAIGNS = {
    "malformed_inputs": malformed_campaign,
    "agreement": agreement_campaign,
    "nan_injection": nan_campaign,
    "infeasible_level": infeasible_campaign,
    "outside_limits": outside_campaign,
    "command_line": command_line_campaign,
    "soak": soak_campaign,
    "conditioning": conditioning_campaign,
}


def run_robustness(
    outdir: str | Path, config: RobustnessConfig = FULL, figures: bool = True
) -> dict[str, Any]:
    """Run every campaign; write ``robustness.json``, ``robustness.md`` and the PNGs in
    ``outdir/robustness``; return the figures (what ``report.json`` stores)."""
    from contopt.verification.robustness.report import markdown_section, plot_figures

    t0 = time.perf_counter()
    out: dict[str, Any] = {"config": asdict(config)}
    for name, campaign in CAMPAIGNS.items():
        out[name] = campaign(config)
    out["seconds"] = time.perf_counter() - t0
    out["ok"] = all(out[name]["ok"] for name in CAMPAIGNS)
    folder = Path(outdir) / "robustness"
    folder.mkdir(parents=True, exist_ok=True)
    if figures:
        out["figures"] = [str(p.relative_to(Path(outdir))) for p in plot_figures(out, folder)]
    (folder / "robustness.json").write_text(json.dumps(out, indent=2, default=str))
    local = {**out, "figures": [Path(f).name for f in out.get("figures", [])]}
    (folder / "robustness.md").write_text(markdown_section(local, level=1))
    return out
