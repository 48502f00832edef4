"""Argument checks shared by the public entry points (never on the hot path)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from contopt.exceptions import InputError

FloatArray = NDArray[np.float64]

#: Largest magnitude accepted for the entries of a matrix or vector argument (a named
#: InputError above). Every operator and law brings each level into range by a power of
#: two before it factorises (the damped ones with the damping scaled alike, the weighted
#: QPs' residuals evaluated on normalised rows) and is homogeneous up to it
#: (``tests/test_scale.py``, ``tests/test_operators.py``, robustness campaign 8); 1e300
#: leaves a margin below the largest double (1.8e308) for the sums and differences of
#: entries (a bound minus a value, a sum of a few entries) that are formed unscaled.
MAX_MAGNITUDE = 1e300


def _describe(a: np.ndarray) -> str:
    return f"array of shape {a.shape} and dtype {a.dtype}"


def as_float_array(x: ArrayLike, name: str, expected: str = "a real array") -> FloatArray:
    """Return ``x`` as a float array of any shape.

    Complex, string, object and ragged inputs are refused (numpy would drop an
    imaginary part with a mere warning, and read ``"1.5"`` as a number).
    """
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise InputError(name, expected, type(x).__name__) from exc
    if a.dtype.kind not in "biuf":  # bool, signed, unsigned, float
        got = f"complex values ({a.dtype})" if a.dtype.kind == "c" else _describe(a)
        raise InputError(name, expected, got)
    return a.astype(float, copy=False)


def _check_entries(a: FloatArray, name: str) -> None:
    """Refuse NaN, inf and entries beyond :data:`MAX_MAGNITUDE`."""
    if a.size and not float(np.abs(a).max()) <= MAX_MAGNITUDE:
        if not np.isfinite(a).all():
            raise InputError(name, "finite entries (no NaN or inf)", "non-finite entries")
        raise InputError(
            name, f"entries of magnitude at most {MAX_MAGNITUDE:g}", f"{np.abs(a).max():.3g}"
        )


def as_matrix(
    x: ArrayLike, name: str, rows: int | None = None, cols: int | None = None
) -> FloatArray:
    """Return ``x`` as a finite float 2-D array, checking its shape."""
    a = as_float_array(x, name, "a real 2-D array")
    if a.ndim != 2:
        raise InputError(name, "a 2-D array", _describe(a))
    if rows is not None and a.shape[0] != rows:
        raise InputError(name, f"{rows} rows", _describe(a))
    if cols is not None and a.shape[1] != cols:
        raise InputError(name, f"{cols} columns", _describe(a))
    _check_entries(a, name)
    return a


def as_vector(x: ArrayLike, name: str, size: int | None = None) -> FloatArray:
    """Return ``x`` as a finite float 1-D array, checking its size."""
    a = as_float_array(x, name, "a real 1-D array")
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise InputError(name, "a 1-D array", _describe(a))
    if size is not None and a.shape[0] != size:
        raise InputError(name, f"{size} entries", _describe(a))
    _check_entries(a, name)
    return a


def as_broadcast(x: ArrayLike, name: str, size: int, nan_hint: str = "") -> FloatArray:
    """Return a scalar or ``size`` entries as a new float vector of ``size`` entries.

    Infinite entries are kept (bounds use them); NaN is refused, with ``nan_hint``
    appended to the message.
    """
    expected = f"a scalar or {size} entries"
    a = as_float_array(x, name, expected)
    try:
        out = np.broadcast_to(a, (size,)).astype(float)
    except ValueError as exc:
        raise InputError(name, expected, _describe(a)) from exc
    if np.isnan(out).any():
        raise InputError(name, "no NaN entries" + nan_hint, "NaN")
    return out


def as_activation(x: ArrayLike, name: str, size: int) -> FloatArray:
    """Return an activation vector with entries in [0, 1]."""
    a = as_vector(x, name, size)
    if a.size and (a.min() < 0.0 or a.max() > 1.0):
        raise InputError(name, "activations in [0, 1]", f"values in [{a.min():.6g}, {a.max():.6g}]")
    return a


def as_positive(x: Any, name: str, allow_zero: bool = False) -> float:
    """Return a finite positive scalar (a string is refused, even ``"1.5"``, and so is a
    bool: ``True`` is not a number here)."""
    if isinstance(x, str | bytes | bool | np.bool_):
        raise InputError(name, "a real number", f"{type(x).__name__} {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise InputError(name, "a real number", type(x).__name__) from exc
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        raise InputError(name, "a finite number " + (">= 0" if allow_zero else "> 0"), repr(v))
    return v


def as_flag(x: Any, name: str) -> bool:
    """Return a bool given as one (``True``/``False``, numpy's bools): a string such as
    ``"no"`` or a number is refused rather than taken by its truthiness."""
    if isinstance(x, bool | np.bool_):
        return bool(x)
    raise InputError(name, "True or False", f"{type(x).__name__} {x!r}")


def as_symmetric_activation(
    W: ArrayLike, name: str, size: int, sym_tol: float, eig_tol: float
) -> tuple[FloatArray, FloatArray | None, FloatArray]:
    """Check a symmetric activation matrix and return ``(W, U, sigma)``.

    ``U`` is ``None`` when ``W`` is diagonal (then ``sigma = diag(W)`` and the
    eigenbasis is the canonical one, chosen so that the operator stays continuous
    along diagonal paths even where eigenvalues cross). Otherwise ``W = U diag(sigma) U^T``.
    Eigenvalues within ``eig_tol`` outside [0, 1] are clipped; beyond it, an error.
    Both tolerances must be finite and >= 0 (a NaN tolerance would pass any W).
    """
    sym_tol = as_positive(sym_tol, "sym_tol", allow_zero=True)
    eig_tol = as_positive(eig_tol, "eig_tol", allow_zero=True)
    a = as_matrix(W, name, size, size)
    scale = max(1.0, float(np.abs(a).max(initial=0.0)))
    asym = float(np.abs(a - a.T).max(initial=0.0))
    if asym > sym_tol * scale:
        raise InputError(
            name, f"a symmetric matrix (tolerance {sym_tol:g})", f"asymmetry {asym:.3g}"
        )
    off = a - np.diag(np.diag(a))
    if not off.any():
        sigma = np.diag(a).copy()
        U = None
    else:
        a = 0.5 * (a + a.T)
        sigma, U = np.linalg.eigh(a)
    lo, hi = float(sigma.min(initial=0.0)), float(sigma.max(initial=0.0))
    if lo < -eig_tol or hi > 1.0 + eig_tol:
        raise InputError(
            name,
            f"eigenvalues in [0, 1] (tolerance {eig_tol:g})",
            f"eigenvalues in [{lo:.6g}, {hi:.6g}]",
        )
    np.clip(sigma, 0.0, 1.0, out=sigma)
    return a, U, sigma
