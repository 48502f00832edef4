r"""The C-infinity transition (eq. (34)) and the activation of bounded quantities (eq. (33)).

.. math::

    f_\beta(x) = \tfrac12\Big(1 + \tanh\big(\tfrac{1}{1 - x/\beta} - \tfrac{\beta}{x}\big)\Big),
    \quad x \in (0, \beta),

with :math:`f_\beta = 0` for :math:`x \le 0` and :math:`f_\beta = 1` for :math:`x \ge \beta`.
The two terms of the argument swap under :math:`x \mapsto \beta - x`, so
:math:`f_\beta(\beta - x) = 1 - f_\beta(x)` and :math:`f_\beta(\beta/2) = 1/2`; every
derivative vanishes at both ends (the argument tends to :math:`\mp\infty`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from contopt._signature import checked
from contopt._validate import FloatArray, as_broadcast, as_float_array, as_positive, as_vector
from contopt.exceptions import InputError


@checked
def transition(x: ArrayLike, beta: float) -> FloatArray:
    r"""Smooth step :math:`f_\beta(x)` of eq. (34), vectorised, exact 0 / 1 outside (0, beta).

    Parameters
    ----------
    x : array_like
        Points where to evaluate (any shape). NaN is refused.
    beta : float
        Width of the transition, > 0.
    """
    b = as_positive(beta, "beta")
    xa = as_float_array(x, "x")
    if np.isnan(xa).any():
        raise InputError("x", "no NaN entries", "NaN")
    out = np.where(xa >= b, 1.0, 0.0)
    inside = (xa > 0.0) & (xa < b)
    if inside.any():
        xi = xa[inside]
        with np.errstate(over="ignore", divide="ignore"):
            arg = 1.0 / (1.0 - xi / b) - b / xi
        out[inside] = 0.5 * (1.0 + np.tanh(arg))
    return out if out.ndim else out.reshape(())


@checked
def bound_activations(
    e: ArrayLike, lower: ArrayLike, upper: ArrayLike, buffer: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    r"""Activations of the lower and upper sides of ``lower <= e <= upper``.

    Each side rises from 0 at ``buffer`` inside its bound to 1 at the bound, through
    :math:`f_\beta` (eq. (34)), and stays 1 beyond the bound; this is eq. (33) written in
    the units of ``e``. Infinite bounds give a side that never activates.

    Returns
    -------
    (h_lower, h_upper) : tuple of arrays of shape (m,)
    """
    ev = as_vector(e, "e")
    lo, up, buf = check_bounds(lower, upper, buffer, ev.size)
    return side_activations(ev, lo, up, buf)


def check_bounds(
    lower: ArrayLike, upper: ArrayLike, buffer: ArrayLike, m: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Check the bounds and bands of ``m`` bounded quantities; return them as vectors.

    Each of ``lower``, ``upper``, ``buffer`` is a scalar or ``m`` entries. A bound may be
    infinite on its own side only (``lower = +inf`` or ``upper = -inf`` is a bound nothing
    meets, not the absence of one); ``lower <= upper``; the bands are finite, > 0 and at
    most half of ``upper - lower`` where both bounds are finite (wider bands would
    overlap, and both sides would push at once).
    """
    hint = " (use +/-inf for no bound)"
    lo = as_broadcast(lower, "lower", m, hint)
    up = as_broadcast(upper, "upper", m, hint)
    if (lo == np.inf).any():
        raise InputError("lower", "a finite bound or -inf (no bound)", "+inf")
    if (up == -np.inf).any():
        raise InputError("upper", "a finite bound or +inf (no bound)", "-inf")
    if (lo > up).any():
        i = int(np.flatnonzero(lo > up)[0])
        raise InputError(
            "lower/upper", "lower <= upper", f"lower[{i}]={lo[i]:g} > upper[{i}]={up[i]:g}"
        )
    buf = as_broadcast(buffer, "buffer", m)
    if not np.isfinite(buf).all() or (buf <= 0).any():
        raise InputError("buffer", "finite band widths > 0", repr(buf))
    both = np.isfinite(lo) & np.isfinite(up)
    if (2 * buf[both] > (up - lo)[both]).any():
        raise InputError("buffer", "at most half of upper - lower", "a band wider than that")
    return lo, up, buf


def side_activations(
    e: FloatArray, lower: FloatArray, upper: FloatArray, buffer: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`bound_activations` without argument checks (hot path)."""
    h = stacked_side_activations(e, lower, upper, buffer)
    return h[: e.size], h[e.size :]


def stacked_side_activations(
    e: FloatArray, lower: FloatArray, upper: FloatArray, buffer: FloatArray
) -> FloatArray:
    """``concatenate(side_activations(...))``, in one pass over both sides."""
    x = np.concatenate(((lower - e) / buffer, (e - upper) / buffer))
    x += 1.0
    return _unit_transition(x)


def _unit_transition(x: FloatArray) -> FloatArray:
    """f_1(x) without checks; NaN (from infinite bounds) maps to 0.

    Inside (0, 1) neither ``1 / (1 - x)`` nor ``1 / x`` can overflow (both are at most
    ``1 / eps``), so no floating-point state needs guarding.
    """
    out = (x >= 1.0).astype(float)
    inside = (x > 0.0) & (x < 1.0)
    if inside.any():
        xi = x[inside]
        out[inside] = 0.5 * (1.0 + np.tanh(1.0 / (1.0 - xi) - 1.0 / xi))
    return out


@checked
def joint_limit_activation(
    q: ArrayLike, q_min: ArrayLike, q_max: ArrayLike, beta: float
) -> FloatArray:
    r"""Activation :math:`h_i` of eq. (33) on the normalised joint state.

    :math:`q^N_i = 2 (q_i - q^{min}_i)/(q^{max}_i - q^{min}_i) - 1 \in [-1, 1]`;
    :math:`h_i = 1` outside [-1, 1], :math:`f_\beta(\beta - 1 - q^N_i)` on [-1, -1 + beta],
    :math:`f_\beta(\beta - 1 + q^N_i)` on [1 - beta, 1], 0 elsewhere. ``beta`` is the width
    of the transition band in normalised units (the whole range has width 2), in (0, 1].
    """
    qv = as_vector(q, "q")
    n = qv.size
    lo = as_vector(as_broadcast(q_min, "q_min", n), "q_min", n)
    hi = as_vector(as_broadcast(q_max, "q_max", n), "q_max", n)
    if (hi <= lo).any():
        raise InputError(
            "q_min/q_max", "q_min < q_max for every joint", "an empty or swapped range"
        )
    b = as_positive(beta, "beta")
    if b > 1.0:
        raise InputError("beta", "a band width in (0, 1] (normalised units)", repr(b))
    qn = 2.0 * (qv - lo) / (hi - lo) - 1.0
    return np.maximum(transition(b - 1.0 - qn, b), transition(b - 1.0 + qn, b))
