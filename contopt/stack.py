r"""The two kinds of stack entries: bilateral :class:`Task` and unilateral :class:`Inequality`.

A stack is a list of them, highest priority first. Each solver family reads an entry
in its own natural form (:func:`compile_stack`):

* the continuous and pseudo-inverse laws see an :class:`Inequality` as an *activated
  task* (eq. (33)): one row per finite bound, with activation rising through
  :math:`f_\beta` (eq. (34)) from 0 at ``buffer`` inside the bound to 1 at the bound,
  and the reference of eq. (2), :math:`\dot e^* = -\lambda\,e'` on the unilateral
  function :math:`e' = (\text{lower} + \text{buffer}) - e \le 0` (and its mirror for the
  upper bound): it drives :math:`e` back to the inner edge of the band;
* the QP solvers see it as a *velocity damper*, the inequality
  :math:`\lambda(\text{lower} - e) \le J\dot q \le \lambda(\text{upper} - e)`.

At torque level the reference is a task acceleration :math:`J\ddot q`: for a
bilateral task the caller passes :math:`\ddot e^* - \dot J\dot q`; for an inequality
the PD form :math:`k_p(\cdot) - k_d\dot e - \dot J\dot q` is built with
:math:`k_p = \lambda^2`, :math:`k_d = 2\lambda` (critical damping), from the
``velocity`` (:math:`\dot e`) and ``drift`` (:math:`\dot J\dot q`) given to the inequality.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from contopt._signature import checked, checked_init
from contopt._validate import (
    FloatArray,
    as_activation,
    as_broadcast,
    as_matrix,
    as_positive,
    as_vector,
)
from contopt.activation import check_bounds, side_activations
from contopt.exceptions import InputError

Level = Literal["velocity", "torque"]


@checked_init
class Task:
    r"""Bilateral task ``J dq = ref`` (or ``J qdd = ref`` at torque level).

    Parameters
    ----------
    J : array_like, shape (m, n)
        Task Jacobian.
    ref : array_like, shape (m,)
        Desired task velocity (velocity level) or task acceleration term
        :math:`\ddot e^* - \dot J \dot q` (torque level).
    activation : array_like, shape (m,), optional
        Row activations in [0, 1]; ``None`` is a bilateral task (all rows at 1).
    weight : float
        Weight of the task in the weighted-QP baseline (``wqp-*``): it costs
        :math:`\text{weight}^2\|J x - ref\|^2`, also beside other tasks of its level;
        ignored elsewhere.
    name : str
        Label used in reports.
    """

    __slots__ = ("J", "ref", "activation", "weight", "name")

    def __init__(
        self,
        J: ArrayLike,
        ref: ArrayLike,
        activation: ArrayLike | None = None,
        *,
        weight: float = 1.0,
        name: str = "",
    ) -> None:
        self.J = as_matrix(J, "J")
        m = self.J.shape[0]
        if m == 0:
            raise InputError("J", "a task with at least one row", "0 rows")
        if self.J.shape[1] == 0:
            raise InputError("J", "at least one column (joint)", "0 columns")
        self.ref = as_vector(ref, "ref", m)
        self.activation = None if activation is None else as_activation(activation, "activation", m)
        self.weight = as_positive(weight, "weight")
        self.name = str(name)

    @classmethod
    def trusted(
        cls,
        J: FloatArray,
        ref: FloatArray,
        activation: FloatArray | None = None,
        weight: float = 1.0,
        name: str = "",
    ) -> Task:
        """Build without argument checks, for loops whose arrays are known valid."""
        t = cls.__new__(cls)
        t.J, t.ref, t.activation, t.weight, t.name = J, ref, activation, weight, name
        return t

    @property
    def n(self) -> int:
        return int(self.J.shape[1])

    def __repr__(self) -> str:
        return f"Task(name={self.name!r}, rows={self.J.shape[0]}, n={self.n})"


@checked_init
class Inequality:
    """Unilateral task ``lower <= e <= upper`` with ``J = de/dq``.

    Parameters
    ----------
    J : array_like, shape (m, n)
    value : array_like, shape (m,)
        Current value of ``e``.
    lower, upper : array_like, shape (m,) or scalar
        Bounds; use ``-inf`` / ``inf`` for a one-sided constraint.
    buffer : array_like or float
        Width of the transition band inside each bound, in the units of ``e`` (> 0).
    gain : float
        Gain :math:`\\lambda` [1/s] of the reference (continuous / pinv) and of the
        velocity damper (QP).
    velocity, drift : array_like, shape (m,), optional
        :math:`\\dot e` and :math:`\\dot J \\dot q`, used at torque level only.
    """

    __slots__ = ("J", "value", "lower", "upper", "buffer", "gain", "velocity", "drift", "name")

    def __init__(
        self,
        J: ArrayLike,
        value: ArrayLike,
        lower: ArrayLike,
        upper: ArrayLike,
        *,
        buffer: ArrayLike = 0.1,
        gain: float = 10.0,
        velocity: ArrayLike | None = None,
        drift: ArrayLike | None = None,
        name: str = "",
    ) -> None:
        self.J = as_matrix(J, "J")
        m = self.J.shape[0]
        if m == 0:
            raise InputError("J", "an inequality with at least one row", "0 rows")
        if self.J.shape[1] == 0:
            raise InputError("J", "at least one column (joint)", "0 columns")
        self.value = as_vector(value, "value", m)
        self.lower, self.upper, self.buffer = check_bounds(lower, upper, buffer, m)
        self.gain = as_positive(gain, "gain")
        self.velocity = None if velocity is None else as_vector(velocity, "velocity", m)
        self.drift = None if drift is None else as_vector(drift, "drift", m)
        self.name = str(name)

    @classmethod
    def trusted(
        cls,
        J: FloatArray,
        value: FloatArray,
        lower: FloatArray,
        upper: FloatArray,
        buffer: FloatArray,
        gain: float,
        velocity: FloatArray | None = None,
        drift: FloatArray | None = None,
        name: str = "",
    ) -> Inequality:
        """Build without argument checks (arrays of shape (m,) already valid)."""
        t = cls.__new__(cls)
        t.J, t.value, t.lower, t.upper, t.buffer = J, value, lower, upper, buffer
        t.gain, t.velocity, t.drift, t.name = gain, velocity, drift, name
        return t

    @property
    def n(self) -> int:
        return int(self.J.shape[1])

    def activations(self) -> tuple[FloatArray, FloatArray]:
        """``(h_lower, h_upper)`` of eq. (33) in the units of e."""
        return side_activations(self.value, self.lower, self.upper, self.buffer)

    def __repr__(self) -> str:
        return f"Inequality(name={self.name!r}, rows={self.J.shape[0]}, n={self.n})"


@checked_init
class VelocityLimit(Inequality):
    r"""Hard bounds on the velocity command, ``lower <= J dq <= upper`` (velocity level).

    Every law honours it, each by its own mechanism:

    * the QP laws (``hqp-*``, ``wqp-*``) as the constraint itself: it is an
      :class:`Inequality` of value 0 and gain 1, whose velocity damper
      :math:`\lambda(\text{lower} - e) \le J\dot q \le \lambda(\text{upper} - e)` is
      exactly these bounds; in the ``hqp-*`` cascade, where a level's inequalities are
      soft against that level's own tasks, a limit sharing the top level is solved as a
      level of its own just above the rest of it (the answer keeps the caller's levels
      in its info and activations), so that it stays hard;
    * the projection laws (``continuous``, ``pinv``), whose activated rows cannot hold
      a bound on the command (the rows' value does not move), by **saturating it in
      priority order**: the command is the sum of one contribution per level
      (:math:`\dot q = \sum_i c_i`, the law being linear in the references), and from
      the top down each level keeps the largest share :math:`s_i \in [0, 1]` of its
      own contribution for which the bounds still hold (:meth:`step_scale`), so that
      the lower levels give way first (the task scaling of Flacco, De Luca and Khatib,
      2012). The factors are reported in ``Solution.info["velocity_scales"]`` (one per
      level) and ``info["velocity_scale"]`` (the highest level with a motion). While one
      level is saturating the command is continuous; when a level below meets a bound
      that a level above already holds, its factor can drop to 0 at once (a jump of
      that lower level's motion, as in the saturation in the null space). Before, the
      whole command was scaled by one factor: a posture with pink's default gain then
      throttled a frame task to 5 % of its motion.

    It bounds the whole command: it belongs in the top level (``tasks[0]``, alone or
    beside other entries) and at velocity level only (``solve_torque`` refuses it).

    Parameters
    ----------
    J : array_like, shape (m, n)
        The bounded rates ``J dq`` (the identity: the joint velocities, see
        :meth:`joints`).
    lower, upper : array_like, shape (m,) or scalar
        ``lower < 0 < upper`` (a zero command must be allowed); ``-inf`` / ``inf`` for no
        bound on that side, not both.
    name : str
    """

    __slots__ = ()

    def __init__(
        self, J: ArrayLike, lower: ArrayLike, upper: ArrayLike, *, name: str = "velocity limit"
    ) -> None:
        Jm = as_matrix(J, "J")
        m = Jm.shape[0]
        hint = " (use +/-inf for no bound)"
        lo = as_broadcast(lower, "lower", m, hint)
        up = as_broadcast(upper, "upper", m, hint)
        if not (lo < 0.0).all() or not (up > 0.0).all():
            raise InputError(
                "lower/upper",
                "lower < 0 < upper on every row (the zero command must be allowed)",
                f"lower max {lo.max(initial=-np.inf):g}, upper min {up.min(initial=np.inf):g}",
            )
        half = 0.5 * np.minimum(-lo, up)
        if not np.isfinite(half).all():
            raise InputError("lower/upper", "a finite bound on one side of every row", "none")
        # the band keeps the activated rows of the projection laws at 0 (value 0 is at
        # least two bands from each bound): those laws scale their command instead
        super().__init__(Jm, np.zeros(m), lo, up, buffer=half, gain=1.0, name=name)

    @classmethod
    @checked
    def joints(cls, vmax: ArrayLike, *, name: str = "joint velocity limit") -> VelocityLimit:
        """``-vmax <= dq <= vmax``, ``vmax`` of shape (n,), > 0 [rad/s]."""
        v = as_vector(vmax, "vmax")
        if not (v > 0.0).all():
            raise InputError("vmax", "joint velocity limits > 0", repr(v))
        return cls(np.eye(v.size), -v, v, name=name)

    def step_scale(self, base: FloatArray, dq: FloatArray) -> float:
        r"""The largest :math:`s \in [0, 1]` with ``lower <= J (base + s dq) <= upper``
        (``base`` within the bounds; 0 when ``dq`` points out at a bound ``base`` is on)."""
        a, r = self.J @ base, self.J @ dq
        s = 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            up = r > 0.0
            if up.any():
                s = min(s, float(((self.upper[up] - a[up]) / r[up]).min()))
            down = r < 0.0
            if down.any():
                s = min(s, float(((self.lower[down] - a[down]) / r[down]).min()))
        return s if s > 0.0 else 0.0

    def scale(self, dq: FloatArray) -> float:
        r"""The largest :math:`s \in (0, 1]` with ``lower <= J (s dq) <= upper``."""
        r = self.J @ dq
        s = 1.0
        over = r > self.upper
        if over.any():
            s = min(s, float((self.upper[over] / r[over]).min()))
        under = r < self.lower
        if under.any():
            s = min(s, float((self.lower[under] / r[under]).min()))
        return s

    def __repr__(self) -> str:
        return f"VelocityLimit(name={self.name!r}, rows={self.J.shape[0]}, n={self.n})"


#: What a torque-level solve says of a VelocityLimit in its stack.
TORQUE_REFUSAL = (
    "no VelocityLimit at torque level (it bounds the velocity command; bound the joint "
    "velocities through an Inequality on them instead)"
)


def top_velocity_limits(tasks: object) -> list[VelocityLimit]:
    """The :class:`VelocityLimit` entries of a stack's top level (none elsewhere: the
    stack's check refuses them below the top)."""
    if not isinstance(tasks, list | tuple) or not tasks:
        return []
    top = tasks[0]
    if isinstance(top, VelocityLimit):
        return [top]
    if isinstance(top, list | tuple):
        return [t for t in top if isinstance(t, VelocityLimit)]
    return []


StackEntry = Task | Inequality
