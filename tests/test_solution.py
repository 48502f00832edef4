"""``Solution.info`` deferred by a law's fast path: the same dict, built at its first read."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.solution import Solution


def _solution() -> Solution:
    return Solution(solver="x", level="velocity", dq=np.zeros(2))


def test_a_deferred_info_is_built_once_at_its_first_read() -> None:
    calls = []
    sol = _solution()
    sol.defer_info(lambda: calls.append(1) or {"a": 1})
    assert calls == []
    assert sol.info == {"a": 1} and sol.info == {"a": 1}
    assert calls == [1]


def test_keys_set_before_the_first_read_stay_on_top() -> None:
    sol = _solution()
    sol.defer_info(lambda: {"a": 1, "b": 2})
    sol.info["b"] = 3  # as the velocity scaling writes velocity_scale
    assert sol.info == {"a": 1, "b": 3}


def test_setting_info_drops_the_builder() -> None:
    sol = _solution()
    sol.defer_info(lambda: {"a": 1})
    sol.info = {"c": 1}
    assert sol.info == {"c": 1}


def test_a_solution_with_a_deferred_info_pickles_with_it() -> None:
    sol = Solution(solver="x", level="velocity", dq=np.zeros(2), info={"z": 1})
    sol.defer_info(lambda: {"a": 1})
    assert pickle.loads(pickle.dumps(sol)).info == {"a": 1, "z": 1}


@pytest.mark.parametrize("solver", ["hqp-daqp", "hqp-quadprog"])
def test_the_fast_paths_info_is_the_general_paths(solver: str) -> None:
    pytest.importorskip(solver.split("-")[1])
    rng = np.random.default_rng(3)
    n = 7
    q = rng.uniform(-1.0, 1.0, n)
    stack = [
        Inequality(np.eye(n), q, -2 * np.ones(n), 2 * np.ones(n), buffer=0.2, gain=10.0),
        Task(rng.standard_normal((3, n)), rng.standard_normal(3)),
        Task(np.eye(n), -q),
    ]
    fast = contopt.make_solver(solver)
    general = contopt.make_solver(solver, path="numpy")
    for _ in range(3):  # the kept stack's fast path from the second call on
        a = fast.solve_velocity(stack)
    b = general.solve_velocity(stack)
    assert "_build_info" in a.__dict__  # the fast path deferred it
    np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e-12)
    assert a.info.keys() == b.info.keys()
    assert a.info["status"] == b.info["status"]
    np.testing.assert_allclose(a.info["residuals"], b.info["residuals"], rtol=0, atol=1e-12)
