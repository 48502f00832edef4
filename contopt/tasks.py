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

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ._validate import FloatArray, as_activation, as_matrix, as_positive, as_vector
from .activation import check_bounds, side_activations, stacked_side_activations
from .exceptions import InputError

Level = Literal["velocity", "torque"]


class Task:
    """Bilateral task ``J dq = ref`` (or ``J qdd = ref`` at torque level).

    Parameters
    ----------
    J : array_like, shape (m, n)
        Task Jacobian.
    ref : array_like, shape (m,)
        Desired task velocity (velocity level) or task acceleration term
        :math:`\\ddot e^* - \\dot J \\dot q` (torque level).
    activation : array_like, shape (m,), optional
        Row activations in [0, 1]; ``None`` is a bilateral task (all rows at 1).
    weight : float
        Weight of the task in the weighted-QP baseline (``wqp-*``); ignored elsewhere.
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


StackEntry = Task | Inequality


@dataclass
class CompiledLevel:
    """One priority level in the forms every solver family needs.

    Activated-task form (continuous, pinv): ``J`` (m, n), ``ref`` (m,), ``h`` (m,)
    (``None`` means all ones), ``unilateral`` marks the rows from inequalities.
    QP form: equality rows ``A x = b`` weighted by ``w`` (the task activations) and
    inequality rows ``lo <= C x <= up``.
    """

    J: FloatArray
    ref: FloatArray
    h: FloatArray | None
    unilateral: np.ndarray
    A: FloatArray
    b: FloatArray
    w: FloatArray | None
    C: FloatArray
    lo: FloatArray
    up: FloatArray
    names: list[str] = field(default_factory=list)
    weight: float = 1.0

    @property
    def has_inequalities(self) -> bool:
        return self.C.shape[0] > 0


def _inequality_rows(
    t: Inequality, level: Level
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Activated rows (J, ref, h) and damper rows (C, lo, up) of one inequality."""
    h_both = stacked_side_activations(t.value, t.lower, t.upper, t.buffer)
    # a side is absent only where its bound is exactly -inf / +inf: a NaN bound (from a
    # trusted() entry) stays in, reaches the reference and is refused by compile_stack
    fin_lo = t.lower != -np.inf
    fin_up = t.upper != np.inf
    lam = t.gain
    target_lo = t.lower + t.buffer
    target_up = t.upper - t.buffer
    if level == "velocity":
        ref_lo = lam * (target_lo - t.value)
        ref_up = lam * (target_up - t.value)
        c_lo = lam * (t.lower - t.value)
        c_up = lam * (t.upper - t.value)
    else:
        edot = np.zeros_like(t.value) if t.velocity is None else t.velocity
        drift = np.zeros_like(t.value) if t.drift is None else t.drift
        kp, kd = lam * lam, 2.0 * lam
        ref_lo = kp * (target_lo - t.value) - kd * edot - drift
        ref_up = kp * (target_up - t.value) - kd * edot - drift
        c_lo = kp * (t.lower - t.value) - kd * edot - drift
        c_up = kp * (t.upper - t.value) - kd * edot - drift
    if fin_lo.all() and fin_up.all():
        return (np.concatenate((t.J, t.J)), np.concatenate((ref_lo, ref_up)),
                h_both, t.J, c_lo, c_up)
    h_lo, h_up = h_both[: t.value.size], h_both[t.value.size :]
    Jr = np.vstack([t.J[fin_lo], t.J[fin_up]])
    ref = np.concatenate([ref_lo[fin_lo], ref_up[fin_up]])
    h = np.concatenate([h_lo[fin_lo], h_up[fin_up]])
    c_lo = np.where(fin_lo, c_lo, -np.inf)
    c_up = np.where(fin_up, c_up, np.inf)
    return Jr, ref, h, t.J, c_lo, c_up


_NO_ROWS: dict[int, FloatArray] = {}


def _no_rows(n: int) -> FloatArray:
    if n not in _NO_ROWS:
        _NO_ROWS[n] = np.zeros((0, n))
        _NO_ROWS[n].flags.writeable = False
    return _NO_ROWS[n]


_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False


def _single_task(t: Task, n: int) -> CompiledLevel:
    m = t.J.shape[0]
    h = t.activation
    return CompiledLevel(
        J=t.J, ref=t.ref, h=h, unilateral=np.zeros(m, dtype=bool), A=t.J, b=t.ref,
        w=None if h is None or (h == 1.0).all() else h, C=_no_rows(n), lo=_EMPTY, up=_EMPTY,
        names=[t.name], weight=t.weight,
    )


def _single_inequality(t: Inequality, n: int, level: Level) -> CompiledLevel:
    Jr, ref, h, C, lo, up = _inequality_rows(t, level)
    return CompiledLevel(
        J=Jr, ref=ref, h=h, unilateral=np.ones(Jr.shape[0], dtype=bool), A=_no_rows(n),
        b=_EMPTY, w=None, C=C, lo=lo, up=up, names=[t.name],
    )


def compile_level(entries: list[StackEntry], n: int, level: Level) -> CompiledLevel:
    """Merge the entries of one priority level (several entries may share a level)."""
    if len(entries) == 1:
        t0 = entries[0]
        if isinstance(t0, Task):
            return _single_task(t0, n)
        return _single_inequality(t0, n, level)
    Js, refs, hs, uni = [], [], [], []
    As, bs, ws = [], [], []
    Cs, los, ups = [], [], []
    any_h = False
    names = []
    weight = 1.0
    for t in entries:
        names.append(t.name)
        if isinstance(t, Task):
            Js.append(t.J)
            refs.append(t.ref)
            m = t.J.shape[0]
            hs.append(np.ones(m) if t.activation is None else t.activation)
            any_h |= t.activation is not None
            uni.append(np.zeros(m, dtype=bool))
            As.append(t.J)
            bs.append(t.ref)
            ws.append(np.ones(m) if t.activation is None else t.activation)
            weight = t.weight
        else:
            Jr, ref, h, C, lo, up = _inequality_rows(t, level)
            Js.append(Jr)
            refs.append(ref)
            hs.append(h)
            any_h = True
            uni.append(np.ones(Jr.shape[0], dtype=bool))
            Cs.append(C)
            los.append(lo)
            ups.append(up)
    J = np.vstack(Js) if Js else np.zeros((0, n))
    A = np.vstack(As) if As else np.zeros((0, n))
    C = np.vstack(Cs) if Cs else np.zeros((0, n))
    w_all = np.concatenate(ws) if ws else np.zeros(0)
    return CompiledLevel(
        J=J,
        ref=np.concatenate(refs) if refs else np.zeros(0),
        h=np.concatenate(hs) if any_h else None,
        unilateral=np.concatenate(uni) if uni else np.zeros(0, dtype=bool),
        A=A,
        b=np.concatenate(bs) if bs else np.zeros(0),
        w=None if (w_all.size == 0 or (w_all == 1.0).all()) else w_all,
        C=C,
        lo=np.concatenate(los) if los else np.zeros(0),
        up=np.concatenate(ups) if ups else np.zeros(0),
        names=names,
        weight=weight,
    )


def compile_stack(
    tasks: list[StackEntry] | tuple, level: Level = "velocity"
) -> list[CompiledLevel]:
    """Check a stack and compile each entry into its level (one entry per level).

    An entry may also be a list of entries, which then share one priority level.
    """
    if isinstance(tasks, Task | Inequality):
        tasks = [tasks]
    if not isinstance(tasks, list | tuple) or len(tasks) == 0:
        raise InputError(
            "tasks",
            "a non-empty list of Task / Inequality (highest priority first)",
            type(tasks).__name__ if not isinstance(tasks, list | tuple) else "an empty list",
        )
    n: int | None = None
    out = []
    for i, entry in enumerate(tasks):
        group = list(entry) if isinstance(entry, list | tuple) else [entry]
        if not group:
            raise InputError(
                f"tasks[{i}]", "a Task, an Inequality or a non-empty list of them", "[]"
            )
        for t in group:
            if not isinstance(t, Task | Inequality):
                raise InputError(f"tasks[{i}]", "a Task or an Inequality", type(t).__name__)
            if n is None:
                n = t.n
            elif t.n != n:
                raise InputError(f"tasks[{i}].J", f"{n} columns like the levels above", f"{t.n}")
        assert n is not None
        if n == 0:
            raise InputError(f"tasks[{i}].J", "at least one column (joint)", "0 columns")
        lv = compile_level(group, n, level)
        if not _finite(lv):
            raise InputError(
                f"tasks[{i}]",
                "finite Jacobians, references, activations and weights",
                f"NaN or inf in {_non_finite_part(lv)} (an entry built with trusted()?)",
            )
        out.append(lv)
    return out


def _finite(lv: CompiledLevel) -> bool:
    """Whether every number of a compiled level is finite, by one sum per array.

    A NaN or inf anywhere makes a sum non-finite (so would an overflowing sum of
    entries near 1e308, refused anyway). The references hold the values, bounds, bands,
    gains, velocities and drifts of the inequalities: a NaN in any of them shows there
    (where it would otherwise silently switch the row's activation off).
    """
    s = float(np.add.reduce(lv.J, axis=None)) + float(np.add.reduce(lv.ref)) + lv.weight
    if lv.h is not None:
        s += float(np.add.reduce(lv.h))
    if lv.C.shape[0]:
        s += float(np.add.reduce(lv.C, axis=None))
    return math.isfinite(s)


def _non_finite_part(lv: CompiledLevel) -> str:
    """Name of the first non-finite array of a level (for the error message)."""
    parts = {"the Jacobian": lv.J, "the reference (or an inequality's data)": lv.ref}
    parts.update({"the activations": lv.h} if lv.h is not None else {})
    parts.update({"the inequality Jacobian": lv.C, "the weight": np.array(lv.weight)})
    for what, a in parts.items():
        if not np.isfinite(a).all():
            return what
    return "a sum of its entries (entries near the float range)"
