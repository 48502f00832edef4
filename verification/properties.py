r"""Properties of the continuous inverse, as plain functions.

Each ``check_*`` takes an operator (a callable with the signature of
:func:`contopt.continuous_inverse`) and an instance, returns the measured figures and
raises :class:`PropertyFailure` when the property does not hold, so a researcher can
run them on an operator of their own::

    from contopt.verification import properties as pr
    pr.check_continuity(my_inverse, J, h0, h1)

Tolerances are scaled to the instance through :func:`inverse_scale`, the largest
norm of a subset pseudo-inverse :math:`\max_S \|J_S^+\|_2` (the conditioning the
operator inherits).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from contopt.activation import transition
from contopt.inverse import RCOND, batched_pinv
from contopt.verification.reference import (
    binary_reference,
    literal_continuous_inverse,
    subset_pinvs,
)

FloatArray = np.ndarray
Operator = Callable[[FloatArray, FloatArray], FloatArray]


class PropertyFailure(AssertionError):
    """A property does not hold; the message gives the measured figures."""


def _fail(msg: str, **figures: Any) -> None:
    detail = ", ".join(
        f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in figures.items()
    )
    raise PropertyFailure(f"{msg} ({detail})")


def inverse_scale(J: FloatArray, rcond: float = RCOND) -> float:
    """max over row subsets S of ||pinv(J_S)||_2 (at least 1)."""
    P = subset_pinvs(J, rcond)
    return max(1.0, float(np.linalg.norm(P, ord=2, axis=(1, 2)).max(initial=0.0)))


#: Instances whose subset pseudo-inverses exceed this norm are outside the suite's
#: range (the strategies filter them): beyond it round-off dominates every check.
MAX_SCALE = 1e6


def _tol(J: FloatArray, rel: float = 1e-11) -> float:
    """Round-off bound eps * kappa * ||X|| with kappa = s ||J||, with a margin."""
    s = inverse_scale(J)
    return rel * s * s * max(1.0, float(np.linalg.norm(J, 2))) + 1e-13


# ------------------------------------------------------------------ 1. binary equality
def check_binary_equality(op: Operator, J: FloatArray, h: FloatArray) -> dict[str, float]:
    """At binary h, ``op(J, h) = (HJ)^+ H``; at h = 1, ``op(J, 1) = J^+``."""
    hb = (h > 0.5).astype(float)
    tol = _tol(J)
    err = float(np.abs(op(J, hb) - binary_reference(J, hb)).max(initial=0.0))
    err_full = float(
        np.abs(op(J, np.ones(J.shape[0])) - binary_reference(J, np.ones(J.shape[0]))).max()
    )
    if err > tol or err_full > tol:
        _fail("op(J, h) differs from (HJ)^+ H at binary h", err=err, err_identity=err_full, tol=tol)
    return {"err": err, "err_identity": err_full, "tol": tol}


# ------------------------------------------------------------------ 2. literal form
def check_matches_literal(op: Operator, J: FloatArray, h: FloatArray) -> dict[str, float]:
    """``op(J, h)`` equals the literal sum over all 2^m subsets, eqs. (7)-(8)."""
    tol = _tol(J)
    ref = literal_continuous_inverse(J, h, method="recursion" if J.shape[0] <= 6 else "mobius")
    err = float(np.abs(op(J, h) - ref).max(initial=0.0))
    if err > tol:
        _fail("op(J, h) differs from the literal form (7)-(8)", err=err, tol=tol)
    return {"err": err, "tol": tol}


# ------------------------------------------------------------------ 2b. homogeneity
def check_homogeneity(
    op: Operator, J: FloatArray, h: FloatArray, exponent: int
) -> dict[str, float]:
    """``c op(cJ, h) = op(J, h)`` at ``c = 10^exponent``: the undamped inverse is
    homogeneous of degree -1, over the whole double range (its rank tolerance is
    relative, so a change of units changes nothing)."""
    c = 10.0**exponent
    tol = _tol(J)
    ref = op(J, h)
    err = float(np.abs(c * op(c * J, h) - ref).max(initial=0.0))
    if not err <= tol:  # NaN fails too
        _fail("c op(cJ, h) differs from op(J, h)", err=err, tol=tol, c=c)
    return {"err": err, "tol": tol}


# ------------------------------------------------------------------ 3. continuity
def lipschitz_modulus(J: FloatArray, rcond: float = RCOND) -> float:
    r"""Stated modulus :math:`L = \max_{S, i\notin S}\|J^+_{S\cup i} - J^+_S\|_2`.

    The continuous inverse is affine in each :math:`h_i` with slope
    :math:`\sum_{S\not\ni i} w_S(h_{-i})(J^+_{S\cup i} - J^+_S)`, a convex combination,
    hence :math:`\|X(h) - X(h')\|_2 \le L\,\|h - h'\|_1` for all h, h'.
    """
    m = J.shape[0]
    P = subset_pinvs(J, rcond)
    idx = np.arange(1 << m)
    L = 0.0
    for i in range(m):
        without = idx[(idx >> i) & 1 == 0]
        d = P[without | (1 << i)] - P[without]
        L = max(L, float(np.linalg.norm(d, ord=2, axis=(1, 2)).max(initial=0.0)))
    return L


def check_continuity(
    op: Operator, J: FloatArray, h0: FloatArray, h1: FloatArray, steps: int = 64
) -> dict[str, float]:
    r"""Along :math:`h(t) = h_0 + t(h_1 - h_0)`, :math:`\|\Delta X\|_2 \le L\|\Delta h\|_1`.

    The path is sampled on a grid refined geometrically near t = 0 (where rows leave
    zero and the plain pseudo-inverse jumps). Returns the modulus L and the largest
    measured ratio.
    """
    L = lipschitz_modulus(J)
    ts = np.unique(
        np.concatenate([np.linspace(0.0, 1.0, steps), np.geomspace(1e-9, 1.0 / steps, 12)])
    )
    Xs = [op(J, h0 + t * (h1 - h0)) for t in ts]
    worst = 0.0
    for k in range(1, len(ts)):
        dh = float(np.abs((ts[k] - ts[k - 1]) * (h1 - h0)).sum())
        if dh == 0.0:
            continue
        dX = float(np.linalg.norm(Xs[k] - Xs[k - 1], 2))
        worst = max(worst, dX / dh)
        slack = 1e-7 * max(1.0, L) + 1e-9 * inverse_scale(J) / dh
        if dX > L * dh * (1 + 1e-6) + slack * dh:
            _fail(
                "output jumps along the activation path",
                t=float(ts[k - 1]),
                jump=dX,
                dh=dh,
                ratio=dX / dh,
                modulus=L,
            )
    return {"modulus": L, "max_ratio": worst}


def check_continuity_refinement(
    fn: Callable[[float], FloatArray],
    steps: int = 16,
    bisections: int = 40,
    candidates: int = 3,
    eps: float = 1e-7,
) -> dict[str, float]:
    r"""Black-box continuity of ``t -> fn(t)`` on [0, 1], for stacks without a modulus.

    The path is sampled on ``steps`` intervals; the ``candidates`` intervals with the
    largest change are bisected ``bisections`` times, each time keeping the half that
    changes most. A continuous map changes by at most its modulus times the final
    width (:math:`2^{-40}` of a step); a jump keeps its size. The check fails when the
    change across the final interval is still above a tenth of the interval's initial
    change and above ``eps * (1 + max |fn|)`` (round-off).
    """
    ts = np.linspace(0.0, 1.0, steps + 1)
    vals = [fn(float(t)) for t in ts]
    size = max(float(np.abs(v).max()) for v in vals)
    d = np.array([float(np.abs(vals[k] - vals[k - 1]).max()) for k in range(1, len(vals))])
    worst = 0.0
    for k in np.argsort(d)[::-1][:candidates]:
        a, b = float(ts[k]), float(ts[k + 1])
        fa, fb = vals[k], vals[k + 1]
        start = float(d[k])
        for _ in range(bisections):
            mid = 0.5 * (a + b)
            fm = fn(mid)
            if float(np.abs(fm - fa).max()) >= float(np.abs(fb - fm).max()):
                b, fb = mid, fm
            else:
                a, fa = mid, fm
        final = float(np.abs(fb - fa).max())
        worst = max(worst, final)
        if final > 0.1 * start and final > eps * (1.0 + size):
            _fail("output jumps along the path", jump=final, t=a, width=b - a)
    return {"largest_step": float(d.max(initial=0.0)), "residual_jump": worst}


# ------------------------------------------------------------------ 4. left/right forms
def _pinv_abs(M: FloatArray, scale: float) -> FloatArray:
    """Pseudo-inverse with the library's absolute cut-off ``RCOND * scale``.

    numpy's relative ``rcond`` inverts a product such as ``J W`` whose entries are all
    round-off (1e-17) and returns 1e16: the cut-off must refer to the factors' size.
    """
    return batched_pinv(M, RCOND * scale, 0.0)


LeftOp = Callable[[FloatArray, FloatArray], FloatArray]


def check_left_projector(op_left: LeftOp, Q: FloatArray, W: FloatArray) -> dict[str, float]:
    """At an orthogonal projector W, ``Q^{(+)W} = pinv(W Q) W`` (eqs. (12)-(13))."""
    tol = _tol(Q, 1e-8)
    ref = _pinv_abs(W @ Q, float(np.linalg.norm(Q))) @ W
    err = float(np.abs(op_left(Q, W) - ref).max(initial=0.0))
    if err > tol:
        _fail("left form differs from pinv(W Q) W at a projector", err=err, tol=tol)
    return {"err": err, "tol": tol}


def check_right_projector(op_right: LeftOp, J: FloatArray, W: FloatArray) -> dict[str, float]:
    """At an orthogonal projector W, ``J^{W(+)} = W pinv(J W)`` (eq. (14))."""
    tol = _tol(J, 1e-8)
    ref = W @ _pinv_abs(J @ W, float(np.linalg.norm(J)))
    err = float(np.abs(op_right(J, W) - ref).max(initial=0.0))
    if err > tol:
        _fail("right form differs from W pinv(J W) at a projector", err=err, tol=tol)
    return {"err": err, "tol": tol}


# ------------------------------------------------------------------ 5. projector
def check_projector(op: Operator, J: FloatArray, h: FloatArray) -> dict[str, float]:
    """``P = I - op(J, h) J`` is symmetric with eigenvalues in [0, 1]."""
    n = J.shape[1]
    P = np.eye(n) - op(J, h) @ J
    tol = _tol(J)
    asym = float(np.abs(P - P.T).max(initial=0.0))
    ev = np.linalg.eigvalsh(0.5 * (P + P.T))
    lo, hi = float(ev.min()), float(ev.max())
    if asym > tol or lo < -tol or hi > 1 + tol:
        _fail(
            "I - op(J, h) J is not a symmetric matrix with spectrum in [0, 1]",
            asymmetry=asym,
            eig_min=lo,
            eig_max=hi,
            tol=tol,
        )
    return {"asymmetry": asym, "eig_min": lo, "eig_max": hi}


# ------------------------------------------------------------------ 6. realisation
def check_realisation(
    op: Operator, J: FloatArray, h: FloatArray, v: FloatArray
) -> dict[str, float]:
    """Rows with h_i = 1 are realised exactly (when the active rows are independent);
    rows with h_i = 0 are ignored (their column of the inverse is zero)."""
    X = op(J, h)
    tol = _tol(J)
    off = h == 0.0
    ignored = float(np.abs(X[:, off]).max(initial=0.0))
    if ignored > tol:
        _fail("a row with h_i = 0 is not ignored", column_norm=ignored, tol=tol)
    full = h == 1.0
    active = h > 0.0
    realised = 0.0
    if full.any() and np.linalg.matrix_rank(J[active], tol=1e-8) == int(active.sum()):
        realised = float(np.abs((J @ (X @ v))[full] - v[full]).max())
        if realised > tol * max(1.0, float(np.abs(v).max())):
            _fail("a row with h_i = 1 is not realised exactly", err=realised, tol=tol)
    return {"ignored": ignored, "realised_err": realised}


# ------------------------------------------------------------------ 7. transition
def check_transition(beta: float, xs: FloatArray) -> dict[str, float]:
    """f_beta: values in [0, 1], exact 0/1 outside, monotone, f(beta/2) = 1/2,
    f(beta - x) = 1 - f(x), and flat at both ends (f(x) <= (x/beta)^4 near 0)."""
    f = transition(xs, beta)
    if (f < 0).any() or (f > 1).any():
        _fail("f_beta leaves [0, 1]", min=float(f.min()), max=float(f.max()))
    if (f[xs <= 0] != 0).any() or (f[xs >= beta] != 1).any():
        _fail("f_beta is not exactly 0 / 1 outside (0, beta)")
    order = np.argsort(xs)
    if (np.diff(f[order]) < -1e-15).any():
        _fail("f_beta is not monotone")
    mid = float(transition(beta / 2, beta))
    if abs(mid - 0.5) > 1e-15:
        _fail("f_beta(beta/2) != 1/2", value=mid)
    sym = float(np.abs(transition(beta - xs, beta) - (1 - f)).max(initial=0.0))
    if sym > 1e-12:
        _fail("f_beta(beta - x) != 1 - f_beta(x)", err=sym)
    t = np.linspace(1e-4, 0.15, 50) * beta
    flat0 = transition(t, beta) - (t / beta) ** 4
    flat1 = (1 - transition(beta - t, beta)) - (t / beta) ** 4
    if (flat0 > 0).any() or (flat1 > 0).any():
        _fail("f_beta is not flat at its ends")
    return {"symmetry_err": sym, "f_mid": mid}
