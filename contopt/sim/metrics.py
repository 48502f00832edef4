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
    "max_command_discontinuity_outside_events",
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


def command_discontinuity(command: FloatArray) -> FloatArray:
    r"""Per step, the part of the command's change that no smooth command makes, (T-1,).

    With :math:`\Delta_k = u_k - u_{k-1}` the change into step ``k`` (a row of
    ``np.diff(command, axis=0)``), the value for that change is the inf-norm of

    .. math::

        \delta_k = \Delta_k - \operatorname{med}(\Delta_{k-2}, \Delta_{k-1},
        \Delta_{k+1}, \Delta_{k+2})

    (the median per joint; fewer neighbours at the ends of the trace): the change
    minus the local trend that its neighbours show. With a control period
    :math:`\delta t`:

    * a smooth command (three times differentiable) has :math:`\Delta_{k+j} =
      \Delta_k + j\,\delta t^2 \ddot u + O(\delta t^3)`, and the median of an affine
      function of ``j`` over the symmetric set ``{-2, -1, 1, 2}`` is its value at 0:
      :math:`\delta_k = O(\delta t^3\,\dddot u)`, while the step's change itself is
      :math:`\dot u\,\delta t`;
    * a discontinuity of size ``J`` between two samples gives :math:`\delta_k = J +
      O(\delta t)`: it does not shrink with the period (one outlier among four
      neighbours leaves their median between the other three: the steps next to the
      jump stay small);
    * chattering, changes of alternating sign :math:`\pm J` at every step, gives
      neighbours of median 0: :math:`\delta_k = J` (their mean would give ``2 J``).

    Under a time scaling (:meth:`~contopt.sim.scenario.Scenario.time_scaled`) the
    velocity command of the run at scale ``s`` is :math:`u_s(t) = u(t/s)/s`: a
    discontinuity ``J`` becomes ``J/s`` whatever the period, the smooth part
    :math:`\delta t^3 \dddot u(t/s)/s^4`. So ``s`` times this metric is ``J`` for a
    jump and :math:`c\,(\delta t/s)^3` for a smooth command, and a threshold divided
    by ``s`` gives the same verdict at every scale and period as long as
    :math:`\delta t/s` resolves the command's fastest smooth transient. The one-step
    change (``max_command_jump*``) is instead :math:`\dot u\,\delta t/s^2` on a
    smooth ramp: ``s`` times it grows as ``1/s`` and with the period, and a steep
    continuous ramp fails a test that a short run or a long period makes harder.
    Measured on exp2, where the continuous law's activation of S2 rises from 0.07 to
    0.88 in about 20 ms x s and its command by 2.7 rad/s / s: ``s`` times this metric
    is 0.002, 0.013, 0.053, 0.092, 0.34 at :math:`\delta t/s` = 0.5, 1, 1.67, 2,
    3.3 ms (``s`` times the one-step change: 0.12, 0.24, 0.47, 0.53, 0.94), the
    pseudo-inverse's 6.8 to 9.0 at all of them (its one-step change 6.8 to 7.0).
    """
    D = np.diff(np.asarray(command, dtype=float), axis=0)
    n = D.shape[0]
    if n == 0:
        return np.zeros(0)
    if n == 1:
        return np.abs(D).max(axis=1)  # no neighbour tells a jump from a trend
    pad = np.full((2, D.shape[1]), np.nan)
    P = np.concatenate([pad, D, pad])
    neighbours = np.stack([P[0:n], P[1 : n + 1], P[3 : n + 3], P[4 : n + 4]])
    trend = np.nanmedian(neighbours, axis=0)
    return np.abs(D - trend).max(axis=1)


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
    ``max_command_jump_outside_events`` leaves the jumps into those steps out, and so
    does ``max_command_discontinuity_outside_events`` (:func:`command_discontinuity`,
    the part of a step's change that a smooth command cannot make: what the claims on
    jumps test).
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
        steps = command_discontinuity(tr.command)
        m["max_command_discontinuity_outside_events"] = (
            float(steps[keep].max()) if keep.any() else 0.0
        )
        m["command_total_variation"] = float(jumps.sum())
    else:
        m["max_command_jump"] = 0.0
        m["max_command_jump_outside_events"] = 0.0
        m["max_command_discontinuity_outside_events"] = 0.0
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
