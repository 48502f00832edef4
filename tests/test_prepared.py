"""PreparedStack: checked once, updated every step, the same answers as a plain stack."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import Inequality, PreparedStack, Task
from contopt.compile import compile_stack
from contopt.exceptions import InputError


def _entries(rng: np.random.Generator, n: int = 7) -> tuple[Inequality, Task, Task, Task]:
    q = rng.uniform(-1.0, 1.0, n)
    lo, up = q - rng.uniform(0.12, 1.0, n), q + rng.uniform(0.12, 1.0, n)
    ineq = Inequality(np.eye(n), q, lo, up, buffer=0.1, gain=10.0, velocity=np.zeros(n))
    task = Task(rng.standard_normal((3, n)), rng.standard_normal(3))
    part = Task(rng.standard_normal((2, n)), rng.standard_normal(2), rng.uniform(0, 1, 2))
    return ineq, task, part, Task(np.eye(n), -q)


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_levels_equal_compile_stack_bit_for_bit(level: str) -> None:
    rng = np.random.default_rng(0)
    ineq, task, part, posture = _entries(rng)
    prepared = PreparedStack([ineq, task, [part, posture]])
    for _ in range(10):
        q = ineq.value + rng.uniform(-0.05, 0.05, 7)
        prepared.update(0, value=q, velocity=rng.standard_normal(7))
        prepared.update(1, J=rng.standard_normal((3, 7)), ref=rng.standard_normal(3))
        prepared.update((2, 0), activation=rng.uniform(0, 1, 2))
        got = prepared.levels(level)
        want = compile_stack([ineq, task, [part, posture]], level)
        for a, b in zip(got, want, strict=True):
            for name in ("J", "ref", "h", "A", "b", "w", "C", "lo", "up", "unilateral"):
                x, y = getattr(a, name), getattr(b, name)
                assert (x is None) == (y is None), name
                if x is not None:
                    np.testing.assert_array_equal(x, y, err_msg=name)


def test_every_solver_takes_a_prepared_stack() -> None:
    rng = np.random.default_rng(1)
    entries = list(_entries(rng))
    prepared = PreparedStack(entries)
    A = np.eye(7) + 0.1 * np.ones((7, 7))
    for name in ("continuous", "pinv", "hqp-daqp", "wqp-daqp"):
        if name not in contopt.available_solvers():
            continue

        # one fresh instance per call: the QP solvers warm-start from their last answer
        def fresh(name=name):
            return contopt.make_solver(name)

        np.testing.assert_array_equal(
            fresh().solve_velocity(prepared).dq, fresh().solve_velocity(entries).dq
        )
        np.testing.assert_array_equal(
            fresh().solve_torque(prepared, A).tau, fresh().solve_torque(entries, A).tau
        )


def test_structure_is_checked_when_prepared() -> None:
    with pytest.raises(InputError):
        PreparedStack([Task(np.eye(3), np.zeros(3)), Task(np.eye(4), np.zeros(4))])


@pytest.mark.parametrize(
    ("index", "numbers", "match"),
    [
        (0, {"value": np.full(7, np.nan)}, "finite"),
        (0, {"value": np.zeros(6)}, "shape"),
        (0, {"lower": np.zeros(7)}, "prepare again"),
        (1, {"J": np.zeros((2, 7))}, "shape"),
        (1, {"ref": [np.inf, 0.0, 0.0]}, "finite"),
        (1, {"activation": np.ones(3)}, "only where one was given"),
        ((2, 0), {"activation": [0.5, 1.5]}, r"\[0, 1\]"),
        (5, {"ref": np.zeros(3)}, "index"),
    ],
)
def test_bad_numbers_are_refused(index, numbers, match) -> None:
    ineq, task, part, posture = _entries(np.random.default_rng(2))
    prepared = PreparedStack([ineq, task, [part, posture]])
    with pytest.raises(InputError, match=match):
        prepared.update(index, **numbers)
