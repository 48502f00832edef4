"""The same input, the same answer: a solver reused in a loop answers as a fresh one.

A control loop builds its solver once and calls it every step (the README's use). On a
redundant arm whose only task is a frame target, the weighted QP's Hessian
``J^T J + 1e-12 I`` has eigenvalues of 1e-12 in the self-motion directions: a backend
warm-started from the previous step's point stops within its tolerance of the optimum
*from there* and keeps a self-motion after the target is met (``wqp-proxqp`` kept
7e-3 rad/s, ``wqp-daqp`` 5.5e-3 and q drifted 1.7e-2 rad in 3 s, where a fresh solver
gives 1e-14). Every law and backend here runs that loop on the Panda of
example-robot-data (7 joints, a 6-D pose task) and must (1) answer as a fresh solver at
every checked step and (2) come to rest once the target is met.
"""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task

pin = pytest.importorskip("pinocchio")


def _panda() -> tuple[object, object, int]:
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data (extra 'robots') not installed")
    path = next((f for f in files if str(f).endswith("panda_description/urdf/panda.urdf")), None)
    if path is None:
        pytest.skip("the Panda is not in the installed example-robot-data")
    model = pin.buildModelFromUrdf(str(path.locate()))
    fingers = [model.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model = pin.buildReducedModel(model, fingers, pin.neutral(model))
    return model, model.createData(), model.getFrameId("panda_link8")


def _pose_task(model, data, fid: int, q: np.ndarray, target, gain: float) -> Task:
    """The body-frame pose error ``log6(T^-1 T*)`` and its exact Jacobian."""
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    delta = data.oMf[fid].actInv(target)
    J = pin.Jlog6(delta) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
    return Task(J, gain * pin.log6(delta).vector)


def _solvers() -> list[str]:
    # hqp-highs: HiGHS reports 'not found' on the final least-norm level of this loop
    # (its own status; a fresh solver fails the same way), see PITFALLS.md
    return [s for s in contopt.available_solvers() if s != "hqp-highs"]


@pytest.fixture(scope="module")
def panda():
    return _panda()


@pytest.mark.parametrize("name", _solvers())
def test_loop_at_rest_once_the_target_is_met(panda, name: str) -> None:
    model, data, fid = panda
    q = np.array([0.3, -0.4, 0.2, -2.0, 0.1, 1.7, 0.6])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    target = data.oMf[fid].copy()
    target.translation += np.array([0.05, -0.03, 0.04])
    solver = contopt.make_solver(name)
    dt, steps, checks = 0.01, 260, 0
    for k in range(steps):
        stack = [_pose_task(model, data, fid, q, target, gain=20.0)]
        dq = solver.solve_velocity(stack).dq
        if k % 20 == 0 or k >= steps - 3:
            fresh = contopt.make_solver(name).solve_velocity(stack).dq
            assert np.linalg.norm(dq - fresh) <= 1e-9 * max(1.0, np.linalg.norm(fresh)), (
                f"{name}: reused answer differs from a fresh solver's at step {k}"
            )
            checks += 1
        if k == 200:
            q_met = q.copy()
        q = pin.integrate(model, q, dq * dt)
    assert checks > 10
    # the error has decayed as exp(-20 t): 1e-17 of the start at step 200
    assert np.linalg.norm(dq) < 1e-9, f"{name}: |dq| {np.linalg.norm(dq):.3g} at rest"
    assert np.linalg.norm(q - q_met) < 1e-9, f"{name}: q drifted by {np.linalg.norm(q - q_met)}"


def _random_stacks(model, data, fid: int, count: int) -> list[list]:
    """Pose task alone, under joint bounds with a posture, or with a weak posture in
    its level; a third of the targets met exactly (the exact answer then 0)."""
    rng = np.random.default_rng(2026)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    n = model.nv
    stacks = []
    for i in range(count):
        q = lo + (hi - lo) * (0.15 + 0.7 * rng.random(n))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        target = data.oMf[fid].copy()
        if i % 3:
            target = target * pin.exp6(pin.Motion(0.05 * rng.standard_normal(6)))
        task = _pose_task(model, data, fid, q, target, gain=1.0)
        posture = Task(np.eye(n), 0.1 * (0.5 * (lo + hi) - q))
        kind = i % 3
        if kind == 0:
            stacks.append([task])
        elif kind == 1:
            box = Inequality(np.eye(n), q, lo, hi, buffer=0.1 * (hi - lo), gain=10.0)
            stacks.append([box, task, posture])
        else:
            stacks.append([[task, Task(1e-3 * np.eye(n), np.zeros(n))]])
    return stacks


@pytest.mark.parametrize("name", _solvers())
def test_reused_solver_answers_as_a_fresh_one_over_a_sequence(panda, name: str) -> None:
    """One solver through 45 different stacks (structures changing) against a fresh
    solver per stack."""
    stacks = _random_stacks(*panda, count=45)
    solver = contopt.make_solver(name)
    for i, stack in enumerate(stacks):
        dq = solver.solve_velocity(stack).dq
        fresh = contopt.make_solver(name).solve_velocity(stack).dq
        err = np.linalg.norm(dq - fresh) / max(1.0, np.linalg.norm(fresh))
        assert err <= 1e-9, f"{name}: stack {i}: reused differs from fresh by {err:.3g}"


@pytest.mark.parametrize("name", ["wqp-quadprog", "wqp-daqp"])
def test_direct_backends_give_the_exact_weighted_least_squares(panda, name: str) -> None:
    """A pose task with a posture one level below (``level_ratio`` 1e-4, damping 1e-12,
    no inequality): the weighted QP's minimiser is the least squares of
    ``[J; 1e-2 I; 1e-6 I] x = [r; 1e-2 p; 0]`` (cond(H) about 1e5 here). The direct
    backends meet it to round-off; a regularisation of 1e-12 max(H_ii) added to a
    positive definite H (quadprog's before) moved it by 1e-12 / lambda_min = 1e-8."""
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    model, data, fid = panda
    rng = np.random.default_rng(4)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    n = model.nv
    solver = contopt.make_solver(name)
    worst = 0.0
    for _ in range(40):
        q = lo + (hi - lo) * (0.15 + 0.7 * rng.random(n))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        target = data.oMf[fid] * pin.exp6(pin.Motion(0.05 * rng.standard_normal(6)))
        task = _pose_task(model, data, fid, q, target, gain=1.0)
        p = 0.1 * (0.5 * (lo + hi) - q)
        F = np.vstack([task.J, 1e-2 * np.eye(n), 1e-6 * np.eye(n)])
        f = np.concatenate([task.ref, 1e-2 * p, np.zeros(n)])
        exact = np.linalg.lstsq(F, f, rcond=None)[0]
        dq = solver.solve_velocity([task, Task(np.eye(n), p)]).dq
        worst = max(worst, np.linalg.norm(dq - exact) / max(1.0, np.linalg.norm(exact)))
    assert worst < 1e-10, f"{name}: {worst:.3g} from the exact weighted least squares"


def _pink_stacks(panda, count: int):
    """pink's limits, a frame task and a posture on the Panda, as a pink user writes
    them (targets up to 0.3 rad / 0.3 m away, some joints at a limit)."""
    pink = pytest.importorskip("pink")
    from pink.tasks import FrameTask, PostureTask

    model, _, fid = panda
    frame = model.frames[fid].name
    rng = np.random.default_rng(7)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for i in range(count):
        q = lo + (hi - lo) * (0.15 + 0.7 * rng.random(model.nq))
        if i % 3 == 0:
            k = rng.integers(model.nq)
            q[k] = hi[k] if rng.random() < 0.5 else lo[k]
        conf = pink.Configuration(model, model.createData(), q)
        task = FrameTask(frame, position_cost=1.0, orientation_cost=1.0)
        T = conf.get_transform_frame_to_world(frame)
        task.set_target(T * pin.exp6(pin.Motion(0.3 * rng.standard_normal(6))))
        posture = PostureTask(cost=1e-3)
        posture.set_target(pin.neutral(model) + 0.2 * rng.standard_normal(model.nq))
        yield conf, [[task], [posture]], [0.005, 0.01, 0.05][i % 3]


@pytest.mark.parametrize("name", ["hqp-quadprog", "hqp-daqp", "hqp-piqp", "hqp-proxqp"])
def test_strict_priorities_of_pink_tasks_are_solved(panda, name: str) -> None:
    """v = 0 satisfies pink's limits: every stack is feasible, and every backend must
    solve it (quadprog refused 31 of 300 such stacks, "matrix P is not positive
    definite", while its Hessian was regularised only when LAPACK's Cholesky failed)."""
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    from contopt.interop import pink as cpink

    solver = contopt.make_solver(name)
    for conf, levels, dt in _pink_stacks(panda, 45):
        v = cpink.solve_ik(conf, levels, dt, solver)
        assert np.isfinite(v).all()
