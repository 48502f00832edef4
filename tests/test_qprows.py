"""QPRows (the QP laws' block on a prepared stack) and the hqp fast path it feeds."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import Inequality, PreparedStack, Task
from contopt.compile import compile_stack
from contopt.interface import inertia_factor
from contopt.solvers.qprows import QPRows
from contopt.solvers.qpstack import StackRows

N = 7


def _stack(rng: np.random.Generator) -> list:
    """Every kind of level: a bounded inequality, a one-sided one with a row bounded on
    neither side dropped, a task with activations, a shared level, a posture."""
    q = rng.uniform(-1.0, 1.0, N)
    lo, up = q - rng.uniform(0.12, 1.0, N), q + rng.uniform(0.12, 1.0, N)
    limits = Inequality(np.eye(N), q, lo, up, buffer=0.1, gain=10.0, velocity=np.zeros(N))
    one_sided = Inequality(
        rng.standard_normal((3, N)), rng.standard_normal(3), [-2.0, -np.inf, -1.0],
        [np.inf, 2.0, 1.0], buffer=0.5, gain=5.0, velocity=np.zeros(3), drift=np.ones(3),
    )  # fmt: skip
    part = Task(rng.standard_normal((2, N)), rng.standard_normal(2), rng.uniform(0, 1, 2))
    task = Task(rng.standard_normal((3, N)), rng.standard_normal(3))
    return [limits, one_sided, part, [task, Task(np.eye(N)[:2], -q[:2])], Task(np.eye(N), -q)]


def _move(
    prepared: PreparedStack,
    rng: np.random.Generator,
    scale: float,
    where: tuple[float, float] = (-0.05, 1.0),
    rate: float = 1.0,
) -> None:
    """New numbers: the joints at ``where`` of the way from their lower bounds to their
    upper ones, the references of size ``rate``."""
    limits = prepared.entry(0)
    q = limits.lower + rng.uniform(*where, N) * (limits.upper - limits.lower)
    prepared.update(0, value=q, velocity=rng.standard_normal(N))
    k = 1
    if len(prepared) == 5:
        prepared.update(1, value=rng.uniform(-2.5, 2.5, 3), velocity=rng.standard_normal(3))
        k = 2
    prepared.update(k, J=scale * rng.standard_normal((2, N)), activation=rng.uniform(0, 1, 2))
    prepared.update((k + 1, 0), J=rng.standard_normal((3, N)), ref=rate * rng.standard_normal(3))
    prepared.update(k + 2, ref=-q)


@pytest.mark.parametrize("normalise", [True, False])
@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_the_block_is_stack_rows_bit_for_bit(level: str, normalise: bool) -> None:
    """The block refreshed in place holds what StackRows builds from compile_stack's
    levels, normalised (hqp) or not (wqp): W, lo, up, factors, offsets, and the
    activations' split."""
    rng = np.random.default_rng(11)
    stack = _stack(rng)
    prepared = PreparedStack(stack)
    rows = QPRows(prepared.groups, N, normalise=normalise)
    for k in range(12):
        # a level of 1e-200 and one of 1e200: their factors take the guarded branch
        _move(prepared, rng, [1.0, 1e-200, 1e200][k % 3])
        if k % 4 == 1:  # a new posture Jacobian; the limits' changed in place
            prepared.update(len(stack) - 1, J=rng.uniform(0.5, 2.0) * np.eye(N))
            J = prepared.entry(0).J
            if J.flags.writeable:
                J[k % N, k % N] = rng.uniform(0.5, 2.0)
        assert rows.fill(level)
        want = StackRows(compile_stack(stack, level), normalise=normalise)
        for name in ("W", "lo", "up", "factors"):
            np.testing.assert_array_equal(getattr(rows, name), getattr(want, name), name)
        for a, b in zip(rows.offsets, want.offsets, strict=True):
            np.testing.assert_array_equal(a, b)
        assert rows.me == want.me
        act = rng.integers(0, 2, want.C.shape[0]).astype(float)
        for x, y in zip(rows.level_activations(act), want.level_activations(act), strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)


def test_hqp_fast_path_is_the_general_path() -> None:
    """hqp on a prepared stack (the kept block: one kernel call, or the Python cascade
    from the level that needs the backend) answers what it answers on the compiled
    levels, bit for bit, at both levels, with the same info."""
    pytest.importorskip("numba")
    if "hqp-daqp" not in contopt.available_solvers():
        pytest.skip("daqp not installed")
    rng = np.random.default_rng(12)
    stack = _stack(rng)
    del stack[1]  # the one-sided level binds at almost every step
    prepared = PreparedStack(stack)
    fast, ref = contopt.make_solver("hqp-daqp"), contopt.make_solver("hqp-daqp")
    M = rng.standard_normal((N, N))
    A = M @ M.T / N + 0.5 * np.eye(N)
    b = rng.standard_normal(N)
    kernel = backend = 0
    for k in range(30):
        # mostly well inside the limits (the least squares of each level stands), at
        # every fifth step across one (a damper binds: the backend is needed)
        _move(prepared, rng, 1.0, (-0.1, 0.1) if k % 5 == 4 else (0.4, 0.6), rate=0.1)
        prepared.update(len(stack) - 1, ref=np.zeros(N))
        got = fast.prepared_velocity(prepared)
        assert got is not None
        want = ref.velocity(compile_stack(stack, "velocity"))
        if want.info["qp_solves"] > sum(s == "least squares" for s in want.info["status"]):
            backend += 1
        else:
            kernel += 1
        np.testing.assert_array_equal(got.dq, want.dq)
        assert got.info == want.info
        for x, y in zip(got.activations, want.activations, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)
        gt = fast.prepared_torque(prepared, A, b)
        wt = ref.torque(compile_stack(stack, "torque"), inertia_factor(A), b)
        assert gt is not None and gt.qdd is not None
        np.testing.assert_array_equal(gt.tau, wt.tau)
        np.testing.assert_array_equal(gt.qdd, wt.qdd)
        assert gt.info == wt.info
    assert kernel >= 5 and backend >= 5, (kernel, backend)


@pytest.mark.parametrize("backend", ["daqp", "quadprog"])
def test_wqp_fast_path_is_the_general_path(backend: str) -> None:
    """wqp on a prepared stack (the kept raw block) builds the QP the general path
    builds, so the backend gives the same answer, bit for bit, at both levels; tasks of
    different weights sharing a level keep their weights."""
    pytest.importorskip("numba")
    name = f"wqp-{backend}"
    if name not in contopt.available_solvers():
        pytest.skip(f"{backend} not installed")
    rng = np.random.default_rng(13)
    stack = _stack(rng)
    del stack[1]
    task = stack[2][0]
    stack[2][0] = Task(task.J, task.ref, weight=3.0)
    prepared = PreparedStack(stack)
    # one instance per path and level (the answers must not depend on it: test_reuse.py)
    fast, ref, listed = (contopt.make_solver(name) for _ in range(3))
    fast_t, ref_t = contopt.make_solver(name), contopt.make_solver(name)
    M = rng.standard_normal((N, N))
    A = M @ M.T / N + 0.5 * np.eye(N)
    b = rng.standard_normal(N)
    for _ in range(10):
        _move(prepared, rng, 1.0, (0.0, 1.0), rate=0.1)
        got = fast.prepared_velocity(prepared)
        assert got is not None
        want = ref.velocity(compile_stack(stack, "velocity"))
        np.testing.assert_array_equal(got.dq, want.dq)
        assert got.info == want.info
        gt = fast_t.prepared_torque(prepared, A, b)
        assert gt is not None
        wt = ref_t.torque(compile_stack(stack, "torque"), inertia_factor(A), b)
        np.testing.assert_array_equal(gt.tau, wt.tau)
        assert gt.info == wt.info
        # and a plain list takes the same path (adopted into the solver's kept stack)
        np.testing.assert_array_equal(listed.solve_velocity(list(stack)).dq, want.dq)


# the compiled checks of the QP laws (solvers/_qp_checks.py) against the NumPy reference


def _reference_extent(F: np.ndarray, C: np.ndarray) -> tuple[float, float, float]:
    top = float(np.abs(F).max()) if F.size else 0.0
    if not C.shape[0]:
        return top, np.inf, 0.0
    tops = np.abs(C).max(axis=1)
    return top, float(tops.min()), float(tops.max())


@pytest.mark.parametrize("seed", range(6))
def test_compiled_extent_is_numpys(seed: int) -> None:
    from contopt.solvers import _qp_checks

    rng = np.random.default_rng(seed)
    F = rng.standard_normal((5, 4)) * 10.0 ** rng.integers(-30, 30)
    C = rng.standard_normal((3, 4)) * 10.0 ** rng.integers(-30, 30, size=(3, 1))
    for f_, c_ in ((F, C), (F[:0], C), (F, C[:0])):
        assert _qp_checks.extent(f_, c_) == _reference_extent(f_, c_)
    bad = C.copy()
    bad[1, 2] = np.nan
    assert all(np.isnan(v) for v in _qp_checks.extent(F, bad)[1:])


@pytest.mark.parametrize("seed", range(6))
def test_compiled_primal_error_is_numpys(seed: int) -> None:
    from contopt.solvers import _qp_checks
    from contopt.solvers.qp import LevelQP, primal_error

    rng = np.random.default_rng(seed)
    K = rng.standard_normal((6, 4))
    z = rng.standard_normal(4)
    Kz = K @ z
    kl = Kz - rng.uniform(-0.1, 1.0, 6)  # some rows violated, one side or the other
    ku = Kz + rng.uniform(-0.1, 1.0, 6)
    kl[0], ku[1] = -np.inf, np.inf
    qp = LevelQP(np.zeros((0, 4)), np.zeros(0), K, kl, ku, 0)
    want = primal_error(qp, z)
    assert _qp_checks.primal_error(K, kl, ku, z) == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert _qp_checks.primal_error(K[:0], kl[:0], ku[:0], z) == 0.0
    assert _qp_checks.primal_error(K, kl, ku, np.full(4, np.nan)) == np.inf


@pytest.mark.parametrize("level", ["velocity", "torque"])
@pytest.mark.parametrize("normalise", [True, False])
def test_levels_of_several_tasks_or_bounded_inequalities_bit_for_bit(level, normalise):
    """The peers' layout, a level of two bounded inequalities over a level of two tasks:
    written in place (not compiled), bit for bit the rows of StackRows."""
    rng = np.random.default_rng(0)
    n = 7
    for _ in range(5):
        stack = [
            [
                Inequality(
                    np.eye(n),
                    rng.uniform(-0.1, 0.1, n),
                    -1.0,
                    1.0,
                    gain=3.0,
                    velocity=rng.standard_normal(n),
                ),  # fmt: skip
                Inequality(rng.standard_normal((2, n)), np.zeros(2), [-1.0, -2.0], [1.0, 2.0]),
            ],
            [
                Task(rng.standard_normal((6, n)), rng.standard_normal(6)),
                Task(1e-2 * np.eye(n), rng.standard_normal(n), weight=0.5),
            ],
        ]
        rows = QPRows(PreparedStack(stack).groups, n, normalise=normalise)
        assert rows.fill(level)
        want = StackRows(compile_stack(stack, level), normalise=normalise)
        for name in ("W", "lo", "up", "factors"):
            np.testing.assert_array_equal(getattr(rows, name), getattr(want, name), err_msg=name)
