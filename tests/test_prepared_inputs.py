"""Issue 26, item 7: duplicated rows, options, inertias and prepared-stack updates."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import InverseOptions, PreparedStack, Task
from contopt.solvers import compiled
from contopt.verification import reference as vr
from contopt.verification.robustness import agree as ra

needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba not installed")
N = 7


def _repeated(seed: int, noise: float, frac: bool) -> list[Task]:
    """A 3-row task, a level repeating its rows plus an extra row (+ noise), a posture."""
    rng = np.random.default_rng(seed)
    J1 = rng.standard_normal((3, N))
    J2 = np.vstack([J1, rng.standard_normal((1, N))]) + noise * rng.standard_normal((4, N))
    h2 = rng.uniform(0.2, 0.9, 4) if frac else None
    return [
        Task(J1, rng.standard_normal(3)),
        Task(J2, rng.standard_normal(4), h2),
        Task(np.eye(N), np.zeros(N)),
    ]


def _reference(stack: list[Task]) -> np.ndarray:
    return vr.nullspace_hierarchy(
        [t.J for t in stack], [t.ref for t in stack], [t.activation for t in stack]
    )


@pytest.mark.parametrize("noise", [0.0, 1e-7, 1e-5])
@pytest.mark.parametrize("frac", [False, True])
def test_pinv_numpy_on_repeated_rows_matches_the_reference(noise: float, frac: bool) -> None:
    """|dq| was 5.7e14 against 1.08e8 at noise 1e-7: P - V_k^T V_k kept eigenvalues of
    +-3e-8 where no freedom was left, and the posture inverted them."""
    for seed in range(5):
        stack = _repeated(seed, noise, frac)
        ref = _reference(stack)
        sol = contopt.make_solver("pinv", path="numpy").solve_velocity(stack)
        err = np.abs(sol.dq - ref).max() / (1.0 + np.abs(ref).max())
        assert err < 1e-6, (seed, err)
        if noise > 0.0:  # rank 7 after the second level: no freedom left, exactly
            assert np.abs(sol.projectors[1]).max() < 1e-15
            assert np.abs(sol.projectors[2]).max() == 0.0


@needs_numba
@pytest.mark.parametrize("noise", [0.0, 1e-7])
def test_pinv_paths_agree_on_repeated_rows(noise: float) -> None:
    for seed in range(5):
        stack = _repeated(seed, noise, False)
        ref = _reference(stack)
        a = contopt.make_solver("pinv", path="numpy").solve_velocity(stack).dq
        b = contopt.make_solver("pinv", path="compiled").solve_velocity(PreparedStack(stack)).dq
        for x in (a, b):
            assert np.abs(x - ref).max() / (1.0 + np.abs(ref).max()) < 1e-6


def test_duplicated_rows_family_agrees() -> None:
    """Classes 1 and 2 on 32 stacks of the campaign's family (320 in the campaign:
    ``python -m contopt.verification.robustness.agree``)."""
    d = ra.duplicated_rows(stacks=32)
    assert d["ok"], d


def _posture_stack() -> list[Task]:
    rng = np.random.default_rng(5)
    return [
        Task(rng.standard_normal((2, N)), rng.standard_normal(2)),
        Task(np.eye(N), rng.standard_normal(N)),
    ]


@pytest.mark.parametrize("law", ["pinv", "continuous"])
@pytest.mark.parametrize("rcond", [0.5, 1e-10])
def test_rcond_is_honoured_alike_on_every_path(law: str, rcond: float) -> None:
    """rcond * ||I||_F = 1.32 > 1 drops the posture (its singular values are 1): the
    NumPy pinv did, the continuous law and the compiled paths took the posture's
    shortcut regardless."""
    stack = _posture_stack()
    opts = InverseOptions(rcond=rcond)
    paths = ["numpy"] + (["compiled"] if compiled.available() else [])
    answers = []
    for p in paths:
        s = contopt.make_solver(law, path=p, options=opts)
        answers += [s.solve_velocity(stack).dq, s.solve_velocity(PreparedStack(stack)).dq]
    ref = vr.nullspace_hierarchy(
        [t.J for t in stack], [t.ref for t in stack], [None, None], rcond=rcond
    )
    for x in answers:
        np.testing.assert_allclose(x, ref, atol=1e-12)
    if rcond == 0.5:  # the task's rows are dropped too only if below 0.5 ||J||_F
        assert np.allclose(
            answers[0], vr.nullspace_hierarchy([stack[0].J], [stack[0].ref], [None], rcond=rcond)
        )


@pytest.mark.parametrize(
    "kw",
    [
        {"max_subsets": 2**63},
        {"max_subsets": 2**70},
        {"max_subsets": 0},
        {"max_subsets": 2.0},
        {"max_subsets": True},
        {"damping": 10**400},
        {"damping": complex(1, 0)},
        {"rcond": "1e-10"},
        {"rcond": True},
        {"rcond": float("nan")},
        {"damping": -1e-3},
    ],
)
def test_invalid_options_are_named(kw: dict) -> None:
    """2**63 raised OverflowError (in the kernel's layout), Fraction TypeError."""
    name = next(iter(kw))
    with pytest.raises(contopt.InputError, match=name):
        InverseOptions(**kw)


def test_real_options_are_taken_as_floats() -> None:
    from fractions import Fraction

    o = InverseOptions(damping=Fraction(1, 10), rcond=np.float32(1e-8), max_subsets=np.int64(8))
    assert (type(o.damping), type(o.rcond), type(o.max_subsets)) == (float, float, int)
    assert o.damping == 0.1
    big = InverseOptions(max_subsets=2**62, damping=Fraction(1, 10))
    for law in ("pinv", "continuous"):
        s = contopt.make_solver(law, options=big)
        stack = [Task(np.ones((1, 3)), [1.0]), Task(np.eye(3), np.zeros(3))]
        assert np.isfinite(s.solve_velocity(PreparedStack(stack)).dq).all()


def _laws() -> list[str]:
    names = contopt.available_solvers()
    qp = [next((s for s in names if s.startswith(p)), None) for p in ("hqp-", "wqp-")]
    return ["pinv", "continuous", *[s for s in qp if s]]


@pytest.mark.parametrize("t", [7.7, 10.3, 12.0, 20.0])
def test_ill_conditioned_inertia_with_even_pivots_is_refused(t: float) -> None:
    """A = L L^T with a unit lower-triangular L: every Cholesky pivot is 1, so the check
    that estimated the condition only when the pivots spread by more than 1e3 let
    condition numbers of 1e13-1e18 through (the documented limit is 1e12)."""
    L = np.eye(N) + t * np.tril(np.ones((N, N)), -1)
    A = L @ L.T
    assert np.linalg.cond(A) > 1e13
    d = np.diag(np.linalg.cholesky(A))
    assert d.min() > 1e-3 * d.max()
    stack = [Task(np.ones((1, N)), [1.0]), Task(np.eye(N), np.zeros(N))]
    for law in _laws():
        with pytest.raises(contopt.InputError, match="condition"):
            contopt.make_solver(law).solve_torque(stack, A, bias=np.zeros(N))


def test_rotated_well_conditioned_inertia_is_accepted() -> None:
    Q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((N, N)))
    A = Q @ np.diag(np.logspace(0, 9, N)) @ Q.T
    stack = [Task(np.ones((1, N)), [1.0]), Task(np.eye(N), np.zeros(N))]
    for law in _laws():
        assert np.isfinite(
            contopt.make_solver(law).solve_torque(stack, A, bias=np.zeros(N)).tau
        ).all()


# ------------------------------------------------------------------ class 6: updates


def _prepared() -> tuple[PreparedStack, list]:
    rng = np.random.default_rng(2)
    limits = contopt.Inequality(np.eye(N), rng.uniform(-0.5, 0.5, N), -1.0, 1.0)
    task = Task(rng.standard_normal((3, N)), rng.standard_normal(3), np.full(3, 0.5))
    stack = [limits, task, Task(np.eye(N), np.zeros(N))]
    return PreparedStack(stack), stack


@pytest.mark.parametrize(
    "index, kw",
    [
        (1, {"J": np.ones((3, N)) + 1j}),
        (1, {"ref": ["1", "2", "3"]}),
        (1, {"ref": np.array([1.0, 2.0, None], dtype=object)}),
        (1, {"ref": np.full(3, 1e305)}),
        (0, {"value": np.full(N, np.nan)}),
        (0, {"velocity": np.zeros(N)}),  # prepared without one
        (1, {"activation": np.full(3, 1.2)}),
        (True, {"ref": np.zeros(3)}),
        ((True, 0), {"ref": np.zeros(3)}),
    ],
)
def test_update_validates_as_the_constructors(index: object, kw: dict) -> None:
    prepared, _ = _prepared()
    with pytest.raises(contopt.InputError):
        prepared.update(index, **kw)


@pytest.mark.parametrize(
    "where, value",
    [("activation", np.nan), ("activation", 1.7), ("activation", -0.5), ("ref", np.inf)],
)
@pytest.mark.parametrize("law", ["pinv", "continuous", "hqp"])
def test_in_place_writes_after_update_are_refused(where: str, value: float, law: str) -> None:
    names = contopt.available_solvers()
    name = law if law != "hqp" else next((s for s in names if s.startswith("hqp-")), None)
    if name is None:
        pytest.skip("no hqp backend")
    prepared, stack = _prepared()
    solver = contopt.make_solver(name)
    solver.solve_velocity(prepared)
    arr = np.array(getattr(stack[1], where))
    prepared.update(1, **{where: arr})
    arr[0] = value  # written in place after the update
    with pytest.raises(contopt.InputError, match="in place"):
        solver.solve_velocity(prepared)


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_update_with_the_same_array_changed_in_place(path: str) -> None:
    """The NumPy paths kept the old stacked J of the inequality (dq off by 1.67)."""
    if path == "compiled" and not compiled.available():
        pytest.skip("numba not installed")
    rng = np.random.default_rng(4)
    J = rng.standard_normal((2, N))
    ineq = contopt.Inequality(J, [0.95, -0.95], -1.0, 1.0, buffer=0.2)
    stack = [ineq, Task(rng.standard_normal((2, N)), rng.standard_normal(2))]
    for law in ("pinv", "continuous"):
        prepared = PreparedStack(stack)
        solver = contopt.make_solver(law, path=path)
        solver.solve_velocity(prepared)
        Jk = prepared.entry(0).J
        Jk[:] = rng.standard_normal((2, N))
        prepared.update(0, J=Jk)
        got = solver.solve_velocity(prepared).dq
        fresh = [contopt.Inequality(Jk.copy(), [0.95, -0.95], -1.0, 1.0, buffer=0.2), stack[1]]
        want = contopt.make_solver(law, path="numpy").solve_velocity(fresh).dq
        np.testing.assert_allclose(got, want, atol=1e-10)
