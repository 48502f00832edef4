r"""Benchmark ``peers``: contopt's weighted QP beside pink and mink on a matched IK problem.

The problem is the one both peers are built for: a pose task on the PA-10's ``camera``
frame (position and orientation costs 1), a posture task (cost 1e-2), the joint limits
(``ConfigurationLimit`` with gain 0.5), solved for the displacement :math:`\Delta q`
over ``dt = 1 ms`` with DAQP through qpsolvers, Tikhonov damping 1e-12 (pink's and
mink's default). Pink's objective is :math:`\sum_i \|W_i(J_i\Delta q + \alpha_i e_i)\|^2`
with :math:`W_i = \mathrm{diag}(\text{cost})`: costs 1 and 1e-2 weigh the two tasks 1
and 1e-4, the ratio of ``wqp``'s priority factors. contopt's stack is then

``[Inequality(I, q, q_min, q_max, gain=0.5 / dt), Task(J_pose, -e_pose / dt),
Task(I, -e_posture / dt)]``

with pink's own errors and Jacobians (body-frame error, :math:`J_{log6}` applied), and
``wqp-daqp`` answers :math:`\dot q = \Delta q / dt` (the agreement is in the notes).
Timed per control step, in one process, in turn: ``pink.solve_ik`` (after
``Configuration.update(q)``: the forward kinematics it needs); ``mink.solve_ik`` on the
MuJoCo model of the same arm (after ``Configuration.update(q)``); the adapters
``contopt.interop.pink.solve_ik`` and ``contopt.interop.mink.solve_ik`` in the peers'
own call (the same task objects at every step, ``solver="daqp"``, read as
``wqp-daqp``; their stack kept between calls), after the same update; contopt's
``wqp-daqp`` with the stack built from pink's tasks at each step (kinematics, errors,
Jacobians, the ``Task`` and ``Inequality`` objects: the work pink's call does), and
the same with a :class:`~contopt.PreparedStack` updated from pink's tasks, and
``wqp-daqp`` on the prebuilt stack (the solve alone). ``q`` follows a slow sinusoid.
"""

from __future__ import annotations

import gc
import importlib.util
import time
from typing import Any

import numpy as np

from contopt.bench.common import BenchConfig, BenchResult, Cell, Table, fmt_ratio
from contopt.exceptions import MissingDependency

DT = 1e-3
POSE_COST, POSTURE_COST, LIMIT_GAIN = 1.0, 1e-2, 0.5
#: The peers' packages (the ``bench`` extra).
NEEDS = ("pink", "mink", "pinocchio", "mujoco", "qpsolvers", "daqp")


class Matched:
    """The matched problem at a configuration, for pink, mink and contopt."""

    def __init__(self, seed: int) -> None:
        import mink
        import pink
        import pinocchio as pin

        from contopt.robot import RobotModel

        self.robot = RobotModel.pa10()
        model = self.robot.pin_model
        self.model, self.pin = model, pin
        rng = np.random.default_rng([seed, 7])
        lo, up = model.lowerPositionLimit, model.upperPositionLimit
        self.q0 = rng.uniform(0.5 * lo, 0.5 * up)
        self.phase = rng.uniform(0, 2 * np.pi, self.q0.size)
        self.lo, self.up = lo.copy(), up.copy()
        self.config = pink.Configuration(model, model.createData(), self.q0)
        target = self.config.get_transform_frame_to_world("camera").copy()
        target.translation += np.array([2e-3, -1e-3, 1e-3])
        self.pose = pink.tasks.FrameTask(
            "camera", position_cost=POSE_COST, orientation_cost=POSE_COST
        )
        self.pose.set_target(target)
        self.posture = pink.tasks.PostureTask(cost=POSTURE_COST)
        self.posture.set_target(self.q0.copy())
        self.limits = [pink.limits.ConfigurationLimit(model, config_limit_gain=LIMIT_GAIN)]
        self.pink_solve = pink.solve_ik
        # mink on the MuJoCo model of the same arm
        self.mconfig = mink.Configuration(self.robot.mj_model, self.q0.copy())
        self.mpose = mink.FrameTask(
            "camera", "site", position_cost=POSE_COST, orientation_cost=POSE_COST
        )
        self.mpose.set_target(mink.SE3.from_matrix(target.homogeneous))
        self.mposture = mink.PostureTask(self.robot.mj_model, cost=POSTURE_COST)
        self.mposture.set_target(self.q0.copy())
        self.mlimits = [mink.ConfigurationLimit(self.robot.mj_model, gain=LIMIT_GAIN)]
        self.mink_solve = mink.solve_ik

    def q(self, t: int) -> np.ndarray:
        return self.q0 + 0.01 * np.sin(2 * np.pi * t / 200 + self.phase)

    def pink_adapter_step(self, q: np.ndarray) -> np.ndarray:
        """``contopt.interop.pink.solve_ik`` in pink's call, as a pink user's loop has
        it (the same task objects, the configuration updated, ``solver="daqp"``)."""
        from contopt.interop import pink as cpink

        self.config.update(q)
        dq = cpink.solve_ik(
            self.config,
            [self.pose, self.posture],
            DT,
            solver="daqp",
            limits=self.limits,
            safety_break=False,
        )
        return np.asarray(dq)

    def mink_adapter_step(self, q: np.ndarray) -> np.ndarray:
        """``contopt.interop.mink.solve_ik`` in mink's call, as a mink user's loop."""
        from contopt.interop import mink as cmink

        self.mconfig.update(q)
        dq = cmink.solve_ik(
            self.mconfig, [self.mpose, self.mposture], DT, solver="daqp", limits=self.mlimits
        )
        return np.asarray(dq)

    def pink_step(self, q: np.ndarray) -> np.ndarray:
        self.config.update(q)
        dq = self.pink_solve(
            self.config,
            [self.pose, self.posture],
            DT,
            solver="daqp",
            limits=self.limits,
            safety_break=False,
        )
        return np.asarray(dq)

    def mink_step(self, q: np.ndarray) -> np.ndarray:
        self.mconfig.update(q)
        dq = self.mink_solve(
            self.mconfig, [self.mpose, self.mposture], DT, solver="daqp", limits=self.mlimits
        )
        return np.asarray(dq)

    def update_prepared(self, prepared: Any, q: np.ndarray) -> Any:
        """The same numbers into a prepared stack (its structure checked once)."""
        self.config.update(q)
        e1, J1 = self.pose.compute_error(self.config), self.pose.compute_jacobian(self.config)
        e2 = self.posture.compute_error(self.config)
        prepared.update(0, value=q)
        prepared.update(1, J=J1, ref=-self.pose.gain * e1 / DT)
        prepared.update(2, ref=-self.posture.gain * e2 / DT)
        return prepared

    def contopt_stack(self, q: np.ndarray) -> list[Any]:
        """contopt's stack of the problem at q, from pink's errors and Jacobians."""
        from contopt import Inequality, Task

        self.config.update(q)
        e1, J1 = self.pose.compute_error(self.config), self.pose.compute_jacobian(self.config)
        e2 = self.posture.compute_error(self.config)
        n = q.size
        return [
            Inequality(np.eye(n), q, self.lo, self.up, buffer=0.01, gain=LIMIT_GAIN / DT),
            Task(J1, -self.pose.gain * e1 / DT),
            Task(np.eye(n), -self.posture.gain * e2 / DT),
        ]


def peer_settings(prob: Matched) -> list[str]:
    """What each peer is called with: its keywords and the defaults it falls back on,
    read from its own signature (pink and mink pass no solver keyword to qpsolvers, so
    DAQP runs with its defaults)."""
    import inspect

    from contopt.bench.anchors import daqp_defaults

    out = []
    for name, fn, given in (
        ("pink.solve_ik", prob.pink_solve, {"solver": "daqp", "safety_break": False}),
        ("mink.solve_ik", prob.mink_solve, {"solver": "daqp"}),
    ):
        sig = inspect.signature(fn).parameters
        defaults = {
            k: sig[k].default for k in ("damping", "safety_break") if k in sig and k not in given
        }
        args = ", ".join(f"{k}={v!r}" for k, v in given.items())
        kept = ", ".join(f"{k}={v!r}" for k, v in defaults.items())
        out.append(
            f"{name}(configuration, tasks, dt, {args}, limits=...): {kept} (its defaults); "
            f"no solver keyword, so {daqp_defaults()}"
        )
    return out


def _check() -> None:
    for module in NEEDS:
        if importlib.util.find_spec(module) is None:
            raise MissingDependency("the peers benchmark", module, "bench")


def run_peers(config: BenchConfig, repeat: int | None = None) -> BenchResult:
    """pink, mink and contopt's wqp-daqp on the matched problem."""
    _check()
    import contopt

    steps = repeat or config.stack_steps
    prob = Matched(config.seed)
    wqp = contopt.make_solver("wqp-daqp")
    # agreement on a few steps (untimed)
    dmink = dwqp = dapink = damink = 0.0
    for t in range(0, 50, 5):
        q = prob.q(t)
        ref = prob.pink_step(q)
        scale = 1.0 + float(np.abs(ref).max())
        dmink = max(dmink, float(np.abs(prob.mink_step(q) - ref).max()) / scale)
        dwqp = max(
            dwqp, float(np.abs(wqp.solve_velocity(prob.contopt_stack(q)).dq - ref).max()) / scale
        )
        mref = prob.mink_step(q)
        dapink = max(dapink, float(np.abs(prob.pink_adapter_step(q) - ref).max()) / scale)
        mscale = 1.0 + float(np.abs(mref).max())
        damink = max(damink, float(np.abs(prob.mink_adapter_step(q) - mref).max()) / mscale)
    stacks = [prob.contopt_stack(prob.q(t)) for t in range(config.warmup + steps)]
    prepared = contopt.PreparedStack(prob.contopt_stack(prob.q(0)))
    calls = {
        "pink.solve_ik": lambda t: prob.pink_step(prob.q(t)),
        "mink.solve_ik": lambda t: prob.mink_step(prob.q(t)),
        "contopt.interop.pink.solve_ik (wqp-daqp)": lambda t: prob.pink_adapter_step(prob.q(t)),
        "contopt.interop.mink.solve_ik (wqp-daqp)": lambda t: prob.mink_adapter_step(prob.q(t)),
        "wqp-daqp, stack built from pink's tasks": lambda t: wqp.solve_velocity(
            prob.contopt_stack(prob.q(t))
        ),
        "wqp-daqp, prepared stack updated from pink's tasks": lambda t: wqp.solve_velocity(
            prob.update_prepared(prepared, prob.q(t))
        ),
        "wqp-daqp, solve only": lambda t: wqp.solve_velocity(stacks[t]),
    }
    times: dict[str, list[float]] = {k: [] for k in calls}
    enabled = gc.isenabled()
    gc.disable()  # as the guard of the other benchmarks: no collection inside a call
    try:
        for t in range(config.warmup + steps):
            for name, f in calls.items():  # in turn at each step
                t0 = time.perf_counter()
                f(t)
                if t >= config.warmup:
                    times[name].append(time.perf_counter() - t0)
    finally:
        if enabled:
            gc.enable()
    cells = {k: Cell.of(v) for k, v in times.items()}
    pink_cell = cells["pink.solve_ik"]
    table = Table(["call", "median [us]", "q25 [us]", "q75 [us]", "/ pink.solve_ik"])
    for k, c in cells.items():
        table.rows.append(
            [k, f"{c.median_us:.1f}", f"{c.q25_us:.1f}", f"{c.q75_us:.1f}", fmt_ratio(c, pink_cell)]
        )
    apink, amink, built, prep, only = (cells[k] for k in list(calls)[2:7])
    notes = [
        f"agreement with pink (max abs difference of dq over 10 steps, relative to 1 + "
        f"max |dq|): mink {dmink:.1e}, contopt wqp-daqp {dwqp:.1e}; the adapters with their "
        f"peer: pink {dapink:.1e}, mink {damink:.1e}",
        f"adapters in the peers' own call (same task objects every step, the configuration "
        f"updated, solver='daqp', a kept stack): contopt.interop.pink.solve_ik / "
        f"pink.solve_ik = {fmt_ratio(apink, pink_cell)}; contopt.interop.mink.solve_ik / "
        f"mink.solve_ik = {fmt_ratio(amink, cells['mink.solve_ik'])}",
        f"ratios: wqp-daqp with its stack built / pink.solve_ik = {fmt_ratio(built, pink_cell)}; "
        f"with a prepared stack / pink = {fmt_ratio(prep, pink_cell)}; solve only / pink = "
        f"{fmt_ratio(only, pink_cell)}; mink / pink = "
        f"{fmt_ratio(cells['mink.solve_ik'], pink_cell)}",
    ]
    setup = [
        "PA-10, pose task on the camera frame (costs 1, 1), posture task (cost 1e-2), "
        "ConfigurationLimit gain 0.5, dt = 1 ms, DAQP via qpsolvers, damping 1e-12",
        *peer_settings(prob),
        f"{config.warmup} warm-up then {steps} timed steps, the {len(calls)} calls in turn at each "
        f"step; q = q0 + 0.01 sin(2 pi t / 200 + phase); seed {config.seed}",
    ]
    return BenchResult(
        name="peers",
        title="Peers: pink and mink against contopt's weighted QP on a matched IK problem",
        setup=setup,
        tables=[("### median time per step [us]", table)],
        notes=notes,
        records=[
            {"benchmark": "peers", "call": k, "median_us": c.median_us, "repeats": c.repeats}
            for k, c in cells.items()
        ],
    )
