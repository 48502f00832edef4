"""Unit tests of the operators: errors, tolerances, damping and the cost structure."""

import warnings

import numpy as np
import pytest

import contopt
from contopt import inverse as inv
from contopt.verification.reference import literal_continuous_inverse, pinv_activated

RNG = np.random.default_rng(12345)


def test_transition_exact_ends_without_warnings():
    x = np.array([-1.0, 0.0, 1e-300, 0.5, 1.0 - 1e-16, 1.0, 2.0, np.inf, -np.inf])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f = contopt.transition(x, 1.0)
    assert f[0] == 0.0 and f[1] == 0.0 and f[5] == 1.0 and f[6] == 1.0
    assert f[7] == 1.0 and f[8] == 0.0
    assert f[3] == 0.5


def test_transition_rejects_bad_beta_and_nan():
    with pytest.raises(contopt.InputError, match="beta"):
        contopt.transition([0.1], 0.0)
    with pytest.raises(contopt.InputError, match="x"):
        contopt.transition([np.nan], 1.0)


def test_joint_limit_activation_is_eq_33():
    q_min, q_max, beta = np.array([-1.0]), np.array([3.0]), 0.4
    qs = np.linspace(-2, 4, 301)
    h = np.array([contopt.joint_limit_activation([q], q_min, q_max, beta)[0] for q in qs])
    e = 2 * (qs - q_min) / (q_max - q_min) - 1
    f = lambda x: contopt.transition(x, beta)  # noqa: E731
    ref = np.where(
        (e < -1) | (e > 1),
        1.0,
        np.where(e <= -1 + beta, f(beta - 1 - e), np.where(e >= 1 - beta, f(beta - 1 + e), 0.0)),
    )
    np.testing.assert_allclose(h, ref, atol=1e-15)
    # the general form in the units of e gives the same on each side
    lo, up = contopt.bound_activations(qs, -1.0, 3.0, beta * 2.0)
    np.testing.assert_allclose(np.maximum(lo, up), ref, atol=1e-12)


def test_joint_limit_activation_errors():
    with pytest.raises(contopt.InputError, match="q_min/q_max"):
        contopt.joint_limit_activation([0.0], [1.0], [0.0], 0.1)
    with pytest.raises(contopt.InputError, match="beta"):
        contopt.joint_limit_activation([0.0], [-1.0], [1.0], 1.5)


@pytest.mark.parametrize(
    "J,h,match",
    [
        (np.ones((3, 2)), np.ones(2), "h"),
        (np.ones(3), np.ones(3), "J"),
        (np.array([[np.nan, 1.0]]), np.ones(1), "J"),
        (np.ones((2, 2)), np.array([0.5, 1.2]), r"h: expected activations in \[0, 1\]"),
        (np.ones((2, 2)), np.array([0.5, -1e-3]), "h"),
        (np.ones((2, 2)), np.array([0.5, np.inf]), "h"),
    ],
)
def test_continuous_inverse_bad_input(J, h, match):
    with pytest.raises(contopt.InputError, match=match):
        contopt.continuous_inverse(J, h)


def test_symmetric_activation_errors():
    J = RNG.standard_normal((3, 4))
    W = np.eye(3)
    W[0, 1] = 0.3
    with pytest.raises(contopt.InputError, match="W: expected a symmetric"):
        contopt.continuous_inverse_left(J, W)
    with pytest.raises(contopt.InputError, match="eigenvalues in"):
        contopt.continuous_inverse_left(J, 1.5 * np.eye(3))
    with pytest.raises(contopt.InputError, match="W"):
        contopt.continuous_inverse_right(J, np.eye(3))
    # within the stated tolerance: accepted and clipped
    contopt.continuous_inverse_left(J, (1 + 1e-12) * np.eye(3))


def test_rank_tolerance_cuts_round_off_rows():
    J = np.array([[1.0, 0.0], [0.0, 1e-13]])
    X = contopt.continuous_inverse(J, np.array([1.0, 0.5]))
    assert np.abs(X).max() <= 1.0 + 1e-12  # the 1e-13 row is below rcond * ||J||_F
    X2 = contopt.continuous_inverse(J, np.array([1.0, 0.5]), rcond=1e-16)
    assert np.abs(X2).max() > 1e12  # a looser tolerance inverts it, as numpy's pinv would


def test_damping_bounds_the_inverse_near_singularity():
    eps = 1e-7
    J = np.array([[1.0, 0.0], [1.0, eps]])
    h = np.array([1.0, 0.7])
    plain = contopt.continuous_inverse(J, h)
    damped = contopt.continuous_inverse(J, h, damping=1e-2)
    assert np.abs(plain).max() > 1e6
    assert np.abs(damped).max() < 1e2
    # damping -> 0 recovers the exact form
    np.testing.assert_allclose(
        contopt.continuous_inverse(J, h, damping=1e-14), plain, rtol=1e-6, atol=1e-6
    )


def _spy_kernels(monkeypatch):
    """Record each subset factorisation as ``(kernel, subsets)``: ``"pinv"`` (one
    matrix), ``"svd"`` (a batch), ``"rows"`` / ``"cols"`` (a Gram kernel that answered)."""
    calls = []
    orig = inv.batched_pinv
    orig_rows, orig_cols = inv._gram_rows, inv._gram_cols

    def spy(M, tol, damping):
        calls.append(("svd", M.shape[0]) if M.ndim == 3 else ("pinv", 1))
        return orig(M, tol, damping)

    def gram(kind, fn):
        def spied(M, *args):
            out = fn(M, *args)
            if out is not None:
                calls.append((kind, M.shape[0]))
            return out

        return spied

    orig_mix = inv.svd_mixture

    def spy_mix(M, w, tol, damping, proj):
        calls.append(("svd", M.shape[0]) if M.shape[0] > 1 else ("pinv", 1))
        return orig_mix(M, w, tol, damping, proj)

    monkeypatch.setattr(inv, "batched_pinv", spy)
    monkeypatch.setattr(inv, "svd_mixture", spy_mix)
    monkeypatch.setattr(inv, "_gram_rows", gram("rows", orig_rows))
    monkeypatch.setattr(inv, "_gram_cols", gram("cols", orig_cols))
    return calls


def _subsets(calls):
    """How many subset matrices were factorised."""
    return sum(n for _, n in calls)


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_cost_is_two_to_the_partial_coupled_rows(monkeypatch, k):
    m, n = 10, 7
    J = RNG.standard_normal((m, n))
    h = np.zeros(m)
    h[:3] = 1.0
    h[3 : 3 + k] = RNG.uniform(0.1, 0.9, k)
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    assert _subsets(calls) == (1 << k if k else 1)
    np.testing.assert_allclose(X, literal_continuous_inverse(J, h), atol=1e-9)


def test_orthogonal_groups_add_costs(monkeypatch):
    # three mutually orthogonal groups of 2 coupled partial rows each: 3 * 4 subsets, not 2^6
    J = np.zeros((6, 6))
    for g in range(3):
        J[2 * g : 2 * g + 2, 2 * g : 2 * g + 2] = RNG.standard_normal((2, 2))
    h = RNG.uniform(0.1, 0.9, 6)
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    assert _subsets(calls) == 3 * 4
    np.testing.assert_allclose(X, literal_continuous_inverse(J, h), atol=1e-10)


def test_orthonormal_rows_are_linear_in_h(monkeypatch):
    J = np.vstack([np.eye(7), np.eye(7)])  # joint-limit rows, lower and upper
    h = np.zeros(14)
    h[[0, 3, 12]] = [0.2, 1.0, 0.6]
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    assert _subsets(calls) <= 1  # only the fully active row, no enumeration
    np.testing.assert_allclose(X, J.T * h, atol=1e-15)


def test_enumeration_cap():
    J = RNG.standard_normal((12, 12))
    with pytest.raises(contopt.EnumerationTooLarge):
        contopt.continuous_inverse(J, np.full(12, 0.5), max_subsets=1024)


def test_pinv_operator_jumps_where_continuous_does_not():
    J = np.array([[1.0, 0.0], [1.0, 1.0]])
    for eps in (1e-3, 1e-6, 1e-9):
        h = np.array([1.0, eps])
        jump_bad = np.abs(pinv_activated(J, h) - pinv_activated(J, np.array([1.0, 0.0]))).max()
        jump_ok = np.abs(
            contopt.continuous_inverse(J, h) - contopt.continuous_inverse(J, np.array([1.0, 0.0]))
        ).max()
        assert jump_bad > 0.5
        assert jump_ok < 3 * eps


def test_repeated_eigenvalue_depends_on_basis():
    """Documented limitation of eq. (13): at W = 0.5 I two eigenbases give two answers."""
    J = np.array([[1.0, 0.0]])
    # the right-activated inverse through the canonical basis (diagonal W)
    canonical = contopt.continuous_inverse_right(J, 0.5 * np.eye(2))
    c = s = np.sqrt(0.5)
    U = np.array([[c, -s], [s, c]])
    X, _ = inv.activated_inverse(J @ U, None, np.array([0.5, 0.5]), want_proj=False)
    rotated = U @ X
    np.testing.assert_allclose(canonical, [[0.5], [0.0]], atol=1e-15)
    np.testing.assert_allclose(rotated, [[0.75], [0.0]], atol=1e-12)


def test_null_space_projector_is_mixture_of_projectors():
    J = RNG.standard_normal((3, 5))
    h = np.array([0.3, 1.0, 0.0])
    P = contopt.null_space_projector(J, h)
    ref = 0.7 * (np.eye(5) - np.linalg.pinv(J[[1]]) @ J[[1]]) + 0.3 * (
        np.eye(5) - np.linalg.pinv(J[[0, 1]]) @ J[[0, 1]]
    )
    np.testing.assert_allclose(P, ref, atol=1e-12)


def _kernels(calls):
    """The kernel of each enumeration: 'svd', 'rows' or 'cols'."""
    return [k for k, _ in calls if k != "pinv"]


@pytest.mark.parametrize("cond", [1.0, 1e2, 1e5, 1e9])
def test_gram_kernels_fall_back_to_the_svd_when_ill_conditioned(monkeypatch, cond):
    # rows of a 3 x 7 matrix with singular values 1 .. 1/cond, two of them partial
    U, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    V, _ = np.linalg.qr(RNG.standard_normal((7, 3)))
    J = U @ np.diag([1.0, 0.5, 1.0 / cond]) @ V.T
    h = np.array([1.0, 0.4, 0.7])
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    ref = literal_continuous_inverse(J, h)
    assert _kernels(calls) == (["rows"] if cond < 1e3 else ["svd"])
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize(("cond", "kernel"), [(1.0, "cols"), (1e5, "svd")])
def test_column_gram_kernel_matches_the_literal_form(monkeypatch, cond, kernel):
    # a tall 7 x 3 matrix activated on its rows: the 4 rows always in span R^3 (cols kernel)
    U, _ = np.linalg.qr(RNG.standard_normal((7, 3)))
    V, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    J = U @ np.diag([1.0, 0.3, 1.0 / cond]) @ V.T
    h = np.array([1.0, 1.0, 1.0, 1.0, 0.2, 0.5, 0.9])
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    ref = literal_continuous_inverse(J, h)
    assert _kernels(calls) == [kernel]
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_gram_kernel_with_a_singular_subset_takes_the_svd(monkeypatch):
    # rows 0 and 1 equal: the subset holding both is singular, LAPACK refuses the inverse
    J = RNG.standard_normal((3, 6))
    J[1] = J[0]
    h = np.array([1.0, 0.5, 0.5])
    calls = _spy_kernels(monkeypatch)
    X = contopt.continuous_inverse(J, h)
    assert _kernels(calls) == ["svd"]
    np.testing.assert_allclose(X, literal_continuous_inverse(J, h), atol=1e-10)


# ---------------------------------------------------------------------- homogeneity
_HOMOGENEOUS_CASES = [
    (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]]), np.array([0.5, 0.3])),
    (np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), np.array([1.0, 1.0])),  # duplicate rows
    (np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), np.array([0.7, 0.2])),
    (np.random.default_rng(3).normal(size=(4, 7)), np.array([1.0, 0.6, 0.0, 0.25])),
]
# from far below the square root of the smallest normal double (where squared norms
# underflow) to the largest accepted entry (MAX_MAGNITUDE = 1e300)
_EXPONENTS = (-300, -250, -200, -170, -160, -155, -100, -50, -8, 8, 30, 45, 100, 160, 200, 299)
_SCALES = [10.0**e for e in _EXPONENTS]


@pytest.mark.parametrize("case", range(len(_HOMOGENEOUS_CASES)))
def test_operators_are_homogeneous_over_the_double_range(case):
    """``c X(cJ) = X(J)`` and ``P(cJ) = P(J)`` for every undamped operator."""
    J, h = _HOMOGENEOUS_CASES[case]
    W = np.diag(h)
    Wc = np.diag(np.linspace(1.0, 0.2, J.shape[1]))
    ref = {
        "inverse": contopt.continuous_inverse(J, h),
        "left": contopt.continuous_inverse_left(J, W),
        "right": contopt.continuous_inverse_right(J, Wc),
        "projector": contopt.null_space_projector(J, h),
    }
    for c in _SCALES:
        got = {
            "inverse": c * contopt.continuous_inverse(c * J, h),
            "left": c * contopt.continuous_inverse_left(c * J, W),
            "right": c * contopt.continuous_inverse_right(c * J, Wc),
            "projector": contopt.null_space_projector(c * J, h),
        }
        for key, value in got.items():
            err = np.abs(value - ref[key]).max() / max(1.0, np.abs(ref[key]).max())
            assert err < 1e-12, f"{key} at c = {c:g}: {err:.3g}"


def test_an_unrepresentable_inverse_is_a_named_error():
    J0 = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]])
    J = J0 * 1e-310  # subnormal entries
    with pytest.raises(contopt.InputError, match="J: expected a matrix whose inverse is"):
        contopt.continuous_inverse(J, [0.5, 0.3])
    # the projector is scale-invariant: representable at any scale
    P = contopt.null_space_projector(J, [0.5, 0.3])
    np.testing.assert_allclose(P, contopt.null_space_projector(J0, [0.5, 0.3]), rtol=0, atol=1e-9)


def _near_singular_draws():
    """40 draws of a 6 x 3 J of singular values 1, 1e-3 and 1e-9..1e-5 with fractional h,
    each with the literal mixture of its subsets' null-space projectors (each subset's
    from its SVD)."""
    import itertools

    rng = np.random.default_rng(3)
    for _ in range(40):
        U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        J = U[:, :3] @ np.diag([1.0, 1e-3, 10.0 ** rng.uniform(-9, -5)]) @ V.T
        h = rng.uniform(0.05, 0.95, 6)
        tol = inv.RCOND * np.linalg.norm(J)
        ref = np.zeros((3, 3))
        for S in itertools.product([0, 1], repeat=6):
            w = np.prod([hi if si else 1 - hi for hi, si in zip(h, S, strict=True)])
            _, s, vt = np.linalg.svd(J * np.array(S)[:, None])
            Vk = vt[: int((s > tol).sum())]
            ref += w * (np.eye(3) - Vk.T @ Vk)
        yield J, h, ref


def test_null_space_projector_near_singular_is_the_mixture():
    """On the near-singular draws, the projector of eq. (10) equals the literal mixture
    to round-off. Computed as I - X J it was off by up to 39 (eps * cond^2)."""
    worst = 0.0
    for J, h, ref in _near_singular_draws():
        P = contopt.null_space_projector(J, h)
        worst = max(worst, float(np.abs(P - ref).max()))
        ev = np.linalg.eigvalsh(P)
        assert ev.min() > -1e-12 and ev.max() < 1 + 1e-12
    assert worst < 1e-12, worst


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_hierarchy_projector_near_singular_is_the_mixture(path):
    """The continuous law's own projector (eq. (16) as implemented, the mixture Z of
    activated_inverse and of the compiled kernels) on the near-singular draws equals the
    literal mixture of the subsets' null-space projectors. Taken as X B it was 2.8e-4
    off on these draws; each SVD subset's projector now comes from its orthonormal basis
    (the compiled kernels' well-conditioned subsets, cond < 1e4, through their Gram
    matrix: 1e-12)."""
    from contopt.solvers import compiled
    from contopt.solvers.continuous import continuous_hierarchy

    if path == "compiled" and not compiled.available():
        pytest.skip("numba not installed")
    worst = 0.0
    for J, h, ref in _near_singular_draws():
        if path == "numpy":
            P = continuous_hierarchy([J], [np.zeros(6)], [h])[1][0]
        else:
            out = compiled.continuous_hierarchy_compiled([J], [np.zeros(6)], [h], inv.DEFAULT)
            assert out is not None
            P = out[1][0]
        worst = max(worst, float(np.abs(P - ref).max()))
    assert worst < 1e-11, worst


@pytest.mark.parametrize("case", range(len(_HOMOGENEOUS_CASES)))
def test_damped_operators_over_the_double_range(case):
    """``X_lam(cJ) = X_{lam/c}(J) / c`` and ``P_lam(cJ) = P_{lam/c}(J)``: the damped
    operators computed on 2^k J with the damping 2^k lam, whatever the two magnitudes
    (the squares overflowed past entries of about 1e150; entries of 1e-200 under a
    damping of 1e-10 gave 0 for an inverse of about 1e-180)."""
    J, h = _HOMOGENEOUS_CASES[case]
    W = np.diag(h)
    for c in (1e-300, 1e-200, 1e-100, 1.0, 1e100, 1e200, 1e299):
        for lam in (1e-300, 1e-10, 0.1, 1e10, 1e300):
            r = lam / c
            if not 1e-250 < r < 1e250:
                continue
            ref = contopt.continuous_inverse(J, h, damping=r)
            X = contopt.continuous_inverse(c * J, h, damping=lam)
            if np.abs(ref).max() / c > 1e-290:  # the answer is a normal double
                err = np.abs(c * X - ref).max() / np.abs(ref).max()
                assert err < 1e-12, (c, lam, err)
            P = contopt.null_space_projector(c * J, h, damping=lam)
            assert np.abs(P - contopt.null_space_projector(J, h, damping=r)).max() < 1e-12
            L = contopt.continuous_inverse_left(c * J, W, damping=lam)
            assert np.isfinite(L).all()
