"""Runs of a report: their plan, the cache of finished runs, parallel execution.

A run is one scenario simulated with one solver at one control level
(:func:`contopt.sim.runner.simulate`). Each run is stored in its own folder
``<out>/runs/<scenario>-<level>-<solver>-<key>/`` holding ``metrics.json``,
``trace.npz``, ``trace_meta.json`` and ``key.json``. ``key`` is a hash of what decides
the run's outcome: the scenario's text and overrides, the solver, the level, the
duration and time scale, and the code (contopt's version and a digest of the
simulation and solver sources, :func:`code_fingerprint`). A later report in the same
``--out`` folder reuses a folder whose key matches instead of simulating again.

A folder is written under a temporary name and renamed when complete, so that a run
killed half-way is never reused. Runs execute in worker processes
(:class:`concurrent.futures.ProcessPoolExecutor`, ``spawn`` context); a worker that
dies (a solver that crashes the interpreter) is detected, the runs it may have held are
re-run one by one, and the one that kills its process is recorded as ``failed``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

import contopt
from contopt.exceptions import SolverError

#: Metrics named in the report's contract, first in ``metrics.csv``.
MAIN_KEYS = (
    "max_limit_violation",
    "max_command_jump",
    "activation_switches",
    "final_task_error",
    "min_limit_distance",
    "step_time_median_s",
    "step_time_p99_s",
    "diverged",
    "failed",
    "solver",
    "level",
    "scenario",
    "duration",
    "realtime_factor",
    "controller_share",
    "seed",
)

#: Sources that do not change a simulated run (excluded from the fingerprint).
_NOT_RUN_CODE = ("report", "bench", "cli")


@dataclass(frozen=True)
class RunSpec:
    """One run of the report: what to simulate and the identity of its result.

    Attributes
    ----------
    scenario : str
        Scenario name (its ``name`` field).
    source : str
        What :func:`~contopt.sim.runner.load_scenario` is given (name or path).
    solver, level : str
    duration : float
        Simulated time [s], after the time scale.
    duration_scale : float
        Time scale applied to the scenario (:meth:`Scenario.time_scaled`).
    text : str
        The scenario file's text.
    budget : float
        Wall time [s] after which the run is stopped (:func:`execute_run`).
    overrides : dict
        Overrides given with the scenario (``"NAME:key=value"``).
    """

    scenario: str
    source: str
    solver: str
    level: str
    duration: float
    duration_scale: float
    text: str
    budget: float = math.inf
    overrides: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def label(self) -> str:
        """Short human-readable name: ``exp1 velocity continuous``."""
        return f"{self.scenario} {self.level} {self.solver}"

    def key(self) -> str:
        """Hash of everything that decides this run's result (16 hex digits)."""
        ident = {
            "text": self.text,
            "overrides": self.overrides,
            "solver": self.solver,
            "level": self.level,
            "duration": round(self.duration, 9),
            "duration_scale": round(self.duration_scale, 9),
            "budget": None if math.isinf(self.budget) else round(self.budget, 3),
            "code": code_fingerprint(),
        }
        blob = json.dumps(ident, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def folder_name(self) -> str:
        """Name of the run's folder under ``runs/``."""
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in self.label)
        return f"{safe.replace(' ', '-')}-{self.key()}"

    def cost(self) -> float:
        """A guess at the run's compute time, to start the long runs first."""
        slow = 20.0 if self.solver.endswith(("cvxpy", "highs", "scs", "clarabel")) else 1.0
        guess = self.duration * slow * (1.5 if self.level == "torque" else 1.0)
        return min(guess, self.budget)


@dataclass
class RunRecord:
    """The outcome of one run: its metrics and the folder holding its trace."""

    spec: RunSpec
    metrics: dict[str, Any]
    folder: Path | None
    cached: bool = False

    @property
    def ok(self) -> bool:
        """True when the run has a trace and neither failed nor diverged."""
        return not self.metrics.get("failed") and not self.metrics.get("diverged")

    def load_trace(self) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
        """``(arrays of trace.npz, trace_meta.json)``, or None when there is no trace."""
        if self.folder is None:
            return None
        npz, meta = self.folder / "trace.npz", self.folder / "trace_meta.json"
        if not (npz.is_file() and meta.is_file()):
            return None
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        return arrays, json.loads(meta.read_text())


def _package_dirs() -> list[Path]:
    import contopt.solvers as solvers

    return [Path(contopt.__file__).parent, Path(solvers.__file__).parent]


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """contopt's version and a digest of the sources a simulated run depends on.

    Every ``.py``, ``.xml`` and ``.urdf`` file of ``contopt`` and ``contopt.solvers``
    except the report, bench and command-line modules. The version alone does not
    change while the code is being worked on; the digest does.
    """
    h = hashlib.sha256()
    for root in _package_dirs():
        for p in sorted(root.rglob("*")):
            if p.suffix not in (".py", ".xml", ".urdf", ".stl", ".obj"):
                continue
            if "__pycache__" in p.parts or p.name.startswith(_NOT_RUN_CODE):
                continue
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return f"{contopt.__version__}+{h.hexdigest()[:12]}"


def failed_metrics(spec: RunSpec, reason: str) -> dict[str, Any]:
    """Metrics of a run that produced nothing: the identity and ``failed`` = reason."""
    m: dict[str, Any] = {k: None for k in MAIN_KEYS}
    m.update(
        scenario=spec.scenario,
        solver=spec.solver,
        level=spec.level,
        duration=spec.duration,
        diverged=False,
        failed=reason,
        steps=0,
        activation_switches=None,
    )
    return m


# ---------------------------------------------------------------------- cache
def cached_record(spec: RunSpec, runs_dir: Path) -> RunRecord | None:
    """The finished run of ``spec`` in ``runs_dir``, if its folder is complete and matches."""
    folder = runs_dir / spec.folder_name()
    try:
        key = json.loads((folder / "key.json").read_text())
        metrics = json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if key.get("key") != spec.key():
        return None
    if metrics.get("steps") and not (folder / "trace.npz").is_file():
        return None
    return RunRecord(spec, metrics, folder, cached=True)


def prune_cache(runs_dir: Path, keep: Iterable[Path]) -> int:
    """Remove run folders made by other code versions, and leftovers of killed runs.

    Folders of the current code that this report did not use are kept (a later report
    with other ``--solvers`` may reuse them). Returns the number removed.
    """
    if not runs_dir.is_dir():
        return 0
    keep_set = {p.resolve() for p in keep}
    fp = code_fingerprint()
    removed = 0
    for d in runs_dir.iterdir():
        if not d.is_dir() or d.resolve() in keep_set:
            continue
        stale = ".tmp-" in d.name
        if not stale:
            try:
                stale = json.loads((d / "key.json").read_text()).get("code") != fp
            except (OSError, ValueError):
                stale = True
        if stale:
            shutil.rmtree(d, ignore_errors=True)
            removed += 1
    return removed


# ---------------------------------------------------------------------- worker side
class RunTimeout(BaseException):
    """Raised inside a worker when a run exceeds its hard wall-time allowance."""


class BudgetExceeded(SolverError):
    """The run's wall-time budget is spent: the loop records it as failed and keeps the
    trace up to that step (raised by the solver wrapper of :func:`_budgeted_solvers`)."""


def _on_alarm(signum: int, frame: Any) -> None:
    raise RunTimeout


def time_allowance(spec: RunSpec) -> float:
    """Hard wall-time limit [s] of a run (a run that never returns from one step)."""
    soft = spec.budget if math.isfinite(spec.budget) else 100.0 * spec.duration
    return 120.0 + 3.0 * soft


#: A run is stopped early when, after PROJECT_AFTER seconds of wall time, its pace
#: projects a total beyond PROJECT_MARGIN times its budget: it would be stopped anyway,
#: and waiting for the budget would only spend the report's time.
PROJECT_AFTER = 2.0
PROJECT_MARGIN = 1.5


@contextmanager
def _budgeted_solvers(budget: float, steps: int | None = None) -> Iterator[None]:
    """Within the block, solvers built for a simulation stop the run after ``budget`` s.

    The controller builds its solver once (``contopt.sim.control.make_solver``); the
    wrapper makes each ``solve_velocity`` / ``solve_torque`` raise
    :class:`BudgetExceeded` once ``budget`` seconds have passed since the solver was
    built, or earlier when the run has ``steps`` control steps in all and its pace
    projects a total beyond :data:`PROJECT_MARGIN` x ``budget`` (checked from
    :data:`PROJECT_AFTER` s on). ``run_loop`` records that like any solver error:
    ``failed`` with the time reached, and the trace (and metrics) up to there.
    """
    import contopt.sim.control as sim_control

    if not math.isfinite(budget):
        yield
        return
    original = sim_control.make_solver

    def make(name: Any, **options: Any) -> Any:
        solver = original(name, **options)
        t0 = time.perf_counter()
        deadline = t0 + budget
        done = [0]
        for meth in ("solve_velocity", "solve_torque"):
            bound = getattr(solver, meth)

            def guarded(*args: Any, _bound: Any = bound, **kw: Any) -> Any:
                now = time.perf_counter()
                if now > deadline:
                    raise BudgetExceeded(
                        f"stopped after the run's budget of {budget:.0f} s of wall time "
                        "(the metrics cover the part simulated)"
                    )
                done[0] += 1
                spent = now - t0
                if steps and spent > PROJECT_AFTER and done[0] > 1:
                    projected = spent * steps / (done[0] - 1)
                    if projected > PROJECT_MARGIN * budget:
                        raise BudgetExceeded(
                            f"stopped: at its pace the run would take {projected:.0f} s of "
                            f"wall time, beyond its budget of {budget:.0f} s (the metrics "
                            "cover the part simulated)"
                        )
                return _bound(*args, **kw)

            setattr(solver, meth, guarded)
        return solver

    sim_control.make_solver = make  # type: ignore[assignment]
    try:
        yield
    finally:
        sim_control.make_solver = original


def _total_steps(spec: RunSpec) -> int | None:
    """Control steps of a run (None when the scenario does not load here)."""
    from contopt.sim.runner import load_scenario

    try:
        period = float(load_scenario(spec.source).control_period)
    except Exception:  # noqa: BLE001 - the run itself reports a bad scenario
        return None
    return max(1, int(round(spec.duration / period)))


def execute_run(spec: RunSpec, runs_dir: str) -> dict[str, Any]:
    """Simulate ``spec`` and store it under ``runs_dir`` (runs in a worker process).

    Never raises for a run's own failure: an exception from the scenario or the solver,
    or the time allowance running out, gives ``failed`` metrics, which are not cached
    (they may depend on the installation or the machine's load); a run that
    :func:`~contopt.sim.runner.simulate` reports as failed or diverged is cached.
    Returns ``{"metrics": ..., "folder": ...}``.
    """
    from contopt.sim.runner import simulate, write_outputs

    final = Path(runs_dir) / spec.folder_name()
    tmp = final.with_name(f"{final.name}.tmp-{os.getpid()}")
    allowance = time_allowance(spec)
    use_alarm = hasattr(signal, "setitimer")
    if use_alarm:
        signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, allowance)
    store = True
    try:
        with _budgeted_solvers(spec.budget, _total_steps(spec)):
            res = simulate(
                spec.source,
                spec.solver,
                spec.level,
                duration=spec.duration,
                duration_scale=spec.duration_scale,
            )
        write_outputs(res, tmp)
        metrics = res.metrics
    except RunTimeout:
        metrics = failed_metrics(spec, f"timed out after {allowance:.0f} s of wall time")
        store = False
    except Exception as exc:  # a run's failure is a row of the report, not a crash
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        metrics = failed_metrics(spec, f"{type(exc).__name__}: {exc}{where}")
        store = False  # may depend on the installation (a missing backend): not cached
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
    if not store:
        shutil.rmtree(tmp, ignore_errors=True)
        return {"metrics": metrics, "folder": None}
    tmp.mkdir(parents=True, exist_ok=True)
    if not (tmp / "metrics.json").is_file():
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    key = {"key": spec.key(), "code": code_fingerprint(), "spec": asdict(spec)}
    (tmp / "key.json").write_text(json.dumps(key, indent=2, default=str) + "\n")
    if final.exists():
        shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return {"metrics": json.loads((final / "metrics.json").read_text()), "folder": str(final)}


def _worker_init() -> None:
    """One BLAS thread; the workers' standard output (solver banners) goes nowhere."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)


# ---------------------------------------------------------------------- progress
class Progress:
    """A one-line progress bar on stderr: ``[####......] 12/40 exp1 velocity pinv, ETA 20 s``."""

    def __init__(self, total: int, stream: Any = None, width: int = 30) -> None:
        self.total = max(total, 1)
        self.done = 0
        self.width = width
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    def step(self, label: str, n: int = 1) -> None:
        """Count ``n`` more finished items and redraw with ``label``."""
        self.done += n
        self.draw(label)

    def draw(self, label: str) -> None:
        """Redraw the bar."""
        frac = min(self.done / self.total, 1.0)
        bar = "#" * int(self.width * frac) + "." * (self.width - int(self.width * frac))
        elapsed = time.perf_counter() - self.t0
        eta = ""
        if 0 < self.done < self.total:
            eta = f", ETA {elapsed / self.done * (self.total - self.done):.0f} s"
        line = f"\r[{bar}] {self.done}/{self.total} {label[:48]:<48} {elapsed:5.0f} s{eta}"
        self.stream.write(f"{line:<110}")
        self.stream.flush()

    def close(self) -> None:
        """End the line."""
        self.stream.write("\n")
        self.stream.flush()


# ---------------------------------------------------------------------- scheduling
@dataclass
class Extra:
    """A task run in the same pool as the simulations (the verification suite)."""

    name: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    cost: float


def _pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        max_workers=max(1, jobs), mp_context=get_context("spawn"), initializer=_worker_init
    )


def execute(
    specs: list[RunSpec],
    runs_dir: Path,
    jobs: int = 1,
    extras: list[Extra] | None = None,
    progress: Progress | None = None,
) -> tuple[list[RunRecord], dict[str, Any]]:
    """Run ``specs`` (reusing cached runs) and ``extras`` in worker processes.

    The runs share ``jobs`` workers; each extra (the verification suite, which does not
    depend on the runs) has a worker of its own beside them. Returns the records in the
    order of ``specs`` and the extras' results by name (an extra that raises gives
    ``{"error": message}``).
    """
    runs_dir.mkdir(parents=True, exist_ok=True)
    records: dict[int, RunRecord] = {}
    todo: list[int] = []
    for i, s in enumerate(specs):
        rec = cached_record(s, runs_dir)
        if rec is not None:
            records[i] = rec
        else:
            todo.append(i)
    extras = list(extras or [])
    if progress is not None and records:
        progress.step(f"{len(records)} runs reused from {runs_dir.name}/", len(records))
    extra_results: dict[str, Any] = {}
    pending: list[tuple[float, str, Any]] = [(specs[i].cost(), "run", i) for i in todo]
    pending += [(e.cost, "extra", e) for e in extras]
    pending.sort(key=lambda x: -x[0])
    isolate: list[tuple[str, Any]] = []
    if pending:
        isolate = _run_batch(
            [(k, x) for _, k, x in pending],
            specs,
            runs_dir,
            jobs,
            records,
            extra_results,
            progress,
        )
    for kind, x in isolate:  # after a broken pool: one at a time, each in its own worker
        _run_batch([(kind, x)], specs, runs_dir, 1, records, extra_results, progress, isolated=True)
    return [records[i] for i in range(len(specs))], extra_results


def _run_batch(
    items: list[tuple[str, Any]],
    specs: list[RunSpec],
    runs_dir: Path,
    jobs: int,
    records: dict[int, RunRecord],
    extra_results: dict[str, Any],
    progress: Progress | None,
    isolated: bool = False,
) -> list[tuple[str, Any]]:
    """Run ``items``; return those left unfinished when their pool broke."""
    futures: dict[Future[Any], tuple[str, Any]] = {}
    left: list[tuple[str, Any]] = []
    n_runs = sum(kind == "run" for kind, _ in items)
    n_extras = len(items) - n_runs
    with contextlib.ExitStack() as stack:
        run_pool = stack.enter_context(_pool(min(jobs, n_runs))) if n_runs else None
        extra_pool = stack.enter_context(_pool(n_extras)) if n_extras else None
        stack.enter_context(_stop_on_interrupt([p for p in (run_pool, extra_pool) if p]))
        for kind, x in items:
            if kind == "run":
                assert run_pool is not None
                fut = run_pool.submit(execute_run, specs[x], str(runs_dir))
            else:
                assert extra_pool is not None
                fut = extra_pool.submit(x.fn, *x.args)
            futures[fut] = (kind, x)
        for fut in as_completed(futures):
            kind, x = futures[fut]
            label = specs[x].label if kind == "run" else x.name
            try:
                res = fut.result()
            except BrokenProcessPool:
                if not isolated:
                    left.append((kind, x))
                    continue
                res = _crashed(kind, x, specs)
            except Exception as exc:  # noqa: BLE001 - recorded, never raised
                res = _errored(kind, x, specs, exc)
            if kind == "run":
                folder = Path(res["folder"]) if res.get("folder") else None
                records[x] = RunRecord(specs[x], res["metrics"], folder)
            else:
                extra_results[x.name] = res
            if progress is not None:
                progress.step(label)
    return left


@contextlib.contextmanager
def _stop_on_interrupt(pools: list[ProcessPoolExecutor]) -> Iterator[None]:
    """On the way out of an interrupted batch (Ctrl-C, SIGTERM), stop the workers now
    instead of waiting for the runs in flight (the executor's exit would wait)."""
    try:
        yield
    except BaseException:
        for pool in pools:
            # the executor forgets its processes on shutdown: take them first
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
        raise


def _crashed(kind: str, x: Any, specs: list[RunSpec]) -> dict[str, Any]:
    why = "the worker process died during the run (a crash in native code?)"
    if kind == "run":
        return {"metrics": failed_metrics(specs[x], why), "folder": None}
    return {"error": why}


def _errored(kind: str, x: Any, specs: list[RunSpec], exc: BaseException) -> dict[str, Any]:
    why = f"{type(exc).__name__}: {exc}"
    if kind == "run":
        return {"metrics": failed_metrics(specs[x], why), "folder": None}
    return {"error": why}


def finite_or_none(x: Any) -> float | None:
    """``x`` as a float when it is a finite number, else None."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    return float(x) if math.isfinite(x) else None
