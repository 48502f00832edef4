"""Numbers that summarise one run, computed from its trace.

Every metric is a plain float, int, bool, str or None so that ``metrics.json`` is
portable; :data:`METRIC_KEYS` lists the keys every run writes (a failed or diverged
run too, with what it reached).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt._validate import FloatArray
from contopt.sim.loop import LoopOutcome

#: Keys present in every metrics.json.
METRIC_KEYS = (
    "scenario",
    "solver",
    "level",
    "duration",
    "simulated_time",
    "steps",
    "seed",
    "time_scale",
    "max_limit_violation",
    "min_limit_distance",
    "max_command_jump",
    "max_command_jump_outside_events",
    "command_total_variation",
    "activation_switches",
    "max_activation",
    "final_task_error",
    "final_task_errors",
    "min_obstacle_distance",
    "obstacle_margin",
    "step_time_median_s",
    "step_time_p99_s",
    "solve_time_median_s",
    "realtime_factor",
    "controller_share",
    "wall_time_s",
    "diverged",
    "diverged_time",
    "diverged_cause",
    "failed",
    "failed_time",
    "failure_cause",
    "failure_replay",
    "failure_defaults",
    "mujoco_warnings",
    "contact_steps",
)
#: The metrics read off the wall clock (the machine's speed and load decide them); every
#: other metric of a run repeats exactly when the run is made again.
WALL_CLOCK_KEYS = (
    "step_time_median_s",
    "step_time_p99_s",
    "solve_time_median_s",
    "realtime_factor",
    "controller_share",
    "wall_time_s",
)


def limit_violation(q: FloatArray, q_min: FloatArray, q_max: FloatArray) -> FloatArray:
    """Per step and joint, how far ``q`` is beyond its limits [rad] (0 inside), (T, n)."""
    return np.maximum(q_min - q, 0.0) + np.maximum(q - q_max, 0.0)


def limit_distance(q: FloatArray, q_min: FloatArray, q_max: FloatArray) -> FloatArray:
    """Per step and joint, distance to the nearer limit over the range (< 0: beyond), (T, n)."""
    rng = q_max - q_min
    return np.minimum(q - q_min, q_max - q) / rng


def activation_switches(a: FloatArray) -> int:
    """Number of times a row goes from inactive (0) to active (> 0) or back, over the trace."""
    if a.shape[0] < 2 or a.shape[1] == 0:
        return 0
    on = np.nan_to_num(a, nan=0.0) > 0.0
    return int(np.count_nonzero(on[1:] != on[:-1]))


def compute_metrics(
    outcome: LoopOutcome,
    *,
    q_min: FloatArray,
    q_max: FloatArray,
    main_level: int | None,
    event_steps: list[int],
    obstacle_margin: float | None,
) -> dict[str, Any]:
    """The run's metrics (the part that depends on the trace and the loop's timing).

    ``event_steps`` are the control steps at which the reference jumps (target moves):
    ``max_command_jump_outside_events`` leaves the jumps into those steps out.
    """
    tr = outcome.trace
    T = tr.t.size
    lim = np.isfinite(q_min) & np.isfinite(q_max)
    m: dict[str, Any] = {"steps": int(T)}
    if T and lim.any():
        m["max_limit_violation"] = float(
            limit_violation(tr.q[:, lim], q_min[lim], q_max[lim]).max()
        )
        m["min_limit_distance"] = float(limit_distance(tr.q[:, lim], q_min[lim], q_max[lim]).min())
    else:
        m["max_limit_violation"] = 0.0
        m["min_limit_distance"] = None
    if T >= 2:
        jumps = np.abs(np.diff(tr.command, axis=0)).max(axis=1)  # (T-1,) inf-norm
        m["max_command_jump"] = float(jumps.max())
        keep = np.ones(T - 1, dtype=bool)
        for k in event_steps:
            if 1 <= k < T:
                keep[k - 1] = False
        m["max_command_jump_outside_events"] = float(jumps[keep].max()) if keep.any() else 0.0
        m["command_total_variation"] = float(jumps.sum())
    else:
        m["max_command_jump"] = 0.0
        m["max_command_jump_outside_events"] = 0.0
        m["command_total_variation"] = 0.0
    m["activation_switches"] = activation_switches(tr.activations)
    acts = tr.activations
    m["max_activation"] = float(np.nanmax(acts)) if acts.size and np.isfinite(acts).any() else None
    if T:
        m["final_task_errors"] = [float(x) for x in tr.task_error[-1]]
        m["final_task_error"] = (
            float(tr.task_error[-1, main_level]) if main_level is not None else None
        )
        m["step_time_median_s"] = float(np.median(tr.step_time))
        m["step_time_p99_s"] = float(np.percentile(tr.step_time, 99))
        m["solve_time_median_s"] = float(np.median(tr.solve_time))
    else:
        m["final_task_errors"] = []
        m["final_task_error"] = None
        m["step_time_median_s"] = m["step_time_p99_s"] = m["solve_time_median_s"] = None
    if tr.obstacle_distance.shape[1] and T:
        m["min_obstacle_distance"] = float(tr.obstacle_distance.min())
    else:
        m["min_obstacle_distance"] = None
    m["obstacle_margin"] = obstacle_margin
    sim_time = float(T * (tr.t[1] - tr.t[0])) if T >= 2 else 0.0
    m["simulated_time"] = sim_time
    wall = outcome.wall_time
    m["wall_time_s"] = wall
    m["realtime_factor"] = sim_time / wall if wall > 0 else None
    m["controller_share"] = outcome.controller_time / wall if wall > 0 else None
    m["diverged"] = outcome.diverged
    m["diverged_time"] = outcome.diverged_time
    m["diverged_cause"] = outcome.diverged_cause
    m["failed"] = outcome.failed
    m["failed_time"] = outcome.failed_time
    # whose failure: "backend", "contopt settings" or "contopt" (contopt.solvers.replay)
    why = outcome.failure or {}
    m["failure_cause"] = why.get("failure_cause") if outcome.failed else None
    m["failure_replay"] = why.get("failure_replay")
    m["failure_defaults"] = why.get("failure_defaults")
    m["mujoco_warnings"] = list(outcome.mujoco_warnings)
    m["contact_steps"] = outcome.contact_steps  # steps with a MuJoCo contact (floor)
    return m
