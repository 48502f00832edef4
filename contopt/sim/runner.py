"""Simulated experiments of Mansard & Khatib (ICRA 2008, section VI) in MuJoCo.

Public entry points:

* :func:`simulate` (Python): run one scenario with one solver, return a
  :class:`RunResult` (``.metrics`` dict, ``.trace``), optionally write the outputs;
* ``contopt run SCENARIO --solver NAME [--level L] --out DIR [--duration S]``
  (:mod:`contopt.cli`): the same from the command line, writing ``DIR/metrics.json``,
  ``DIR/trace.npz`` and ``DIR/trace_meta.json``;
* :func:`load_scenario`, :func:`list_scenarios`, :func:`quick` (the shortened variant of
  a scenario used by tests and quick reports).

The pieces: :mod:`contopt.sim.scenario` (TOML files), :mod:`contopt.sim.control`
(the task builders of the stack, through the kind registry of
:mod:`contopt.robot.tasks.kinds`, and the solver), :mod:`contopt.sim.loop` (the MuJoCo
loop, servo, events, divergence, budget) and :mod:`contopt.sim.metrics`.

``trace.npz`` arrays (T control steps, n joints): ``t`` (T,), ``q`` (T, n), ``dq``
(T, n) measured, ``command`` (T, n) (``dq`` command at velocity level, ``tau`` at
torque level), ``task_error`` (T, n_levels), ``activations`` (T, n_rows) of the
unilateral rows of the constraint level (the level holding the joint limits and
obstacles) as the solver used them, ``step_time`` (T,) the control law's compute time
(building the stack and solving it), ``solve_time`` (T,) the solver alone,
``obstacle_distance`` (T, n_pairs). ``trace_meta.json`` holds the names of the joints,
levels and rows, ``q_min``, ``q_max``, the buffer band, the scenario text, solver,
level, seed and control period.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contopt.exceptions import InputError, ScenarioError
from contopt.robot import RobotModel, load_robot
from contopt.robot.tasks import task_kinds
from contopt.runtime import proxsuite_build
from contopt.runtime.threads import blas_threads
from contopt.sim.budget import Budget, BudgetExceeded
from contopt.sim.control import Controller
from contopt.sim.loop import LoopOutcome, Trace, run_loop, stderr_progress
from contopt.sim.metrics import METRIC_KEYS, compute_metrics
from contopt.sim.scenario import Scenario, list_scenarios, load_scenario, parse_scenario

__all__ = [
    "METRIC_KEYS",
    "Budget",
    "BudgetExceeded",
    "RunResult",
    "Scenario",
    "Trace",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "quick",
    "simulate",
    "simulate_many",
    "write_outputs",
]


@dataclass
class RunResult:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    metrics : dict
        Every key of :data:`METRIC_KEYS` (and a few more); JSON-serialisable.
    trace : Trace
        The recorded arrays (see the module docstring).
    meta : dict
        Names, limits, buffer band, scenario text (what ``trace_meta.json`` holds).
    out : Path or None
        Folder the outputs were written to.
    """

    metrics: dict[str, Any]
    trace: Trace
    meta: dict[str, Any]
    out: Path | None = None
    #: The law's failure explained, with its QP (:func:`contopt.solvers.replay.explain`).
    failure: dict[str, Any] | None = None


def quick(scenario: str | Path | Scenario) -> Scenario:
    """The quick variant of a scenario: time-scaled by its ``[quick] duration_scale``.

    See :meth:`Scenario.time_scaled`: durations and event times shrink, gains grow, so
    the configuration-space path and the claims the scenario demonstrates are kept.
    """
    sc = load_scenario(scenario)
    return sc.time_scaled(sc.quick_scale)


def _load_robot(sc: Scenario) -> RobotModel:
    try:
        return load_robot(sc.robot)
    except ValueError as exc:
        raise ScenarioError(f"{sc.source or sc.name}: robot: {exc}") from exc


def simulate(
    scenario: str | Path | Scenario,
    solver: str = "continuous",
    level: str | None = None,
    out: str | Path | None = None,
    duration: float | None = None,
    duration_scale: float = 1.0,
    *,
    progress: bool = False,
    budget: Budget | None = None,
) -> RunResult:
    """Run one scenario with one solver in MuJoCo.

    Parameters
    ----------
    scenario : str, Path or Scenario
        Built-in name, TOML path (see :func:`load_scenario`) or a loaded scenario.
    solver : str
        A registered solver (:func:`contopt.available_solvers`); built once.
    level : {"velocity", "torque"}, optional
        Default: the scenario's.
    out : str or Path, optional
        Folder for ``metrics.json``, ``trace.npz``, ``trace_meta.json``.
    duration : float, optional
        Simulated time [s] (after ``duration_scale``); default the scenario's.
    duration_scale : float
        Time scale of the experiment (:meth:`Scenario.time_scaled`).
    progress : bool
        Print progress on stderr.
    budget : Budget, optional
        Wall-time budget of the run (:mod:`contopt.sim.budget`): a run that spends it,
        or whose pace would, stops with ``failed`` set and the metrics of the part
        simulated. Default: no limit.

    Returns
    -------
    RunResult
        A run that diverges or whose solver fails still returns, with ``diverged`` /
        ``failed`` set in its metrics. A solver without the requested level's variant
        returns an empty trace with ``failed`` = the reason.

    Raises
    ------
    ScenarioError
        A missing or malformed scenario.
    SolverNotAvailable
        An unknown solver name.
    """
    if budget is not None and not isinstance(budget, Budget):
        raise InputError("budget", "a contopt.sim.Budget (or None)", type(budget).__name__)
    sc = load_scenario(scenario).time_scaled(duration_scale)
    lvl = sc.level if level is None else level
    if lvl not in ("velocity", "torque"):
        raise ScenarioError(f"level: expected 'velocity' or 'torque', got {lvl!r}")
    dur = sc.duration if duration is None else float(duration)
    if not (math.isfinite(dur) and dur > 0):
        raise ScenarioError(f"duration: expected a number > 0, got {duration!r}")
    if out is not None:
        _writable_folder(Path(out))  # before the run, not after it
    robot = _load_robot(sc)
    controller = Controller(sc, robot, solver, lvl)
    label = f"contopt run {sc.name} --solver {solver} --level {lvl}" + (
        f" --robot {sc.robot}" if "robot" in sc.overrides else ""
    )
    if lvl == "torque" and not controller.solver.supports_torque:
        outcome = _empty_outcome(robot.n, len(controller.levels), len(controller.row_names()))
        outcome.failed = f"solver {solver!r} has no torque-level variant"
        outcome.failed_time = 0.0
    else:
        # one BLAS thread: at these sizes threads never pay, and on shared cores a
        # multi-threaded OpenBLAS trsm takes milliseconds instead of microseconds
        with blas_threads(1):
            outcome = run_loop(
                sc,
                robot,
                controller,
                lvl,
                dur,
                stderr_progress(label) if progress else None,
                budget=budget,
            )
    meta = _meta(sc, robot, controller, solver, lvl, dur)
    dt = meta["control_period"]
    event_steps = [int(round(mv.at / dt)) for mv in sc.moves]
    main_level = next(
        (
            i
            for i, info in enumerate(controller.infos)
            if any(task_kinds()[k].main for k in info.kinds)
        ),
        None,
    )
    metrics: dict[str, Any] = {
        "scenario": sc.name,
        "robot": sc.robot,
        "solver": solver,
        "level": lvl,
        "duration": dur,
        "seed": sc.seed,
        "time_scale": sc.time_scale,
        "limits_priority": sc.limits_priority,
        "damping": sc.damping,
        "servo": sc.servo_kind if lvl == "velocity" else None,
        "main_level": main_level,
    }
    metrics.update(
        compute_metrics(
            outcome,
            q_min=robot.q_min,
            q_max=robot.q_max,
            main_level=main_level,
            event_steps=event_steps,
            obstacle_margin=None if controller.obstacles is None else controller.obstacles.margin,
        )
    )
    result = RunResult(metrics=metrics, trace=outcome.trace, meta=meta, failure=outcome.failure)
    if out is not None:
        result.out = write_outputs(result, out)
    return result


def _simulate_kwargs(kwargs: dict[str, Any]) -> RunResult:
    return simulate(**kwargs)


def simulate_many(runs: list[dict[str, Any]], jobs: int = 1) -> list[RunResult]:
    """Run several :func:`simulate` calls, ``jobs`` at a time in separate processes.

    Parameters
    ----------
    runs : list of dict
        Keyword arguments of :func:`simulate` for each run (``scenario`` may be a loaded
        :class:`Scenario`).
    jobs : int
        Worker processes (``spawn`` start method, one BLAS thread each); 1 runs them here.

    Returns
    -------
    list of RunResult
        In the order of ``runs``. An exception in a run (a malformed scenario, an unknown
        solver) is raised here.

    Notes
    -----
    As with any ``spawn`` pool, the calling script must be importable (call it under
    ``if __name__ == "__main__":`` in a file, not from ``python -`` / stdin).
    """
    if jobs <= 1 or len(runs) <= 1:
        return [simulate(**kw) for kw in runs]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(_simulate_kwargs, runs))


def _empty_outcome(n: int, n_levels: int, n_rows: int) -> LoopOutcome:
    z = np.zeros
    tr = Trace(
        t=z(0),
        q=z((0, n)),
        dq=z((0, n)),
        command=z((0, n)),
        task_error=z((0, n_levels)),
        activations=z((0, n_rows)),
        step_time=z(0),
        solve_time=z(0),
        obstacle_distance=z((0, 0)),
    )
    return LoopOutcome(trace=tr, wall_time=0.0, controller_time=0.0)


def _meta(
    sc: Scenario, robot: RobotModel, ctl: Controller, solver: str, level: str, duration: float
) -> dict[str, Any]:
    lim = ctl.limits
    buffer = None
    if lim is not None:
        buffer = {
            "beta": lim.beta,
            "joints": [robot.joint_names[i] for i in lim.rows],
            "width_rad": [float(x) for x in lim.buffer],
            "inner_min": [float(x) for x in lim.lower + lim.buffer],
            "inner_max": [float(x) for x in lim.upper - lim.buffer],
        }
    return {
        "scenario": sc.name,
        "scenario_source": sc.source,
        "scenario_text": sc.text,
        "overrides": sc.overrides,
        "time_scale": sc.time_scale,
        "solver": solver,
        "proxsuite_build": proxsuite_build.loaded_build() if "proxqp" in solver else None,
        "level": level,
        "seed": sc.seed,
        "duration": duration,
        "control_period": sc.control_period,
        "joint_names": list(robot.joint_names),
        "level_names": [info.name for info in ctl.infos],
        "level_tasks": [info.task_names for info in ctl.infos],
        "level_kinds": [info.kinds for info in ctl.infos],
        "constraint_level": ctl.constraint_level,
        "row_names": ctl.row_names(),
        "q_min": [float(x) for x in robot.q_min],
        "q_max": [float(x) for x in robot.q_max],
        "buffer": buffer,
        "obstacle_pairs": None if ctl.obstacles is None else [list(p) for p in ctl.obstacles.pairs],
        "events": {
            "move_target": [{"at": mv.at, "offset": list(mv.offset)} for mv in sc.moves],
            "force": [
                {
                    "body": f.body,
                    "start": f.start,
                    "stop": f.stop,
                    "force": list(f.force),
                    "torque": list(f.torque),
                }
                for f in sc.forces
            ],
        },
        "servo": {"kind": sc.servo_kind, "gain": sc.servo_gain} if level == "velocity" else None,
        "command_unit": "rad/s" if level == "velocity" else "N m",
    }


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def _writable_folder(d: Path) -> None:
    """Create the output folder ``d`` (and its parents), or raise an OSError naming it."""
    d.mkdir(parents=True, exist_ok=True)
    if not d.is_dir():
        raise NotADirectoryError(20, "not a directory", str(d))
    if not os.access(d, os.W_OK | os.X_OK):
        raise PermissionError(13, "not writable", str(d))


def write_outputs(result: RunResult, out: str | Path) -> Path:
    """Write ``metrics.json``, ``trace.npz`` and ``trace_meta.json`` into ``out``, and
    ``failed_qp.npz`` when the law failed on a QP (:mod:`contopt.solvers.replay`)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    (d / "trace_meta.json").write_text(json.dumps(_json_safe(result.meta), indent=2) + "\n")
    arrays: dict[str, Any] = result.trace.as_arrays()
    np.savez_compressed(d / "trace.npz", **arrays)
    if result.failure is not None and result.failure.get("problem") is not None:
        from contopt.solvers.replay import save

        save(d / "failed_qp.npz", result.failure)  # python -m contopt.solvers.replay
    # metrics.json last, through a rename: a folder holding it is a complete run
    tmp = d / ".metrics.json.tmp"
    tmp.write_text(json.dumps(_json_safe(result.metrics), indent=2) + "\n")
    tmp.replace(d / "metrics.json")
    return d
