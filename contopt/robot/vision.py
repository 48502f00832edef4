r"""Pinhole projection, image moments of points and their interaction matrices.

The visual task of Mansard & Khatib (ICRA 2008, section V-A) regulates three
features computed from the image moments of :math:`n_p \ge 4` points
(Tahri & Chaumette, ICRA 2004): the centre of gravity :math:`(x_g, y_g)` and a
depth-like feature built from the centred moments of order 2. Its task Jacobian
is :math:`J = L_s\,M\,J_q` (section V-A), built here by :func:`task_jacobian`.

Conventions
-----------
*Camera frame* (optical frame): :math:`z` forward along the optical axis, :math:`x`
right, :math:`y` down. A point :math:`(X, Y, Z)` in this frame has normalised image
coordinates :math:`x = X/Z`, :math:`y = Y/Z`. MuJoCo cameras look along
:math:`-z` with :math:`y` up: for them use
``R_wc = R_mujoco_camera @ MUJOCO_CAMERA_TO_OPTICAL``.

*Camera velocity* :math:`\mathbf v = (v, \omega) \in \mathbb R^6`: the velocity of
the camera frame relative to the static target, **expressed in the camera frame**
(linear velocity of the optical centre first). With the pose
:math:`(R_{wc}, p_{wc})` of the camera in the world,
:math:`\dot R_{wc} = R_{wc}[\omega]_\times` and :math:`\dot p_{wc} = R_{wc} v`; a
static point seen in the camera frame moves as :math:`\dot P = -v - \omega \times P`,
which gives the classical point interaction matrix

.. math::

    \dot{\mathbf x} = L_{\mathbf x}\mathbf v, \qquad
    L_{\mathbf x} = \begin{bmatrix}
        -1/Z & 0 & x/Z & xy & -(1+x^2) & y \\
        0 & -1/Z & y/Z & 1+y^2 & -xy & -x
    \end{bmatrix}.

Every interaction matrix here follows from it by the chain rule (see
:func:`moment_interaction` and :func:`centred_moment_interaction`), for any
per-point depth :math:`Z_k` (a general 3-D target, not only a plane parallel to the
image).

Feature sets (:func:`features`, :func:`interaction_matrix`)
------------------------------------------------------------
``"raw"``        :math:`(x_g, y_g, a)`, :math:`a = \mu_{20} + \mu_{02}`;
``"normalised"`` :math:`(x_n, y_n, a_n)`, :math:`a_n = Z^*\sqrt{a^*/a}`,
:math:`x_n = a_n x_g`, :math:`y_n = a_n y_g` (Tahri & Chaumette 2004);
``"paper"``      :math:`(x_g, y_g, a_n)`: the literal reading of the paper's
:math:`(x_g, y_g, a_z)`, with :math:`a_z` the normalised area of [17].
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_matrix, as_positive, as_vector
from contopt.exceptions import InputError

FeatureKind = Literal["raw", "normalised", "paper"]

MIN_POINTS = 4
"""Fewest points accepted by the moment features (the paper's target has 4 or more)."""

ROTATION_TOL = 1e-6
"""Tolerance on :math:`\\|R^T R - I\\|_\\infty` and :math:`|\\det R - 1|` for a rotation."""

MUJOCO_CAMERA_TO_OPTICAL: FloatArray = np.diag([1.0, -1.0, -1.0])
"""Rotation from a MuJoCo camera frame (looks along -z, y up) to the optical frame."""

_KINDS = ("raw", "normalised", "paper")


class Projection(NamedTuple):
    """Result of :func:`project`."""

    xy: FloatArray
    """(N, 2) normalised image coordinates :math:`(X/Z, Y/Z)`."""
    Z: FloatArray
    """(N,) depths in the camera frame [m], all > 0."""


class VisualJacobian(NamedTuple):
    """Result of :func:`task_jacobian`."""

    J_cam: FloatArray
    """(6, n) Jacobian of the camera twist expressed in the camera frame."""
    J_s: FloatArray
    """(m, n) task Jacobian :math:`L_s J_{cam}`, so that :math:`\\dot s = J_s \\dot q`."""


# ---------------------------------------------------------------- validation


def _rotation(R: ArrayLike, name: str) -> FloatArray:
    a = as_matrix(R, name, 3, 3)
    orth = float(np.abs(a.T @ a - np.eye(3)).max())
    det = float(np.linalg.det(a))
    if orth > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
        raise InputError(
            name,
            f"a rotation matrix (tolerance {ROTATION_TOL:g})",
            f"|R^T R - I| = {orth:.3g}, det = {det:.6g}",
        )
    return a


def _image_points(xy: ArrayLike, name: str = "xy") -> FloatArray:
    a = as_matrix(xy, name, cols=2)
    if a.shape[0] < MIN_POINTS:
        raise InputError(name, f"at least {MIN_POINTS} points", f"{a.shape[0]}")
    return a


def _depths(Z: ArrayLike, n: int) -> FloatArray:
    z = as_vector(Z, "Z", n)
    if (z <= 0.0).any():
        k = int(np.flatnonzero(z <= 0.0)[0])
        raise InputError("Z", "depths > 0 (points in front of the camera)", f"Z[{k}] = {z[k]:g}")
    return z


def _kind(kind: str) -> FeatureKind:
    if kind == "normalized":
        kind = "normalised"
    if kind not in _KINDS:
        raise InputError("kind", f"one of {_KINDS}", repr(kind))
    return kind  # type: ignore[return-value]


def _normalisation(
    kind: FeatureKind, a_star: float | None, z_star: float | None
) -> tuple[float, float]:
    if kind == "raw":
        return 1.0, 1.0  # unused
    if a_star is None or z_star is None:
        raise InputError("a_star, z_star", f"both given for kind={kind!r}", "None")
    return as_positive(a_star, "a_star"), as_positive(z_star, "z_star")


def _order(i: int, j: int) -> tuple[int, int]:
    if int(i) != i or int(j) != j or i < 0 or j < 0:
        raise InputError("i, j", "non-negative integers", f"({i!r}, {j!r})")
    return int(i), int(j)


# ---------------------------------------------------------------- projection


def project(points_world: ArrayLike, R_wc: ArrayLike, p_wc: ArrayLike) -> Projection:
    r"""Project world points with a pinhole camera in normalised coordinates.

    .. math::

        P_k^c = R_{wc}^T (P_k^w - p_{wc}) = (X_k, Y_k, Z_k), \qquad
        (x_k, y_k) = (X_k/Z_k,\; Y_k/Z_k).

    Parameters
    ----------
    points_world : array_like, shape (N, 3)
        Points in world coordinates [m].
    R_wc : array_like, shape (3, 3)
        Orientation of the optical frame (z forward, x right, y down) in the world.
    p_wc : array_like, shape (3,)
        Position of the optical centre in the world [m].

    Returns
    -------
    Projection
        ``(xy, Z)``, of shapes (N, 2) and (N,).

    Raises
    ------
    InputError
        On a wrong shape, a non-finite entry, ``R_wc`` not a rotation, or a point
        with :math:`Z_k \le 0` (behind or on the camera plane).
    """
    P = as_matrix(points_world, "points_world", cols=3)
    if P.shape[0] == 0:
        raise InputError("points_world", "at least one point", "0 points")
    R = _rotation(R_wc, "R_wc")
    p = as_vector(p_wc, "p_wc", 3)
    Pc = (P - p) @ R  # (N, 3): rows of R^T (P - p)
    Z = Pc[:, 2]
    if (Z <= 0.0).any():
        k = int(np.flatnonzero(Z <= 0.0)[0])
        raise InputError(
            "points_world", "points in front of the camera (Z > 0)", f"point {k} at Z = {Z[k]:g}"
        )
    return Projection(Pc[:, :2] / Z[:, None], Z.copy())


def point_interaction(xy: ArrayLike, Z: ArrayLike) -> FloatArray:
    r"""Interaction matrices :math:`L_{\mathbf x_k}` of the image points, shape (N, 2, 6).

    ``point_interaction(xy, Z).reshape(-1, 6)`` is the classical stacked
    (2N, 6) matrix with rows :math:`x_1, y_1, x_2, y_2, \dots`. See the module
    docstring for the formula and the velocity convention.
    """
    pts = as_matrix(xy, "xy", cols=2)
    z = _depths(Z, pts.shape[0])
    return _point_interaction(pts, z)


def _point_interaction(xy: FloatArray, Z: FloatArray) -> FloatArray:
    x, y = xy[:, 0], xy[:, 1]
    iz = 1.0 / Z
    zero = np.zeros_like(x)
    Lx = np.stack([-iz, zero, x * iz, x * y, -(1.0 + x * x), y], axis=-1)
    Ly = np.stack([zero, -iz, y * iz, 1.0 + y * y, -x * y, -x], axis=-1)
    return np.stack([Lx, Ly], axis=1)  # (N, 2, 6)


# ---------------------------------------------------------------- moments


def moment(xy: ArrayLike, i: int, j: int) -> float:
    r"""Raw moment :math:`m_{ij} = \sum_k x_k^i y_k^j` of a set of points."""
    i, j = _order(i, j)
    pts = as_matrix(xy, "xy", cols=2)
    return float(np.sum(pts[:, 0] ** i * pts[:, 1] ** j))


def centred_moment(xy: ArrayLike, i: int, j: int) -> float:
    r"""Centred moment :math:`\mu_{ij} = \sum_k (x_k - x_g)^i (y_k - y_g)^j`."""
    i, j = _order(i, j)
    pts = as_matrix(xy, "xy", cols=2)
    if pts.shape[0] == 0:
        raise InputError("xy", "at least one point", "0 points")
    d = pts - pts.mean(axis=0)
    return float(np.sum(d[:, 0] ** i * d[:, 1] ** j))


def area(xy: ArrayLike) -> float:
    r"""The feature :math:`a = \mu_{20} + \mu_{02}` (use it at the desired pose for :math:`a^*`)."""
    pts = _image_points(xy)
    return _area(pts)


def _area(xy: FloatArray) -> float:
    d = xy - xy.mean(axis=0)
    return float(np.sum(d * d))


def moment_interaction(xy: ArrayLike, Z: ArrayLike, i: int, j: int) -> FloatArray:
    r"""Interaction matrix (6,) of the raw moment :math:`m_{ij}`.

    Differentiating :math:`m_{ij} = \sum_k x_k^i y_k^j` along the motion and
    substituting :math:`\dot x_k = L_{x_k}\mathbf v`, :math:`\dot y_k = L_{y_k}\mathbf v`:

    .. math::

        L_{m_{ij}} = \sum_{k=1}^{n_p}
            \left( i\,x_k^{i-1} y_k^j\, L_{x_k} + j\,x_k^i y_k^{j-1}\, L_{y_k} \right),

    where a term with a zero factor :math:`i` or :math:`j` is absent
    (so :math:`L_{m_{00}} = 0`: the number of points does not change).
    :math:`L_{x_k}`, :math:`L_{y_k}` are the rows of :func:`point_interaction` with
    the depth :math:`Z_k` of each point.
    """
    i, j = _order(i, j)
    pts = as_matrix(xy, "xy", cols=2)
    z = _depths(Z, pts.shape[0])
    Lp = _point_interaction(pts, z)
    x, y = pts[:, 0], pts[:, 1]
    L = np.zeros(6)
    if i > 0:
        L += (i * x ** (i - 1) * y**j) @ Lp[:, 0]
    if j > 0:
        L += (j * x**i * y ** (j - 1)) @ Lp[:, 1]
    return L


def centred_moment_interaction(xy: ArrayLike, Z: ArrayLike, i: int, j: int) -> FloatArray:
    r"""Interaction matrix (6,) of the centred moment :math:`\mu_{ij}`.

    With :math:`\tilde x_k = x_k - x_g`, :math:`\tilde y_k = y_k - y_g` and
    :math:`\dot{\tilde x}_k = \dot x_k - \dot x_g`, the chain rule gives

    .. math::

        \dot\mu_{ij} = \sum_k \left( i\,\tilde x_k^{i-1}\tilde y_k^j (\dot x_k - \dot x_g)
                                   + j\,\tilde x_k^i \tilde y_k^{j-1} (\dot y_k - \dot y_g)
                              \right),

    and since :math:`\sum_k \tilde x_k^{i-1}\tilde y_k^j = \mu_{i-1,j}`,

    .. math::

        L_{\mu_{ij}} = \sum_k \left( i\,\tilde x_k^{i-1}\tilde y_k^j L_{x_k}
                                   + j\,\tilde x_k^i \tilde y_k^{j-1} L_{y_k} \right)
                       - i\,\mu_{i-1,j} L_{x_g} - j\,\mu_{i,j-1} L_{y_g},

    with :math:`L_{x_g} = \frac1{n_p}\sum_k L_{x_k}` (see :func:`interaction_matrix`).
    For order 2 the correction vanishes (:math:`\mu_{10} = \mu_{01} = 0`):
    :math:`L_{\mu_{20}} = 2\sum_k \tilde x_k L_{x_k}`,
    :math:`L_{\mu_{02}} = 2\sum_k \tilde y_k L_{y_k}`,
    :math:`L_{\mu_{11}} = \sum_k (\tilde y_k L_{x_k} + \tilde x_k L_{y_k})`.
    """
    i, j = _order(i, j)
    pts = as_matrix(xy, "xy", cols=2)
    if pts.shape[0] == 0:
        raise InputError("xy", "at least one point", "0 points")
    z = _depths(Z, pts.shape[0])
    Lp = _point_interaction(pts, z)
    d = pts - pts.mean(axis=0)
    dx, dy = d[:, 0], d[:, 1]
    Lg = Lp.mean(axis=0)  # (2, 6): rows L_xg, L_yg
    L = np.zeros(6)
    if i > 0:
        w = i * dx ** (i - 1) * dy**j
        L += w @ Lp[:, 0] - w.sum() * Lg[0]
    if j > 0:
        w = j * dx**i * dy ** (j - 1)
        L += w @ Lp[:, 1] - w.sum() * Lg[1]
    return L


# ---------------------------------------------------------------- features


def features(
    xy: ArrayLike,
    kind: FeatureKind = "normalised",
    *,
    a_star: float | None = None,
    z_star: float | None = None,
) -> FloatArray:
    r"""The 3 visual features of the paper's task, shape (3,).

    .. math::

        x_g = \frac{m_{10}}{m_{00}},\quad y_g = \frac{m_{01}}{m_{00}},\quad
        a = \mu_{20} + \mu_{02},\quad
        a_n = Z^*\sqrt{\frac{a^*}{a}},\quad x_n = a_n x_g,\quad y_n = a_n y_g.

    Parameters
    ----------
    xy : array_like, shape (N, 2), N >= 4
        Normalised image coordinates of the points.
    kind : {"raw", "normalised", "paper"}
        ``"raw"``: :math:`(x_g, y_g, a)`; ``"normalised"``: :math:`(x_n, y_n, a_n)`;
        ``"paper"``: :math:`(x_g, y_g, a_n)`.
    a_star : float, optional
        :math:`a^*`, the value of :math:`a` at the desired pose (:func:`area` of the
        desired image). Required unless ``kind="raw"``.
    z_star : float, optional
        :math:`Z^*`, the desired depth [m]. Required unless ``kind="raw"``.

    Notes
    -----
    For a planar target parallel to the image plane at depth :math:`Z`,
    :math:`a \propto 1/Z^2`, so :math:`a_n = Z` exactly: :math:`a_n` is the depth,
    and :math:`(x_n, y_n) = (X_g, Y_g)` the metric position of the centroid.
    """
    k = _kind(kind)
    pts = _image_points(xy)
    a_s, z_s = _normalisation(k, a_star, z_star)
    xg, yg = pts.mean(axis=0)
    a = _area(pts)
    if k == "raw":
        return np.array([xg, yg, a])
    if a <= 0.0:
        raise InputError("xy", "points not all at one image position (a > 0)", "a = 0")
    an = z_s * np.sqrt(a_s / a)
    if k == "paper":
        return np.array([xg, yg, an])
    return np.array([an * xg, an * yg, an])


def interaction_matrix(
    xy: ArrayLike,
    Z: ArrayLike,
    kind: FeatureKind = "normalised",
    *,
    a_star: float | None = None,
    z_star: float | None = None,
) -> FloatArray:
    r"""Interaction matrix :math:`L_s` (3, 6) of :func:`features`, :math:`\dot s = L_s\mathbf v`.

    Derivation (chain rule from :math:`L_{\mathbf x_k}`, depths :math:`Z_k` per point):

    * centre of gravity, :math:`m_{00} = n_p` constant:

      .. math::

          L_{x_g} = \frac1{n_p}\sum_k L_{x_k}
          = \left[-\overline{Z^{-1}},\ 0,\ \overline{x Z^{-1}},\
                  \overline{xy},\ -(1+\overline{x^2}),\ y_g\right],

      (bars are means over the points), and likewise :math:`L_{y_g}`;
    * :math:`a = \mu_{20}+\mu_{02}`, from :func:`centred_moment_interaction`:

      .. math:: L_a = 2\sum_k \left(\tilde x_k L_{x_k} + \tilde y_k L_{y_k}\right);

    * :math:`a_n = Z^*\sqrt{a^*}\,a^{-1/2}`:

      .. math:: L_{a_n} = -\frac{a_n}{2a} L_a;

    * :math:`x_n = a_n x_g`, :math:`y_n = a_n y_g`:

      .. math:: L_{x_n} = a_n L_{x_g} + x_g L_{a_n}, \qquad
                L_{y_n} = a_n L_{y_g} + y_g L_{a_n}.

    For a plane parallel to the image at depth :math:`Z`, :math:`\sum_k \tilde x_k = 0`
    and :math:`\sum_k(\tilde x_k x_k + \tilde y_k y_k) = a` give
    :math:`L_a = [0, 0, 2a/Z, \dots]`, hence :math:`L_{a_n} = [0, 0, -a_n/Z, \dots]`
    and :math:`L_{x_n} = [-a_n/Z, 0, 0, \dots]`: since :math:`a_n = Z` there, the
    translational block of :math:`(x_n, y_n, a_n)` is exactly :math:`-I_3`
    (the rotational block is not zero for a point set).

    Parameters
    ----------
    xy : array_like, shape (N, 2), N >= 4
    Z : array_like, shape (N,)
        Depth of each point in the camera frame [m] (from :func:`project`).
    kind, a_star, z_star
        As in :func:`features`.
    """
    k = _kind(kind)
    pts = _image_points(xy)
    z = _depths(Z, pts.shape[0])
    a_s, z_s = _normalisation(k, a_star, z_star)
    Lp = _point_interaction(pts, z)  # (N, 2, 6)
    Lg = Lp.mean(axis=0)  # (2, 6): L_xg, L_yg
    d = pts - pts.mean(axis=0)  # (N, 2)
    La = 2.0 * np.einsum("ki,kij->j", d, Lp)
    if k == "raw":
        return np.vstack([Lg, La])
    a = _area(pts)
    if a <= 0.0:
        raise InputError("xy", "points not all at one image position (a > 0)", "a = 0")
    an = z_s * np.sqrt(a_s / a)
    Lan = -0.5 * an / a * La
    if k == "paper":
        return np.vstack([Lg, Lan])
    g = pts.mean(axis=0)
    Lxy_n = an * Lg + g[:, None] * Lan
    return np.vstack([Lxy_n, Lan])


# ---------------------------------------------------------------- robot


def camera_jacobian(J_world: ArrayLike, R_wc: ArrayLike) -> FloatArray:
    r"""Jacobian (6, n) of the camera twist expressed in the camera frame.

    .. math:: J_{cam} = \begin{bmatrix} R_{wc}^T & 0 \\ 0 & R_{wc}^T \end{bmatrix} J_{world}

    Parameters
    ----------
    J_world : array_like, shape (6, n)
        ``[linear; angular]`` Jacobian of the optical centre, both parts expressed
        in world axes (MuJoCo ``mj_jacSite`` / ``mj_jacBody`` order ``jacp`` then
        ``jacr``; Pinocchio ``LOCAL_WORLD_ALIGNED``).
    R_wc : array_like, shape (3, 3)
        Orientation of the optical frame in the world (see the module docstring for
        a MuJoCo camera).

    Notes
    -----
    This is :math:`M J_q` of section V-A. The linear part must be the velocity of
    the optical centre itself (not of another point of the body), since
    :math:`L_s` uses :math:`v` at the projection centre.
    """
    R = _rotation(R_wc, "R_wc")
    J = as_matrix(J_world, "J_world", rows=6)
    return np.vstack([R.T @ J[:3], R.T @ J[3:]])


def task_jacobian(L_s: ArrayLike, J_world: ArrayLike, R_wc: ArrayLike) -> VisualJacobian:
    r"""Camera-frame and task Jacobians: :math:`J_s = L_s J_{cam}`, :math:`\dot s = J_s\dot q`.

    No sign change is needed: :math:`L_s` is already written for a moving camera
    in front of a static target, and :math:`J_{cam}\dot q` is that camera's twist.

    Parameters
    ----------
    L_s : array_like, shape (m, 6)
        Interaction matrix (:func:`interaction_matrix`).
    J_world, R_wc
        As in :func:`camera_jacobian`.
    """
    L = as_matrix(L_s, "L_s", cols=6)
    J_cam = camera_jacobian(J_world, R_wc)
    return VisualJacobian(J_cam, L @ J_cam)


__all__ = [
    "MIN_POINTS",
    "MUJOCO_CAMERA_TO_OPTICAL",
    "FeatureKind",
    "Projection",
    "VisualJacobian",
    "area",
    "camera_jacobian",
    "centred_moment",
    "centred_moment_interaction",
    "features",
    "interaction_matrix",
    "moment",
    "moment_interaction",
    "point_interaction",
    "project",
    "task_jacobian",
]
