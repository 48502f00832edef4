r"""What the projector-recursion laws (``continuous``, ``pinv``) share.

At torque level both run their kinematic recursion on the mass-normalised Jacobians
:math:`\tilde J_i = J_i L^{-\top}` (:math:`A = LL^\top`, :func:`normalise`): with
:math:`u = L^\top\ddot q`, :math:`J_i\ddot q = \tilde J_i u` and
:math:`\ddot q^\top A\ddot q = \|u\|^2`, so the least-norm answer in :math:`u` is the
least-acceleration-energy one of eq. (19) and the projectors are orthogonal in these
coordinates (the normalisation :math:`N^\parallel` of eq. (29), with the Cholesky factor
in place of :math:`\sqrt A`: both give the same torque). Then
:math:`\tau = Lu + b` and :math:`\ddot q = L^{-\top}u`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg.lapack import dtrtrs

from contopt._validate import FloatArray, as_flag
from contopt.compile import CompiledLevel
from contopt.exceptions import InputError
from contopt.flatrows import FlatRows
from contopt.interface import StackSolver, inertia_factor
from contopt.inverse import DEFAULT, InverseOptions, unit_exponent
from contopt.prepared import PreparedStack
from contopt.solution import Solution
from contopt.solvers import compiled


class ProjectionSolver(StackSolver):
    """A law computed by a projector recursion (``continuous``, ``pinv``).

    Subclasses give the recursion (:meth:`hierarchy`) and the activations they use
    (:meth:`row_activations`); the torque level is the same recursion on the
    mass-normalised Jacobians ``J L^-T``, with ``tau = L u + bias``.
    """

    def hierarchy(
        self, Js: list[FloatArray], refs: list[FloatArray], hs: list[FloatArray | None]
    ) -> tuple[FloatArray, list[FloatArray]]:
        """Command and per-level projectors of the recursion."""
        raise NotImplementedError

    #: Whether the law runs on the compiled kernel (:mod:`~contopt.solvers.compiled`).
    compiled: bool = False
    scales_velocity = True

    def __init__(self, options: InverseOptions = DEFAULT, keep_projectors: bool = True) -> None:
        self.options = inverse_options(options)
        self.keep_projectors = as_flag(keep_projectors, "keep_projectors")

    def flat_activations(self, flat: FlatRows) -> FloatArray | None:
        """The activations the kernel takes for the rows of ``flat`` (all levels in one
        block), or None when the law cannot run on it this step (the general path)."""
        return flat.h

    def prepared_velocity(self, prepared: PreparedStack) -> Solution | None:
        """The compiled path on a prepared stack: its rows refreshed in one block
        (:class:`~contopt.flatrows.FlatRows`) and passed to the kernel in one call, with
        no compiled level built; None (the general path) without the compiled path, or
        when the kernel declines the step (see :func:`~.compiled.flat_hierarchy`)."""
        if not self.compiled:
            return None
        flat = prepared.flat_rows(compiled.rows_kernel())
        flat.fill("velocity")
        h = self.flat_activations(flat)
        if h is None:
            return None
        out = compiled.flat_hierarchy(flat, flat.J, h, self.options, self.keep_projectors)
        if out is None:
            return None
        dq, projs = out
        return Solution(
            solver=self.name,
            level="velocity",
            dq=dq,
            projectors=projs,
            activations=flat.activations(h),
        )

    def prepared_torque(
        self, prepared: PreparedStack, A: FloatArray, b: FloatArray
    ) -> Solution | None:
        """:meth:`prepared_velocity` at torque level: the block of rows is normalised by
        one triangular solve, ``J L^-T`` (:func:`normalise`)."""
        if not self.compiled:
            return None
        L = inertia_factor(A)
        flat = prepared.flat_rows(compiled.rows_kernel())
        flat.fill("torque")
        h = self.flat_activations(flat)
        if h is None:
            return None
        # C order, as the general path passes its levels (and one compiled signature)
        Jn = np.ascontiguousarray(normalise(flat.J, L))
        out = compiled.flat_hierarchy(flat, Jn, h, self.options, self.keep_projectors)
        if out is None:
            return None
        u, projs = out
        return Solution(
            solver=self.name,
            level="torque",
            tau=L @ u + b,
            qdd=from_normalised(u, L),
            projectors=projs,
            activations=flat.activations(h),
        )

    def row_activations(self, levels: list[CompiledLevel]) -> list[FloatArray | None]:
        return [lv.h for lv in levels]

    def velocity(self, levels: list[CompiledLevel]) -> Solution:
        hs = self.row_activations(levels)
        Js, refs = self._in_range([lv.J for lv in levels], [lv.ref for lv in levels])
        dq, projs = self.hierarchy(Js, refs, hs)
        return Solution(solver=self.name, level="velocity", dq=dq, projectors=projs, activations=hs)

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        hs = self.row_activations(levels)
        Jn = normalise_all([lv.J for lv in levels], L)
        Jt, refs = self._in_range(Jn, [lv.ref for lv in levels])
        u, projs = self.hierarchy(Jt, refs, hs)
        return Solution(
            solver=self.name,
            level="torque",
            tau=L @ u + bias,
            qdd=from_normalised(u, L),
            projectors=projs,
            activations=hs,
        )

    def _in_range(
        self, Js: list[FloatArray], refs: list[FloatArray]
    ) -> tuple[list[FloatArray], list[FloatArray]]:
        r"""The levels, each with its rows and reference scaled by a power of two when its
        largest entry lies outside [2^-64, 2^64] (undamped laws only).

        A level's contribution :math:`J^{H\oplus}(r - J\dot q)` and its projector do not
        change when its rows and reference are multiplied by one factor, and a power of
        two does so exactly; outside that range the rank tolerance's norm and the Gram
        matrices underflow or overflow (tasks of 1e-200 lost their rank decisions). The
        damped inverse is not homogeneous (``damping`` has the units of the rows): a
        damped law takes its levels as they are."""
        if self.options.damping > 0.0:
            return Js, refs
        out_J: list[FloatArray] | None = None
        for i, J in enumerate(Js):
            sq = float(np.vdot(J, J))  # one reduction, no copy: the common case
            if _LOW2 <= sq <= _HIGH2 or (sq == 0.0 and not J.any()) or sq != sq:
                continue
            k = unit_exponent(float(np.abs(J).max()))
            if k == 0:
                continue
            if out_J is None:
                out_J, out_r = list(Js), list(refs)
            out_J[i], out_r[i] = np.ldexp(J, k), np.ldexp(refs[i], k)
        return (Js, refs) if out_J is None else (out_J, out_r)


# squared Frobenius norms inside which a level is left as it is (norms of 2^-64 to 2^64)
_LOW2, _HIGH2 = 2.0**-128, 2.0**128


def inverse_options(options: Any) -> InverseOptions:
    """``options`` checked to be an :class:`~contopt.inverse.InverseOptions`."""
    if not isinstance(options, InverseOptions):
        raise InputError("options", "an InverseOptions instance", type(options).__name__)
    return options


def normalise(J: FloatArray, L: FloatArray) -> FloatArray:
    """``J L^{-T}``: the Jacobian in the mass-normalised coordinates ``u = L^T qdd``.

    LAPACK's triangular solve ``dtrtrs`` directly (scipy's ``solve_triangular``
    wrapper costs four times the solve at these sizes).
    """
    X, info = dtrtrs(L, J.T, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dtrtrs: singular factor (info={info})")
    return X.T


def normalise_all(Js: list[FloatArray], L: FloatArray) -> list[FloatArray]:
    """:func:`normalise` of every level's Jacobian, by one triangular solve."""
    if len(Js) == 1:
        return [normalise(Js[0], L)]
    X = normalise(np.vstack(Js), L)
    out, i = [], 0
    for J in Js:
        out.append(X[i : i + J.shape[0]])
        i += J.shape[0]
    return out


def from_normalised(u: FloatArray, L: FloatArray) -> FloatArray:
    """``qdd = L^{-T} u``."""
    x, info = dtrtrs(L, u, lower=1, trans=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dtrtrs: singular factor (info={info})")
    return x
