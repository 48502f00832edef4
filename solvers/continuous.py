r"""The continuous law: kinematic hierarchy (eqs. (15)-(16)) and operational space (eqs. (23)-(31)).

Kinematic recursion, as implemented (:math:`P^0 = I`, :math:`\dot q_0 = 0`):

.. math::

    \dot q_i = \dot q_{i-1} + J_i^{H_i, P^{i-1}\oplus}\,(\dot e_i^* - J_i \dot q_{i-1}),
    \qquad
    P^i = U\big(\Sigma - \textstyle\sum_{R,S} w_R w_S\,(D_R J_i U D_S)^+(D_R J_i U D_S)\big)U^\top,

with :math:`P^{i-1} = U\Sigma U^\top`, row subsets R weighted by the activation
:math:`h_i` and eigen-direction subsets S weighted by :math:`\Sigma`, and the doubly
activated inverse :math:`J^{H,P\oplus} = U\sum_{R,S} w_R w_S (D_R J U D_S)^+`.

Departures from the printed equations, each checked by a property test:

1. Eq. (16) prints :math:`P^i = P^{i-1} - J_i^{P^{i-1}\oplus} J_i`. At binary
   activations that is :math:`P - P(J P)^+ J`, which is not symmetric and not the
   null-space projector of the stacked Jacobian (the correct one, Siciliano-Slotine, is
   :math:`P - (JP)^+ JP`). At continuous activations, right-multiplying by
   :math:`P^{i-1}` is not enough either: the symmetric form with eigenvalues in [0, 1]
   is the mixture above, where each subset's projector is taken with its own
   :math:`D_S` (it lies under :math:`D_S`, and :math:`\sum_S w_S D_S = \Sigma`, so
   :math:`0 \le P^i \le P^{i-1}`). At binary activations it is exactly
   :math:`P - (JP)^+JP`.
2. Eqs. (15)-(16) print :math:`e_i^*` for the reference task velocity
   :math:`\dot e_i^*`, and (15) writes the first inverse :math:`J_1^{\oplus H}` (left
   notation) for the row-activated :math:`J_1^{H\oplus}` of eq. (7).
3. The paper activates rows at the top level only; here any level may carry row
   activations (an inequality lower in the stack), handled by the doubly activated
   inverse, which at binary values is :math:`P(H J P)^+ H`.
8. The paper has no damping. With ``damping = lam > 0`` the command uses the damped
   subset inverses :math:`s/(s^2+\lambda^2)` but the projector :math:`P^i` is built
   from the undamped (rank-truncated) ones, as in ``pinv`` and as the HQP's damped
   increment does (its upper levels stay equality constraints): a damped
   :math:`I - J^\# J` is not a projector, and the levels below leak into this one
   (measured on the force scenario: the visual error stalled at 1.2e-4 under the
   posture task, against 1e-9 for pinv and the HQPs with the same damping). At binary
   activations the damped continuous law is then the damped ``pinv`` exactly.

Operational space. With :math:`A = LL^\top` and :math:`u = L^\top\ddot q`, the
task :math:`J\ddot q = r` reads :math:`(JL^{-\top})u = r`, and minimising the
acceleration energy :math:`\ddot q^\top A\ddot q = \|u\|^2` makes the
operational-space hierarchy the kinematic one applied to :math:`\tilde J_i = J_i
L^{-\top}`; then :math:`\tau = L u + b`. This is eqs. (28)-(31) (there with the
symmetric root :math:`\sqrt A`; any factor gives the same torque since the inverse is
covariant under an orthogonal change of coordinates). Departures:

4. Eqs. (22)-(24) print :math:`(\ddot e^* - b)`; with eq. (17)'s
   :math:`\ddot e + b = JA^{-1}\tau` the sign is :math:`+b` (as in (19), (30), (31)).
5. Eq. (25) prints :math:`J^\top N_\oplus` where eq. (24) has :math:`J^\top\Lambda_\oplus`.
6. Eq. (30) prints :math:`(J_2A^{-1})N^\parallel_\oplus A(\cdot)` and (31)
   :math:`\sqrt A (J_iA^{-1/2})N^\parallel_\oplus(\cdot)`: the inverse sign is lost; the
   law is :math:`\tau_i = \tau_{i-1} + \sqrt A\,(J_iA^{-1/2})^{N^\parallel_{i-1}\oplus}
   (\ddot e_i^* + b_i - J_iA^{-1}\tau_{i-1})`, and the projector recursion under (31) is
   the corrected recursion 1 applied to :math:`J_iA^{-1/2}`.
7. Gravity and Coriolis forces are compensated outside the hierarchy
   (:math:`\tau = A\ddot q + b`, as whole-body controllers do) instead of entering
   each task's :math:`b_i`; both agree when the stack constrains every joint (a
   posture task at the bottom), and this one does not let gravity act in the null space.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from contopt._validate import FloatArray
from contopt.inverse import DEFAULT, InverseOptions, activated_inverse, eigh, frobenius, snap
from contopt.solvers import compiled
from contopt.solvers.projection import ProjectionSolver


def _is_diagonal(P: FloatArray) -> bool:
    """Whether every off-diagonal entry of ``P`` is exactly 0."""
    return int(np.count_nonzero(P)) == int(np.count_nonzero(np.diagonal(P)))


def _orthonormal_columns(J: FloatArray) -> bool:
    m, n = J.shape
    if m < n:
        return False
    G = J.T @ J
    G.flat[:: n + 1] -= 1.0
    return bool(np.abs(G).max() < 1e-12)


def _inverse_and_projector(
    B: FloatArray,
    h: FloatArray | None,
    cols: FloatArray | None,
    opts: InverseOptions,
    exact: InverseOptions,
    scale: float,
) -> tuple[FloatArray, FloatArray]:
    """The (damped) activated inverse of ``B`` and the undamped projector mixture
    (departure 8): one call when ``opts`` has no damping, else two."""
    X, Z = activated_inverse(B, h, cols, opts, scale=scale, want_proj=opts is exact)
    if opts is not exact:
        _, Z = activated_inverse(B, h, cols, exact, scale=scale)
    assert Z is not None
    return X, Z


def continuous_hierarchy(
    Js: list[FloatArray],
    refs: list[FloatArray],
    hs: list[FloatArray | None],
    opts: InverseOptions = DEFAULT,
    keep_projectors: bool = True,
    level_opts: list[InverseOptions] | None = None,
) -> tuple[FloatArray, list[FloatArray]]:
    r"""Kinematic continuous hierarchy: returns ``dq`` and the projector after each level.

    While the projector is diagonal (joint limits on top: it is ``diag(1 - h)``) the
    columns are activated directly; once it is not, by its eigen-decomposition
    :math:`P = U\Sigma U^\top` (eq. (14)). ``level_opts``: each level's options (the
    damping of a level scaled into range), default ``opts`` for all.
    """
    n = Js[0].shape[1]
    exact = opts if opts.damping == 0.0 else dataclasses.replace(opts, damping=0.0)
    dq = np.zeros(n)
    diag: FloatArray | None = np.ones(n)  # P as a diagonal while it is one
    P: FloatArray | None = None
    projectors: list[FloatArray] = []
    each = level_opts if level_opts is not None else [opts] * len(Js)
    for J, ref, h, opts in zip(Js, refs, hs, each, strict=True):
        shrink = 1.0 / (1.0 + opts.damping * opts.damping)
        resid = ref - J @ dq
        scale = frobenius(J)
        if diag is not None:
            # the shortcut's singular values are all 1, kept only below the cut-off
            # (rcond * ||J||_F >= 1 drops the level, as the general path does)
            ortho = h is None and opts.rcond * scale < 1.0 and _orthonormal_columns(J)
            if ortho:
                # J^T J = I: the column-activated inverse is W J^T / (1 + lam^2)
                # (every singular value of each J D_S is 1), and P becomes 0
                dq += diag * (J.T @ resid) * shrink
                diag = np.zeros(n)
            else:
                full_cols = float(diag.min()) == 1.0
                cols = None if full_cols else diag
                X, Z = _inverse_and_projector(J, h, cols, opts, exact, scale)
                dq += X @ resid
                Pn = -Z
                Pn.flat[:: n + 1] += diag
                Pn = 0.5 * (Pn + Pn.T)
                if _is_diagonal(Pn):
                    diag = np.diagonal(Pn).copy()
                else:
                    diag, P = None, Pn
        else:
            assert P is not None
            if h is None and opts.rcond * scale < 1.0 and _orthonormal_columns(J):
                dq += P @ (J.T @ resid) * shrink
                P = np.zeros((n, n))
            else:
                sigma, U = eigh(P)
                sigma = snap(sigma)  # also clips round-off outside [0, 1]
                # directions with sigma = 0 take no part in any subset: drop them (eigh
                # sorts ascending, so they are the first columns of U)
                z = int(np.searchsorted(sigma, 0.0, side="right"))
                if z == n:
                    P = np.zeros((n, n))
                else:
                    sigma, U = sigma[z:], U[:, z:]
                    X, Z = _inverse_and_projector(J @ U, h, sigma, opts, exact, scale)
                    dq += U @ (X @ resid)
                    S = -Z
                    S.flat[:: n - z + 1] += sigma
                    Pn = U @ S @ U.T
                    P = 0.5 * (Pn + Pn.T)
        if keep_projectors:
            projectors.append(np.diag(diag) if diag is not None else P.copy())  # type: ignore[union-attr]
    return dq, projectors


#: Values of ``path`` (:data:`contopt.solvers.compiled.PATHS`).
PATHS = compiled.PATHS


class ContinuousSolver(ProjectionSolver):
    """The paper's continuous law (``continuous``).

    Parameters
    ----------
    options : InverseOptions
        Rank tolerance, damping, enumeration cap.
    keep_projectors : bool
        Return every level's projector in the :class:`~contopt.solution.Solution`.
    path : {"auto", "numpy", "compiled"}
        ``numpy``: :func:`continuous_hierarchy`, the reference; ``compiled``: the Numba
        kernels of :mod:`contopt.solvers.compiled` (they agree with the reference on the
        property suite; a step that would enumerate more than ``max_subsets`` subsets
        runs on the reference); ``auto`` (default): compiled when Numba is installed.
        The first solver built in a process compiles the kernels (about 15 s) or loads
        them from Numba's cache (0.3 s).
    """

    name = "continuous"
    family = "continuous"

    def __init__(
        self,
        options: InverseOptions = DEFAULT,
        keep_projectors: bool = True,
        path: str = "auto",
        check: bool = False,
    ) -> None:
        super().__init__(options, keep_projectors, check)
        self.compiled = compiled.use_compiled(path, "the compiled path of the continuous law")
        self.path = path
        if self.compiled:
            compiled.warm_up()  # compiles (or loads) the kernels now, not in the loop

    def hierarchy(
        self,
        Js: list[FloatArray],
        refs: list[FloatArray],
        hs: list[FloatArray | None],
        level_opts: list[InverseOptions] | None = None,
    ) -> tuple[FloatArray, list[FloatArray]]:
        if level_opts is not None:  # damped levels scaled into range: options per level
            return continuous_hierarchy(
                Js, refs, hs, self.options, self.keep_projectors, level_opts
            )
        if self.compiled:
            try:
                out = compiled.continuous_hierarchy_compiled(
                    Js, refs, hs, self.options, self.keep_projectors
                )
            except np.linalg.LinAlgError:
                out = None
            if out is not None:
                return out
        return continuous_hierarchy(Js, refs, hs, self.options, self.keep_projectors)
