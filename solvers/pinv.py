r"""The classical laws the paper compares against (``pinv``).

* eq. (3): a unilateral row is in the task (h = 1) as soon as it enters its band
  (continuous activation > 0) and out otherwise, :math:`\dot q = (HJ)^+H\dot e^*`;
  row activations given explicitly to a :class:`~contopt.stack.Task` are used as they
  are, which is the operator ``pinv(diag(h) J) diag(h)``;
* eq. (6), the recursive hierarchy of Siciliano and Slotine,
  :math:`\dot q_i = \dot q_{i-1} + (H_iJ_iP_{i-1})^+H_i(\dot e_i^* - J_i\dot q_{i-1})`,
  :math:`P_i = P_{i-1} - (H_iJ_iP_{i-1})^+(H_iJ_iP_{i-1})`. Eq. (5) prints
  :math:`J_1\dot e_1^*` and :math:`J_2J_1\dot e_1^*` where :math:`J_1^+` is meant;
* eqs. (21)-(22), the operational-space hierarchy, computed as the same recursion on
  :math:`J_iL^{-\top}` with :math:`A = LL^\top` (the corrected (21):
  :math:`\tau_i = \tau_{i-1} + N_{i-1}^\top J_i^\top\Lambda_{i|i-1}(\ddot e_i^* + b_i -
  J_iA^{-1}\tau_{i-1})` with :math:`\Omega_{i|i-1} = J_iA^{-1}N_{i-1}^\top J_i^\top`;
  the printed form drops the :math:`N_{i-1}^\top` in front of :math:`J_i^\top`, the
  transpose on the last :math:`J_i` of :math:`\Omega_{i|i-1}`, and the index of
  :math:`b_i`; the verification suite checks the two computations agree).

Rank decisions use the same tolerance as the continuous law (``rcond * ||J||_F``).
"""

from __future__ import annotations

import numpy as np

from contopt._validate import FloatArray
from contopt.compile import CompiledLevel
from contopt.flatrows import FlatRows
from contopt.inverse import DEFAULT, InverseOptions, frobenius, pinv_and_null_space
from contopt.solvers import compiled
from contopt.solvers.projection import ProjectionSolver


def binary_activation(lv: CompiledLevel) -> FloatArray | None:
    """Activation of eq. (3): unilateral rows are 1 inside their band, 0 outside."""
    if lv.h is None:
        return None
    return np.where(lv.unilateral, (lv.h > 0.0).astype(float), lv.h)


def pinv_hierarchy(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    opts: InverseOptions = DEFAULT,
    keep_projectors: bool = True,
    level_opts: list[InverseOptions] | None = None,
) -> tuple[FloatArray, list[FloatArray]]:
    r"""Recursive pseudo-inverse hierarchy (eq. (6)) with row activations (eq. (3));
    ``level_opts``: each level's options (default ``opts`` for all).

    Computed in the coordinates of the freedom left: :math:`P_{i-1} = Z Z^\top` with
    :math:`Z` (n, k) orthonormal, :math:`(H_iJ_iP_{i-1})^+ = Z(H_iJ_iZ)^+` (the same
    singular values, so the same rank decisions at ``rcond * ||J_i||_F``, absolute), and
    :math:`Z \leftarrow Z V_\perp` with :math:`V_\perp` the right singular vectors of
    :math:`H_iJ_iZ` beyond its rank. The projector stays :math:`ZZ^\top` to round-off
    and is exactly 0 once no freedom is left. Departure from the subtraction
    :math:`P_i = P_{i-1} - V_k^\top V_k` this replaces: ``V_k`` taken from the SVD of
    :math:`H_iJ_iP_{i-1}` holds components of eps / sigma outside the range of
    :math:`P_{i-1}` (1e-9 at a singular value of 1e-7), and the difference kept
    eigenvalues of +-3e-8 where no freedom was left; the posture below inverted them
    (a level repeating the rows above plus 1e-7 noise: |dq| 5.7e14 against 1.08e8,
    ``tests/test_prepared_inputs.py``)."""
    n = Js[0].shape[1]
    dq = np.zeros(n)
    Z: FloatArray | None = None  # None: the identity (no level has acted yet)
    projectors = []
    each = level_opts if level_opts is not None else [opts] * len(Js)
    for J, ref, h, opts in zip(Js, refs, hs, each, strict=True):
        k = n if Z is None else Z.shape[1]
        if k and J.shape[0]:
            tol = opts.rcond * frobenius(J)
            HJ = J if h is None else h[:, None] * J
            M = HJ if Z is None else HJ @ Z
            Mp, Vperp = pinv_and_null_space(M, tol, opts.damping)
            r = ref - J @ dq
            step = Mp @ (r if h is None else h * r)
            dq = dq + (step if Z is None else Z @ step)
            # the projector is that of the exact (truncated) inverse even when the command
            # is damped: a damped I - J#J is not a projector and lets lower levels
            # override this one (a full-rank posture would undo the top task)
            Z = Vperp.T if Z is None else Z @ Vperp.T
        if keep_projectors:
            projectors.append(np.eye(n) if Z is None else Z @ Z.T)
    return dq, projectors


class PinvSolver(ProjectionSolver):
    """Classical pseudo-inverse laws (``pinv``).

    Parameters
    ----------
    options : InverseOptions
    keep_projectors : bool
    path : {"auto", "numpy", "compiled"}
        On a :class:`~contopt.PreparedStack`, ``compiled`` (and ``auto`` when Numba is
        installed) computes the hierarchy with the continuous law's kernel at the binary
        activations of eq. (3): at binary :math:`H` the continuous inverse is
        :math:`(HJ)^+H` and its projector that of eq. (6) (the property suite's
        ``binary_equality`` and ``hierarchy_binary``), each subset inverse taken from its
        Gram matrix when well conditioned, from the SVD otherwise, the projector from
        its SVD basis as here. A step whose tasks carry fractional activations
        (``pinv(diag(h) J) diag(h)``, not a continuous inverse) runs on
        :func:`pinv_hierarchy`, the reference, as every step of ``numpy`` and every plain
        stack does. ``tests/test_prepared.py`` checks both agree to 1e-12.
    """

    name = "pinv"
    family = "pinv"

    fractional_optimum = True  # (HJP)^+ H minimises ||H (r - J x)|| at any h

    def __init__(
        self,
        options: InverseOptions = DEFAULT,
        keep_projectors: bool = True,
        path: str = "auto",
        check: bool = False,
    ) -> None:
        super().__init__(options, keep_projectors, check)
        self.compiled = compiled.use_compiled(path, "the compiled path of pinv")
        self.path = path
        if self.compiled:
            compiled.warm_up()

    def flat_activations(self, flat: FlatRows) -> FloatArray | None:
        """Eq. (3) on the block: the inequality rows at 1 inside their band, 0 outside;
        None (the reference) when a task row has a fractional activation."""
        h = np.where(flat.unilateral, (flat.h > 0.0).astype(float), flat.h)
        if np.count_nonzero(h * (1.0 - h)):
            return None
        return h

    def hierarchy(
        self,
        Js: list[FloatArray],
        refs: list[FloatArray],
        hs: list[FloatArray | None],
        level_opts: list[InverseOptions] | None = None,
    ) -> tuple[FloatArray, list[FloatArray]]:
        return pinv_hierarchy(Js, refs, hs, self.options, self.keep_projectors, level_opts)

    def row_activations(self, levels: list[CompiledLevel]) -> list[FloatArray | None]:
        return [binary_activation(lv) for lv in levels]
