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
from contopt.exceptions import InputError, SolverError
from contopt.flatrows import FlatRows
from contopt.interface import StackSolver, inertia_factor
from contopt.inverse import DEFAULT, InverseOptions, scaled_damping, unit_exponent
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
        self,
        Js: list[FloatArray],
        refs: list[FloatArray],
        hs: list[FloatArray | None],
        level_opts: list[InverseOptions] | None = None,
    ) -> tuple[FloatArray, list[FloatArray]]:
        """Command and per-level projectors of the recursion (``level_opts``: each
        level's options, where a damped level was scaled into range; see
        :meth:`_in_range`)."""
        raise NotImplementedError

    #: Whether the law runs on the compiled kernel (:mod:`~contopt.solvers.compiled`).
    compiled: bool = False
    scales_velocity = True

    #: Whether the law minimises each level's activated residual (``pinv``: at any
    #: activation; ``continuous``: only where the level's activations are binary).
    fractional_optimum = False

    def __init__(
        self,
        options: InverseOptions = DEFAULT,
        keep_projectors: bool = True,
        check: bool = False,
    ) -> None:
        self.options = inverse_options(options)
        #: Re-check every answer against the levels' optimality conditions
        #: (:func:`optimality_ratios`; the general path, projectors kept).
        self.check = as_flag(check, "check")
        self.keep_projectors = as_flag(keep_projectors, "keep_projectors") or self.check

    def flat_activations(self, flat: FlatRows) -> FloatArray | None:
        """The activations the kernel takes for the rows of ``flat`` (all levels in one
        block), or None when the law cannot run on it this step (the general path)."""
        return flat.h

    def prepared_velocity(self, prepared: PreparedStack) -> Solution | None:
        """The compiled path on a prepared stack: its rows refreshed in one block
        (:class:`~contopt.flatrows.FlatRows`) and passed to the kernel in one call, with
        no compiled level built; None (the general path) without the compiled path, or
        when the kernel declines the step (see :func:`~.compiled.flat_hierarchy`)."""
        if not self.compiled or self.check:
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
        if not self.compiled or self.check:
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
        Js, refs, lopts = self._in_range([lv.J for lv in levels], [lv.ref for lv in levels])
        dq, projs = self.hierarchy(Js, refs, hs, lopts)
        sol = Solution(solver=self.name, level="velocity", dq=dq, projectors=projs, activations=hs)
        if self.check:
            self._recheck(sol, Js, refs, hs, dq)
        return sol

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        hs = self.row_activations(levels)
        Jn = normalise_all([lv.J for lv in levels], L)
        Jt, refs, lopts = self._in_range(Jn, [lv.ref for lv in levels])
        u, projs = self.hierarchy(Jt, refs, hs, lopts)
        sol = Solution(
            solver=self.name,
            level="torque",
            tau=L @ u + bias,
            qdd=from_normalised(u, L),
            projectors=projs,
            activations=hs,
        )
        if self.check:
            self._recheck(sol, Jt, refs, hs, u)
        return sol

    def _recheck(
        self,
        sol: Solution,
        Js: list[FloatArray],
        refs: list[FloatArray],
        hs: list[FloatArray | None],
        x: FloatArray,
    ) -> None:
        """``info["optimality"]`` of :func:`optimality_ratios`; a ratio above 1 is a
        :class:`~contopt.SolverError` (the answer is not the law's)."""
        ratios = optimality_ratios(
            Js, refs, hs, x, sol.projectors, self.options, self.fractional_optimum
        )
        sol.info["optimality"] = ratios
        bad = [i for i, r in enumerate(ratios) if r is not None and not r <= 1.0]
        if bad:
            i = bad[0]
            raise SolverError(
                f"{self.name}: level {i}: the normal-equation residual of its activated rows "
                f"in the freedom the levels above leave is {ratios[i]:.3g} times its bound: "
                "not the law's answer (a numerical failure)",
                result={"x": x, "optimality": ratios},
            )

    def _in_range(
        self, Js: list[FloatArray], refs: list[FloatArray]
    ) -> tuple[list[FloatArray], list[FloatArray], list[InverseOptions] | None]:
        r"""The levels, each with its rows and reference scaled by a power of two when its
        largest entry lies outside [2^-64, 2^64], and (damped laws) each level's options.

        A level's contribution :math:`J^{H\oplus}(r - J\dot q)` and its projector do not
        change when its rows and reference are multiplied by one factor, and a power of
        two does so exactly; outside that range the rank tolerance's norm and the Gram
        matrices underflow or overflow (tasks of 1e-200 lost their rank decisions). The
        damped inverse is not homogeneous (``damping`` has the units of the rows), but
        :math:`X_\lambda(J)(r - J\dot q) = X_{c\lambda}(cJ)(cr - cJ\dot q)`: a damped
        level is scaled with the damping :math:`c\lambda`, ``c`` bringing the larger of
        its entries and the damping to about 1 (its squares overflowed past entries of
        about 1e150), and then runs on the NumPy recursion, which takes options per level
        (the third value; None when no damped level was scaled)."""
        lam = self.options.damping
        out_J: list[FloatArray] | None = None
        lopts: list[InverseOptions] | None = None
        for i, J in enumerate(Js):
            sq = float(np.vdot(J, J))  # one reduction, no copy: the common case
            if _LOW2 <= sq <= _HIGH2 or (sq == 0.0 and not J.any()) or sq != sq:
                continue
            k = unit_exponent(max(float(np.abs(J).max()), lam))
            if k == 0:
                continue
            if out_J is None:
                out_J, out_r = list(Js), list(refs)
            out_J[i], out_r[i] = np.ldexp(J, k), np.ldexp(refs[i], k)
            if lam > 0.0:
                if lopts is None:
                    lopts = [self.options] * len(Js)
                lopts[i] = scaled_damping(self.options, k)
        return (Js, refs, None) if out_J is None else (out_J, out_r, lopts)


# squared Frobenius norms inside which a level is left as it is (norms of 2^-64 to 2^64)
_LOW2, _HIGH2 = 2.0**-128, 2.0**128


#: Factor of the round-off term of :func:`optimality_ratios`' bound.
RECHECK_FACTOR = 1e3


def optimality_ratios(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    x: FloatArray,
    projectors: list[FloatArray],
    options: InverseOptions,
    fractional: bool,
) -> list[float | None]:
    r"""Each level's optimality condition at the answer ``x``, as a ratio to its bound.

    Level :math:`i` of the recursion (eq. (6)) minimises its activated residual
    :math:`\|H_i(J_i x - r_i)\|` over the freedom :math:`P_{i-1}` the levels above leave,
    and the levels below move :math:`x` only within :math:`P_i`; so at the answer

    .. math::

        g_i = P_{i-1} J_i^\top H_i^2 (J_i x - r_i) = 0

    up to round-off and to the directions dropped by the rank decisions (singular values
    below ``rcond * ||J_i||_F``, in which the levels below may still move). The bound is
    the accuracy the laws state, :math:`\epsilon\kappa_i` per level
    (:class:`~contopt.Solution`):
    :math:`\|J_i\|_F\,(c\,\epsilon\,\kappa_i + \text{rcond})(\|J_i\|_F\|x\| +
    \|r_i\|)` with :math:`c` = :data:`RECHECK_FACTOR` (the rank term: along a dropped
    direction of singular value below ``rcond * ||J_i||_F`` the gradient is that singular
    value times the residual, bounded by :math:`\|J_i\|\|x\| + \|r_i\|`) and
    :math:`\kappa_i` the condition number of :math:`H_iJ_iP_{i-1}` at the law's rank (an
    SVD per level: the check is an option). The laws apply each level's inverse as one
    matrix (the continuous law's is a mixture of them), whose product with the error
    carries round-off of :math:`\epsilon\|r\|/\sigma_{min}` in every direction, hence
    the :math:`\kappa_i`: a top task of :math:`\sigma_{min} = 10^{-8}` is met to a
    residual of 1e-9. A wrong answer, such as the top-task residual of 1.6e9 that
    ``pinv`` once left at a singular value of 1e-7, exceeds the bound by orders of
    magnitude.

    None for a level that has no such condition: with ``fractional=False`` (the
    continuous law), a level with a fractional activation and every level below it (its
    answer is the mixture of eq. (11), not a least squares, and the projector it passes
    down is a mixture, not the orthogonal one of the condition); a damped law (its
    increments trade the residual for :math:`\lambda^2\|\Delta\|^2`).
    """
    eps = float(np.finfo(float).eps)
    nx = float(np.linalg.norm(x))
    out: list[float | None] = []
    P_prev: FloatArray | None = None
    mixed = False  # a level above had a fractional activation (continuous law)
    for i, (J, r, h) in enumerate(zip(Js, refs, hs, strict=True)):
        P = projectors[i] if i < len(projectors) else None
        binary = h is None or bool(np.all((h == 0.0) | (h == 1.0)))
        mixed = mixed or not (binary or fractional)
        if options.damping > 0.0 or mixed or J.shape[0] == 0:
            out.append(None)
        else:
            res = J @ x - r
            if h is not None:
                res = h * (h * res)
            g = J.T @ res
            if P_prev is not None:
                g = P_prev @ g
            nJ = float(np.linalg.norm(J))
            M = J if h is None else h[:, None] * J
            if P_prev is not None:
                M = M @ P_prev
            sv = np.linalg.svd(M, compute_uv=False)
            kept = sv[sv > options.rcond * nJ]
            kappa = float(kept[0] / kept[-1]) if kept.size else 1.0
            scale = nJ * nx + float(np.linalg.norm(r))
            bound = nJ * (RECHECK_FACTOR * eps * kappa + options.rcond) * scale
            ng = float(np.linalg.norm(g))
            out.append(ng / bound if bound > 0.0 else (0.0 if ng == 0.0 else np.inf))
        P_prev = P
    return out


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
