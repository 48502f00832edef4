r"""The MuJoCo loop: the controller at the control period, MuJoCo's dynamics in between.

Velocity level, ``servo = "dynamic"`` (default): the command :math:`\dot q_{cmd}` drives
velocity-servoed joints. The servo is part of the simulated robot, computed here at every
MuJoCo step from Pinocchio's model of the same arm:

.. math:: \tau = M(q)\,k_v(\dot q_{cmd} - \dot q) + b(q, \dot q),

so that :math:`\ddot q = k_v(\dot q_{cmd} - \dot q)` whatever the inertia (a plain
gain diverges at 1 ms on the light distal links; see PITFALLS). With
:math:`k_v = 200` /s the joint velocities follow the command with a 5 ms time constant,
and MuJoCo's dynamics (inertia, gravity, external forces) stay in the loop.
``servo = "kinematic"`` integrates :math:`q \leftarrow q + \Delta t\,\dot q_{cmd}` (and
sets :math:`\dot q = \dot q_{cmd}`) with MuJoCo only evaluating positions: no dynamics.

Torque level: :math:`\tau` from ``solve_torque`` with the inertia ``crba`` and the bias
``rnea(q, dq, 0)`` of Pinocchio goes to the joint motors (``d.ctrl``, gear 1). External
forces of the scenario go to ``d.xfrc_applied`` (world axes, at the body's centre of
mass) while they are on.

MuJoCo's joint-range constraints (the model's ``range``, a mechanical stop) are
disabled unless the scenario sets ``hard_stops = true``: the joint limits are the
controller's business, and a simulated stop would hide the violations that a law
lets happen (exp2 with the limits at low priority). The robot's links still touch the
floor.

Divergence is checked after every control step: non-finite ``qpos``, ``qvel`` or
``qacc``, a new MuJoCo warning (``d.warning[...].number``: MuJoCo resets the state
after a bad acceleration, so finite values alone do not prove health), or a joint
speed beyond the scenario's ``max_joint_speed``. The run then stops with the time and
the cause recorded. A :class:`~contopt.exceptions.ContoptError` from the controller
(``SolverError``, ``InfeasibleProblem``, the target leaving the camera's half space)
also ends the run, recorded as ``failed`` (so does a ``numpy.linalg.LinAlgError`` from a
factorisation). So does a spent wall-time budget (``budget``, a
:class:`~contopt.sim.budget.Budget`, checked at every control step before the solver is
called: :class:`~contopt.sim.budget.BudgetExceeded`). MuJoCo's own warning messages are
captured instead of being written to ``MUJOCO_LOG.TXT``.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from contopt._validate import FloatArray
from contopt.exceptions import ContoptError, ScenarioError
from contopt.robot import RobotModel
from contopt.sim.budget import Budget
from contopt.sim.control import Controller
from contopt.sim.scenario import Scenario

_WARNINGS = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADCTRL),
        int(mujoco.mjtWarning.mjWARN_INERTIA),
    ]
)


@dataclass
class Trace:
    """What one run recorded, one row per control step (T steps)."""

    t: FloatArray  # (T,) [s]
    q: FloatArray  # (T, n) [rad]
    dq: FloatArray  # (T, n) measured [rad/s]
    command: FloatArray  # (T, n) dq_cmd [rad/s] or tau [N m]
    task_error: FloatArray  # (T, n_levels)
    activations: FloatArray  # (T, n_rows) of the constraint level
    step_time: FloatArray  # (T,) [s] controller: stack + solve
    solve_time: FloatArray  # (T,) [s] solver only (Solution.time_s)
    obstacle_distance: FloatArray  # (T, n_pairs) [m], empty without obstacles

    def as_arrays(self) -> dict[str, FloatArray]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class LoopOutcome:
    """The trace and how the run ended."""

    trace: Trace
    wall_time: float
    controller_time: float
    diverged: bool = False
    diverged_time: float | None = None
    diverged_cause: str | None = None
    failed: str | None = None
    failed_time: float | None = None
    #: Whose failure it was and the failed QP (:func:`contopt.solvers.replay.explain`).
    failure: dict[str, Any] | None = None
    mujoco_warnings: list[str] = field(default_factory=list)
    contact_steps: int = 0


def _explained(exc: BaseException, solver: Any) -> dict[str, Any]:
    """The law's failure replayed (:func:`contopt.solvers.replay.explain`); a failure of
    the replay itself is recorded, never raised."""
    try:
        from contopt.solvers.replay import explain

        return explain(exc, solver)
    except Exception as err:  # the run's record must be written whatever happens here
        return {"failure_cause": "unknown", "failure_replay": f"replay failed: {err}"}


def run_loop(
    scenario: Scenario,
    robot: RobotModel,
    controller: Controller,
    level: str,
    duration: float,
    progress: Callable[[float, float], None] | None = None,
    *,
    budget: Budget | None = None,
) -> LoopOutcome:
    """Simulate ``duration`` seconds; never raises on divergence or solver failure.

    ``budget``: the run's wall-time budget, its clock started with the first step (a run
    that spends it ends as ``failed``, see :mod:`contopt.sim.budget`); None: no limit.
    """
    m = robot.mj_model
    if not scenario.hard_stops:
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    if scenario.timestep is not None:
        m.opt.timestep = scenario.timestep
    d = mujoco.MjData(m)
    n = robot.n
    step = float(m.opt.timestep)
    n_sub = int(round(scenario.control_period / step))
    if n_sub < 1 or abs(n_sub * step - scenario.control_period) > 1e-12:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: control_period: expected a multiple of the "
            f"model's timestep {step:g} s, got {scenario.control_period:g}"
        )
    dt = n_sub * step
    body_ids = []
    for f in scenario.forces:
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f.body)
        if bid < 0:
            raise ScenarioError(
                f"{scenario.source or scenario.name}: events: force body {f.body!r}: expected a "
                f"body of the model"
            )
        body_ids.append(bid)
    torque_in = _joint_torque_input(m, d, n, robot.path)
    q0 = scenario.initial_configuration(robot)
    d.qpos[:] = q0
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)

    T = int(round(duration / dt))
    n_lv = len(controller.levels)
    rows = controller.row_names()
    n_pairs = 0 if controller.obstacles is None else len(controller.obstacles.pairs)
    buf = {
        "t": np.zeros(T),
        "q": np.zeros((T, n)),
        "dq": np.zeros((T, n)),
        "command": np.zeros((T, n)),
        "task_error": np.zeros((T, n_lv)),
        "activations": np.zeros((T, len(rows))),
        "step_time": np.zeros(T),
        "solve_time": np.zeros(T),
        "obstacle_distance": np.zeros((T, n_pairs)),
    }
    out = LoopOutcome(trace=None, wall_time=0.0, controller_time=0.0)  # type: ignore[arg-type]
    warn0 = d.warning.number[_WARNINGS].copy()
    messages: list[str] = []
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: messages.append(str(msg).strip()))
    moves = list(scenario.moves)
    kv = scenario.servo_gain
    pm = robot.pin_model
    pdata = pm.createData()
    kinematic = level == "velocity" and scenario.servo_kind == "kinematic"
    report_every = max(1, T // 10)
    done = 0
    # MuJoCo's arrays as live views, fetched once (each attribute access costs a view)
    qpos, qvel, xfrc = d.qpos, d.qvel, d.xfrc_applied
    health = _Health(d, warn0, scenario.max_joint_speed, messages, robot.joint_names)
    t_buf, q_buf, dq_buf, cmd_buf = buf["t"], buf["q"], buf["dq"], buf["command"]
    step_buf, solve_buf, err_buf = buf["step_time"], buf["solve_time"], buf["task_error"]
    act_buf, dist_buf = buf["activations"], buf["obstacle_distance"]
    forces = list(zip(scenario.forces, body_ids, strict=True))
    pushed = False  # whether xfrc_applied holds a force from the last step
    velocity = level == "velocity"
    solver = controller.solver
    perf = time.perf_counter
    t_wall0 = perf()
    ctrl_total = 0.0
    clock = budget.start(T) if budget is not None else None
    try:
        for k in range(T):
            t = k * dt
            while moves and moves[0].at <= t + 1e-9:
                controller.move_target(moves.pop(0).offset)
            q = qpos.copy()
            dq = qvel.copy()
            c0 = perf()
            try:
                stack = controller.stack(q, dq)
                if clock is not None:
                    clock.check(k)
                prepared = controller.prepared(stack)
                if velocity:
                    sol = solver.solve_velocity(prepared)
                else:
                    M = robot.mass_matrix(q)
                    b = robot.bias(q, dq)
                    sol = solver.solve_torque(prepared, M, bias=b)
                cmd = sol.command
            except (ContoptError, np.linalg.LinAlgError) as exc:  # the law failed this step
                out.failed = f"{type(exc).__name__} at t = {t:.3f} s: {_one_line(exc)}"
                out.failed_time = t
                out.failure = _explained(exc, solver)
                break
            c1 = perf()
            ctrl_total += c1 - c0
            t_buf[k] = t
            q_buf[k] = q
            dq_buf[k] = dq
            cmd_buf[k] = cmd
            step_buf[k] = c1 - c0
            solve_buf[k] = sol.time_s
            err_buf[k] = controller.errors(q, stack)
            act_buf[k] = controller.row_activations(sol.activations, stack)
            if n_pairs:
                dist_buf[k] = controller.obstacle_distances(q, stack)
            done = k + 1

            if pushed:
                xfrc[:] = 0.0
                pushed = False
            for f, bid in forces:
                if f.start <= t < f.stop:
                    xfrc[bid, :3] = f.force
                    xfrc[bid, 3:] = f.torque
                    pushed = True
            if kinematic:
                qpos[:] = q + dt * cmd
                qvel[:] = cmd
                mujoco.mj_forward(m, d)
            else:
                for _ in range(n_sub):
                    if velocity:
                        # M(q) kv (cmd - dq) + b(q, dq) in one RNEA (armature included)
                        dqs = qvel.copy()
                        torque_in[:] = pin.rnea(pm, pdata, qpos.copy(), dqs, kv * (cmd - dqs))
                    else:
                        torque_in[:] = cmd
                    mujoco.mj_step(m, d)
            if d.ncon:
                out.contact_steps += 1
            cause = health.check()
            if cause is not None:
                out.diverged, out.diverged_time, out.diverged_cause = True, t + dt, cause
                break
            if progress is not None and (k + 1) % report_every == 0:
                progress(t + dt, duration)
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    out.wall_time = time.perf_counter() - t_wall0
    out.controller_time = ctrl_total
    out.mujoco_warnings = messages
    out.trace = Trace(**{key: v[:done] for key, v in buf.items()})
    return out


class _Health:
    """The divergence check after a step (:meth:`check`: the cause, or None; about a
    microsecond when healthy): non-finite ``qpos``/``qvel``/``qacc``, a new MuJoCo
    warning of :data:`_WARNINGS`, a joint speed beyond the sanity bound."""

    def __init__(
        self, d: mujoco.MjData, warn0: np.ndarray, max_speed: float, msgs: list[str],
        names: list[str],
    ) -> None:  # fmt: skip
        self.d = d
        self.qpos, self.qvel, self.qacc = d.qpos, d.qvel, d.qacc
        self.number = d.warning.number  # a live view of MuJoCo's warning counters
        self.total = int(self.number.sum())  # unchanged: no new warning of any kind
        self.warn0, self.max_speed, self.msgs, self.names = warn0, max_speed, msgs, names

    def check(self) -> str | None:
        qvel = self.qvel
        total = float(self.qpos.sum() + qvel.sum() + self.qacc.sum())
        if not math.isfinite(total):
            for name, arr in (("qpos", self.qpos), ("qvel", qvel), ("qacc", self.qacc)):
                if not np.isfinite(arr).all():
                    return f"non-finite {name}"
            return "overflow in qpos / qvel / qacc"
        count = int(self.number.sum())
        if count != self.total:
            self.total = count
            new = self.number[_WARNINGS] > self.warn0
            if new.any():
                w = mujoco.mjtWarning(_WARNINGS[int(np.flatnonzero(new)[0])])
                extra = f" ({self.msgs[-1]})" if self.msgs else ""
                return f"MuJoCo warning {w.name}{extra}"
        speed = max(float(qvel.max()), -float(qvel.min()))
        if speed > self.max_speed:
            j = int(np.abs(qvel).argmax())
            return (
                f"joint {self.names[j]} speed {speed:.3g} rad/s beyond the sanity bound "
                f"{self.max_speed:g} rad/s"
            )
        return None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def stderr_progress(label: str) -> Callable[[float, float], None]:
    """A progress callback printing ``label: t = x / y s`` on stderr."""
    t0 = time.perf_counter()

    def report(t: float, total: float) -> None:
        print(
            f"{label}: t = {t:.2f} / {total:.2f} s (wall {time.perf_counter() - t0:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    return report


__all__ = ["LoopOutcome", "Trace", "run_loop", "stderr_progress"]


def _joint_torque_input(m: mujoco.MjModel, d: mujoco.MjData, n: int, path: object) -> FloatArray:
    """Where the loop writes the joint torques: ``d.ctrl`` when the model has one
    gear-1 motor per joint in joint order (the bundled models), ``d.qfrc_applied`` when it
    has no actuator (a URDF: MuJoCo's URDF compiler adds none)."""
    if m.nu == 0:
        return d.qfrc_applied
    motors = (
        m.nu == n
        and np.array_equal(m.actuator_trnid[:, 0], np.arange(n))
        and np.all(m.actuator_trntype == int(mujoco.mjtTrn.mjTRN_JOINT))
        and np.all(m.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_FIXED))
        and np.all(m.actuator_biastype == int(mujoco.mjtBias.mjBIAS_NONE))
        and np.allclose(m.actuator_gainprm[:, 0], 1.0)
        and np.allclose(m.actuator_gear[:, 0], 1.0)
        and not np.any(m.actuator_ctrllimited)
    )
    if not motors:
        raise ScenarioError(
            f"model file {path}: expected one unlimited gear-1 motor per joint in joint order "
            f"(or no actuator at all), got {m.nu} actuators of another kind"
        )
    return d.ctrl
