"""Numba kernel of the visual task's features and Jacobian (see :mod:`.visual`).

Imported on first use only (it imports Numba); ``nopython``, cached on disk. The NumPy of
:meth:`~contopt.robot.tasks.visual.VisualServo._evaluate` is the reference, and raises the
named errors: the kernel only reports that one occurred (``status``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def features_jacobian(points, R, p, Jw, z_star, a_star):  # type: ignore[no-untyped-def]
    r"""``(s, J_s, status)`` at the camera pose ``(R, p)`` with its world-aligned Jacobian
    ``Jw`` (6, n): :math:`s = (x_g, y_g, a_n)` and :math:`J_s = L_s M J_q`, with the rows
    of :func:`contopt.robot.vision.interaction_matrix` (kind ``"paper"``) for the point
    rows :math:`L_x = (-1/Z, 0, x/Z, xy, -(1+x^2), y)`,
    :math:`L_y = (0, -1/Z, y/Z, 1+y^2, -xy, -x)`: :math:`L_{x_g}, L_{y_g}` their means,
    :math:`L_{a_n} = -\frac{a_n}{2a}\sum_k 2(\tilde x_k L_{x_k} + \tilde y_k L_{y_k})`.
    ``status``: 0, 1 (a point not in front of the camera), 2 (every point at one image
    position)."""
    N = points.shape[0]
    n = Jw.shape[1]
    s = np.zeros(3)
    J = np.zeros((3, n))
    x = np.empty(N)
    y = np.empty(N)
    iz = np.empty(N)
    for k in range(N):
        d0 = points[k, 0] - p[0]
        d1 = points[k, 1] - p[1]
        d2 = points[k, 2] - p[2]
        Z = d0 * R[0, 2] + d1 * R[1, 2] + d2 * R[2, 2]
        if not Z > 0.0:
            return s, J, 1
        iz[k] = 1.0 / Z
        x[k] = (d0 * R[0, 0] + d1 * R[1, 0] + d2 * R[2, 0]) * iz[k]
        y[k] = (d0 * R[0, 1] + d1 * R[1, 1] + d2 * R[2, 1]) * iz[k]
    xg = x.sum() / N
    yg = y.sum() / N
    a = 0.0
    for k in range(N):
        a += (x[k] - xg) ** 2 + (y[k] - yg) ** 2
    if not a > 0.0:
        return s, J, 2
    an = z_star * np.sqrt(a_star / a)
    s[0], s[1], s[2] = xg, yg, an
    L = np.zeros((3, 6))
    c = -0.5 * an / a
    for k in range(N):
        xk, yk, zk = x[k], y[k], iz[k]
        Lx = (-zk, 0.0, xk * zk, xk * yk, -(1.0 + xk * xk), yk)
        Ly = (0.0, -zk, yk * zk, 1.0 + yk * yk, -xk * yk, -xk)
        wx = 2.0 * (xk - xg)
        wy = 2.0 * (yk - yg)
        for j in range(6):
            L[0, j] += Lx[j] / N
            L[1, j] += Ly[j] / N
            L[2, j] += wx * Lx[j] + wy * Ly[j]
    for j in range(6):
        L[2, j] *= c
    # J = L[:, :3] R^T Jw[:3] + L[:, 3:] R^T Jw[3:]: first M = L R^T per block (3 x 3)
    for i in range(3):
        for b in range(2):
            m0 = L[i, 3 * b] * R[0, 0] + L[i, 3 * b + 1] * R[0, 1] + L[i, 3 * b + 2] * R[0, 2]
            m1 = L[i, 3 * b] * R[1, 0] + L[i, 3 * b + 1] * R[1, 1] + L[i, 3 * b + 2] * R[1, 2]
            m2 = L[i, 3 * b] * R[2, 0] + L[i, 3 * b + 1] * R[2, 1] + L[i, 3 * b + 2] * R[2, 2]
            for col in range(n):
                J[i, col] += m0 * Jw[3 * b, col] + m1 * Jw[3 * b + 1, col] + m2 * Jw[3 * b + 2, col]
    return s, J, 0
