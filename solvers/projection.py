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
from contopt.interface import StackSolver
from contopt.inverse import DEFAULT, InverseOptions
from contopt.solution import Solution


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

    def __init__(self, options: InverseOptions = DEFAULT, keep_projectors: bool = True) -> None:
        self.options = inverse_options(options)
        self.keep_projectors = as_flag(keep_projectors, "keep_projectors")

    def row_activations(self, levels: list[CompiledLevel]) -> list[FloatArray | None]:
        return [lv.h for lv in levels]

    def velocity(self, levels: list[CompiledLevel]) -> Solution:
        hs = self.row_activations(levels)
        dq, projs = self.hierarchy([lv.J for lv in levels], [lv.ref for lv in levels], hs)
        return Solution(solver=self.name, level="velocity", dq=dq, projectors=projs, activations=hs)

    def torque(self, levels: list[CompiledLevel], L: FloatArray, bias: FloatArray) -> Solution:
        hs = self.row_activations(levels)
        Jt = normalise_all([lv.J for lv in levels], L)
        u, projs = self.hierarchy(Jt, [lv.ref for lv in levels], hs)
        return Solution(
            solver=self.name,
            level="torque",
            tau=L @ u + bias,
            qdd=from_normalised(u, L),
            projectors=projs,
            activations=hs,
        )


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
