r"""The compiled path of the continuous hierarchy (Numba, ``nopython``, cached on disk).

The same recursion as :func:`contopt.solvers.continuous.continuous_hierarchy`, which
stays the reference: at each level, with row weights :math:`h` and column weights
:math:`d` (the diagonal of :math:`P^{i-1}`, or its eigenvalues :math:`\sigma` in its
eigenbasis :math:`U` once it is not diagonal),

.. math::

    X = \sum_{R,S} w_R w_S\,(D_R B D_S)^\#, \qquad
    Z = \sum_{R,S} w_R w_S\,(D_R B D_S)^+(D_R B D_S),

with :math:`B = J` (or :math:`JU`), :math:`^\#` the damped inverse when ``damping > 0``
and :math:`^+` the undamped one (departure 8 of :mod:`~contopt.solvers.continuous`);
:math:`\dot q \mathrel{+}= X(r - J\dot q)` (or :math:`UX(\cdot)`) and
:math:`P = \mathrm{diag}(d) - Z` (or :math:`U(\Sigma - Z)U^\top`). Each subset inverse
is taken from the Gram matrix of the subset (a Cholesky factorisation, written out for
these small sizes) when that matrix is well conditioned (:data:`GRAM_COND`, stricter
than the NumPy path's, so that both agree to round-off), and from the SVD otherwise,
with the same rank tolerance ``rcond * ||J||_F``. Mutually orthogonal rows with full
columns (joint limits on top) use the closed form :math:`\sum_i h_i c_i^\top/|c_i|^2`,
and a level whose Jacobian has orthonormal columns (a posture task) the shortcut
:math:`P J^\top/(1+\lambda^2)`, as the NumPy path does.

The eigenbasis of :math:`P` once it is not diagonal: :math:`P = I` on the orthogonal
complement of the span :math:`W` of the directions the levels acted on (the
:math:`e_j` of the joints already activated, the rows of each later level with
:math:`h > 0`: the range of every :math:`Z` lies in it). With :math:`n \ge 16` joints
(``_kernels.BESIDE_MIN_N``) and while :math:`\dim W \le n/2`, the kernel decomposes
only :math:`Q^\top P Q` (:math:`Q` an orthonormal basis of a space containing
:math:`W`) and gives the complement eigenvalue 1, instead of a full ``eigh``: a
departure from the NumPy path, which decomposes :math:`P` whole, in the basis chosen
inside the eigenspace of 1 only (which eqs. (13)-(14) do not see). Measured at n = 56
with two joints in their bands: 174 us of ``eigh`` become 27 us of SVD;
``tests/test_compiled.py`` checks the agreement on chains of 16 to 56 joints.

Where the enumeration would exceed ``max_subsets`` the kernel stops and the NumPy path
computes the step (it splits coupled rows into independent components); a LAPACK
failure falls back the same way. The first call compiles the kernels (cached in
``__pycache__``, or ``NUMBA_CACHE_DIR``): ``contopt bench`` reports that one-time cost.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np

from contopt._validate import FloatArray
from contopt.exceptions import InputError, MissingDependency
from contopt.flatrows import FlatRows
from contopt.inverse import COUPLING_TOL, SNAP_TOL, InverseOptions
from contopt.runtime.signals import raised_within

#: A subset's Gram matrix G is used when ``||G^-1||_F * max(GRAM_COND * tr(G), tol^2)
#: < 1``: its condition number is then below 1e4 and the Gram route's round-off below
#: about 1e-12 relative; otherwise that subset goes through the SVD.
GRAM_COND = 1e-4

#: Status codes of the kernel.
OK, TOO_MANY_SUBSETS, LAPACK_FAILED, OUT_OF_RANGE = 0, 1, 2, 3


def available() -> bool:
    """Whether Numba is installed (the compiled path can be used)."""
    return importlib.util.find_spec("numba") is not None


#: Values of a law's ``path``: the compiled kernels when Numba is installed, else NumPy
#: (``auto``); the NumPy reference; the compiled kernels (Numba required).
PATHS = ("auto", "numpy", "compiled")


def use_compiled(path: Any, what: str) -> bool:
    """Whether a law built with ``path`` (one of :data:`PATHS`) runs compiled; ``what``
    names the compiled path in the error raised when Numba is required and missing."""
    if not isinstance(path, str) or path not in PATHS:
        raise InputError("path", f"one of {', '.join(PATHS)}", repr(path))
    if path == "compiled" and not available():
        raise MissingDependency(what, "numba", "jit")
    return path == "compiled" or (path == "auto" and available())


_KERNEL: Any = None


def kernel() -> Any:
    """The compiled hierarchy kernel (compiled, or loaded from the cache, on first use)."""
    global _KERNEL
    if _KERNEL is None:
        from contopt.solvers import _kernels

        _KERNEL = _kernels.hierarchy
    return _KERNEL


_WARM = False


def warm_up() -> None:
    """Compile the kernels (or load them from the cache) now, on a tiny problem, so
    that the first control step is not the one that pays for it."""
    global _WARM
    if not _WARM:
        J = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]])
        continuous_hierarchy_compiled(
            [J, np.eye(3)],
            [np.ones(2), np.zeros(3)],
            [np.array([0.5, 1.0]), None],
            InverseOptions(),
        )
        _WARM = True


def continuous_hierarchy_compiled(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    opts: InverseOptions,
    keep_projectors: bool = True,
) -> tuple[FloatArray, list[FloatArray]] | None:
    """The continuous hierarchy on the compiled path: ``(dq, projectors)``, or None when
    the step needs the NumPy path (too many subsets, a LAPACK failure)."""
    L = len(Js)
    n = Js[0].shape[1]
    # layout: the levels' row counts, whether each has activations, then max_subsets,
    # keep_projectors, n; the float options in one array (fewer arguments to dispatch)
    layout = np.array(
        [
            *(J.shape[0] for J in Js),
            *(h is not None for h in hs),
            opts.max_subsets,
            keep_projectors,
            n,
            False,  # the levels are in range (ProjectionSolver._in_range)
        ],
        dtype=np.int64,
    )
    J_all = np.concatenate(Js, axis=0, dtype=np.float64)
    r_all = np.concatenate(refs, dtype=np.float64)
    h_all = np.concatenate(
        [_ones(J.shape[0]) if h is None else h for J, h in zip(Js, hs, strict=True)]
    )
    dq, projs, status = _run(J_all, r_all, h_all, layout, _floats(opts))
    if status != OK:
        return None
    return dq, (list(projs[:L]) if keep_projectors else [])


def rows_kernel() -> Any:
    """The compiled rows of a bounded inequality (:func:`._kernels.inequality_rows`)."""
    from contopt.solvers import _kernels

    return _kernels.inequality_rows


def flat_hierarchy(
    flat: FlatRows, J: FloatArray, h: FloatArray, opts: InverseOptions, keep_projectors: bool
) -> tuple[FloatArray, list[FloatArray]] | None:
    """The kernel on the rows of a prepared stack in one block (``J``: ``flat.J``, or
    its mass-normalised form; ``h``: ``flat.h``, or the law's activations of those rows):
    ``(dq, projectors)``, or None when the step needs the
    general path -- more than ``max_subsets`` subsets, a LAPACK failure, or a level whose
    squared norm lies outside [2^-128, 2^128], which ``ProjectionSolver._in_range``
    scales (damped levels too: the kernel took them as they were, and a damped prepared
    stack of rows of 1e200 came out wrong by 0.9 without an error)."""
    key = (opts.max_subsets, bool(keep_projectors))
    layout = flat.layouts.get(key)
    if layout is None:  # the last entry: check the levels' range
        layout = flat.layouts[key] = np.array(
            [*flat.sizes, *flat.has_h, key[0], key[1], flat.n, True], dtype=np.int64
        )
    try:
        dq, projs, status = _run(J, flat.ref, h, layout, _floats(opts))
    except np.linalg.LinAlgError:
        return None
    if status != OK:
        return None
    return dq, (list(projs) if keep_projectors else [])


def _run(
    J: FloatArray, r: FloatArray, h: FloatArray, layout: Any, floats: FloatArray
) -> tuple[FloatArray, FloatArray, int]:
    """The kernel, with a signal raised while it ran re-raised as itself."""
    try:
        return kernel()(J, r, h, layout, floats)  # type: ignore[no-any-return]
    except SystemError as exc:
        # a signal handler that raised while the kernel ran (SIGTERM, Ctrl-C)
        inner = raised_within(exc)
        if inner is not None:
            raise inner from None
        raise


_ONES: dict[int, FloatArray] = {}
_FLOATS: dict[int, tuple[InverseOptions, FloatArray]] = {}


def _ones(m: int) -> FloatArray:
    if m not in _ONES:
        _ONES[m] = np.ones(m)
        _ONES[m].flags.writeable = False
    return _ONES[m]


def _floats(opts: InverseOptions) -> FloatArray:
    """``[rcond, damping, COUPLING_TOL, SNAP_TOL, GRAM_COND]``, cached per options
    object (by identity: hashing the dataclass costs more than building the array)."""
    hit = _FLOATS.get(id(opts))
    if hit is None or hit[0] is not opts:
        a = np.array([opts.rcond, opts.damping, COUPLING_TOL, SNAP_TOL, GRAM_COND])
        a.flags.writeable = False
        hit = _FLOATS[id(opts)] = (opts, a)
    return hit[1]
