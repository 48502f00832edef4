"""The compiled path of the continuous law: selection, fall-backs, agreement."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt.exceptions import InputError, MissingDependency
from contopt.inverse import InverseOptions
from contopt.solvers import compiled
from contopt.stack import Inequality, Task

needs_numba = pytest.mark.skipif(not compiled.available(), reason="numba not installed")


def _stack(rng: np.random.Generator, n: int = 7, k: int = 3) -> list:
    q = rng.uniform(-1.0, 1.0, n)
    lo, up = q - 2.0, q + 2.0
    lo[:k] = q[:k] - rng.uniform(0.02, 0.18, k)  # k joints inside their bands
    return [
        Inequality(np.eye(n), q, lo, up, buffer=0.2, gain=10.0),
        Task(rng.standard_normal((3, n)), rng.standard_normal(3)),
        Task(rng.standard_normal((2, n)), rng.standard_normal(2), rng.uniform(0, 1, 2)),
        Task(np.eye(n), -q),
    ]


def test_path_is_checked() -> None:
    with pytest.raises(InputError, match="path"):
        contopt.make_solver("continuous", path="fast")


def test_compiled_path_needs_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compiled, "available", lambda: False)
    with pytest.raises(MissingDependency, match="numba"):
        contopt.make_solver("continuous", path="compiled")
    assert contopt.make_solver("continuous").compiled is False  # auto: the reference


@needs_numba
@pytest.mark.parametrize("damping", [0.0, 0.05])
def test_compiled_equals_reference(damping: float) -> None:
    opts = InverseOptions(damping=damping)
    fast = contopt.make_solver("continuous", path="compiled", options=opts)
    ref = contopt.make_solver("continuous", path="numpy", options=opts)
    assert fast.compiled and not ref.compiled
    rng = np.random.default_rng(3)
    A = np.eye(7) + 0.1 * np.ones((7, 7))
    for _ in range(20):
        stack = _stack(rng)
        a, b = fast.solve_velocity(stack), ref.solve_velocity(stack)
        np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e-12 * (1 + np.abs(b.dq).max()))
        for P, Q in zip(a.projectors, b.projectors, strict=True):
            np.testing.assert_allclose(P, Q, rtol=0, atol=1e-12)
        ta, tb = fast.solve_torque(stack, A).tau, ref.solve_torque(stack, A).tau
        np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-12 * (1 + np.abs(tb).max()))


@needs_numba
def test_too_many_subsets_runs_on_the_reference() -> None:
    # 12 coupled partial rows: 2^12 subsets over a cap of 2^8; the compiled kernel
    # stops and the NumPy path (which splits coupled rows into components) answers
    rng = np.random.default_rng(0)
    J = rng.standard_normal((12, 14))
    h = rng.uniform(0.2, 0.8, 12)
    opts = InverseOptions(max_subsets=1 << 8)
    stack = [Task(J, rng.standard_normal(12), h), Task(np.eye(14), np.zeros(14))]
    out = compiled.continuous_hierarchy_compiled(
        [J, np.eye(14)], [stack[0].ref, np.zeros(14)], [h, None], opts
    )
    assert out is None
    fast = contopt.make_solver("continuous", path="compiled", options=opts)
    ref = contopt.make_solver("continuous", path="numpy", options=opts)
    try:
        expected = ref.solve_velocity(stack).dq
    except contopt.exceptions.EnumerationTooLarge:
        with pytest.raises(contopt.exceptions.EnumerationTooLarge):
            fast.solve_velocity(stack)
    else:
        np.testing.assert_allclose(fast.solve_velocity(stack).dq, expected, atol=1e-12)


@needs_numba
def test_eigh_beside_the_span_is_eigh() -> None:
    """The kernel's eigen-decomposition of a P equal to I off a small span W gives the
    eigenvalues and the spectral projectors of a full ``eigh`` (the basis inside the
    eigenspace of 1 is free: compared through the projectors)."""
    from contopt.solvers._kernels import _eigh_beside

    rng = np.random.default_rng(5)
    n, w = 30, 6
    Wc = rng.standard_normal((n, w))
    Wc[:, 5] = Wc[:, 0] + Wc[:, 1]  # a dependent column: the basis still covers W
    Q, _ = np.linalg.qr(Wc[:, :5])
    sig = np.array([0.0, 0.0, 0.3, 0.55, 0.9])
    P = np.eye(n) - Q @ np.diag(1.0 - sig) @ Q.T
    s, U = _eigh_beside(P, Wc)
    want = np.linalg.eigvalsh(P)
    np.testing.assert_allclose(np.sort(s), want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(U.T @ U, np.eye(n), rtol=0, atol=1e-13)
    np.testing.assert_allclose((U * s) @ U.T, P, rtol=0, atol=1e-14)
    assert (s[:2] == np.sort(s)[:2]).all()  # the zeros first, as the kernel expects


@needs_numba
@pytest.mark.parametrize(("n", "seed"), [(n, s) for n in (16, 28, 56) for s in range(4)])
def test_compiled_equals_reference_on_long_chains(n: int, seed: int) -> None:
    """Chains where the compiled hierarchy takes the small eigen-decomposition (n >= 16,
    the span acted on at most half of n): the same answer and projectors as the NumPy
    reference, which takes the full one."""
    rng = np.random.default_rng([n, seed])
    q = rng.uniform(-1.0, 1.0, n)
    lo, up = q - 2.0, q + 2.0
    lo[:2] = q[:2] - rng.uniform(0.02, 0.18, 2)  # two joints in their bands
    stack = [
        Inequality(np.eye(n), q, lo, up, buffer=0.2, gain=10.0),
        Task(rng.standard_normal((3, n)), rng.standard_normal(3)),
        Task(rng.standard_normal((6, n)), rng.standard_normal(6), rng.uniform(0, 1, 6)),
        Task(rng.standard_normal((2, n)), rng.standard_normal(2)),
        Task(np.eye(n), -q),
    ]
    a = contopt.make_solver("continuous", path="compiled").solve_velocity(stack)
    b = contopt.make_solver("continuous", path="numpy").solve_velocity(stack)
    scale = 1.0 + np.abs(b.dq).max()
    np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e-12 * scale)
    for Pa, Pb in zip(a.projectors, b.projectors, strict=True):
        np.testing.assert_allclose(Pa, Pb, rtol=0, atol=1e-12)
