r"""The base classes of the task builders, in the manner of pink's and mink's tasks.

A builder is made once on a :class:`~contopt.robot.RobotModel` (its arguments are
checked then) and asked at every control step for its stack entry. A subclass defines
what is particular to it, and the two entries are derived here, once:

* :class:`TaskBuilder` (a bilateral task): :meth:`~TaskBuilder.error` :math:`e(q)`, the
  error *towards* the target (desired minus current, so that the paper's task function
  is :math:`-e`), :meth:`~TaskBuilder.jacobian` :math:`J = \partial(\text{current})/
  \partial q` and :meth:`~TaskBuilder.drift` :math:`\dot J\dot q`. Then

  .. math::

      \text{velocity:}\ J\dot q = \lambda e, \qquad
      \text{torque:}\ J\ddot q = k_p e - k_d J\dot q - \dot J\dot q,

  the reference behaviour :math:`\dot e^* = -\lambda e` of section II-A at velocity
  level, and its critically damped second-order form at torque level
  (:math:`k_p = \lambda^2`, :math:`k_d = 2\lambda` unless given; the reference of
  eq. (17) is :math:`\ddot e^* - \dot J\dot q`).
* :class:`InequalityBuilder` (a unilateral task, eqs. (32)-(33)):
  :meth:`~InequalityBuilder.evaluate` the value :math:`e(q)` and its Jacobian, and
  :meth:`~InequalityBuilder.rates` :math:`(\dot e, \dot J\dot q)`, with the bounds,
  band and gain as attributes; the :class:`~contopt.Inequality` builds its own
  reference (:mod:`contopt.compile`).

``velocity(q)`` and ``torque(q, dq)`` check the state; ``velocity_trusted`` and
``torque_trusted`` skip that check, for loops whose state is known valid (the
simulation, which checks MuJoCo's state every step). Entries are built with
``Task.trusted`` / ``Inequality.trusted``; constant arrays are shared between steps and
read-only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_matrix, as_positive
from contopt.exceptions import InputError
from contopt.robot.model import RobotModel
from contopt.stack import Inequality, StackEntry, Task

_ROTATION_TOL = 1e-6


def frozen(a: FloatArray) -> FloatArray:
    """``a``, made read-only (a constant shared between control steps)."""
    a.setflags(write=False)
    return a


def check_rotation(R: ArrayLike, name: str) -> FloatArray:
    """``R`` as a (3, 3) rotation matrix (tolerance 1e-6), or InputError."""
    a = as_matrix(R, name, 3, 3)
    err = max(float(np.abs(a.T @ a - np.eye(3)).max()), abs(float(np.linalg.det(a)) - 1.0))
    if err > _ROTATION_TOL:
        raise InputError(
            name, f"a rotation matrix (tolerance {_ROTATION_TOL:g})", f"error {err:.3g}"
        )
    return a


class Builder(ABC):
    """What every task builder offers: its entry at velocity and at torque level.

    Parameters
    ----------
    model : RobotModel
    name : str
        Label of the entry (reports, solver diagnostics).
    """

    #: Whether the builder has a target that a scenario's ``move_target`` event moves.
    has_target: ClassVar[bool] = False

    def __init__(self, model: RobotModel, name: str) -> None:
        if not isinstance(model, RobotModel):
            raise InputError("model", "a contopt.robot.RobotModel", type(model).__name__)
        self.model = model
        self.name = str(name)

    def velocity(self, q: ArrayLike) -> StackEntry:
        """The entry for velocity control at ``q`` (n,)."""
        return self.velocity_trusted(self.model.check_q(q))

    def torque(self, q: ArrayLike, dq: ArrayLike) -> StackEntry:
        """The entry for torque control at ``(q, dq)`` (n,), (n,)."""
        return self.torque_trusted(self.model.check_q(q), self.model.check_q(dq, "dq"))

    @abstractmethod
    def velocity_trusted(self, q: FloatArray) -> StackEntry:
        """:meth:`velocity` without the check of ``q``."""

    @abstractmethod
    def torque_trusted(self, q: FloatArray, dq: FloatArray) -> StackEntry:
        """:meth:`torque` without the checks of ``q`` and ``dq``."""

    def translate_target(self, offset: ArrayLike) -> None:
        """Move the target to its initial value plus ``offset`` [m] (``has_target``)."""
        raise InputError(
            f"{self.name}: offset", "a task with a target to move", type(self).__name__
        )

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


class TaskBuilder(Builder):
    r"""A bilateral task: define :meth:`error`, :meth:`jacobian` and :meth:`drift`.

    A subclass may set ``cost`` ((m,) row multipliers :math:`W`, or None): the entry
    is then ``Task(W J, W r)``.

    Parameters
    ----------
    model : RobotModel
    gain : float
        :math:`\lambda` [1/s].
    kp, kd : float, optional
        Torque-level gains (default :math:`\lambda^2`, :math:`2\lambda`).
    weight : float
        Weight of the task in the weighted-QP baseline (``wqp-*``).
    lm_damping : float
        Levenberg-Marquardt term (pink's ``lm_damping``), >= 0: the entry gains the rows
        :math:`\sqrt{\mu}\,I` (reference 0) with :math:`\mu = \text{lm\_damping}
        \,\|r\|^2` for its reference :math:`r` (the weighted rows), so that its level
        minimises :math:`\|WJ\dot q - r\|^2 + \mu\|\dot q\|^2`: a damping that grows
        with the error and vanishes at the target. Every law reads it as rows of the
        level (a full-rank level: lower levels then move only ``wqp``'s answer). pink's
        term is on the displacement :math:`\Delta q = \dot q\,dt`: its ``lm_damping``
        is this one divided by :math:`dt^2`.
    name : str
    """

    #: Row multipliers W of the entry (None: all 1).
    cost: FloatArray | None = None

    def __init__(
        self,
        model: RobotModel,
        gain: float,
        *,
        kp: float | None = None,
        kd: float | None = None,
        weight: float = 1.0,
        lm_damping: float = 0.0,
        name: str,
    ) -> None:
        super().__init__(model, name)
        self.gain = as_positive(gain, "gain")
        self.kp = self.gain * self.gain if kp is None else as_positive(kp, "kp", allow_zero=True)
        self.kd = 2.0 * self.gain if kd is None else as_positive(kd, "kd", allow_zero=True)
        self.weight = as_positive(weight, "weight")
        self.lm_damping = as_positive(lm_damping, "lm_damping", allow_zero=True)

    @abstractmethod
    def error(self, q: ArrayLike) -> FloatArray:
        """:math:`e(q)`, desired minus current, shape (m,)."""

    @abstractmethod
    def jacobian(self, q: ArrayLike) -> FloatArray:
        """:math:`J(q)` of the current value, shape (m, n)."""

    @abstractmethod
    def drift(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """:math:`\\dot J\\dot q`, shape (m,)."""

    def error_and_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(e, J)``; override to share the work of both (one kinematics pass)."""
        return self.error(q), self.jacobian(q)

    def velocity_trusted(self, q: FloatArray) -> Task:
        """``Task(J, gain e)`` (with its ``cost`` and LM rows)."""
        e, J = self.error_and_jacobian(q)
        self._entry_error = (q, e)
        return self._entry(J, self.gain * e)

    def torque_trusted(self, q: FloatArray, dq: FloatArray) -> Task:
        """``Task(J, kp e - kd J dq - dJ dq)`` (with its ``cost`` and LM rows)."""
        e, J = self.error_and_jacobian(q)
        self._entry_error = (q, e)
        ref = self.kp * e - self.kd * (J @ dq) - self.drift(q, dq)
        return self._entry(J, ref)

    def _entry(self, J: FloatArray, ref: FloatArray) -> Task:
        """``Task(W J, W ref)``, and below it ``sqrt(mu) I, 0`` with ``lm_damping``."""
        if self.cost is not None:
            J = self.cost[:, None] * J
            ref = self.cost * ref
        if self.lm_damping > 0.0:
            mu = self.lm_damping * float(ref @ ref)
            n = J.shape[1]
            J = np.vstack((J, np.sqrt(mu) * np.eye(n)))
            ref = np.concatenate((ref, np.zeros(n)))
        return Task.trusted(J, ref, None, self.weight, self.name)

    def current_error(self, q: FloatArray) -> FloatArray:
        """:math:`e(q)`: the one computed for the last entry built from this very ``q``
        array (the simulation builds the stack, then reads the errors of the same
        state), else computed."""
        last = getattr(self, "_entry_error", None)
        if last is not None and last[0] is q:
            return last[1]  # type: ignore[no-any-return]
        return self.error(q)


class InequalityBuilder(Builder):
    """A unilateral task ``lower <= e(q) <= upper``: define :meth:`evaluate`, :meth:`bounds`
    (and :meth:`rates` when the Jacobian varies), and set ``gain``.

    :meth:`row_names` names the activated rows (the lower-side rows of the finite lower
    bounds, then the upper-side rows of the finite upper bounds, as
    :func:`contopt.compile.compile_stack` orders them).
    """

    gain: float

    @abstractmethod
    def bounds(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(lower, upper, buffer)``, each of the rows' shape (m,), read-only."""

    @abstractmethod
    def evaluate(self, q: FloatArray) -> tuple[FloatArray, FloatArray, object]:
        """``(e (m,), J (m, n), aux)``; ``aux`` is handed to :meth:`rates`."""

    def rates(
        self, q: FloatArray, dq: FloatArray, J: FloatArray, aux: object
    ) -> tuple[FloatArray, FloatArray]:
        """``(e_dot, dJ dq)``, each (m,); default ``(J dq, 0)`` (a constant Jacobian)."""
        return J @ dq, np.zeros(J.shape[0])

    def row_names(self) -> list[str]:
        """Names of the activated rows (see the class docstring)."""
        lower, upper, _ = self.bounds()
        lo = [f"{self.name}[{i}]_min" for i, b in enumerate(lower) if b != -np.inf]
        up = [f"{self.name}[{i}]_max" for i, b in enumerate(upper) if b != np.inf]
        return lo + up

    def velocity_trusted(self, q: FloatArray) -> Inequality:
        """``lower <= e <= upper`` with ``J = de/dq``."""
        e, J, _ = self.evaluate(q)
        lower, upper, buffer = self.bounds()
        return Inequality.trusted(J, e, lower, upper, buffer, self.gain, name=self.name)

    def torque_trusted(self, q: FloatArray, dq: FloatArray) -> Inequality:
        """As :meth:`velocity_trusted`, with ``velocity = e_dot`` and ``drift = dJ dq``."""
        e, J, aux = self.evaluate(q)
        edot, drift = self.rates(q, dq, J, aux)
        lower, upper, buffer = self.bounds()
        return Inequality.trusted(
            J,
            e,
            lower,
            upper,
            buffer,
            self.gain,
            velocity=edot,
            drift=drift,
            name=self.name,
        )
