"""Hypothesis strategies for Jacobians, activations and symmetric activation matrices.

Elements are bounded floats (no NaN, no subnormals); the conditioning is then set
through the singular values, so every kind of matrix stays shrinkable: a shrunk
draw moves towards identity bases and simple spectra.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

FloatArray = np.ndarray

JACOBIAN_KINDS = ("well", "rank_deficient", "tall", "wide", "near_singular")
ACTIVATION_KINDS = ("binary", "interior", "near_ends", "mixed")
SPECTRUM_KINDS = ("projector", "interior", "mixed")

_unit = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _orthonormal(base: FloatArray) -> FloatArray:
    """Orthonormal factor of a square draw (identity where the draw is degenerate)."""
    q, r = np.linalg.qr(base + 1e-3 * np.eye(base.shape[0]))
    return q * np.where(np.diag(r) < 0, -1.0, 1.0)[None, :]


@st.composite
def orthogonal_matrices(draw: st.DrawFn, n: int) -> FloatArray:
    """A random orthogonal (n, n) matrix."""
    return _orthonormal(draw(hnp.arrays(float, (n, n), elements=_unit)))


def _shape(kind: str, draw: st.DrawFn, max_rows: int, max_cols: int) -> tuple[int, int]:
    if kind == "tall":
        n = draw(st.integers(1, max(1, min(max_cols, max_rows - 1))))
        m = draw(st.integers(n + 1, max(n + 1, max_rows)))
    elif kind == "wide":
        m = draw(st.integers(1, max(1, min(max_rows, max_cols - 1))))
        n = draw(st.integers(m + 1, max(m + 1, max_cols)))
    else:
        m = draw(st.integers(1, max_rows))
        n = draw(st.integers(1, max_cols))
    return m, n


@st.composite
def jacobians(
    draw: st.DrawFn,
    kind: str | None = None,
    max_rows: int = 6,
    max_cols: int = 6,
    rows: int | None = None,
    cols: int | None = None,
) -> FloatArray:
    """A Jacobian of a given kind (drawn among :data:`JACOBIAN_KINDS` if ``None``).

    * ``well``: singular values in [0.5, 2];
    * ``rank_deficient``: rank at most min(m, n) - 1 (exact zeros in the spectrum);
    * ``tall`` (m > n) and ``wide`` (m < n): well conditioned;
    * ``near_singular``: the smallest singular value in [1e-5, 1e-3].
    """
    if kind is None:
        kind = draw(st.sampled_from(JACOBIAN_KINDS))
    if rows is not None and cols is not None:
        m, n = rows, cols
    else:
        m, n = _shape(kind, draw, max_rows, max_cols)
    r = min(m, n)
    U = draw(orthogonal_matrices(m))
    V = draw(orthogonal_matrices(n))
    s = np.array(draw(st.lists(st.floats(0.5, 2.0), min_size=r, max_size=r)))
    if kind == "rank_deficient" and r >= 1:
        drop = draw(st.integers(1, r))
        s[-drop:] = 0.0
    elif kind == "near_singular" and r >= 1:
        s[-1] = draw(st.floats(1e-5, 1e-3))
    S = np.zeros((m, n))
    S[:r, :r] = np.diag(s)
    J = U @ S @ V.T
    J[np.abs(J) < 1e-14] = 0.0  # round-off of exact zeros, not tiny rows to invert
    if m <= 8:
        from contopt.verification.properties import MAX_SCALE, inverse_scale

        assume(inverse_scale(J) <= MAX_SCALE)
    return J


@st.composite
def activations(draw: st.DrawFn, m: int, kind: str | None = None) -> FloatArray:
    """An activation vector of size m of a kind among :data:`ACTIVATION_KINDS`.

    ``near_ends`` puts entries within 1e-12 of 0 and of 1 (and at 0 and 1 exactly).
    """
    if kind is None:
        kind = draw(st.sampled_from(ACTIVATION_KINDS))
    if kind == "binary":
        vals = st.sampled_from([0.0, 1.0])
    elif kind == "interior":
        vals = st.floats(1e-3, 1.0 - 1e-3)
    elif kind == "near_ends":
        vals = st.sampled_from([0.0, 1e-12, 1.0 - 1e-12, 1.0, 0.5])
    else:
        vals = st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0))
    return np.array(draw(st.lists(vals, min_size=m, max_size=m)), dtype=float)


@st.composite
def symmetric_activations(
    draw: st.DrawFn, m: int, spectrum: str | None = None, distinct: bool = False
) -> FloatArray:
    """A symmetric (m, m) matrix U diag(sigma) U^T with sigma in [0, 1].

    ``spectrum``: ``projector`` (sigma in {0, 1}: an orthogonal projector),
    ``interior`` (sigma in (0, 1)), ``mixed``, or ``general``: 0 and 1 with any
    multiplicity (both, either or none), the fractional eigenvalues distinct, at least
    0.02 apart and from 0 and 1 (not drawn when ``spectrum`` is ``None``). ``distinct``
    spaces the eigenvalues apart (at least 0.02), the case where the eigenbasis is
    unique. A ``general`` W has a unique eigenbasis up to rotations inside its
    eigenspaces at 0 and 1, which the continuous inverses of eqs. (13)-(14) do not see.
    """
    if spectrum is None:
        spectrum = draw(st.sampled_from(SPECTRUM_KINDS))
    U = draw(orthogonal_matrices(m))
    if spectrum == "general":
        sig = _general_spectrum(draw, m)
    elif spectrum == "projector":
        sig = np.array(draw(st.lists(st.sampled_from([0.0, 1.0]), min_size=m, max_size=m)))
    elif distinct:
        base = np.linspace(0.05, 0.95, m) if m > 1 else np.array([0.5])
        jitter = np.array(draw(st.lists(st.floats(-0.01, 0.01), min_size=m, max_size=m)))
        sig = base + (jitter if m > 1 else 0.0)
        if spectrum == "mixed" and m > 1:
            sig[0], sig[-1] = 0.0, 1.0
    elif spectrum == "interior":
        sig = np.array(draw(st.lists(st.floats(1e-3, 1 - 1e-3), min_size=m, max_size=m)))
    else:
        sig = np.array(
            draw(
                st.lists(
                    st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0, 1)), min_size=m, max_size=m
                )
            )
        )
    W = (U * sig) @ U.T
    return 0.5 * (W + W.T)


def _general_spectrum(draw: st.DrawFn, m: int, gap: float = 0.02) -> FloatArray:
    """m eigenvalues: each 0, 1 or fractional; the fractional ones in [gap, 1 - gap] and
    at least ``gap`` apart (their free spacing drawn; a shrunk draw spaces them evenly)."""
    kinds = draw(st.lists(st.sampled_from(["frac", "zero", "one"]), min_size=m, max_size=m))
    k = kinds.count("frac")
    # k + 1 free gaps share what the k - 1 minimal gaps between them and both ends leave
    free = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=k + 1, max_size=k + 1))) + 1e-3
    free *= (1.0 - 2 * gap - gap * max(k - 1, 0)) / free.sum()
    kind = np.array(kinds)
    sig = np.where(kind == "one", 1.0, 0.0)
    sig[kind == "frac"] = gap + np.cumsum(free[:k]) + gap * np.arange(k)
    return sig


@dataclass
class Instance:
    """One drawn case: a Jacobian and activations (and optionally more)."""

    J: FloatArray
    h: FloatArray
    h2: FloatArray | None = None
    W: FloatArray | None = None
    v: FloatArray | None = None

    def __repr__(self) -> str:  # shown as the counterexample in reports
        with np.printoptions(precision=4, suppress=True, linewidth=120):
            parts = [
                f"J={np.array2string(self.J, separator=', ')}",
                f"h={np.array2string(self.h, separator=', ')}",
            ]
            if self.h2 is not None:
                parts.append(f"h2={np.array2string(self.h2, separator=', ')}")
            if self.W is not None:
                parts.append(f"W={np.array2string(self.W, separator=', ')}")
        return "Instance(" + "; ".join(parts) + ")"


@st.composite
def instances(
    draw: st.DrawFn,
    jac_kind: str | None = None,
    act_kind: str | None = None,
    max_rows: int = 6,
    max_cols: int = 6,
    second: str | None = None,
) -> Instance:
    """A Jacobian with a matching activation vector (and a second one, if asked)."""
    J = draw(jacobians(jac_kind, max_rows, max_cols))
    m = J.shape[0]
    h = draw(activations(m, act_kind))
    h2 = draw(activations(m, second)) if second is not None else None
    v = np.array(draw(st.lists(st.floats(-1, 1), min_size=m, max_size=m)))
    return Instance(J=J, h=h, h2=h2, v=v)


@st.composite
def path_instances(
    draw: st.DrawFn, jac_kind: str | None = None, max_rows: int = 5, max_cols: int = 5
) -> Instance:
    """A Jacobian and a path of activations from ``h`` (some rows at 0) to ``h2``.

    The path crosses the rank changes that break the plain pseudo-inverse.
    """
    J = draw(jacobians(jac_kind, max_rows, max_cols))
    m = J.shape[0]
    h = draw(activations(m, "mixed"))
    zero = draw(st.integers(0, m - 1))
    h[zero] = 0.0
    h2 = draw(activations(m, "interior"))
    return Instance(J=J, h=h, h2=h2)
