"""``contopt report``: run the paper's experiments with every solver and write a comparison.

``contopt report [--scenarios ...] [--solvers ...] [--level ...] [--jobs N] [--quick]
[--out DIR] [--no-verify]`` writes into ``DIR`` (default ``reports/latest``):

* ``index.html`` (a self-contained page; figures as PNG files in ``figures/``) and
  ``report.md`` (the same content, for a repository);
* ``metrics.csv``: one row per scenario, level and solver with every metric (a solver
  that fails or is missing has its row, with ``failed`` giving the reason);
* ``config.json``: versions, seeds, the scenario files' text, solver settings, the
  command line;
* ``runs/``: the runs themselves (:mod:`contopt.report_runs`), reused by the next report
  in the same folder when their configuration has not changed;
* ``verify/``: the verification suite's report (``run_verify(profile="ci")``), unless
  ``--no-verify``; a fresh one (made by the same code) is reused.

Without arguments: every built-in scenario (and the variants of
:data:`DEFAULT_VARIANTS`: exp2 with the limits under the task, the paper's Fig. 5) at
its own level and at the other one where it makes sense (:func:`default_levels`), with
every available solver. Every run uses its scenario's ``[quick] duration_scale``
(:data:`DEFAULT_SCALE`): :meth:`Scenario.time_scaled` keeps the path in configuration
space and the claims of the scenario while the simulated time shrinks (the full-length
default takes about half an hour on two cores, this one a third of it). A run more than about 4
times slower than real time is stopped (:func:`run_budget`). ``--quick``: the same time
scale, each scenario at its own level only, the main solvers (:data:`QUICK_SOLVERS`).
``build_report(duration_scale=1)`` runs the experiments at their full length.

A report killed half-way does not look complete: ``index.html`` and ``report.md`` are
removed when a report starts and written last, through a temporary file and a rename.
See :mod:`contopt.report_figures` (the figures), :mod:`contopt.report_render` (the
pictures of the arm), :mod:`contopt.report_write` (tables, Markdown, HTML).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime as _dt
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

import contopt

from . import report_figures as figs
from .exceptions import InputError, SolverNotAvailable
from .report_render import GLStatus, key_instants, probe_gl, render_strips
from .report_runs import (
    Extra,
    Progress,
    RunRecord,
    RunSpec,
    code_fingerprint,
    execute,
    failed_metrics,
    prune_cache,
)
from .report_write import (
    Block,
    Bullets,
    Heading,
    Image,
    Para,
    Pre,
    Table,
    anchor,
    fmt,
    overall_table,
    status_of,
    summary_table,
    to_html,
    to_markdown,
    write_atomic,
    write_csv,
)

#: Variants run by default beside the built-in scenarios (when they exist): exp2 with
#: the joint limits under the visual task is the paper's Fig. 5 ("the joint limits are
#: then violated"), against Figs. 6-7 with the limits on top.
DEFAULT_VARIANTS = {"exp2": ["limits_priority='bottom'"]}
#: Time scale of the default report: a number, or "quick" for each scenario's own
#: ``[quick] duration_scale``.
DEFAULT_SCALE: float | str = "quick"
#: A run slower than this many times real time is stopped (plus :data:`BUDGET_BASE` s).
BUDGET_FACTOR = 4.0
BUDGET_BASE = 5.0
#: The main solvers of ``--quick`` (those installed are used).
QUICK_SOLVERS = ("continuous", "pinv", "hqp-daqp", "hqp-proxqp", "wqp-daqp")
LEVELS = ("velocity", "torque")
#: Backend packages whose versions go to config.json.
PACKAGES = (
    "numpy",
    "scipy",
    "mujoco",
    "pin",
    "qpsolvers",
    "proxsuite",
    "osqp",
    "daqp",
    "quadprog",
    "piqp",
    "clarabel",
    "highspy",
    "scs",
    "cvxpy",
    "matplotlib",
    "hypothesis",
    "threadpoolctl",
)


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
        """Runs that failed or diverged."""
        return [r for r in self.records if status_of(r.metrics)]


# ---------------------------------------------------------------------- entry points
def main_report(args: argparse.Namespace) -> int:
    """``contopt report``: build the report from the parsed command line.

    Reads ``scenarios``, ``solvers``, ``level``, ``jobs``, ``quick``, ``out``,
    ``no_verify`` and, when the parser has it, ``duration_scale``.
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
        command=cmd if cmd and " report" in cmd else None,
    )
    n_reused = sum(r.cached for r in res.records)
    print(
        f"report written to {res.out / 'index.html'} ({len(res.records)} runs, {n_reused} "
        f"reused, {len(res.failed)} failed or diverged; {res.seconds:.0f} s)"
    )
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
    budget: float | None = None,
    command: str | None = None,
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
        Default: every available solver (``--quick``: :data:`QUICK_SOLVERS`). A name
        that is not available gives rows with ``failed`` set.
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
    budget : float, optional
        Wall time [s] after which a run is stopped and recorded as failed, with its
        metrics over the part simulated (default :func:`run_budget`; ``math.inf``: none).
    command : str, optional
        The command line recorded in the report (default: rebuilt from the arguments).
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
    if jobs < 1:
        raise InputError("--jobs", "an integer >= 1", str(jobs))
    for lv in levels or ():
        if lv not in LEVELS:
            raise InputError("--level", "velocity or torque", repr(lv))
    plan = make_plan(scenarios, solvers, levels, quick, duration_scale, budget)
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    for name in ("index.html", "report.md"):  # not complete until written again
        (outdir / name).unlink(missing_ok=True)
    figdir = outdir / "figures"
    shutil.rmtree(figdir, ignore_errors=True)
    figdir.mkdir()
    dpi = dpi or (72 if quick else 80)
    command = command or _command(outdir, scenarios, solvers, levels, jobs, quick, verify)
    runnable = [s for s in plan.specs if s.solver not in plan.missing]
    extras: list[Extra] = []
    verify_info: dict[str, Any] = {"status": "skipped (--no-verify)"} if not verify else {}
    if verify:
        fresh = fresh_verification(outdir / "verify")
        if fresh is not None:
            verify_info = {"status": f"reused ({fresh})"}
        else:
            extras.append(
                Extra("verification suite", run_verification, (str(outdir / "verify"),), cost=1e6)
            )
    bar = Progress(len(runnable) + len(extras)) if progress else None
    if bar is not None:
        bar.draw("starting workers")
    with ThreadPoolExecutor(1) as tp:
        gl_future = tp.submit(probe_gl) if render else None
        recs, extra_res = execute(runnable, outdir / "runs", jobs, extras, bar)
        gl = gl_future.result() if gl_future is not None else None
    if bar is not None:
        bar.close()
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
        if pic_future is not None:
            pictures = pic_future.result()
    write_csv(records, outdir / "metrics.csv", outdir)
    seconds = time.perf_counter() - t0
    config = make_config(plan, records, command, jobs, quick, gl, verify_info, seconds)
    write_atomic(outdir / "config.json", json.dumps(config, indent=2, default=str) + "\n")
    blocks = page(plan, groups, figures, pictures, gl, verify_info, outdir, command, config)
    title = "contopt report: " + ", ".join(plan.scenario_names)
    md_tmp = write_atomic(outdir / ".report.md.staged", to_markdown(blocks))
    html_tmp = write_atomic(outdir / ".index.html.staged", to_html(blocks, title))
    prune_cache(outdir / "runs", [r.folder for r in records if r.folder is not None])
    md_tmp.replace(outdir / "report.md")
    html_tmp.replace(outdir / "index.html")  # last: the report is complete
    return ReportResult(outdir, records, time.perf_counter() - t0, gl, verify_info)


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
) -> str:
    parts = ["contopt", "report"]
    if scenarios:
        parts += ["--scenarios", *scenarios]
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
    scenario: Any  # contopt.sim_scenario.Scenario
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
    if quick or sc.forces:
        return [own]
    return [own] + [lv for lv in LEVELS if lv != own]


def run_budget(duration: float) -> float:
    """Default wall-time budget [s] of a run simulating ``duration`` seconds.

    :data:`BUDGET_BASE` + :data:`BUDGET_FACTOR` x ``duration``: a run more than about 4
    times slower than real time (a law needing 4 ms or more for a 1 ms control step,
    with the simulation) is stopped and its row says so, instead of holding the report
    up for minutes; its step times are kept for the timing figure.
    """
    return BUDGET_BASE + BUDGET_FACTOR * duration


def _scale(sc: Any, duration_scale: float | str | None, quick: bool) -> float:
    if duration_scale is None:
        duration_scale = "quick" if quick else DEFAULT_SCALE
    if duration_scale == "quick":
        return float(sc.quick_scale)
    if isinstance(duration_scale, str):
        raise InputError("duration_scale", "a number > 0 or 'quick'", repr(duration_scale))
    return float(duration_scale)


def make_plan(
    scenarios: Sequence[str] | None,
    solvers: Sequence[str] | None,
    levels: Sequence[str] | None,
    quick: bool,
    duration_scale: float | str | None = None,
    budget: float | None = None,
) -> Plan:
    """Load the scenarios (a bad one raises ScenarioError) and list the runs."""
    from .simulation import list_scenarios, load_scenario

    if scenarios:
        names = list(scenarios)
    else:
        names = []
        for n in list_scenarios():
            names.append(n)
            if not quick:
                names += [f"{n}:{v}" for v in DEFAULT_VARIANTS.get(n, [])]
    available = contopt.available_solvers()
    if solvers:
        chosen = list(dict.fromkeys(solvers))
    elif quick:
        chosen = [s for s in QUICK_SOLVERS if s in available]
        if not any(s.startswith("wqp-") for s in chosen):
            chosen += [s for s in available if s.startswith("wqp-")][:1]
    else:
        chosen = list(available)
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
        sc = load_scenario(src)
        scale = _scale(sc, duration_scale, quick)
        lvls = list(dict.fromkeys(levels)) if levels else default_levels(sc, quick)
        plans.append(ScenarioPlan(src, sc, lvls, float(scale), float(sc.duration * scale)))
    specs = [
        RunSpec(
            scenario=p.name,
            source=p.source,
            solver=s,
            level=lv,
            duration=p.duration,
            duration_scale=p.duration_scale,
            text=p.scenario.text,
            budget=run_budget(p.duration) if budget is None else float(budget),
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


# ---------------------------------------------------------------------- verification
def _source_files(include_verification: bool = True) -> list[Path]:
    import contopt.solvers as solvers

    roots = [Path(contopt.__file__).parent, Path(solvers.__file__).parent]
    if include_verification:
        import contopt.verification as verification

        roots.append(Path(verification.__file__).parent)
    files = []
    for root in roots:
        files += [p for p in root.rglob("*.py") if not p.name.startswith(("report", "bench"))]
    return files


def verification_fingerprint() -> str:
    """Digest of the sources the verification suite depends on."""
    import hashlib

    h = hashlib.sha256(contopt.__version__.encode())
    for p in sorted(_source_files()):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def fresh_verification(dest: Path) -> str | None:
    """Where a verification report made by the current code was found, or None.

    In order: ``dest`` itself, the ``verify/`` folder of another report beside ``dest``'s
    report (``reports/*/verify``), both recognised by their ``fingerprint.txt`` (the
    :func:`verification_fingerprint` of the code they ran), then ``reports/verify``
    (``contopt verify``'s default folder, under the working directory) when newer than
    every source file. A report found elsewhere is copied into ``dest``.
    """
    fp = verification_fingerprint()
    cands = [dest] + sorted(p for p in dest.parent.parent.glob("*/verify") if p != dest)
    for cand in cands:
        stamp = cand / "fingerprint.txt"
        if not ((cand / "report.json").is_file() and stamp.is_file()):
            continue
        if stamp.read_text().strip() == fp:
            if cand != dest:
                _copy_verification(cand, dest, fp)
            return str(cand)
    other = Path("reports/verify")
    rj = other / "report.json"
    if other.resolve() != dest.resolve() and rj.is_file():
        newest = max(p.stat().st_mtime for p in _source_files())
        try:
            profile = json.loads(rj.read_text())["meta"]["profile"]
        except (OSError, ValueError, KeyError):
            return None
        if rj.stat().st_mtime > newest and profile == "ci":
            _copy_verification(other, dest, fp)
            return str(other)
    return None


def _copy_verification(src: Path, dest: Path, fp: str) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("report.json", "report.md"):
        if (src / name).is_file():
            shutil.copy2(src / name, dest / name)
    (dest / "fingerprint.txt").write_text(fp + "\n")


def run_verification(dest: str) -> dict[str, Any]:
    """Run the suite with the ``ci`` profile into ``dest`` (in a worker process).

    Its own progress output goes to ``dest/verify.log``.
    """
    from contopt.verification.runner import run_verify

    d = Path(dest)
    d.mkdir(parents=True, exist_ok=True)
    (d / "fingerprint.txt").unlink(missing_ok=True)
    fp = verification_fingerprint()  # of the code imported now, the code that is tested
    t0 = time.perf_counter()
    with (
        (d / "verify.log").open("w") as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        rc = run_verify(d, profile="ci")
    (d / "fingerprint.txt").write_text(fp + "\n")
    return {"status": f"ran (exit status {rc}, {time.perf_counter() - t0:.0f} s)"}


def verification_blocks(dest: Path, outdir: Path, info: dict[str, Any]) -> list[Block]:
    """The verification section: properties, operators that pass, counterexamples."""
    blocks: list[Block] = [Heading(2, "Verification", "verification")]
    status = info.get("status") or info.get("error") or ""
    rj = dest / "report.json"
    if not rj.is_file():
        blocks.append(Para(f"No verification report ({status or 'not run'})."))
        return blocks
    data = json.loads(rj.read_text())
    res = data.get("results", [])
    meta = data.get("meta", {})
    rel = os.path.relpath(dest, outdir)
    n_ok = sum(bool(r.get("as_expected")) for r in res)
    blocks.append(
        Para(
            f"The property suite (`contopt verify`, profile `{meta.get('profile', '?')}`, "
            f"{meta.get('date', '?')}; {status}): **{n_ok} / {len(res)} cases as expected**. "
            "Each property is checked by hypothesis on each operator; the known-bad operators "
            "(the plain pseudo-inverse, the printed equations) are expected to fail, which "
            f"shows the properties can fail. Full report: [{rel}/report.md]({rel}/report.md)."
        )
    )
    props: dict[str, list[dict[str, Any]]] = {}
    for r in res:
        props.setdefault(r["prop"], []).append(r)
    rows = []
    for prop, rs in props.items():
        passing = ", ".join(f"`{r['operator']}`" for r in rs if r.get("held"))
        failing = ", ".join(f"`{r['operator']}`" for r in rs if not r.get("held"))
        unexpected = [r["operator"] for r in rs if not r.get("as_expected")]
        from .report_write import Cell

        rows.append(
            [
                Cell(prop),
                Cell(_plain(passing) or "-"),
                Cell(_plain(failing) or "-"),
                Cell("yes" if not unexpected else "NO: " + ", ".join(unexpected)),
            ]
        )
    blocks.append(
        Table(
            ["property", "operators that pass", "operators that fail", "as expected"],
            rows,
            attrs={"class": "verify"},
        )
    )
    fails = [r for r in res if not r.get("held")]
    if fails:
        blocks.append(Heading(3, "Counterexamples (shrunk by hypothesis)", "counterexamples"))
        for r in fails:
            text = f"{r.get('message') or ''}\n\n{r.get('counterexample') or ''}"
            if len(text) > 1500:
                text = text[:1500] + "\n..."
            blocks.append(
                Pre(text, summary=f"{r['prop']} on `{r['operator']}` (expected {r.get('expect')})")
            )
    return blocks


def _plain(s: str) -> str:
    return s.replace("`", "")


# ---------------------------------------------------------------------- figures
def _stem(scenario: str, level: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in f"{scenario}-{level}")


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
            ((sc, lv), (f"{sc}, {lv} level", _stem(sc, lv), items, colours, str(figdir), dpi))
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
                    "out": str(figdir / f"{_stem(sp.name, lv)}-arm.png"),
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


# ---------------------------------------------------------------------- config.json
def _versions() -> dict[str, str | None]:
    v: dict[str, str | None] = {
        "contopt": contopt.__version__,
        "code": code_fingerprint(),
        "python": platform.python_version(),
    }
    for p in PACKAGES:
        try:
            v[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            v[p] = None
    try:
        import qpsolvers

        v["qpsolvers backends"] = ", ".join(qpsolvers.available_solvers)
    except ImportError:
        v["qpsolvers backends"] = None
    return v


def _settings(obj: Any, depth: int = 0) -> Any:
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            "class": type(obj).__name__,
            **{k: _settings(v, depth + 1) for k, v in dataclasses.asdict(obj).items()},
        }
    if isinstance(obj, dict):
        return {str(k): _settings(v, depth + 1) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_settings(v, depth + 1) for v in obj][:20]
    if isinstance(obj, np.ndarray):
        return f"array{obj.shape}"
    if depth >= 2 or not hasattr(obj, "__dict__"):
        return type(obj).__name__
    d = {k: _settings(v, depth + 1) for k, v in vars(obj).items() if not k.startswith("_")}
    return {"class": type(obj).__name__, **d}


def solver_settings(name: str) -> Any:
    """The settings of a freshly built solver (public attributes, two levels deep)."""
    try:
        return _settings(contopt.make_solver(name))
    except Exception as exc:  # noqa: BLE001 - recorded
        return f"not available: {exc}"


def _damping(sc: Any, solver: str) -> float | None:
    damping_for = getattr(sc, "damping_for", None)
    return damping_for(solver) if damping_for is not None else sc.damping


def _git() -> dict[str, Any] | None:
    root = Path(contopt.__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    if head.returncode != 0:
        return None
    return {"commit": head.stdout.strip(), "modified_files": len(dirty.stdout.splitlines())}


def make_config(
    plan: Plan,
    records: list[RunRecord],
    command: str,
    jobs: int,
    quick: bool,
    gl: GLStatus | None,
    verify_info: dict[str, Any],
    seconds: float,
) -> dict[str, Any]:
    """Everything needed to reproduce the report (written to ``config.json``)."""
    return {
        "command": command,
        "argv": sys.argv,
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "seconds_before_writing": round(seconds, 1),
        "quick": quick,
        "jobs": jobs,
        "machine": {
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        },
        "versions": _versions(),
        "git": _git(),
        "scenarios": {
            p.name: {
                "source": p.source,
                "file": p.scenario.source,
                "seed": p.scenario.seed,
                "own_level": p.scenario.level,
                "levels": p.levels,
                "duration_scale": p.duration_scale,
                "duration_s": p.duration,
                "overrides": p.scenario.overrides,
                "solver_options": {
                    "rcond": p.scenario.rcond,
                    "damping": {
                        s: _damping(p.scenario, s)
                        for s in plan.solvers
                        if s in ("continuous", "pinv")
                    },
                },
                "text": p.scenario.text,
            }
            for p in plan.scenarios
        },
        "solvers": {s: solver_settings(s) for s in plan.solvers},
        "missing_solvers": plan.missing,
        "runs": [
            {
                "scenario": r.spec.scenario,
                "level": r.spec.level,
                "solver": r.spec.solver,
                "key": r.spec.key(),
                "cached": r.cached,
                "seed": r.metrics.get("seed"),
                "status": status_of(r.metrics) or "ok",
                "folder": None if r.folder is None else r.folder.name,
            }
            for r in records
        ],
        "rendering": None if gl is None else {"backend": gl.backend, "tried": gl.tried},
        "verification": verify_info,
    }


# ---------------------------------------------------------------------- the page
def _header_comment(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# ").rstrip())
    return lines[0] if lines else ""


def _bench_link(outdir: Path) -> str | None:
    for base in (Path.cwd(), Path(contopt.__file__).resolve().parent.parent):
        bench = base / "reports" / "bench"
        if bench.is_dir():
            target = bench / "README.md" if (bench / "README.md").is_file() else bench
            return os.path.relpath(target, outdir.resolve())
    return None


def page(
    plan: Plan,
    groups: dict[tuple[str, str], list[RunRecord]],
    figures: dict[Any, dict[str, str]],
    pictures: dict[str, Any],
    gl: GLStatus | None,
    verify_info: dict[str, Any],
    outdir: Path,
    command: str,
    config: dict[str, Any],
) -> list[Block]:
    """The report's content, for both writers."""
    v = config["versions"]
    records = [r for recs in groups.values() for r in recs]
    n_bad = sum(bool(status_of(r.metrics)) for r in records)
    b: list[Block] = [
        Heading(1, "contopt report: continuous control law against its baselines"),
        Para(
            'Simulated experiments of Mansard & Khatib, "Continuous control law from '
            'unilateral constraints" (ICRA 2008), section VI, run in MuJoCo with every '
            "control law behind the same controller interface: the continuous law (31) "
            "(`continuous`), the pseudo-inverse hierarchy with binary activations "
            "(`pinv`), lexicographic hierarchical QPs (`hqp-<backend>`) and weighted QPs "
            "(`wqp-<backend>`)."
            + (
                " Each scenario runs time-scaled (its `[quick] duration_scale`: the same "
                "path in configuration space in a fraction of the time, gains divided by the "
                "scale), as given under each scenario."
                if any(sp.duration_scale != 1 for sp in plan.scenarios)
                else ""
            )
        ),
        Para(
            f"Command: `{command}`. {config['date']}, {len(records)} runs "
            f"({sum(r.cached for r in records)} reused from `runs/`, {n_bad} failed or "
            f"diverged), contopt {v['contopt']} (code `{v['code']}`), numpy {v['numpy']}, "
            f"mujoco {v['mujoco']}, pinocchio {v['pin']}, qpsolvers {v['qpsolvers']}. "
            "Data: [metrics.csv](metrics.csv) (every metric of every run), "
            "[config.json](config.json) (versions, seeds, scenario files, solver settings)."
        ),
        Bullets(
            [
                f"[{sp.name}](#{anchor('scenario ' + sp.name)}): "
                f"{sp.scenario.description or _header_comment(sp.scenario.text)}"
                for sp in plan.scenarios
            ]
            + ["[Compute time](#compute-time)", "[Verification](#verification)"]
        ),
        Heading(2, "Summary over all scenarios", "summary"),
        Para(
            "Each scenario and level ranks the solvers on five columns, lower is better in "
            "each: smoothness (the largest change of the command between two control "
            "steps, and the number of times a constraint row switches between inactive "
            "and active), safety (the largest joint-limit violation), the main task's "
            "final error, and the median compute time of a control step. The position is "
            "the mean rank over the five columns; runs that failed or diverged are not "
            "ranked. Here: the mean position over every scenario and level, a run that "
            "failed or diverged counting as last. Best in **bold**."
        ),
        overall_table(groups, plan.solvers),
    ]
    written = {str(Path(p).name) for p in pictures.get("written", [])}
    for sp in plan.scenarios:
        b.append(Heading(2, f"Scenario {sp.name}", anchor("scenario " + sp.name)))
        desc = sp.scenario.description or ""
        comment = _header_comment(sp.scenario.text)
        b.append(
            Para(
                " ".join(x for x in (comment, desc and f"{desc[0].upper()}{desc[1:]}.") if x)
                + f" Own level: {sp.scenario.level}; simulated {sp.duration:g} s"
                + (
                    f" (time scale {sp.duration_scale:g} of the scenario)"
                    if sp.duration_scale != 1
                    else ""
                )
                + f"; seed {sp.scenario.seed}."
            )
        )
        pic = f"{_stem(sp.name, sp.scenario.level)}-arm.png"
        if pic in written:
            b.append(Image(f"figures/{pic}", f"{sp.name}: the arm at key instants"))
            main = sp.scenario.main_task
            if main is not None and main.kind == "visual":
                cap = (
                    "The arm at key instants (top) and the end-effector camera's view "
                    "(bottom: the target's points in red, the desired centroid +)."
                )
            else:
                cap = "The arm at key instants (the position target in red)."
            if sp.scenario.forces:
                cap += " The push, while it is on: purple arrow."
            if any(t.kind == "obstacle" for lv_ in sp.scenario.levels for t in lv_):
                cap += " The obstacle: translucent sphere."
            b.append(Para(cap))
        elif gl is not None and gl.backend is None:
            b.append(Para(f"No pictures of the arm: {gl.describe()}."))
        elif pictures.get("errors"):
            err = next((e for k, e in pictures["errors"].items() if k.endswith(pic)), None)
            if err:
                b.append(Para(f"No pictures of the arm: {err}"))
        for lv in sp.levels:
            recs = groups.get((sp.name, lv), [])
            if not recs:
                continue
            unit = "rad/s" if lv == "velocity" else "N m"
            b.append(
                Heading(
                    3,
                    f"{sp.name}, {lv} level" + (" (its own)" if lv == sp.scenario.level else ""),
                    anchor(f"{sp.name} {lv}"),
                )
            )
            b.append(summary_table(recs, unit, sp.name, lv))
            fails = [r for r in recs if status_of(r.metrics)]
            if fails:
                b.append(Bullets([f"`{r.spec.solver}`: {status_of(r.metrics)}" for r in fails]))
            f = figures.get((sp.name, lv), {})
            captions = {
                "joints": "Joint positions normalised to their range (0 and 1: the limits, "
                "black; shaded: the buffer bands of eq. (33)), as in Figs. 2-7.",
                "command": f"The command [{unit}] sent to the robot.",
                "task_error": "Error of each level of the stack (log scale; an inequality "
                "level's error is its bound violation).",
                "activations": "Activation of the constraint rows as each law used them "
                "(continuous: h of eq. (33); pinv: binary; QP: active set).",
                "obstacle": "Distance of each robot body to the obstacle, with the margin "
                "(black) and the activation band above it (shaded).",
            }
            for kind in ("joints", "command", "task_error", "activations", "obstacle"):
                if kind in f:
                    b.append(Image(f"figures/{f[kind]}", f"{sp.name} {lv}: {kind}"))
                    b.append(Para(captions[kind]))
    b.append(Heading(2, "Compute time", "compute-time"))
    if "timing" in figures:
        b.append(Image(f"figures/{figures['timing']['timing']}", "compute time per step"))
    b.append(
        Para(
            "Per-step compute time of the controller (building the stack and solving it), "
            f"pooled over the scenarios, measured with one BLAS thread and {config['jobs']} "
            "run(s) at a time on this machine: compare ratios within this report. "
            + (
                f"Benchmarks of the solvers alone: [{_bench_link(outdir)}]({_bench_link(outdir)})."
                if _bench_link(outdir)
                else "No benchmark folder `reports/bench/` was found."
            )
        )
    )
    b += verification_blocks(outdir / "verify", outdir, verify_info)
    b.append(Heading(2, "Notes", "notes"))
    notes = [
        "Metric definitions: `contopt.sim_metrics` (jumps are the infinity norm of the "
        "command's change between consecutive control steps, including the steps where the "
        "target moves; `max_command_jump_outside_events` in metrics.csv leaves those out).",
        "Pictures: " + (gl.describe() if gl is not None else "not rendered") + ".",
        "Runs are cached in `runs/` by a hash of the scenario text, solver, level, duration "
        "and the simulation code: a run whose configuration has not changed is reused.",
    ]
    b.append(Bullets(notes))
    return b


def table_cells(table: Table) -> list[dict[str, Any]]:
    """``{"solver": ..., key: value}`` per row of a summary table (used by the tests)."""
    rows = []
    for row in table.rows:
        d: dict[str, Any] = {}
        for c in row:
            if c.key is not None:
                d[c.key] = c.value
        rows.append(d)
    return rows


__all__ = [
    "QUICK_SOLVERS",
    "Plan",
    "ReportResult",
    "build_report",
    "fmt",
    "main_report",
    "make_plan",
]
