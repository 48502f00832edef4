"""VelocityLimit: every law honours it (QPs as constraints, projection laws by
saturating their levels in priority order)."""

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


def _contribution(law, stack: list, i: int) -> np.ndarray:
    """The law's command with every reference but level ``i``'s set to 0."""
    alone = [t if j == i else Task(t.J, np.zeros(t.J.shape[0])) for j, t in enumerate(stack)]
    return law.solve_velocity(alone).dq


@pytest.mark.parametrize("name", ["continuous", "pinv"])
def test_projection_laws_saturate_in_priority_order(name):
    """dq = s_0 c_0 + s_1 c_1 with c_i the command of level i's reference alone; s_0 is
    the largest share of the top task's motion within the bounds, s_1 the largest of the
    posture's given it: the top task is realised whole whenever it fits alone (a uniform
    scaling of the whole command realised a fraction of it, the known-bad law below)."""
    law = _law(name)
    rng = np.random.default_rng(12)
    whole = uniform_short = 0
    for _ in range(40):
        stack, vmax = _problem(rng)
        free = law.solve_velocity(stack).dq
        sol = law.solve_velocity([VelocityLimit.joints(vmax), *stack])
        c0, c1 = _contribution(law, stack, 0), _contribution(law, stack, 1)
        np.testing.assert_allclose(c0 + c1, free, rtol=1e-9, atol=1e-12)  # linear in refs
        s0 = min(1.0, float((vmax / np.abs(c0)).min()))
        base = s0 * c0
        with np.errstate(divide="ignore"):
            room = np.where(c1 > 0, (vmax - base) / c1, np.where(c1 < 0, (-vmax - base) / c1, 1))
        s1 = max(0.0, min(1.0, float(room.min())))
        scales = sol.info["velocity_scales"]
        if (np.abs(free) <= vmax).all():
            assert scales == [1.0, 1.0, 1.0]
            continue
        assert scales[0] == 1.0  # the limit's own level: no motion of its own
        assert scales[1] == pytest.approx(s0, rel=1e-9, abs=1e-12)
        assert scales[2] == pytest.approx(s1, rel=1e-9, abs=1e-12)
        assert sol.info["velocity_scale"] == scales[1]
        np.testing.assert_allclose(sol.dq, s0 * c0 + s1 * c1, rtol=1e-9, atol=1e-12)
        assert np.all(np.abs(sol.dq) <= vmax * (1 + 1e-12))
        J, ref = stack[0].J, stack[0].ref
        if s0 == 1.0:  # the top task fits: realised whole, the posture gave way
            whole += 1
            np.testing.assert_allclose(J @ sol.dq, ref, rtol=1e-9, atol=1e-9)
            uniform = min(1.0, float((vmax / np.abs(free)).min())) * free
            uniform_short += not np.allclose(J @ uniform, ref, rtol=1e-6, atol=1e-6)
    assert whole >= 5 and uniform_short == whole  # the uniform scaling fails every one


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


def test_the_saturated_continuous_law_stays_continuous():
    """Along a path through the limit's edge the command is continuous: halving the
    path's step halves the largest change of the command (a jump would stay). The
    priority saturation is continuous but steeper than one uniform factor: a level's
    share grows as the room on its tightest row over that row's rate."""
    law = _law("continuous")
    rng = np.random.default_rng(15)
    stack, _ = _problem(rng)
    free = law.solve_velocity(stack).dq
    vmax = np.abs(free).max()

    def largest_change(points: int) -> float:
        prev, jumps = None, []
        for c in np.linspace(0.5, 2.0, points):  # the limit goes from binding to free
            dq = law.solve_velocity([VelocityLimit.joints(np.full(N, c * vmax)), *stack]).dq
            if prev is not None:
                jumps.append(float(np.abs(dq - prev).max()))
            prev = dq
        return max(jumps)

    # steps of 1e-3 and 5e-4 of the range: finer than the steepest ramp here (a share
    # growing from 0 to 0.2 over 4e-3 of it, where the uniform scaling moved 23x slower)
    coarse, fine = largest_change(1501), largest_change(3001)
    assert fine <= 0.55 * coarse, (coarse, fine)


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


@pytest.mark.parametrize("name", ["hqp-daqp", "hqp-quadprog"])
def test_a_cascade_holds_a_limit_sharing_the_top_level_with_a_task(name):
    """In the cascade a level's inequalities are soft against its own tasks: a limit
    beside a task on the top level was exceeded up to 31x. It is solved as a level of
    its own above them, and the answer keeps the caller's levels (info, activations)."""
    law = _law(name)
    rng = np.random.default_rng(16)
    vmax = np.full(N, 0.2)
    for k in range(30):
        J, ref = rng.standard_normal((3, N)), 5.0 * rng.standard_normal(3)
        joint_limits = contopt.Inequality(
            np.eye(N), rng.uniform(-0.5, 0.5, N), -1.0, 1.0, buffer=0.2
        )
        limit, task = VelocityLimit.joints(vmax), Task(J, ref)
        others = [task] if k % 2 else [joint_limits, task]
        posture = Task(np.eye(N), rng.standard_normal(N))
        sol = law.solve_velocity([[*others[:-1], limit, task], posture])
        assert np.all(np.abs(sol.dq) <= vmax + 1e-6), np.abs(sol.dq).max()
        assert len(sol.activations) == 2 and len(sol.info["residuals"]) == 2
        assert sol.activations[0] is not None
        assert sol.activations[0].shape == (N if k % 2 else 2 * N,)
        # the answer of the limit alone on a level above, which is what is solved
        split = law.solve_velocity([limit, others, posture])
        np.testing.assert_allclose(sol.dq, split.dq, atol=1e-9)


def test_a_split_stack_names_the_callers_levels():
    law = _law("hqp-daqp")
    top = [VelocityLimit.joints(np.ones(N)), Task(np.ones((1, 3)), [0.0])]
    bad = [top, Task(np.eye(N), np.zeros(N))]
    with pytest.raises(InputError, match=r"tasks\[0\]"):
        law.solve_velocity(bad)
