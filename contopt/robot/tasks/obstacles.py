r"""Avoidance of sphere obstacles by the robot's collision capsules, as an Inequality.

For a capsule of axis segment :math:`[A, B]` and radius :math:`r` and a sphere of centre
:math:`c` and radius :math:`\rho`, the witness point is the closest point of the segment,
:math:`p = A + t^* u` with :math:`u = B - A`,
:math:`t^* = \mathrm{clip}((c - A)\cdot u / |u|^2, 0, 1)`, and the distance is

.. math::

    d = \lVert p - c \rVert - r - \rho, \qquad n = (p - c) / \lVert p - c \rVert .

Because :math:`p` minimises the distance along the segment (an interior minimum, or a
fixed end point), its sliding does not contribute to the first derivative:

.. math::

    \frac{\partial d}{\partial q} = n^T J_p, \qquad
    J_p = J_v - [p - o]_\times J_\omega,

with :math:`(J_v, J_\omega)` the LOCAL_WORLD_ALIGNED Jacobian of the capsule's frame
(origin :math:`o`) and :math:`J_p` that of the material point at :math:`p`. The
second derivative does see the sliding; with :math:`w = p - c`,
:math:`D = \lVert w\rVert` and the material point's velocity :math:`v_p` and
acceleration :math:`a_p` at :math:`\ddot q = 0`,

.. math::

    \dot t = -\frac{v_p\cdot u + w\cdot\dot u}{|u|^2}\ (\text{0 at an end point}),\quad
    \dot w = v_p + \dot t u, \quad
    \dot J_d\dot q = \frac{|\dot w|^2 - (n\cdot\dot w)^2}{D} + n\cdot a_p
                   + 2\dot t\, n\cdot\dot u,

where :math:`\dot u = \omega\times u`. The obstacles are static. When the sphere's
centre lies on the capsule axis (:math:`D = 0`, deep penetration) :math:`n` is
undefined and the row's Jacobian is set to zero.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_positive, as_vector
from contopt.exceptions import InputError
from contopt.robot.model import Capsule, RobotModel
from contopt.robot.tasks.base import InequalityBuilder
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind

_D_MIN = 1e-12  # [m] below this the normal is undefined


class ObstacleAvoidance(InequalityBuilder):
    """Keep every (capsule, sphere) distance above ``margin``: an Inequality of rows
    ``margin <= d_ij(q)`` (no upper bound), one per pair, capsule-major.

    It can share the top priority level with :class:`~contopt.robot.JointLimits`
    (pass ``[limits.velocity(q), obstacles.velocity(q)]`` as the first stack entry).

    Parameters
    ----------
    model : RobotModel
    obstacles : sequence of (center, radius)
        Static spheres, centres (3,) in the world [m], radii >= 0 [m]. Settable
        attribute (a new list may have another length).
    capsules : sequence of Capsule, optional
        Robot shapes; default the model's capsule and sphere geoms
        (:meth:`RobotModel.collision_capsules`).
    bodies : iterable of str, optional
        With ``capsules=None``: keep only the geoms of these bodies.
    margin : float
        Smallest allowed distance [m] between surfaces (>= 0).
    buffer : float
        Width [m] of the activation band above ``margin`` (> 0).
    gain : float
        :math:`\\lambda` [1/s] of the inequality.
    name : str
    """

    def __init__(
        self,
        model: RobotModel,
        obstacles: Sequence[tuple[ArrayLike, float]],
        capsules: Sequence[Capsule] | None = None,
        bodies: Iterable[str] | None = None,
        margin: float = 0.02,
        buffer: float = 0.1,
        gain: float = 10.0,
        *,
        name: str = "obstacles",
    ) -> None:
        super().__init__(model, name)
        caps = list(model.collision_capsules(bodies) if capsules is None else capsules)
        if not caps:
            raise InputError("capsules", "at least one robot capsule", "none")
        for i, c in enumerate(caps):
            if not isinstance(c, Capsule):
                raise InputError(f"capsules[{i}]", "a Capsule", type(c).__name__)
            model.frame_id(c.frame)
            as_positive(c.radius, f"capsules[{i}].radius", allow_zero=True)
        self.capsules = caps
        frames = list(dict.fromkeys(c.frame for c in caps))
        self._frames = frames
        self._frame_of = np.array([frames.index(c.frame) for c in caps])
        self._a = np.array([as_vector(c.a, "capsule.a", 3) for c in caps])  # (k, 3) in frame
        self._b = np.array([as_vector(c.b, "capsule.b", 3) for c in caps])  # (k, 3) in frame
        self._rc = np.array([float(c.radius) for c in caps])  # (k,)
        self.margin = as_positive(margin, "margin", allow_zero=True)
        self.buffer = as_positive(buffer, "buffer")
        self.gain = as_positive(gain, "gain")
        self.obstacles = obstacles

    # ------------------------------------------------------------------ obstacles
    @property
    def obstacles(self) -> list[tuple[FloatArray, float]]:
        """The spheres as ``[(center (3,), radius), ...]``."""
        return [(c.copy(), float(r)) for c, r in zip(self._centers, self._radii, strict=True)]

    @obstacles.setter
    def obstacles(self, value: Sequence[tuple[ArrayLike, float]]) -> None:
        obs = list(value)
        if not obs:
            raise InputError("obstacles", "at least one (center, radius) sphere", "[]")
        centers, radii = [], []
        for i, item in enumerate(obs):
            try:
                c, r = item
            except (TypeError, ValueError) as exc:
                raise InputError(f"obstacles[{i}]", "a (center, radius) pair", repr(item)) from exc
            centers.append(as_vector(c, f"obstacles[{i}] center", 3))
            radii.append(as_positive(r, f"obstacles[{i}] radius", allow_zero=True))
        self._centers = np.array(centers)  # (o, 3)
        self._radii = np.array(radii)  # (o,)
        m = len(self.capsules) * len(obs)
        self._lower = np.full(m, self.margin)  # (m,) [m]
        self._upper = np.full(m, np.inf)
        self._buffer = np.full(m, self.buffer)
        for arr in (self._lower, self._upper, self._buffer):
            arr.setflags(write=False)

    @property
    def pairs(self) -> list[tuple[str, int]]:
        """Row labels ``(capsule name, obstacle index)``, in row order."""
        return [(c.name, j) for c in self.capsules for j in range(len(self._radii))]

    def row_names(self) -> list[str]:
        """``<name>:<capsule>/<obstacle index>`` per row (lower bounds only)."""
        return [f"{self.name}:{c}/{k}" for c, k in self.pairs]

    # ------------------------------------------------------------------ geometry
    def _frames_state(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Per capsule: frame origin o (k, 3), rotation R (k, 3, 3), Jv, Jw (k, 3, n)."""
        R, o, J = self.model.frames_placements_jacobians(q, self._frames)
        idx = self._frame_of
        return o[idx], R[idx], J[idx, :3], J[idx, 3:]

    def _witness(
        self, o: FloatArray, R: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray]:
        """Closest points: u (k, 3), t (k, o), p (k, o, 3), w (k, o, 3), D (k, o), interior."""
        A = o + np.einsum("kij,kj->ki", R, self._a)
        B = o + np.einsum("kij,kj->ki", R, self._b)
        u = B - A
        uu = np.einsum("ki,ki->k", u, u)
        AC = self._centers[None, :, :] - A[:, None, :]  # (k, o, 3)
        safe = np.where(uu > 0.0, uu, 1.0)
        t_raw = np.einsum("koi,ki->ko", AC, u) / safe[:, None]
        t_raw = np.where(uu[:, None] > 0.0, t_raw, 0.0)
        t = np.clip(t_raw, 0.0, 1.0)
        interior = (t_raw > 0.0) & (t_raw < 1.0)
        p = A[:, None, :] + t[..., None] * u[:, None, :]
        w = p - self._centers[None, :, :]
        D = np.sqrt(np.einsum("koi,koi->ko", w, w))
        return u, t, p, w, D, interior

    def distances(self, q: ArrayLike) -> FloatArray:
        """Surface distances ``d`` (k * o,) [m], capsule-major (negative: penetration)."""
        qv = np.asarray(q, dtype=float)
        o, R, _, _ = self._frames_state(qv)
        _, _, _, _, D, _ = self._witness(o, R)
        return (D - self._rc[:, None] - self._radii[None, :]).ravel()

    def distances_and_jacobian(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(d (m,), dd/dq (m, n))`` with ``m = capsules * obstacles``."""
        qv = np.asarray(q, dtype=float)
        d, J, *_ = self._evaluate(qv)
        return d, J

    def _evaluate(self, q: FloatArray) -> tuple:
        o, R, Jv, Jw = self._frames_state(q)
        u, t, p, w, D, interior = self._witness(o, R)
        ok = D > _D_MIN
        n_vec = np.where(ok[..., None], w / np.where(ok, D, 1.0)[..., None], 0.0)  # (k, o, 3)
        r = p - o[:, None, :]  # (k, o, 3)
        J = np.matmul(n_vec, Jv) + np.matmul(_cross(r, n_vec), Jw)  # (k, o, n)
        d = D - self._rc[:, None] - self._radii[None, :]
        m = d.size
        return d.reshape(m), J.reshape(m, self.model.n), (o, u, t, w, D, interior, n_vec, r, Jv, Jw)

    def drift(self, q: ArrayLike, dq: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(J_d dq, dJ_d dq)``, each (m,): distance velocity and its drift at qdd = 0."""
        qv = np.asarray(q, dtype=float)
        dqv = np.asarray(dq, dtype=float)
        _, J, extra = self._evaluate(qv)
        return J @ dqv, self._drift(qv, dqv, extra)

    def _drift(self, q: FloatArray, dq: FloatArray, extra: tuple) -> FloatArray:
        o, u, t, w, D, interior, n_vec, r, Jv, Jw = extra
        nf = len(self._frames)
        vel = np.empty((nf, 6))
        acc = np.empty((nf, 6))
        for i, f in enumerate(self._frames):
            vel[i], acc[i] = self.model.frame_spatial_velocity_acceleration(q, dq, f)
        idx = self._frame_of
        v_o, om = vel[idx, :3], vel[idx, 3:]  # (k, 3)
        a_o, al = acc[idx, :3], acc[idx, 3:]
        omk = om[:, None, :]
        v_p = v_o[:, None, :] + _cross(omk, r)  # (k, o, 3)
        a_p = a_o[:, None, :] + _cross(al[:, None, :], r) + _cross(omk, _cross(omk, r))
        du = _cross(om, u)  # (k, 3)
        uu = np.einsum("ki,ki->k", u, u)
        safe = np.where(uu > 0.0, uu, 1.0)
        t_dot = -(np.einsum("koi,ki->ko", v_p, u) + np.einsum("koi,ki->ko", w, du)) / safe[:, None]
        t_dot = np.where(interior, t_dot, 0.0)
        w_dot = v_p + t_dot[..., None] * u[:, None, :]
        n_wd = np.einsum("koi,koi->ko", n_vec, w_dot)
        ok = D > _D_MIN
        curv = np.where(
            ok, (np.einsum("koi,koi->ko", w_dot, w_dot) - n_wd**2) / np.where(ok, D, 1.0), 0.0
        )
        out = (
            curv
            + np.einsum("koi,koi->ko", n_vec, a_p)
            + 2.0 * t_dot * np.einsum("koi,ki->ko", n_vec, du)
        )
        return out.ravel()

    # ------------------------------------------------------------------ entries
    def bounds(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(margin, inf, buffer)`` per row (m,) [m]."""
        return self._lower, self._upper, self._buffer

    def evaluate(self, q: FloatArray) -> tuple[FloatArray, FloatArray, object]:
        """``(d (m,), dd/dq (m, n), geometry)``: ``margin <= d(q)``."""
        return self._evaluate(q)

    def rates(
        self, q: FloatArray, dq: FloatArray, J: FloatArray, aux: object
    ) -> tuple[FloatArray, FloatArray]:
        """``(J dq, dJ dq)`` (the witness points' sliding included, module docstring)."""
        return J @ dq, self._drift(q, dq, aux)  # type: ignore[arg-type]


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis, with broadcasting (``np.cross`` checks its
    arguments at a cost above that of the products at these sizes)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _build(robot: RobotModel, p: dict[str, Any], q0: FloatArray, name: str) -> ObstacleAvoidance:
    return ObstacleAvoidance(
        robot,
        [(np.array(c), rad) for c, rad in p["spheres"]],
        bodies=p["bodies"],
        margin=p["margin"],
        buffer=p["buffer"],
        gain=p["gain"],
        name=name,
    )


KIND = register_kind(
    TaskKind(
        name="obstacle",
        builder=ObstacleAvoidance,
        params=(
            Param("spheres", "spheres", doc="tables {center, radius} [m]"),
            Param("margin", "number", 0.02, nonneg=True, doc="[m]"),
            Param("buffer", "number", 0.1, positive=True, doc="[m]"),
            Param("gain", "number", 10.0, positive=True, rate=True),
            Param(
                "bodies",
                "strings",
                None,
                doc="default: every body with a capsule",
                expected="a list of body names",
            ),
        ),
        build=_build,
        doc="avoidance of sphere obstacles by the robot's capsules.",
    )
)
