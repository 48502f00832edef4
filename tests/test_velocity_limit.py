"""VelocityLimit: every law honours it (QPs as constraints, projection laws by scaling)."""

import numpy as np
import pytest

import contopt
from contopt import InputError, PreparedStack, Task, VelocityLimit

N = 7
LAWS = ["continuous", "pinv", "hqp-daqp", "hqp-quadprog", "hqp-proxqp", "wqp-daqp", "wqp-quadprog"]


def _law(name: str) -> contopt.interface.StackSolver:
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} is not installed")
    return contopt.make_solver(name)


def _problem(rng: np.random.Generator) -> tuple[list, np.ndarray]:
    J = rng.standard_normal((3, N))
    ref = rng.uniform(1.0, 6.0) * rng.standard_normal(3)
    posture = Task(np.eye(N), 0.5 * rng.standard_normal(N), name="posture")
    return [Task(J, ref, name="task"), posture], rng.uniform(0.2, 2.0, N)


@pytest.mark.parametrize("name", LAWS)
def test_every_law_keeps_its_command_within_the_limit(name):
    law = _law(name)
    rng = np.random.default_rng(11)
    bound = 0
    for _ in range(40):
        stack, vmax = _problem(rng)
        free = law.solve_velocity(stack).dq
        sol = law.solve_velocity([VelocityLimit.joints(vmax), *stack])
        tol = 1e-9 if name in ("continuous", "pinv") else 1e-6  # the QP backends' accuracy
        assert np.all(np.abs(sol.dq) <= vmax + tol), name
        bound += bool((np.abs(free) > vmax).any())
        if not (np.abs(free) > vmax).any():  # not binding: the same answer
            assert np.allclose(sol.dq, free, atol=1e-6), name
    assert bound > 20  # the limit binds in most draws


@pytest.mark.parametrize("name", ["continuous", "pinv"])
def test_projection_laws_scale_their_command_keeping_its_direction(name):
    law = _law(name)
    rng = np.random.default_rng(12)
    for _ in range(40):
        stack, vmax = _problem(rng)
        free = law.solve_velocity(stack).dq
        sol = law.solve_velocity([VelocityLimit.joints(vmax), *stack])
        s = sol.info["velocity_scale"]
        expected = min(1.0, float((vmax / np.abs(free)).min()))
        assert s == pytest.approx(expected, rel=1e-12)
        np.testing.assert_allclose(sol.dq, s * free, rtol=1e-12, atol=1e-15)
        if s < 1.0:  # the tightest joint sits at its bound
            assert np.isclose(np.abs(sol.dq / vmax).max(), 1.0, rtol=1e-12)


def test_a_general_velocity_limit_and_a_shared_top_level():
    rng = np.random.default_rng(13)
    stack, _ = _problem(rng)
    C = rng.standard_normal((2, N))
    lim = VelocityLimit(C, [-0.1, -np.inf], [0.2, 0.3])
    joint_limits = contopt.Inequality(np.eye(N), np.zeros(N), -1.0, 1.0, buffer=0.2)
    for name in ["continuous", "hqp-daqp", "wqp-daqp"]:
        law = _law(name)
        for top in ([lim], [joint_limits, lim]):
            r = C @ law.solve_velocity([top, *stack]).dq
            assert -0.1 - 1e-8 <= r[0] <= 0.2 + 1e-8 and r[1] <= 0.3 + 1e-8, name


@pytest.mark.parametrize("name", ["continuous", "pinv", "wqp-daqp"])
def test_the_prepared_stack_gives_the_same_limited_answer(name):
    law = _law(name)
    rng = np.random.default_rng(14)
    stack, vmax = _problem(rng)
    entries = [VelocityLimit.joints(vmax), *stack]
    prepared = PreparedStack(entries)
    for _ in range(5):
        J = rng.standard_normal((3, N))
        entries[1].J = J
        prepared.update(1, J=J)
        a = law.solve_velocity(entries).dq
        b = law.solve_velocity(prepared).dq
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12)
        assert np.all(np.abs(b) <= vmax * (1 + 1e-9))


def test_the_scaled_continuous_law_stays_continuous():
    """Along a path through the limit's edge the command moves by O(step): the scaling
    factor is continuous in dq (a per-joint clip would be too, but bends the direction,
    caught above)."""
    law = _law("continuous")
    rng = np.random.default_rng(15)
    stack, _ = _problem(rng)
    free = law.solve_velocity(stack).dq
    vmax = np.abs(free).max()
    prev, jumps = None, []
    for c in np.linspace(0.5, 2.0, 301):  # the limit goes from binding to free
        dq = law.solve_velocity([VelocityLimit.joints(np.full(N, c * vmax)), *stack]).dq
        if prev is not None:
            jumps.append(float(np.abs(dq - prev).max()))
        prev = dq
    assert max(jumps) <= 2.0 * (1.5 / 300) * vmax


def test_bad_velocity_limits_are_refused():
    J = np.eye(2)
    with pytest.raises(InputError, match="lower < 0 < upper"):
        VelocityLimit(J, [0.0, -1.0], 1.0)
    with pytest.raises(InputError, match="lower < 0 < upper"):
        VelocityLimit(J, -1.0, [1.0, -0.5])
    with pytest.raises(InputError, match="finite bound on one side"):
        VelocityLimit(J, [-np.inf, -1.0], [np.inf, 1.0])
    with pytest.raises(InputError, match="lower"):
        VelocityLimit(J, [np.nan, -1.0], 1.0)
    with pytest.raises(InputError, match="vmax"):
        VelocityLimit.joints([1.0, 0.0])
    task = Task(np.ones((1, 2)), [1.0])
    lim = VelocityLimit.joints([1.0, 1.0])
    law = contopt.make_solver("continuous")
    with pytest.raises(InputError, match=r"tasks\[1\].*top level"):
        law.solve_velocity([task, lim])
    with pytest.raises(InputError, match="torque level"):
        law.solve_torque([lim, task], np.eye(2))
    with pytest.raises(InputError, match="torque level"):
        law.solve_torque(PreparedStack([lim, task]), np.eye(2))
