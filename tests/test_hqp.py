"""Hierarchical (``hqp-*``) and weighted (``wqp-*``) QP baselines, for every backend here."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.exceptions import (
    ContoptError,
    InfeasibleProblem,
    InputError,
    SolverError,
    SolverNotAvailable,
)
from contopt.solvers.backends import AGREEMENT
from contopt.stack import StackEntry

N = 7
HQP = [s for s in contopt.available_solvers() if s.startswith("hqp-")]
WQP = [s for s in contopt.available_solvers() if s.startswith("wqp-")]
QP = HQP + WQP

#: Agreement expected with the exact answer, per backend (built from the backends' declarations).
TOL = AGREEMENT


#: Backends allowed to raise SolverError on some random stacks (never to answer wrongly):
#: HiGHS 1.16's QP solver cycles on some small degenerate QPs.
MAY_FAIL = {"highs"}


def qdd(sol: contopt.Solution) -> np.ndarray:
    assert sol.qdd is not None
    return sol.qdd


def checked(name: str) -> contopt.solvers.StackSolver:
    """The solver with contopt's optional KKT check on (hqp-*; the wqp-* answers are
    only determined to their backend's tolerance in the directions of tiny weights)."""
    return contopt.make_solver(name, check_kkt=name.startswith("hqp-"))


def tol(name: str) -> float:
    return TOL[name.split("-", 1)[1]]


def _rank_deficient(rng: np.random.Generator, m: int, r: int) -> np.ndarray:
    return rng.standard_normal((m, r)) @ rng.standard_normal((r, N))


def equality_stack(seed: int, posture: bool = True) -> list[StackEntry]:
    """3-4 random levels (one rank deficient), optionally a full posture level last."""
    rng = np.random.default_rng(seed)
    tasks: list[StackEntry] = [
        Task(rng.standard_normal((2, N)), rng.standard_normal(2)),
        Task(_rank_deficient(rng, 3, 1), rng.standard_normal(3)),  # rank 1, inconsistent
        Task(rng.standard_normal((2, N)), rng.standard_normal(2)),
    ]
    if seed % 2:
        act = np.array([1.0, 0.4, 0.0])
        tasks.insert(2, Task(rng.standard_normal((3, N)), rng.standard_normal(3), act))
    if posture:
        tasks.append(Task(np.eye(N), rng.standard_normal(N)))
    return tasks


def spd(seed: int) -> np.ndarray:
    rng = np.random.default_rng(100 + seed)
    M = rng.standard_normal((N, N))
    return M @ M.T + N * np.eye(N)


def joint_limits(q: np.ndarray, gain: float = 10.0) -> Inequality:
    return Inequality(np.eye(N), q, -np.ones(N), np.ones(N), buffer=0.1, gain=gain)


# (a) ------------------------------------------------------------------ equality stacks
@pytest.mark.parametrize("name", HQP)
@pytest.mark.parametrize("posture", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_equality_stack_matches_pinv(name: str, seed: int, posture: bool) -> None:
    tasks = equality_stack(seed, posture)
    ref = contopt.solve_velocity(tasks, "pinv").command
    sol = contopt.solve_velocity(tasks, name)
    np.testing.assert_allclose(sol.command, ref, atol=tol(name) * (1 + np.abs(ref).max()))
    assert sol.activations == [None] * len(tasks)


@pytest.mark.parametrize("name", HQP)
@pytest.mark.parametrize("posture", [True, False])
@pytest.mark.parametrize("seed", range(2))
def test_equality_stack_torque_matches_pinv(name: str, seed: int, posture: bool) -> None:
    tasks = equality_stack(seed, posture)
    A, b = spd(seed), np.random.default_rng(seed).standard_normal(N)
    ref = contopt.solve_torque(tasks, A, solver="pinv", bias=b)
    sol = contopt.solve_torque(tasks, A, solver=name, bias=b)
    scale = 1 + np.abs(qdd(ref)).max()
    np.testing.assert_allclose(qdd(sol), qdd(ref), atol=tol(name) * scale)
    np.testing.assert_allclose(
        sol.command, A @ qdd(sol) + b, atol=1e-9 * (1 + np.abs(sol.command).max())
    )
    np.testing.assert_allclose(sol.command, ref.command, atol=tol(name) * scale * np.abs(A).max())


def test_backends_agree_with_each_other() -> None:
    tasks = equality_stack(1, posture=False)
    answers = {name: contopt.solve_velocity(tasks, name).command for name in HQP}
    first = answers[HQP[0]]
    for name, dq in answers.items():
        np.testing.assert_allclose(dq, first, atol=2 * max(tol(name), tol(HQP[0])))


def mixed_stack(seed: int) -> list[Any]:
    """Random levels of tasks, inequalities (some one-sided) and both, full posture last."""
    rng = np.random.default_rng(seed)
    out: list[Any] = []
    for kind in rng.choice(["task", "ineq", "mixed"], size=3):
        m = int(rng.integers(1, 4))
        task = Task(rng.standard_normal((m, N)), rng.standard_normal(m))
        lo = np.where(rng.random(m) < 0.3, -np.inf, -1.0)
        ineq = Inequality(
            rng.standard_normal((m, N)), rng.uniform(-1, 1, m), lo, 1.0, buffer=0.1, gain=10.0
        )
        out.append({"task": task, "ineq": ineq, "mixed": [task, ineq]}[kind])
    if seed % 2:
        out.append(Task(np.eye(N), rng.standard_normal(N)))
    return out


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("seed", range(4))
def test_backends_agree_on_mixed_stacks(seed: int, level: str) -> None:
    """After the least-norm level the lexicographic optimum is unique: all backends agree."""
    tasks = mixed_stack(seed)
    A = spd(seed)
    answers = {}
    for name in HQP:
        try:
            if level == "velocity":
                answers[name] = contopt.solve_velocity(tasks, checked(name)).command
            else:
                answers[name] = qdd(contopt.solve_torque(tasks, A, solver=checked(name)))
        except SolverError:
            if name.split("-", 1)[1] not in MAY_FAIL:
                raise
    ref = answers.get("hqp-quadprog", next(iter(answers.values())))
    for name, x in answers.items():
        np.testing.assert_allclose(x, ref, atol=10 * tol(name) * (1 + np.abs(ref).max()))


# (b) ------------------------------------------------------------------ inequalities
def _in_bounds(sol: contopt.Solution, ineq: Inequality, name: str) -> None:
    Jdq = ineq.J @ sol.command
    lo, up = ineq.gain * (ineq.lower - ineq.value), ineq.gain * (ineq.upper - ineq.value)
    slack = tol(name) * (1 + np.abs(Jdq).max())
    assert (Jdq >= lo - slack).all() and (Jdq <= up + slack).all()


@pytest.mark.parametrize("name", QP)
def test_inequality_on_top_holds(name: str) -> None:
    q = np.array([0.95, -0.97, 0.5, 0.0, -0.3, 0.99, -1.0])  # near / at the limits
    limits = joint_limits(q)
    target = Task(np.eye(N), 5.0 * np.sign(q + 1e-3))  # pushes every joint outwards
    sol = contopt.solve_velocity([limits, target], checked(name))  # type: ignore[list-item]
    _in_bounds(sol, limits, name)
    act = sol.activations[0]
    assert act is not None and act.shape == (N,)
    # joints 0, 1, 5, 6 are driven into their damper bound
    assert act[[0, 1, 5, 6]].tolist() == [1.0] * 4


@pytest.mark.parametrize("name", QP)
def test_inequality_in_the_middle_holds(name: str) -> None:
    rng = np.random.default_rng(4)
    J1 = rng.standard_normal((2, N))
    Jc = rng.standard_normal((3, N))
    middle = Inequality(
        Jc, np.zeros(3), -0.05 * np.ones(3), 0.05 * np.ones(3), buffer=0.01, gain=5.0
    )
    stack: list[StackEntry] = [
        Task(J1, np.array([0.3, -0.2])),
        middle,
        Task(np.eye(N), 3 * rng.standard_normal(N)),
    ]
    sol = contopt.solve_velocity(stack, checked(name))
    _in_bounds(sol, middle, name)
    if name.startswith("hqp-"):  # strict priority: the top task is met exactly
        np.testing.assert_allclose(J1 @ sol.command, [0.3, -0.2], atol=tol(name) * 10)


@pytest.mark.parametrize("name", HQP)
def test_top_level_wins_whatever_lower_levels_ask(name: str) -> None:
    rng = np.random.default_rng(5)
    J1 = rng.standard_normal((3, N))
    for gain in (1.0, 1e3):
        stack: list[StackEntry] = [
            Task(J1, np.ones(3)),
            Task(np.eye(N), gain * rng.standard_normal(N)),
        ]
        sol = contopt.solve_velocity(stack, checked(name))
        np.testing.assert_allclose(J1 @ sol.command, np.ones(3), atol=tol(name) * 10 * (1 + gain))


@pytest.mark.parametrize("name", HQP)
def test_torque_inequality_holds(name: str) -> None:
    q = np.array([0.95, -0.97, 0.5, 0.0, -0.3, 0.99, -1.0])
    limits = Inequality(
        np.eye(N), q, -np.ones(N), np.ones(N), buffer=0.1, gain=10.0, velocity=np.zeros(N)
    )
    A = spd(3)
    sol = contopt.solve_torque([limits, Task(np.eye(N), 50.0 * np.sign(q + 1e-3))], A, solver=name)
    lo = 100.0 * (limits.lower - q)
    up = 100.0 * (limits.upper - q)
    slack = tol(name) * (1 + np.abs(qdd(sol)).max())
    assert (qdd(sol) >= lo - slack).all() and (qdd(sol) <= up + slack).all()


# (c) ------------------------------------------------------------------ infeasibility
@pytest.mark.parametrize("name", WQP)
def test_contradictory_hard_rows_raise_infeasible(name: str) -> None:
    e0 = np.eye(N)[:1]
    up = Inequality(e0, [0.0], [1.0], [2.0], buffer=0.1)  # dq_0 in [10, 20]
    down = Inequality(e0, [0.0], [-2.0], [-1.0], buffer=0.1)  # dq_0 in [-20, -10]
    stack: list[StackEntry] = [Task(np.eye(N), np.zeros(N)), up, down]
    with pytest.raises(InfeasibleProblem) as info:
        contopt.solve_velocity(stack, name)
    assert info.value.level == 2
    assert info.value.problem is not None


@pytest.mark.parametrize("name", HQP)
def test_conflicting_lower_inequality_is_soft(name: str) -> None:
    e0 = np.eye(N)[:1]
    stack: list[StackEntry] = [Task(e0, [1.0]), Inequality(e0, [0.0], [-2.0], [-1.0], buffer=0.1)]
    sol = contopt.solve_velocity(stack, name)
    assert sol.command[0] == pytest.approx(1.0, abs=tol(name) * 10)
    assert sol.info["violations"][1] == pytest.approx(11.0, abs=tol(name) * 100)
    assert sol.info["residuals"][0] == pytest.approx(0.0, abs=tol(name) * 10)
    assert sol.activations[1] is not None and sol.activations[1][0] == 1.0


# (d) ------------------------------------------------------------------ repeated calls
@pytest.mark.parametrize("name", QP)
def test_same_answer_on_second_call(name: str) -> None:
    q = np.array([0.95, -0.5, 0.2, 0.0, -0.3, 0.99, -1.0])
    rng = np.random.default_rng(6)
    stack: list[StackEntry] = [
        joint_limits(q),
        Task(rng.standard_normal((3, N)), rng.standard_normal(3)),
        Task(np.eye(N), rng.standard_normal(N)),
    ]
    solver = contopt.make_solver(name)
    first = contopt.solve_velocity(stack, solver).command
    other = contopt.solve_velocity(equality_stack(0), solver).command  # another stack in between
    second = contopt.solve_velocity(stack, solver).command
    assert np.isfinite(other).all()
    np.testing.assert_allclose(second, first, atol=tol(name) * (1 + np.abs(first).max()))


# (e) ------------------------------------------------------------------ registry
def test_unknown_solver_is_not_available() -> None:
    with pytest.raises(SolverNotAvailable):
        contopt.make_solver("hqp-doesnotexist")


def test_every_backend_is_registered_or_explained() -> None:
    from contopt.solvers import backends

    for spec in backends.specs():
        for family in spec.families:
            name = f"{family}-{spec.name}"
            if spec.installed():
                assert contopt.make_solver(name).family == family
            else:
                with pytest.raises(SolverNotAvailable, match="pip install"):
                    contopt.make_solver(name)


def _registry_without(monkeypatch: pytest.MonkeyPatch, modules: set[str]) -> tuple[list, dict]:
    """Register the built-in solvers again as if ``modules`` were not installed."""
    import importlib.util

    from contopt import solvers
    from contopt.solvers import registry

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name in modules else real(name, *a)
    )
    monkeypatch.setattr(registry, "_FACTORIES", {})
    monkeypatch.setattr(registry, "_MISSING", {})
    solvers.register_builtin()
    return registry.available_solvers(), registry.missing_solvers()


def test_missing_backend_names_its_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    registered, missing = _registry_without(monkeypatch, {"daqp", "highspy"})
    assert "hqp-daqp" not in registered and "wqp-highs" not in registered
    assert missing["hqp-daqp"] == "pip install daqp (or contopt[fast])"
    assert missing["wqp-highs"] == "pip install highspy (or contopt[extra])"
    from contopt.solvers import registry

    monkeypatch.setitem(registry._MISSING, "hqp-notinstalled", missing["hqp-daqp"])
    with pytest.raises(SolverNotAvailable, match=r"contopt\[fast\]"):
        contopt.make_solver("hqp-notinstalled")


def test_missing_qpsolvers_names_the_extra_for_every_name(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without qpsolvers the backends it reaches (quadprog, ...) are missing by their real
    names, each naming what installs it; the native backends do not need it."""
    registered, missing = _registry_without(monkeypatch, {"qpsolvers"})
    assert "hqp-daqp" in registered and "hqp-proxqp" in registered
    assert missing["hqp-quadprog"] == "pip install qpsolvers (or contopt[fast])"
    assert missing["wqp-scs"] == "pip install qpsolvers (or contopt[extra])"
    with pytest.raises(SolverNotAvailable, match=r"qpsolvers \(or contopt\[fast\]\)"):
        contopt.make_solver("hqp-quadprog")
    assert "hqp-*" not in missing


def test_a_non_string_solver_name_is_an_input_error() -> None:
    for bad in (3, None, ["pinv"]):
        with pytest.raises(InputError, match="solver"):
            contopt.make_solver(bad)  # type: ignore[arg-type]


def test_info_reports_residuals_and_iterations() -> None:
    sol = contopt.solve_velocity(equality_stack(0, posture=False), HQP[0])
    for key in ("residuals", "task_residuals", "violations", "optimum", "iterations"):
        assert len(sol.info[key]) == 3
    assert sol.info["qp_solves"] >= 3


@pytest.mark.parametrize("name", HQP)
@pytest.mark.parametrize("scale", [1e-5, 1e3])
def test_answers_do_not_depend_on_the_units_of_the_tasks(name: str, scale: float) -> None:
    """Tasks in other units (a Jacobian and target of 1e-5): the same least-squares cascade.

    Without the per-level normalisation every backend returned the starting point 0 for
    the 1e-5 stack, and contopt's absolute checks let it through."""
    rng = np.random.default_rng(3)
    stack = [
        Task(scale * rng.standard_normal((3, N)), scale * rng.standard_normal(3)),
        Task(scale * rng.standard_normal((N, N)), scale * rng.standard_normal(N)),
    ]
    ref = contopt.make_solver("pinv").solve_velocity(stack).dq
    sol = contopt.make_solver(name).solve_velocity(stack)
    assert np.abs(sol.dq - ref).max() <= 100 * tol(name) * np.abs(ref).max()
    # the reported residuals are in the tasks' units
    assert sol.info["residuals"][0] == pytest.approx(0.0, abs=1e-6 * scale)


@pytest.mark.parametrize("name", HQP)
def test_an_unknown_backend_setting_is_refused(name: str) -> None:
    """A misspelt setting is an error, when the solver is built or at its first solve,
    never silently ignored (qpsolvers passes QPALM's unknown settings on without a word)."""
    with pytest.raises(ContoptError, match="no_such_setting"):
        contopt.make_solver(name, no_such_setting=1.0).solve_velocity(mixed_stack(0))


@pytest.mark.parametrize("name", HQP)
@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_damped_cascade_equals_the_damped_pseudo_inverse(name: str, level: str) -> None:
    """The same ``damping`` for every law: on task stacks the cascade with damping
    lam equals the damped pseudo-inverse hierarchy (damped increments, exact projectors),
    at both levels (torque: the damping in the mass-normalised coordinates)."""
    from contopt import InverseOptions

    rng = np.random.default_rng(5)
    B = rng.standard_normal((N, N))
    A = B @ B.T + N * np.eye(N)
    for seed in range(4):
        tasks = equality_stack(seed)
        for lam in (0.05, 0.5):
            ref = contopt.make_solver("pinv", options=InverseOptions(damping=lam))
            hqp = contopt.make_solver(name, damping=lam)
            if level == "velocity":
                a, b = ref.solve_velocity(tasks).dq, hqp.solve_velocity(tasks).dq
            else:
                a, b = ref.solve_torque(tasks, A).qdd, hqp.solve_torque(tasks, A).qdd
            assert a is not None and b is not None
            assert np.abs(a - b).max() <= tol(name) * (1 + np.abs(a).max()), (seed, lam)
            undamped = contopt.make_solver(name).solve_velocity(tasks).dq
            if level == "velocity":  # the damping does something
                assert np.abs(undamped - b).max() > 1e-6


def test_an_infeasible_inequality_level_is_reported_relaxed_by_every_backend() -> None:
    # dq >= 2 on the top level, dq <= -2 on the next: every hqp-* backend returns the
    # least violation (dq = 2, the second level violated by 4) and says which level it
    # relaxed; none returns a violating answer as if it were feasible
    from contopt import Inequality, Task

    row = np.array([[1.0, 0.0]])
    stack = [
        Inequality(row, [0.0], [0.2], [1.0], buffer=0.1, gain=10.0),
        Inequality(row, [0.0], [-1.0], [-0.2], buffer=0.1, gain=10.0),
        Task(np.eye(2), np.zeros(2)),
    ]
    names = [n for n in contopt.available_solvers() if n.startswith("hqp-")]
    assert names
    for name in names:
        sol = contopt.make_solver(name).solve_velocity(stack)
        assert sol.info["relaxed_levels"] == [1], name
        np.testing.assert_allclose(sol.dq, [2.0, 0.0], atol=1e-5, err_msg=name)
        assert abs(sol.info["violations"][1] - 4.0) < 1e-5, name


def test_an_unknown_option_lists_the_solvers_own_options_too() -> None:
    """``level_ratio`` is a wqp option: hqp-daqp's error names hqp's own options beside
    the backend's settings (it listed the 19 DAQP settings alone)."""
    import contopt

    if "hqp-daqp" not in contopt.available_solvers():
        pytest.skip("daqp not installed")
    with pytest.raises(contopt.InputError) as info:
        contopt.make_solver("hqp-daqp", level_ratio=1.0)
    msg = str(info.value)
    assert "options of solver 'hqp-daqp'" in msg
    for own in ("tolerance", "rcond", "margin", "damping", "check_kkt"):
        assert own in msg
    assert "eps_prox" in msg and "level_ratio" in msg


def _mixed_stack(rng: np.random.Generator, k: int) -> list[StackEntry]:
    """Joint limits on top (k joints inside their bands), a task, one with partial
    activations, a posture: the kernel's steps (no backend) and the backend's."""
    q = rng.uniform(-0.5, 0.5, N)
    q[:k] = rng.choice([-1.0, 1.0], k) * rng.uniform(0.9, 0.99, k)
    act = np.array([1.0, 0.4, 0.0])
    return [
        joint_limits(q),
        Task(rng.standard_normal((3, N)), 5.0 * rng.standard_normal(3)),
        Task(rng.standard_normal((3, N)), rng.standard_normal(3), act),
        Task(np.eye(N), rng.standard_normal(N)),
    ]


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("damping", [0.0, 0.05])
def test_compiled_cascade_equals_the_python_cascade(level: str, damping: float) -> None:
    """``path="compiled"`` (the steps that call no backend on one kernel) gives the
    Python cascade's answer, residuals, optimum, statuses and activations; where a level
    needs the backend both run the same Python. Both kinds of step occur here."""
    pytest.importorskip("numba")
    name = "hqp-daqp" if "hqp-daqp" in HQP else HQP[0]
    fast = contopt.make_solver(name, damping=damping, path="compiled")
    ref = contopt.make_solver(name, damping=damping, path="numpy")
    answered = []
    kernel_step = fast._compiled_cascade

    def counted(*args: Any) -> Any:
        out = kernel_step(*args)
        answered.append(out is not None)
        return out

    fast._compiled_cascade = counted  # type: ignore[method-assign]
    rng = np.random.default_rng(11)
    A = spd(3)
    kinds = set()
    for trial in range(40):
        stack = _mixed_stack(rng, trial % 4)
        if rng.uniform() < 0.3:
            stack = stack[1:]  # task stacks only
        if level == "velocity":
            a, b = fast.solve_velocity(stack), ref.solve_velocity(stack)
            xa, xb = a.dq, b.dq
        else:
            a, b = fast.solve_torque(stack, A), ref.solve_torque(stack, A)
            xa, xb = a.qdd, b.qdd
        assert xa is not None and xb is not None
        assert np.abs(xa - xb).max() <= 1e-12 * (1.0 + np.abs(xb).max()), trial
        assert a.info["status"] == b.info["status"], trial
        # a row at its bound is met to round-off of x: its violation is 0 on one path
        # and that round-off (|x| 1e-12 relative times the row) on the other
        atol = 1e-12 * (1.0 + float(np.abs(xb).max())) * 100.0
        for key in ("residuals", "optimum", "task_residuals", "violations"):
            np.testing.assert_allclose(a.info[key], b.info[key], rtol=1e-9, atol=atol)
        assert a.info["relaxed_levels"] == b.info["relaxed_levels"]
        for x, y in zip(a.activations, b.activations, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)
        kinds.add(all(s in ("satisfied", "least squares", "empty") for s in b.info["status"]))
    assert kinds == {True, False}, "both kinds of step must occur"
    assert any(answered) and not all(answered)


def test_hqp_path_is_checked() -> None:
    with pytest.raises(InputError, match="path"):
        contopt.make_solver(HQP[0], path="fast")


@pytest.mark.parametrize("compiled", [False, True])
def test_a_small_violation_under_a_large_residual_is_reported(compiled: bool) -> None:
    """Each level's residual and violation are their own sums: with differences of one
    cumulative sum, a violation of 1e-9 below a task residual of 10 came out 0."""
    if compiled:
        pytest.importorskip("numba")
    from contopt.compile import compile_stack
    from contopt.solvers.qpstack import StackRows

    x = np.zeros(N)
    x[0] = 1.0 + 1e-9  # the inequality x_0 <= 1 (gain 1, value 0) violated by 1e-9
    task = Task(np.eye(N)[:1], np.array([-10.0]))  # residual |x_0 + 10| = 11
    ineq = Inequality(np.eye(N)[:1], np.zeros(1), [-np.inf], [1.0], buffer=0.1, gain=1.0)
    S = StackRows(compile_stack([task, ineq], "velocity"), compiled=compiled)
    eq, vi, _, _ = S.evaluate(x, 1e-12)
    assert abs(eq[0] - (11.0 + 1e-9)) < 1e-12
    assert abs(vi[1] - 1e-9) < 1e-15


@pytest.mark.parametrize(
    "name", [s for s in contopt.available_solvers() if s.startswith(("hqp-", "wqp-"))]
)
def test_an_unknown_backend_setting_is_refused_when_the_solver_is_built(name: str) -> None:
    """Most backends check their settings' names only when they solve: hqp-proxqp with
    ``foo=1`` answered every stack whose levels need no QP (found by the malformed-input
    campaign). The settings are now tried on a 1-variable QP when the solver is built."""
    with pytest.raises(contopt.InputError, match="foo"):
        contopt.make_solver(name, foo=1)


@pytest.mark.parametrize("name", ["hqp-daqp", "wqp-daqp"])
def test_a_failed_backend_call_is_rescued_only_when_certified(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With ``rescue=True``, a backend that stops at its iteration limit near the optimum
    (DAQP's exitflag -4, ProxQP's MAX_ITER_REACHED: two runs of the quick report fail so)
    is rescued by the exact least squares on its point's active set (rows it violates
    added) when the result is feasible and a KKT point; from a point nothing can be made
    of (NaN), hqp polishes from the level above's point and wqp raises; without
    ``rescue`` the failure is the SolverError."""
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    stack = [
        Inequality(np.eye(3), np.zeros(3), -1.0, 1.0, buffer=0.1, gain=1.0),
        Task(np.eye(3), 3.0 * np.ones(3)),
    ]
    ref = contopt.make_solver(name).solve_velocity(stack)
    # the stalled backend stands for the backend itself: the last try with its own
    # defaults through qpsolvers (defaults_fallback) would go around the stall
    solver = contopt.make_solver(name, rescue=True, defaults_fallback=False)
    real = solver.backend.solve

    def stalled(slot: Any, qp: Any, retry: bool = False) -> Any:
        res = real(slot, qp, retry)
        z = res.z + 1e-9 * np.sign(res.z)  # near the optimum, the status a failure
        return res._replace(z=z, ok=False, status="exitflag -4")

    monkeypatch.setattr(solver.backend, "solve", stalled)
    sol = solver.solve_velocity(stack)
    np.testing.assert_allclose(sol.dq, ref.dq, atol=1e-9)
    status = sol.info["status"]
    shown = status if isinstance(status, str) else " ".join(map(str, status))
    assert "certified" in shown or "refined" in shown

    def lost(slot: Any, qp: Any, retry: bool = False) -> Any:
        res = real(slot, qp, retry)
        return res._replace(z=np.full_like(res.z, np.nan), ok=False, status="exitflag -4")

    monkeypatch.setattr(solver.backend, "solve", lost)
    if name.startswith("hqp-"):  # polished from the level above's point, feasible
        np.testing.assert_allclose(solver.solve_velocity(stack).dq, ref.dq, atol=1e-9)
    else:  # the weighted QP has no such point: the failure stands
        with pytest.raises(contopt.SolverError, match="exitflag -4"):
            solver.solve_velocity(stack)
    plain = contopt.make_solver(name, defaults_fallback=False)  # rescue off by default
    monkeypatch.setattr(plain.backend, "solve", stalled)
    with pytest.raises(contopt.SolverError, match="exitflag -4"):
        plain.solve_velocity(stack)


@pytest.mark.parametrize(
    "name", [s for s in contopt.available_solvers() if s.startswith(("hqp-", "wqp-"))]
)
def test_disjoint_inequalities_end_within_a_safety_net(name: str) -> None:
    """Issue 17 item 7: two disjoint inequalities on one row over a posture took
    wqp-proxqp 86 s to raise InfeasibleProblem. Every backend's iterations are capped
    (ProxQP's inner iterations at 100: 0.19 s here now; DAQP 0.006 s): the weighted QPs
    name the conflicting level, the hierarchies answer with the least violation. The
    10 s below is a safety net against a cap lost again, not a figure of speed."""
    import time

    row = np.r_[1.0, np.zeros(6)][None]
    stack = [
        Inequality(row, [0.0], [1.0], [2.0], buffer=0.1, gain=1.0),
        Inequality(row, [0.0], [-2.0], [-1.0], buffer=0.1, gain=1.0),
        Task(np.eye(7), np.ones(7)),
    ]
    t0 = time.perf_counter()
    if name.startswith("wqp-"):
        with pytest.raises(InfeasibleProblem) as info:
            contopt.make_solver(name).solve_velocity(stack)
        assert info.value.level == 1
    else:
        sol = contopt.make_solver(name).solve_velocity(stack)
        assert sol.info["relaxed_levels"] == [1]
    assert time.perf_counter() - t0 < 10.0


def test_daqp_solves_the_force_scenarios_positive_definite_levels() -> None:
    """The force scenario at torque level, time-scaled by 0.3 (the quick report's): its
    top level (a posture on every joint and the slacks, lambda_min(H) = 2.5e-6) ran
    DAQP's proximal iterations into the iteration limit at t = 0.069 s (exit flag -4);
    a positive definite Hessian is now solved without them."""
    pytest.importorskip("mujoco")
    if "hqp-daqp" not in HQP:
        pytest.skip("daqp not installed")
    from contopt.sim.runner import simulate

    res = simulate("force", "hqp-daqp", "torque", duration_scale=0.3, duration=0.1)
    assert res.metrics.get("failed") is None, res.metrics.get("failed")
    assert res.metrics["steps"] == 100
