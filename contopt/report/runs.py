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
killed half-way is never reused (:func:`prune_cache` removes what it leaves). Runs
execute in spawned worker processes supervised by
:func:`contopt.runtime.processes.run_isolated` (:func:`execute`): a worker that dies (a
solver that crashes the interpreter) costs its own run only, recorded as a run error
(``run_error``, :func:`failed_metrics`), and so does a run that outlives its time-out
(``RunSpec.timeout``, ``--timeout``, none by default; its worker is killed). No limit on
wall time decides which runs complete: a run's outcome does not depend on the machine's
speed or load.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

import contopt
from contopt.runtime import proxsuite_build
from contopt.runtime.processes import Outcome, run_isolated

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

#: Subpackages and modules of ``contopt`` that do not change a simulated run (excluded
#: from the fingerprint, with the verification suite).
_NOT_RUN_CODE = ("report", "bench", "runtime", "sweep", "cli.py", "__main__.py")


#: Tables of a scenario file that do not change its runs: what the page says about
#: them (departures, explanations, searches).
NOT_RUN_TABLES = ("paper",)


def run_text(text: str) -> str:
    """The part of a scenario file's text that decides its runs: its parsed content
    without :data:`NOT_RUN_TABLES` (and without comments), so that editing a departure or
    an explanation keeps every run of the cache."""
    from contopt.sim.scenario import tomllib

    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, TypeError):
        return text
    for k in NOT_RUN_TABLES:
        data.pop(k, None)
    return json.dumps(data, sort_keys=True, default=str)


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
    timeout : float
        Safety net: wall time [s] after which the run's worker is killed and the run is
        an error (``inf``: none, the default). It is not part of the run's identity: a
        run that completes is the same whatever its time-out, and one stopped by it is
        not kept.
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
    timeout: float = math.inf
    overrides: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    @property
    def label(self) -> str:
        """Short human-readable name: ``exp1 velocity continuous``."""
        return f"{self.scenario} {self.level} {self.solver}"

    def key(self) -> str:
        """Hash of everything that decides this run's result (16 hex digits)."""
        ident = {
            "text": run_text(self.text),
            "overrides": self.overrides,
            "solver": self.solver,
            "level": self.level,
            "duration": round(self.duration, 9),
            "duration_scale": round(self.duration_scale, 9),
            "code": code_fingerprint(),
        }
        if "proxqp" in self.solver:  # its last bits depend on the build (proxsuite_build)
            ident["proxsuite_build"] = proxsuite_build.requested_build() or "native"
        blob = json.dumps(ident, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def folder_name(self) -> str:
        """Name of the run's folder under ``runs/``."""
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in self.label)
        return f"{safe.replace(' ', '-')}-{self.key()}"

    def cost(self) -> float:
        """A guess at the run's compute time, to start the long runs first."""
        slow = 20.0 if self.solver.endswith(("cvxpy", "highs", "scs", "clarabel")) else 1.0
        return self.duration * slow * (1.5 if self.level == "torque" else 1.0)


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


def _package_dirs() -> dict[str, Path]:
    """``{installed name: folder}`` of ``contopt`` and of ``contopt.solvers`` (a folder of
    its own in a checkout, ``contopt/solvers`` in an installed tree)."""
    import contopt.solvers as solvers

    return {
        "contopt": Path(contopt.__file__).parent,
        "contopt/solvers": Path(solvers.__file__).parent,
    }


def fingerprint_files(roots: dict[str, Path] | None = None) -> list[tuple[str, Path]]:
    """``(installed name, path)`` of the sources a simulated run depends on, in order.

    Every ``.py``, ``.xml`` and ``.urdf`` file of ``contopt`` and ``contopt.solvers``
    except those of :data:`_NOT_RUN_CODE` (the report, the benchmarks, process
    supervision, the command line) and the verification suite, named by their place in
    an installed tree whatever the layout (``roots``: :func:`_package_dirs`).
    """
    roots = _package_dirs() if roots is None else roots
    skip = {*_NOT_RUN_CODE, "verification", "solvers"}  # solvers: from its own root
    out: dict[str, Path] = {}
    for prefix, root in roots.items():
        for p in sorted(root.rglob("*")):
            if p.suffix not in (".py", ".xml", ".urdf", ".stl", ".obj"):
                continue
            rel = p.relative_to(root).parts
            if "__pycache__" in rel or (prefix == "contopt" and rel[0] in skip):
                continue
            out[f"{prefix}/{'/'.join(rel)}"] = p
    return sorted(out.items())


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """contopt's version and a digest of :func:`fingerprint_files`. The version alone
    does not change while the code is being worked on; the digest does."""
    h = hashlib.sha256()
    for name, p in fingerprint_files():
        h.update(name.encode())
        h.update(p.read_bytes())
    return f"{contopt.__version__}+{h.hexdigest()[:12]}"


def failed_metrics(spec: RunSpec, reason: str) -> dict[str, Any]:
    """Metrics of a run that produced nothing: the identity, ``failed`` and ``run_error``
    = reason. A run error (the run could not be made: a missing solver, a scenario that
    does not load, a crash, a time-out) is not a result of the law, unlike a law that
    fails or diverges during its run; a report with one says so and exits non-zero."""
    m: dict[str, Any] = {k: None for k in MAIN_KEYS}
    m.update(
        scenario=spec.scenario,
        solver=spec.solver,
        level=spec.level,
        duration=spec.duration,
        diverged=False,
        failed=reason,
        run_error=reason,
        steps=0,
        activation_switches=None,
    )
    return m


# ---------------------------------------------------------------------- cache
#: The files of a stored run whose digests ``key.json`` records.
RUN_FILES = ("metrics.json", "trace.npz", "trace_meta.json", "failed_qp.npz")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _metrics_ok(m: Any) -> bool:
    """The schema a stored run's metrics must have to be reused."""
    if not isinstance(m, dict):
        return False
    steps, t = m.get("steps"), m.get("simulated_time")
    return (
        isinstance(steps, int)
        and not isinstance(steps, bool)
        and steps >= 0
        and isinstance(t, int | float)
        and not isinstance(t, bool)
    )


def cached_record(spec: RunSpec, runs_dir: Path) -> RunRecord | None:
    """The finished run of ``spec`` in ``runs_dir``, if its folder is complete, matches
    and is intact: its key, the schema of its metrics, and the SHA-256 of each of its
    files against the digests written with it (a truncated, emptied or edited file, a
    trace with a key missing: the run is made again)."""
    folder = runs_dir / spec.folder_name()
    try:
        key = json.loads((folder / "key.json").read_text())
        if not isinstance(key, dict) or key.get("key") != spec.key():
            return None
        files = key.get("files")
        if not isinstance(files, dict) or "metrics.json" not in files:
            return None
        for name, digest in files.items():
            if name not in RUN_FILES or _digest(folder / name) != digest:
                return None
        metrics = json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if not _metrics_ok(metrics):
        return None
    if metrics["steps"] and "trace.npz" not in files:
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
def time_allowance(spec: RunSpec) -> float | None:
    """The run's time-out [s] (None: none): beyond it the supervisor kills the run's
    worker and the run is an error (:func:`execute`)."""
    return spec.timeout if math.isfinite(spec.timeout) else None


def execute_run(spec: RunSpec, runs_dir: str) -> dict[str, Any]:
    """Simulate ``spec`` and store it under ``runs_dir`` (runs in a worker process).

    Never raises for a run's own failure: an exception outside the law (a scenario or
    an installation problem, a defect) gives the metrics of :func:`failed_metrics`, with
    ``run_error`` set, which are not cached; a run that
    :func:`~contopt.sim.runner.simulate` completes is cached, also when its law failed
    during it (``failed``) or diverged: those are results. Returns ``{"metrics": ...,
    "folder": ...}``.
    """
    from contopt.sim.runner import simulate, write_outputs

    final = Path(runs_dir) / spec.folder_name()
    tmp = final.with_name(f"{final.name}.tmp-{os.getpid()}")
    store = True
    try:
        res = simulate(
            spec.source,
            spec.solver,
            spec.level,
            duration=spec.duration,
            duration_scale=spec.duration_scale,
        )
        write_outputs(res, tmp)
        metrics = res.metrics
    except Exception as exc:  # a run's failure is a row of the report, not a crash
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({Path(last.filename).name}:{last.lineno})"
        metrics = failed_metrics(spec, f"{type(exc).__name__}: {exc}{where}")
        store = False  # may depend on the installation (a missing backend): not cached
    if not store:
        shutil.rmtree(tmp, ignore_errors=True)
        return {"metrics": metrics, "folder": None}
    tmp.mkdir(parents=True, exist_ok=True)
    if not (tmp / "metrics.json").is_file():
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2, default=str) + "\n")
    files = {name: _digest(tmp / name) for name in RUN_FILES if (tmp / name).is_file()}
    key = {"key": spec.key(), "code": code_fingerprint(), "spec": asdict(spec), "files": files}
    (tmp / "key.json").write_text(json.dumps(key, indent=2, default=str) + "\n")
    if final.exists():
        shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return {"metrics": json.loads((final / "metrics.json").read_text()), "folder": str(final)}


def _worker_init() -> None:
    """One BLAS thread for what a worker starts after it (simulate limits BLAS itself);
    the workers' stdout (solver banners) goes nowhere (``quiet="stdout"``)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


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
    """A task run beside the simulations, in a worker of its own (the verification suite).

    ``fn`` and ``args`` must be picklable (the workers are spawned).
    """

    name: str
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    cost: float


#: Why a run or an extra has no result when its worker process died.
DIED = "the worker process died during the run (a crash in native code?)"


def _run_extra(extra: Extra) -> Any:
    return extra.fn(*extra.args)


def _supervise(
    func: Callable[[Any], Any],
    items: list[Any],
    workers: int,
    timeout_s: Callable[[Any], float | None] | None,
    done: Callable[[Outcome], None],
    stop: threading.Event,
) -> None:
    run_isolated(
        func,
        items,
        workers=workers,
        timeout_s=timeout_s,
        quiet="stdout",
        start_method="spawn",  # the report runs threads; runs need fresh interpreters
        initializer=_worker_init,
        on_outcome=done,
        stop=stop,
    )


def execute(
    specs: list[RunSpec],
    runs_dir: Path,
    jobs: int = 1,
    extras: list[Extra] | None = None,
    progress: Progress | None = None,
) -> tuple[list[RunRecord], dict[str, Any]]:
    """Run ``specs`` (reusing cached runs) and ``extras`` in worker processes.

    The runs share ``jobs`` workers (:func:`~contopt.runtime.processes.run_isolated`,
    spawned, the longest runs first); the extras (the verification suite, which does not
    depend on the runs) have a worker each beside them, supervised from a second thread.
    A run whose worker dies is ``failed`` (:data:`DIED`), one that outlives its
    :func:`time_allowance` is ``failed`` ("timed out after N s of wall time"): its worker
    is killed; the other runs go on. An interruption (Ctrl-C, SIGTERM) kills every worker
    of both. Returns the records in the order of ``specs`` and the extras' results by
    name (an extra that raises or dies gives ``{"error": message}``).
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
    extras = sorted(extras or [], key=lambda e: -e.cost)
    if progress is not None and records:
        progress.step(f"{len(records)} runs reused from {runs_dir.name}/", len(records))
    todo.sort(key=lambda i: -specs[i].cost())
    extra_results: dict[str, Any] = {}
    lock = threading.Lock()  # the progress bar is drawn from both threads

    def tick(label: str) -> None:
        if progress is not None:
            with lock:
                progress.step(label)

    def run_done(o: Outcome) -> None:
        spec = o.spec
        if o.status == "done":
            res = o.value
        elif o.status == "timeout":
            why = f"timed out after {time_allowance(spec):.0f} s of wall time"
            res = {"metrics": failed_metrics(spec, why), "folder": None}
        else:
            why = DIED if o.status == "crash" else f"{o.error or o.status}"
            res = {"metrics": failed_metrics(spec, why), "folder": None}
        i = todo[o.index]
        folder = Path(res["folder"]) if res.get("folder") else None
        records[i] = RunRecord(specs[i], res["metrics"], folder)
        tick(spec.label)

    def extra_done(o: Outcome) -> None:
        x = o.spec
        if o.status == "done":
            extra_results[x.name] = o.value
        else:
            extra_results[x.name] = {"error": DIED if o.status == "crash" else o.error}
        tick(x.name)

    stop = threading.Event()
    failure: list[BaseException] = []

    def run_extras() -> None:
        try:
            _supervise(_run_extra, extras, len(extras), None, extra_done, stop)
        except BaseException as exc:  # noqa: BLE001  (raised again by the caller's thread)
            failure.append(exc)
            stop.set()

    side = threading.Thread(target=run_extras, name="report-extras") if extras else None
    try:
        if side is not None:
            side.start()
        if todo:
            run = functools.partial(execute_run, runs_dir=str(runs_dir))
            _supervise(run, [specs[i] for i in todo], jobs, time_allowance, run_done, stop)
        if side is not None:
            side.join()
    finally:
        if side is not None and side.is_alive():  # interrupted: stop the extras too
            stop.set()
            side.join()
    if failure:
        raise failure[0]
    return [records[i] for i in range(len(specs))], extra_results
