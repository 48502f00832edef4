"""``contopt report``: run the paper's experiments with every solver and write a comparison.

``contopt report [--scenarios ...] [--solvers ...] [--level ...] [--jobs N] [--quick]
[--out DIR] [--no-verify]`` writes into ``DIR`` (default ``reports/latest``):

* ``index.html`` (a self-contained page; figures as PNG files in ``figures/``) and
  ``report.md`` (the same content, for a repository);
* ``metrics.csv``: one row per scenario, level and solver with every metric (a solver
  that fails or is missing has its row, with ``failed`` giving the reason);
* ``config.json``: versions, seeds, the scenario files' text, solver settings, the
  command line;
* ``runs/``: the runs themselves (:mod:`contopt.report.runs`), reused by the next report
  in the same folder when their configuration has not changed;
* ``verify/``: the verification suite's report (``run_verify(profile="ci")``), unless
  ``--no-verify``; a fresh one (made by the same code) is reused.

Without arguments: every built-in scenario (and the variants of
:data:`DEFAULT_VARIANTS`: exp1 without its joint limits, the paper's Fig. 1; exp2 with
the limits under the task, Fig. 5; the pushes without their limits, the counterfactual
runs of the claims "locked because of the limit"; and, for a scenario with damping, the
same undamped, every law both ways) at its own level and at the other one where it makes
sense (:func:`default_levels`), with the solvers of :data:`DEFAULT_SOLVERS` that are
installed (``--solvers all``: every available one). Every run is at full length
(:data:`DEFAULT_SCALE` 1: the paper's durations, forces and gains); ``--duration-scale
S`` shortens every scenario by :meth:`Scenario.time_scaled` (the same path in
configuration space in a fraction of the time), and the page then says that its verdicts
are a preview. Every run is simulated to its end, whatever the machine's speed or load;
``--timeout S`` is a safety net (a run slower than S seconds of wall time is an error,
and the report exits non-zero). ``--quick``: each scenario at its own ``[quick]
duration_scale`` and its own level only, the main solvers (:data:`QUICK_SOLVERS`), a
preview.

A report killed half-way does not look complete: ``index.html`` and ``report.md`` are
removed when a report starts and written last, through a temporary file and a rename.
The pieces: :mod:`contopt.report.runs` (runs, cache, workers),
:mod:`contopt.report.figures` (the figures), :mod:`contopt.report.render` (the pictures
of the arm), :mod:`contopt.report.verify` (the verification summary),
:mod:`contopt.report.config` (``config.json``), :mod:`contopt.report.page` (the page's
content) and :mod:`contopt.report.write` (tables, Markdown, HTML).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

import contopt
from contopt.exceptions import InputError, SolverNotAvailable
from contopt.report import figures as figs
from contopt.report.config import make_config
from contopt.report.departures import check_claim_keys
from contopt.report.page import page, stem
from contopt.report.paper import draw_paper_figures
from contopt.report.render import GLStatus, key_instants, probe_gl, render_strips
from contopt.report.runs import (
    Extra,
    Progress,
    RunRecord,
    RunSpec,
    execute,
    failed_metrics,
    prune_cache,
)
from contopt.report.traces import keep_traces
from contopt.report.verify import fresh_verification, run_verification
from contopt.report.write import (
    fmt,
    status_of,
    to_html,
    to_markdown,
    write_atomic,
    write_csv,
)
from contopt.runtime.provenance import load_average

#: Variants run by default beside the built-in scenarios (when they exist): exp1 without
#: its joint-limit level is the paper's Fig. 1; exp2 with the joint limits under the
#: visual task is Fig. 5 ("the joint limits are then violated"), against Figs. 6-7 with
#: the limits on top; the pushes without their joint-limit level are the counterfactual
#: runs of the claims "locked because of the limit" (:attr:`Claim.counterfactual`).
DEFAULT_VARIANTS = {
    "exp1": ["limits_priority='none'"],
    "exp2": ["limits_priority='bottom'"],
    "force": ["limits_priority='none'"],
    "puma_force": ["limits_priority='none'"],
}
#: Built-in scenarios that are not the paper's and stay out of the default report: the
#: portable demonstration that runs on any arm (``--scenarios reach`` or ``--robot``).
NOT_IN_DEFAULT = ("reach",)
#: Time scale of the default report: a number, or "quick" for each scenario's own
#: ``[quick] duration_scale``. 1: the paper's claims are about its experiments at full
#: length (durations, forces, gains); a shortened run's verdicts are a preview (its page
#: says so), ``--quick`` or ``--duration-scale``.
DEFAULT_SCALE: float | str = 1.0
#: The main solvers of ``--quick`` (those installed are used).
QUICK_SOLVERS = ("continuous", "pinv", "hqp-daqp", "hqp-proxqp", "wqp-daqp")
#: The solvers of the default report: the two laws of the paper, the hierarchical QP on
#: the four backends people use for it (DAQP, the fastest exact active set here; ProxQP,
#: Pinocchio's; quadprog, the classic dense one; OSQP, the common first-order one) and the
#: weighted QP on two. Every installed backend is in the benchmarks (``contopt bench``) and
#: in the report with ``--solvers all``; the others take 2-10 times longer per step here
#: and would make most of the default report's time.
DEFAULT_SOLVERS = (
    "continuous",
    "pinv",
    "hqp-daqp",
    "hqp-proxqp",
    "hqp-quadprog",
    "hqp-osqp",
    "wqp-daqp",
    "wqp-proxqp",
)
LEVELS = ("velocity", "torque")


@dataclass
class ReportResult:
    """What :func:`build_report` made."""

    out: Path
    records: list[RunRecord]
    seconds: float
    gl: GLStatus | None
    verify: dict[str, Any]

    @property
    def failed(self) -> list[RunRecord]:
        """Runs that failed or diverged (results of their law, or run errors)."""
        return [r for r in self.records if status_of(r.metrics)]

    @property
    def errors(self) -> list[RunRecord]:
        """Runs that could not be made (``run_error``: a missing solver, a crash, a
        time-out, an exception outside the law): not results; the report says so at its
        top and ``contopt report`` exits 1."""
        return [r for r in self.records if r.metrics.get("run_error")]


# ---------------------------------------------------------------------- entry points
def main_report(args: argparse.Namespace) -> int:
    """``contopt report``: build the report from the parsed command line.

    Reads ``scenarios``, ``solvers``, ``level``, ``jobs``, ``quick``, ``out``,
    ``no_verify`` and, when the parser has them, ``duration_scale`` and ``timeout``.
    Returns 0, or 1 when a run could not be made (:attr:`ReportResult.errors`; the
    report is written and says which at its top).
    """
    cmd = "contopt " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else None
    res = build_report(
        out=args.out,
        scenarios=args.scenarios or None,
        solvers=args.solvers or None,
        levels=args.level or None,
        jobs=args.jobs,
        quick=args.quick,
        verify=not args.no_verify,
        duration_scale=getattr(args, "duration_scale", None),
        timeout=getattr(args, "timeout", None),
        command=cmd if cmd and " report" in cmd else None,
        robot=getattr(args, "robot", None),
    )
    n_reused = sum(r.cached for r in res.records)
    print(
        f"report written to {res.out / 'index.html'} ({len(res.records)} runs, {n_reused} "
        f"reused, {len(res.failed)} failed or diverged; {res.seconds:.0f} s)"
    )
    if res.errors:
        first = res.errors[0]
        print(
            f"contopt report: error: {len(res.errors)} of {len(res.records)} runs could not "
            f"be made (first: {first.spec.label}: {first.metrics['run_error']}); "
            f"see the top of {res.out / 'index.html'}",
            file=sys.stderr,
        )
        return 1
    return 0


def build_report(
    out: str | Path = "reports/latest",
    scenarios: Sequence[str] | None = None,
    solvers: Sequence[str] | None = None,
    levels: Sequence[str] | None = None,
    jobs: int = 1,
    quick: bool = False,
    verify: bool = True,
    *,
    duration_scale: float | str | None = None,
    timeout: float | None = None,
    command: str | None = None,
    robot: str | None = None,
    dpi: int | None = None,
    render: bool = True,
    progress: bool = True,
) -> ReportResult:
    """Run the plan and write the report folder ``out``.

    Parameters
    ----------
    out : str or Path
        Report folder (created; its ``runs/`` cache is reused).
    scenarios : sequence of str, optional
        Built-in names or TOML paths (default: every built-in scenario).
    solvers : sequence of str, optional
        Default: :data:`DEFAULT_SOLVERS` (``--quick``: :data:`QUICK_SOLVERS`), those
        installed; ``["all"]``: every available solver. A name that is not available
        gives rows that are run errors.
    levels : sequence of str, optional
        Control levels for every scenario (default: its own and, without ``quick``, the
        other one).
    jobs : int
        Worker processes for the runs.
    quick : bool
        Quick variants of the scenarios, main solvers, own level only.
    verify : bool
        Run (or reuse) the verification suite.
    duration_scale : float or "quick", optional
        Time scale of every scenario (:meth:`Scenario.time_scaled`); ``"quick"``: each
        scenario's own ``[quick] duration_scale``. Default :data:`DEFAULT_SCALE`, or
        ``"quick"`` with ``quick``.
    timeout : float, optional
        Safety net: wall time [s] after which a run is stopped and is an error (the
        report says so at its top; ``contopt report`` exits 1). Default: none, every run
        goes to its end.
    command : str, optional
        The command line recorded in the report (default: rebuilt from the arguments).
    robot : str, optional
        Run the scenarios on this robot (:func:`contopt.robot.load_robot`: a built-in
        name or a model file). Without ``scenarios``: the portable built-in scenarios and
        those written for this robot; a named scenario written for another robot is
        refused (ScenarioError).
    dpi : int, optional
        Resolution of the figures (default 80, 72 with ``quick``).
    render : bool
        Render the pictures of the arm (when an OpenGL platform works).
    progress : bool
        Progress bar on stderr.

    Returns
    -------
    ReportResult
    """
    t0 = time.perf_counter()
    load0 = load_average()  # the machine's load when the runs start (the timing section)
    if jobs < 1:
        raise InputError("--jobs", "an integer >= 1", str(jobs))
    for lv in levels or ():
        if lv not in LEVELS:
            raise InputError("--level", "velocity or torque", repr(lv))
    plan = make_plan(scenarios, solvers, levels, quick, duration_scale, timeout, robot)
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    for name in ("index.html", "report.md"):  # not complete until written again
        (outdir / name).unlink(missing_ok=True)
    figdir = outdir / "figures"
    shutil.rmtree(figdir, ignore_errors=True)
    figdir.mkdir()
    dpi = dpi or figs.MIN_DPI
    command = command or _command(outdir, scenarios, solvers, levels, jobs, quick, verify, robot)
    runnable = [s for s in plan.specs if s.solver not in plan.missing]
    extras: list[Extra] = []
    verify_info: dict[str, Any] = {"status": "skipped (--no-verify)"} if not verify else {}
    if verify:
        vprofile = "quick" if quick else "ci"
        fresh = fresh_verification(outdir / "verify", vprofile)
        if fresh is not None:
            verify_info = {"status": f"reused ({fresh})"}
        else:
            extras.append(
                Extra(
                    "verification suite",
                    run_verification,
                    (str(outdir / "verify"), vprofile),
                    cost=1e6,
                )
            )
    bar = Progress(len(runnable) + len(extras)) if progress else None
    if bar is not None:
        bar.draw("starting workers")
    try:
        with ThreadPoolExecutor(1) as tp:
            gl_future = tp.submit(probe_gl) if render else None
            recs, extra_res = execute(runnable, outdir / "runs", jobs, extras, bar)
            gl = gl_future.result() if gl_future is not None else None
    finally:
        if bar is not None:
            bar.close()  # ends the bar's line, also when interrupted
    if "verification suite" in extra_res:
        verify_info = extra_res["verification suite"]
    by_spec = {id(s): r for s, r in zip(runnable, recs, strict=True)}
    records = [
        by_spec[id(s)]
        if id(s) in by_spec
        else RunRecord(s, failed_metrics(s, plan.missing[s.solver]), None)
        for s in plan.specs
    ]
    groups = _groups(records)
    pictures: dict[str, Any] = {"written": [], "errors": {}}
    with ThreadPoolExecutor(1) as tp:  # the renderer runs in its own process meanwhile
        pic_future = None
        if render and gl is not None:
            _log("figures and pictures of the arm")
            pic_future = tp.submit(draw_pictures, groups, plan, figdir, gl, outdir, dpi)
        else:
            _log("figures")
        figures = draw_figures(groups, plan.solvers, figdir, dpi, jobs)
        figures["paper"] = draw_paper_figures(groups, figdir, dpi)
        if pic_future is not None:
            pictures = pic_future.result()
    write_csv(records, outdir / "metrics.csv", outdir)
    keep_traces(records, outdir)
    seconds = time.perf_counter() - t0
    config = make_config(
        plan, records, command, jobs, quick, gl, verify_info, seconds, outdir, load=load0
    )
    write_atomic(outdir / "config.json", json.dumps(config, indent=2, default=str) + "\n")
    blocks = page(plan, groups, figures, pictures, gl, verify_info, outdir, command, config)
    title = "contopt report: " + ", ".join(plan.scenario_names)
    md_tmp = write_atomic(outdir / ".report.md.staged", to_markdown(blocks))
    html_tmp = write_atomic(outdir / ".index.html.staged", to_html(blocks, title))
    prune_cache(outdir / "runs", [r.folder for r in records if r.folder is not None])
    md_tmp.replace(outdir / "report.md")
    html_tmp.replace(outdir / "index.html")  # last: the report is complete
    return ReportResult(outdir, records, time.perf_counter() - t0, gl, verify_info)


def with_option(spec: str, key: str, value: str) -> str:
    """``spec`` with one more ``key=value`` override (a TOML string)."""
    item = f"{key}={_toml_string(value)}"
    return f"{spec},{item}" if ":" in spec and not Path(spec).is_file() else f"{spec}:{item}"


def _toml_string(value: str) -> str:
    return "'" + value + "'" if "'" not in value else '"' + value.replace('"', '\\"') + '"'


def _log(what: str) -> None:
    sys.stderr.write(f"contopt report: {what}\n")
    sys.stderr.flush()


def _command(
    out: Path,
    scenarios: Sequence[str] | None,
    solvers: Sequence[str] | None,
    levels: Sequence[str] | None,
    jobs: int,
    quick: bool,
    verify: bool,
    robot: str | None = None,
) -> str:
    parts = ["contopt", "report"]
    if scenarios:
        parts += ["--scenarios", *scenarios]
    if robot:
        parts += ["--robot", robot]
    if solvers:
        parts += ["--solvers", *solvers]
    if levels:
        parts += ["--level", *levels]
    if jobs != 1:
        parts += ["--jobs", str(jobs)]
    if quick:
        parts.append("--quick")
    if not verify:
        parts.append("--no-verify")
    parts += ["--out", str(out)]
    return " ".join(shlex.quote(p) for p in parts)


# ---------------------------------------------------------------------- the plan
@dataclass
class ScenarioPlan:
    """One scenario of the report: the loaded scenario and how it is run."""

    source: str
    scenario: Any  # contopt.sim.scenario.Scenario
    levels: list[str]
    duration_scale: float
    duration: float

    @property
    def name(self) -> str:
        """The scenario's name, with its overrides: ``exp2:limits_priority=bottom``."""
        ov = self.scenario.overrides
        if not ov:
            return str(self.scenario.name)
        return f"{self.scenario.name}:" + ",".join(f"{k}={v}" for k, v in ov.items())


@dataclass
class Plan:
    """Every run of the report, in the order of the tables."""

    scenarios: list[ScenarioPlan]
    solvers: list[str]
    specs: list[RunSpec]
    missing: dict[str, str]  # solver -> why it is not available

    @property
    def scenario_names(self) -> list[str]:
        """Names of the scenarios, in order."""
        return [s.name for s in self.scenarios]


def default_levels(sc: Any, quick: bool) -> list[str]:
    """A scenario's own level, then (without ``quick``) the other one where it makes sense.

    Every task kind has a velocity and a torque form (at the torque level the gains
    become :math:`k_p = \\lambda^2`, :math:`k_d = 2\\lambda`), so the other level is run,
    except for a scenario with external forces: those are about how the robot yields to
    a push under the torque-level law (Fig. 4); behind a stiff velocity servo the push
    is simply rejected, so such a scenario runs at its own level only.
    """
    own = str(sc.level)
    if sc.limits_priority == "none":  # Fig. 1, the task without its limits: one level
        return [own]
    if quick or sc.forces:
        return [own]
    return [own] + [lv for lv in LEVELS if lv != own]


def _scale(sc: Any, duration_scale: float | str | None, quick: bool) -> float:
    if duration_scale is None:
        duration_scale = "quick" if quick else DEFAULT_SCALE
    if duration_scale == "quick":
        return float(sc.quick_scale)
    if isinstance(duration_scale, str):
        raise InputError("duration_scale", "a number > 0 or 'quick'", repr(duration_scale))
    value = float(duration_scale)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError("duration_scale", "a finite number > 0 or 'quick'", repr(value))
    return value


def make_plan(
    scenarios: Sequence[str] | None,
    solvers: Sequence[str] | None,
    levels: Sequence[str] | None,
    quick: bool,
    duration_scale: float | str | None = None,
    timeout: float | None = None,
    robot: str | None = None,
) -> Plan:
    """Load the scenarios (a bad one raises ScenarioError) and list the runs."""
    from contopt.sim.runner import list_scenarios, load_scenario

    if scenarios:
        names = list(scenarios)
    elif robot is not None:
        names = []
        for n in list_scenarios():
            sc = load_scenario(n)
            if sc.robot == robot or (sc.q0_rule and not sc.robot_specific):
                names.append(n)
    else:
        names = []
        for n in list_scenarios():
            if n in NOT_IN_DEFAULT:
                continue
            names.append(n)
            names += [f"{n}:{v}" for v in DEFAULT_VARIANTS.get(n, [])]
    if robot is not None:
        names = [with_option(n, "robot", robot) for n in names]
    available = contopt.available_solvers()
    if solvers and list(solvers) == ["all"]:
        chosen = list(available)
    elif solvers:
        chosen = list(dict.fromkeys(solvers))
    elif quick:
        chosen = [s for s in QUICK_SOLVERS if s in available]
        if not any(s.startswith("wqp-") for s in chosen):
            chosen += [s for s in available if s.startswith("wqp-")][:1]
    else:
        chosen = [s for s in DEFAULT_SOLVERS if s in available]
    missing: dict[str, str] = {}
    for s in chosen:
        if s not in available:
            try:
                contopt.make_solver(s)
                missing[s] = f"solver {s!r} could not be built"
            except SolverNotAvailable as exc:
                missing[s] = f"not available: {exc}"
            except Exception as exc:  # noqa: BLE001 - a row, not a crash
                missing[s] = f"not available: {type(exc).__name__}: {exc}"
    plans = []
    for src in names:
        variants = [(src, load_scenario(src))]
        check_claim_keys(variants[0][1])
        if not scenarios and not quick and variants[0][1].damping > 0:
            # every law both ways: with the scenario's damping and undamped
            undamped = f"{src},damping=0.0" if ":" in src else f"{src}:damping=0.0"
            variants.append((undamped, load_scenario(undamped)))
        for source, sc in variants:
            scale = _scale(sc, duration_scale, quick)
            lvls = list(dict.fromkeys(levels)) if levels else default_levels(sc, quick)
            plans.append(ScenarioPlan(source, sc, lvls, float(scale), float(sc.duration * scale)))
    specs = [
        RunSpec(
            scenario=p.name,
            source=p.source,
            solver=s,
            level=lv,
            duration=p.duration,
            duration_scale=p.duration_scale,
            text=p.scenario.text,
            timeout=math.inf if timeout is None else float(timeout),
            overrides=dict(p.scenario.overrides),
        )
        for p in plans
        for lv in p.levels
        for s in chosen
    ]
    return Plan(plans, chosen, specs, missing)


def _groups(records: list[RunRecord]) -> dict[tuple[str, str], list[RunRecord]]:
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        groups.setdefault((r.spec.scenario, r.spec.level), []).append(r)
    return groups


# ---------------------------------------------------------------------- figures


def draw_figures(
    groups: dict[tuple[str, str], list[RunRecord]],
    solvers: list[str],
    figdir: Path,
    dpi: int,
    jobs: int = 1,
) -> dict[Any, dict[str, str]]:
    """Every figure of the report; returns ``{(scenario, level): {kind: file name}}``.

    Also ``{"timing": {"timing": name}}`` for the compute-time figure. With ``jobs > 1``
    the groups are drawn in worker processes.
    """
    colours = figs.solver_colours(solvers)
    made: dict[Any, dict[str, str]] = {}
    timing: dict[str, dict[str, list[np.ndarray]]] = {}
    tasks = []
    for (sc, lv), recs in groups.items():
        items = [
            (
                r.spec.solver,
                None if r.folder is None else str(r.folder),
                status_of(r.metrics).split(":")[0],
            )
            for r in recs
        ]
        tasks.append(
            ((sc, lv), (f"{sc}, {lv} level", stem(sc, lv), items, colours, str(figdir), dpi))
        )
    if jobs > 1 and len(tasks) > 1:
        with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=get_context("spawn")) as ex:
            futs = [(k, ex.submit(figs.group_figures, *a)) for k, a in tasks]
            results = [(k, f.result()) for k, f in futs]
    else:
        results = [(k, figs.group_figures(*a)) for k, a in tasks]
    for (sc, lv), (names, times) in results:
        made[(sc, lv)] = names
        for solver, st in times.items():
            timing.setdefault(lv, {}).setdefault(solver, []).append(st)
    pooled = {lv: {s: np.concatenate(v) for s, v in d.items()} for lv, d in timing.items()}
    path = figs.timing_figure(pooled, figdir / "timing.png", colours, dpi)
    made["timing"] = {"timing": path.name}
    return made


def draw_pictures(
    groups: dict[tuple[str, str], list[RunRecord]],
    plan: Plan,
    figdir: Path,
    gl: GLStatus,
    outdir: Path,
    dpi: int,
) -> dict[str, Any]:
    """Pictures of the arm at key instants of each scenario, at its own level.

    The run shown is the continuous law's (else the first solver with a trace).
    """
    jobs = []
    for sp in plan.scenarios:
        lv = sp.scenario.level if sp.scenario.level in sp.levels else sp.levels[0]
        recs = groups.get((sp.name, lv), [])
        order = sorted(
            recs, key=lambda r: (r.spec.solver != "continuous", status_of(r.metrics) != "")
        )
        for r in order:
            tr = r.load_trace()
            if tr is None or tr[0]["t"].size == 0:
                continue
            arrays, meta = tr
            frames = [
                {"q": [float(x) for x in arrays["q"][k]], "t": float(arrays["t"][k]), "label": lab}
                for k, lab in key_instants(arrays, meta)
            ]
            jobs.append(
                {
                    "source": sp.source,
                    "duration_scale": sp.duration_scale,
                    "frames": frames,
                    "out": str(figdir / f"{stem(sp.name, lv)}-arm.png"),
                    "dpi": dpi,
                    "title": f"{sp.name}, {lv} level, {r.spec.solver}",
                    "key": [sp.name, lv],
                    "solver": r.spec.solver,
                }
            )
            break
    if not jobs:
        return {"written": [], "errors": {}}
    res = render_strips(jobs, gl, outdir / ".render")
    shutil.rmtree(outdir / ".render", ignore_errors=True)
    return res


__all__ = [
    "QUICK_SOLVERS",
    "Plan",
    "ReportResult",
    "build_report",
    "fmt",
    "main_report",
    "make_plan",
]
