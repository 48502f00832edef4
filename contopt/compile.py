r"""A stack compiled into the forms each solver family reads (:func:`compile_stack`).

Every priority level becomes one :class:`CompiledLevel` holding both forms of its entries
(see :mod:`contopt.stack`): the activated-task rows ``J, ref, h`` of the continuous and
pseudo-inverse laws (an :class:`~contopt.stack.Inequality` as the activated task of
eqs. (2), (33)), and the rows ``A x = b`` (weighted by ``w``), ``lo <= C x <= up`` of
the QP solvers (an inequality as a velocity damper). At torque level an inequality's
reference is the PD form :math:`k_p(\cdot) - k_d\dot e - \dot J\dot q` with
:math:`k_p = \lambda^2`, :math:`k_d = 2\lambda`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contopt._validate import FloatArray
from contopt.activation import _unit_transition
from contopt.exceptions import InputError
from contopt.stack import (
    TORQUE_REFUSAL,
    Inequality,
    Level,
    StackEntry,
    Task,
    VelocityLimit,
)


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
    #: Per row of ``A``: the weight of the row's task relative to ``weight`` (the largest
    #: of the level's), for tasks of different weights sharing the level; None: all 1.
    task_weights: FloatArray | None = None

    @property
    def has_inequalities(self) -> bool:
        return self.C.shape[0] > 0


class InequalityRows:
    """The activated rows (J, ref, h) and damper rows (C, lo, up) of one inequality.

    What does not change between control steps -- the targets of the bands, the masks
    of the finite bounds, the stacked Jacobian while ``J`` is the same array -- is kept:
    :func:`compile_level` builds one per call, a
    :class:`~contopt.prepared.PreparedStack` one per inequality, kept.
    """

    __slots__ = ("t", "lo_t", "up_t", "buf2", "fin_lo", "fin_up", "finite", "_J", "_JJ")

    def __init__(self, t: Inequality) -> None:
        self.t = t
        self.lo_t = t.lower + t.buffer
        self.up_t = t.upper - t.buffer
        self.buf2 = np.concatenate((t.buffer, t.buffer))
        # a side is absent only where its bound is exactly -inf / +inf: a NaN bound (from
        # a trusted() entry) stays in, reaches the reference and is refused by
        # compile_stack
        self.fin_lo = t.lower != -np.inf
        self.fin_up = t.upper != np.inf
        self.finite = bool(self.fin_lo.all() and self.fin_up.all())
        self._J: FloatArray | None = None
        self._JJ = _no_rows(t.n)

    def forget_jacobian(self) -> None:
        """Drop the stacked Jacobian kept for the entry's ``J`` (it is kept while ``J`` is
        the same array; call this when that array may have changed in place)."""
        self._J = None

    def refresh_bounds(self) -> None:
        """Take the entry's current bounds and bands (after
        :meth:`~contopt.prepared.PreparedStack.update` gave new ones; which bounds are
        infinite, the masks, stays as it was)."""
        t = self.t
        self.lo_t = t.lower + t.buffer
        self.up_t = t.upper - t.buffer
        self.buf2 = np.concatenate((t.buffer, t.buffer))

    def rows(
        self, level: Level
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(J, ref, h, C, lo, up)`` at the entry's current numbers: the lower rows
        then the upper ones; at torque level the PD form ``kp (.) - kd e_dot - drift``."""
        t = self.t
        e = t.value
        m = e.size
        x = np.empty(2 * m)
        np.subtract(t.lower, e, out=x[:m])
        np.subtract(e, t.upper, out=x[m:])
        x /= self.buf2
        x += 1.0
        h = _unit_transition(x)  # eq. (33) on both sides
        lam = t.gain
        ref = np.empty(2 * m)
        np.subtract(self.lo_t, e, out=ref[:m])
        np.subtract(self.up_t, e, out=ref[m:])
        lo = t.lower - e
        up = t.upper - e
        k = lam if level == "velocity" else lam * lam
        ref *= k
        lo *= k
        up *= k
        if level != "velocity":
            for v in (None if t.velocity is None else (2.0 * lam) * t.velocity, t.drift):
                if v is not None:
                    ref[:m] -= v
                    ref[m:] -= v
                    lo -= v
                    up -= v
        if self.finite:
            if t.J is not self._J:
                self._J, self._JJ = t.J, np.concatenate((t.J, t.J))
            return self._JJ, ref, h, t.J, lo, up
        fl, fu = self.fin_lo, self.fin_up
        Jr = np.vstack([t.J[fl], t.J[fu]])
        ref = np.concatenate([ref[:m][fl], ref[m:][fu]])
        h = np.concatenate([h[:m][fl], h[m:][fu]])
        lo = np.where(fl, lo, -np.inf)
        up = np.where(fu, up, np.inf)
        return Jr, ref, h, t.J, lo, up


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
        J=t.J,
        ref=t.ref,
        h=h,
        unilateral=np.zeros(m, dtype=bool),
        A=t.J,
        b=t.ref,
        w=None if h is None or (h == 1.0).all() else h,
        C=_no_rows(n),
        lo=_EMPTY,
        up=_EMPTY,
        names=[t.name],
        weight=t.weight,
    )


def _single_inequality(
    t: Inequality, n: int, level: Level, rows: InequalityRows | None = None
) -> CompiledLevel:
    Jr, ref, h, C, lo, up = (InequalityRows(t) if rows is None else rows).rows(level)
    return CompiledLevel(
        J=Jr,
        ref=ref,
        h=h,
        unilateral=np.ones(Jr.shape[0], dtype=bool),
        A=_no_rows(n),
        b=_EMPTY,
        w=None,
        C=C,
        lo=lo,
        up=up,
        names=[t.name],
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
    tw: list[tuple[int, float]] = []  # (rows, weight) of each task, in row order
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
            tw.append((m, t.weight))
        else:
            Jr, ref, h, C, lo, up = InequalityRows(t).rows(level)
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
    # each task keeps its own weight (wqp's cost weight_t^2 |J_t x - ref_t|^2): the level
    # carries the largest, the rows their task's relative to it
    weight = max((w for _, w in tw), default=1.0)
    task_weights = None
    if any(w != weight for _, w in tw):
        task_weights = np.concatenate([np.full(m, w / weight) for m, w in tw])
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
        task_weights=task_weights,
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
            if isinstance(t, VelocityLimit):
                if i > 0:
                    raise InputError(
                        f"tasks[{i}]",
                        "a VelocityLimit in the top level, tasks[0] (it bounds the whole command)",
                        f"one at level {i}",
                    )
                if level != "velocity":
                    raise InputError(f"tasks[{i}]", TORQUE_REFUSAL, "a VelocityLimit")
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
