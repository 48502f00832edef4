"""The projection laws' optional re-check (``check=True``): each level's optimality
condition at the answer, within the accuracy the laws state (``eps * kappa`` per level),
or a SolverError (issue: no silent wrong answer, item 2's re-checks)."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.solvers import pinv as pinv_module
from contopt.verification.robustness import conditioning as rc

LAWS = ["pinv", "continuous"]


def _stacks(rng: np.random.Generator, n: int = 30) -> list[list]:
    out = []
    for _ in range(n):
        q = rng.uniform(-1.2, 1.2, 7)
        out.append(
            [
                Inequality(np.eye(7), q, -1.1, 1.1, buffer=0.3, gain=10.0),
                Task(rng.normal(size=(3, 7)), rng.normal(size=3)),
                Task(np.eye(7), rng.normal(size=7)),
            ]
        )
    return out


@pytest.mark.parametrize("name", LAWS)
def test_the_answers_meet_their_optimality_conditions(name: str) -> None:
    solver = contopt.make_solver(name, check=True)
    checked = 0
    for sigma in rc.SIGMAS:
        for seed in range(3):
            stack, _ = rc.free_near_singular(sigma, seed)
            ratios = solver.solve_velocity(stack).info["optimality"]
            assert all(r is not None and r <= 1.0 for r in ratios), (sigma, ratios)
            checked += len(ratios)
    rng = np.random.default_rng(0)
    for stack in _stacks(rng):
        for sol in (
            solver.solve_velocity(stack),
            solver.solve_torque(stack, np.diag(rng.uniform(0.5, 2.0, 7))),
        ):
            ratios = sol.info["optimality"]
            assert len(ratios) == 3
            checked += sum(r is not None for r in ratios)
    assert checked > 50


def test_pinv_checks_every_level_and_continuous_only_binary_ones() -> None:
    q = np.r_[1.0, np.zeros(6)]  # joint 0 in its band: a fractional activation
    stack = [
        Inequality(np.eye(7), q, -1.1, 1.1, buffer=0.3, gain=10.0),
        Task(np.ones((1, 7)), [1.0]),
    ]
    cont = contopt.make_solver("continuous", check=True).solve_velocity(stack)
    assert 0.0 < cont.activations[0][7] < 1.0  # rows: lower sides, then upper sides
    assert cont.info["optimality"] == [None, None]  # the mixture: no least squares
    assert all(
        r is not None
        for r in contopt.make_solver("pinv", check=True).solve_velocity(stack).info["optimality"]
    )
    damped = contopt.make_solver("pinv", check=True, options=contopt.InverseOptions(damping=0.1))
    assert damped.solve_velocity(stack).info["optimality"] == [None, None]


def test_a_wrong_projector_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """The negative control: the projector taken as I - M^+ M (what pinv once did) leaves
    a top residual far above eps * kappa at sigma = 1e-7; the re-check raises."""
    good = pinv_module.pinv_and_null_space

    def old(M: np.ndarray, tol: float, damping: float):
        Mp, _ = good(M, tol, damping)
        B = np.eye(M.shape[1]) - Mp @ M
        w, v = np.linalg.eigh(0.5 * (B + B.T))
        return Mp, (v * np.sqrt(np.clip(w, 0.0, None))).T  # Z Z^T = sym(I - M^+ M)

    monkeypatch.setattr(pinv_module, "pinv_and_null_space", old)
    stack, _ = rc.free_near_singular(1e-7, 1)
    assert contopt.make_solver("pinv", path="numpy").solve_velocity(stack).dq is not None
    with pytest.raises(contopt.SolverError, match="level 0: the normal-equation residual"):
        contopt.make_solver("pinv", path="numpy", check=True).solve_velocity(stack)


@pytest.mark.parametrize("name", LAWS)
def test_a_checked_prepared_stack_gives_the_compiled_answer(name: str) -> None:
    rng = np.random.default_rng(3)
    stack = _stacks(rng, 1)[0]
    fast = contopt.make_solver(name).solve_velocity(contopt.PreparedStack(stack))
    checked = contopt.make_solver(name, check=True).solve_velocity(contopt.PreparedStack(stack))
    np.testing.assert_allclose(checked.dq, fast.dq, atol=1e-12)
    assert "optimality" in checked.info


def test_check_is_a_flag() -> None:
    with pytest.raises(contopt.InputError, match="check"):
        contopt.make_solver("pinv", check="yes")


@pytest.mark.parametrize("name", LAWS)
def test_a_rank_decision_is_not_a_failure(name: str) -> None:
    """A direction dropped by the rank decision keeps a gradient of its singular value
    times the residual, which grows with the residual (not only with the answer): such
    answers are the law's and pass (they raised before the rank term held ||r||)."""
    solver = contopt.make_solver(name, check=True)
    tiny = [Task(np.diag([1.0, 5e-11]), [0.0, 1.0])]
    a = np.r_[1.0, 2.0, 0.5, np.zeros(4)]
    d = np.r_[0.0, 0.3, -1.0, 1.0, np.zeros(3)]
    close = [
        Task(np.vstack([a, a + 1e-11 * d]), [1.0, -1.0]),
        Task(np.eye(7), 1e-3 * np.ones(7)),
    ]
    for stack in (tiny, close):
        ratios = solver.solve_velocity(stack).info["optimality"]
        assert all(r is not None and r <= 1.0 for r in ratios), ratios
