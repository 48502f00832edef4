r"""A stack checked once, whose numbers are updated every control step (:class:`PreparedStack`).

:class:`~contopt.stack.Task` and :class:`~contopt.stack.Inequality` check everything
they are given, and :func:`~contopt.compile.compile_stack` checks the stack again: the
safe default, and what a control loop at 1 kHz pays at every step. A prepared stack
(in the manner of OSQP's ``update`` or TSID's problem data) checks the structure once
-- the levels, the kinds of their entries, the shapes, the bounds and bands -- and then
takes new numbers with only the checks that stay cheap: the shape of each array and
that it is finite (one sum per array), activations in [0, 1]. Every solver accepts it
wherever it accepts a stack::

    prepared = PreparedStack([limits, task, posture])
    for each step:
        prepared.update(0, value=q)
        prepared.update(1, J=J, ref=r)
        dq = solver.solve_velocity(prepared).dq

What may change: a task's ``J``, ``ref`` and ``activation`` (if it had one); an
inequality's ``J``, ``value``, ``velocity`` and ``drift`` (if given when prepared), and
its ``lower``, ``upper`` and ``buffer`` (bounds that move with the state, as those of
pink's and mink's limits do: checked as :class:`~contopt.stack.Inequality` checks them,
with which bounds are infinite kept as prepared). Which bounds are infinite, gains,
weights and names are the structure: prepare again to change them (a
:class:`~contopt.stack.VelocityLimit`'s bounds too).
The compiled levels are rebuilt from the entries at each solve, by the code of
:func:`~contopt.compile.compile_stack`; an entry alone on its level keeps what does not
change between steps (its :class:`~contopt.compile.InequalityRows`, its compiled task).

:meth:`PreparedStack.adopt` takes a whole new list of entries of the same structure
(what a loop that builds its ``Task`` objects anew at every step has): the entries'
structure is compared with the kept one and their numbers are checked by one sum per
array. Every solver keeps a prepared stack for the plain lists it is given and adopts
each step's entries into it (:meth:`~contopt.interface.StackSolver.solve_velocity`), and
the simulation's controller does the same. The laws' fast paths keep their own blocks of
rows on the prepared stack (:attr:`PreparedStack.kept`: ``continuous`` and ``pinv``
:class:`~contopt.flatrows.FlatRows`, ``hqp-*`` and ``wqp-*``
:class:`~contopt.solvers.qprows.QPRows`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from contopt._signature import checked, checked_init
from contopt._validate import as_activation, as_matrix, as_vector
from contopt.activation import check_bounds
from contopt.compile import (
    CompiledLevel,
    InequalityRows,
    _single_inequality,
    _single_task,
    compile_level,
    compile_stack,
)
from contopt.exceptions import InputError
from contopt.flatrows import FlatRows
from contopt.stack import Inequality, Level, StackEntry, Task, VelocityLimit, top_velocity_limits

#: The numbers an :meth:`PreparedStack.update` may change, per kind of entry.
UPDATABLE = {
    Task: ("J", "ref", "activation"),
    Inequality: ("J", "value", "velocity", "drift", "lower", "upper", "buffer"),
    VelocityLimit: ("J",),
}


class _FastInequality:
    """The compiled level of an inequality alone on its level, from its kept rows."""

    __slots__ = ("t", "rows")

    def __init__(self, t: Inequality) -> None:
        self.t = t
        self.rows = InequalityRows(t)

    def level(self, level: Level) -> CompiledLevel:
        return _single_inequality(self.t, self.t.n, level, self.rows)


class _FastTask:
    """The compiled level of a task alone on its level, kept and refreshed."""

    __slots__ = ("t", "lv")

    def __init__(self, t: Task) -> None:
        self.t = t
        self.lv = _single_task(t, t.n)

    def level(self, level: Level) -> CompiledLevel:
        t, lv = self.t, self.lv
        lv.J = lv.A = t.J
        lv.ref = lv.b = t.ref
        if t.activation is not None:
            lv.h = t.activation
            lv.w = None if (t.activation == 1.0).all() else t.activation
        return lv


class _Structure:
    """What :meth:`PreparedStack.adopt` compares of an entry: its kind, shapes, name,
    options and which optional numbers it has, and the bytes of its bounds and bands."""

    __slots__ = ("kind", "shapes", "name", "options", "bounds")

    def __init__(self, t: Task | Inequality) -> None:
        self.kind = type(t)
        self.name = t.name
        if isinstance(t, Task):
            self.shapes = (t.J.shape, t.ref.shape)
            self.options: tuple[Any, ...] = (t.weight, t.activation is None)
            self.bounds: tuple[bytes, ...] = ()
        else:
            self.shapes = (t.J.shape, t.value.shape)
            self.options = (t.gain, t.velocity is None, t.drift is None)
            self.bounds = (t.lower.tobytes(), t.upper.tobytes(), t.buffer.tobytes())


def _same_structure(t: object, st: _Structure) -> bool:
    """Whether entry ``t`` has the structure ``st`` (see :meth:`PreparedStack.adopt`;
    bounds compared by their bytes: ``-0.0`` against ``0.0`` only prepares again)."""
    if type(t) is not st.kind:
        return False
    if isinstance(t, Task):
        return (
            (t.J.shape, t.ref.shape) == st.shapes
            and t.name == st.name
            and (t.weight, t.activation is None) == st.options
        )
    u = cast(Inequality, t)
    lo, up, buf = st.bounds
    return (
        (u.J.shape, u.value.shape) == st.shapes
        and u.name == st.name
        and (u.gain, u.velocity is None, u.drift is None) == st.options
        and u.lower.tobytes() == lo
        and u.upper.tobytes() == up
        and u.buffer.tobytes() == buf
    )


def _sum_of_numbers(t: Task | Inequality) -> float:
    """The sum of an entry's changing numbers (non-finite if any of them is)."""
    s = float(_reduce(t.J, axis=None))
    if isinstance(t, Task):
        s += float(_reduce(t.ref))
        if t.activation is not None:
            s += float(_reduce(t.activation))
        return s
    s += float(_reduce(t.value))
    if t.velocity is not None:
        s += float(_reduce(t.velocity))
    if t.drift is not None:
        s += float(_reduce(t.drift))
    return s


_reduce = np.add.reduce

#: The names of :data:`UPDATABLE` that are an inequality's bounds (checked together).
_BOUNDS = ("lower", "upper", "buffer")


@checked_init
class PreparedStack:
    """A stack whose structure is checked once (see the module docstring).

    Parameters
    ----------
    tasks : list of Task, Inequality or lists of them
        The stack, highest priority first, as for ``solve_velocity``; it is checked
        here, completely, once. The entries are kept (not copied): :meth:`update`
        changes their numbers.
    """

    def __init__(self, tasks: Sequence[StackEntry]) -> None:
        compile_stack(list(tasks), "velocity")  # every check, once
        self.groups: list[list[Any]] = [
            list(g) if isinstance(g, list | tuple) else [g] for g in tasks
        ]
        for i, g in enumerate(self.groups):  # what only the torque level reads
            for t in g:
                if isinstance(t, Inequality) and not math.isfinite(_sum_of_numbers(t)):
                    raise InputError(f"tasks[{i}]", "finite velocities and drifts", "NaN or inf")
        #: Each entry's structure as prepared (:class:`_Structure`), what adopt() compares.
        self._structure = [[_Structure(t) for t in g] for g in self.groups]
        self.n = int(self.groups[0][0].n)
        #: The stack's :class:`~contopt.stack.VelocityLimit` entries (top level only).
        self.velocity_limits = top_velocity_limits(self.groups)
        self._fast: list[_FastInequality | _FastTask | None] = []
        for g in self.groups:
            t = g[0]
            fast: _FastInequality | _FastTask | None = None
            if len(g) == 1:
                fast = _FastTask(t) if isinstance(t, Task) else _FastInequality(t)
            self._fast.append(fast)
        self._flat: FlatRows | None = None
        self._kept: dict[Any, Any] = {}

    def adopt(self, tasks: object) -> bool:
        """Take the entries of ``tasks`` in place of the kept ones, if ``tasks`` has this
        stack's structure; False (nothing changed) otherwise.

        The structure is what :meth:`update` may not change: the levels and their
        entries' kinds, the shapes, which optional numbers an entry has (activation,
        velocity, drift), the bounds, bands, gains, weights and names. The new entries'
        numbers are checked as :meth:`update` checks them, cheaply: one sum per array
        (a NaN or inf refuses the whole stack: False, and the caller's full check names
        it). A solver given a plain list of entries (not a prepared stack) keeps one
        prepared stack and adopts each step's entries into it, so that a control loop
        which builds its tasks anew at every step pays the structure check once, not at
        every step (:meth:`~contopt.interface.StackSolver.solve_velocity`).
        """
        groups = self.groups
        if not isinstance(tasks, list | tuple) or len(tasks) != len(groups):
            return False
        new: list[Any] = []
        total = 0.0
        for entry, sg in zip(tasks, self._structure, strict=True):
            # against the structure as prepared, also for the same objects (a caller may
            # have changed an entry's bounds, shapes or options in place)
            if isinstance(entry, list | tuple):
                if len(entry) != len(sg):
                    return False
                for t, st in zip(entry, sg, strict=True):
                    if not _same_structure(t, st):
                        return False
                    total += _sum_of_numbers(t)
                new.append(list(entry))
            else:
                if len(sg) != 1 or not _same_structure(entry, sg[0]):
                    return False
                total += _sum_of_numbers(entry)
                new.append(entry)
        if not math.isfinite(total):
            return False
        for g, entry, fast in zip(groups, new, self._fast, strict=True):
            if isinstance(entry, list):
                g[:] = entry
            else:
                g[0] = entry
            if fast is not None:  # an entry alone on its level: its kept compiled level
                fast.t = g[0]
                if isinstance(fast, _FastInequality):
                    fast.rows.t = g[0]
                    fast.rows.forget_jacobian()  # it may be the same array, changed
        if self._flat is not None:
            self._flat.rebind()
        if self.velocity_limits:
            self.velocity_limits = top_velocity_limits(groups)
        return True

    @property
    def kept(self) -> dict[Any, Any]:
        """What a law keeps per prepared stack (its own block of rows), by key; read at
        every solve by the QP laws' fast path, so it checks the numbers first
        (:meth:`check_numbers`)."""
        self.check_numbers()
        return self._kept

    def check_numbers(self) -> None:
        """Refuse numbers written in place into the entries' arrays after :meth:`update`
        (a NaN, an inf, an activation outside [0, 1]) before a law reads them: one sum
        per array and, per activation, its extremes (run by :meth:`levels`,
        :meth:`flat_rows` and :attr:`kept`, i.e. at every solve). Entries beyond
        :data:`~contopt._validate.MAX_MAGNITUDE` written in place are not looked for
        (the sum stays finite); :meth:`update` refuses them."""
        total = 0.0
        for g in self.groups:
            for t in g:
                total += _sum_of_numbers(t)
                if isinstance(t, Task) and t.activation is not None:
                    a = t.activation
                    if a.size and not (a.min() >= 0.0 and a.max() <= 1.0):
                        raise InputError(
                            f"{t!r}.activation",
                            "activations in [0, 1] (changed in place after update?)",
                            f"{a.min():g}..{a.max():g}",
                        )
        if not math.isfinite(total):
            for i, g in enumerate(self.groups):
                for t in g:
                    if not math.isfinite(_sum_of_numbers(t)):
                        raise InputError(
                            f"prepared stack level {i} ({t!r})",
                            "finite numbers (changed in place after update?)",
                            "NaN or inf",
                        )

    def flat_rows(self, rows_kernel: Callable[..., None] | None = None) -> FlatRows:
        """The stack's activated rows in one block (:class:`~contopt.flatrows.FlatRows`),
        allocated at the first call and kept: the projection laws' fast path (its
        numbers checked first, :meth:`check_numbers`)."""
        self.check_numbers()
        if self._flat is None:
            self._flat = FlatRows(self.groups, self.n, rows_kernel)
        return self._flat

    def __len__(self) -> int:
        return len(self.groups)

    def entry(self, index: int | tuple[int, int]) -> Task | Inequality:
        """The entry at ``index`` (``(level, k)`` for the k-th entry of a shared level)."""
        i, k = index if isinstance(index, tuple) and len(index) == 2 else (index, 0)
        if isinstance(i, bool) or isinstance(k, bool):  # True is not a level
            raise InputError("index", "an int level (or (level, k))", repr(index))
        if not (isinstance(i, int) and 0 <= i < len(self.groups)):
            raise InputError("index", f"a level in 0..{len(self.groups) - 1}", repr(index))
        if not (isinstance(k, int) and 0 <= k < len(self.groups[i])):
            raise InputError("index", f"an entry in 0..{len(self.groups[i]) - 1}", repr(index))
        return self.groups[i][k]  # type: ignore[no-any-return]

    @checked
    def update(self, index: int | tuple[int, int], **numbers: ArrayLike) -> None:
        """New numbers for the entry at ``index`` (names as in :data:`UPDATABLE`).

        Every value is checked as the entries' constructors check it
        (:mod:`contopt._validate`), also when it is the array already kept (changed in
        place: its new numbers are taken, and the kept stacked rows dropped).

        Raises
        ------
        InputError
            A name that cannot be updated (or an optional number the entry was prepared
            without), an array of another shape, complex, string or object values, a
            NaN or inf, entries beyond ``MAX_MAGNITUDE``, an activation outside [0, 1],
            a bool as index.
        """
        groups = self.groups
        if type(index) is int and 0 <= index < len(groups):  # the common case, first (not bool)
            t = groups[index][0]
        else:
            t = self.entry(index)
        allowed = UPDATABLE[type(t)]
        bounds: dict[str, ArrayLike] = {}
        for name, value in numbers.items():
            where = f"update({index!r}).{name}"
            if name not in allowed:
                raise InputError(
                    where, f"one of {', '.join(allowed)} (prepare again to change the rest)", name
                )
            if name in _BOUNDS:
                bounds[name] = value
                continue
            old = getattr(t, name)
            if old is None:  # the structure: an activation, velocity or drift given or not
                raise InputError(where, f"a {name} only where one was given when prepared", name)
            # checked as the constructors check (no complex, string or object arrays, no
            # NaN, entries within MAX_MAGNITUDE), also when ``value`` is the array kept:
            # it may have been changed in place
            if name == "J":
                arr = as_matrix(value, where, *old.shape)
            elif name == "activation":
                arr = as_activation(value, where, old.size)
            else:
                arr = as_vector(value, where, old.size)
            setattr(t, name, arr)
            if name == "J" and isinstance(t, Inequality):
                self._forget_jacobian(t)
        if bounds:
            self._update_bounds(index, cast(Inequality, t), bounds)

    def _update_bounds(self, index: object, t: Inequality, given: dict[str, ArrayLike]) -> None:
        """New ``lower`` / ``upper`` / ``buffer`` of inequality ``t``, checked together as
        the constructor checks them (:func:`~contopt.activation.check_bounds`), which
        bounds are infinite kept as prepared; the kept rows' targets and bands refreshed."""
        where = f"update({index!r})"
        m = t.value.size
        try:
            lo, up, buf = check_bounds(
                given.get("lower", t.lower), given.get("upper", t.upper),
                given.get("buffer", t.buffer), m,
            )  # fmt: skip
        except InputError as exc:
            raise InputError(f"{where}.{exc.argument}", exc.expected, exc.got) from exc
        for name, new, old in (("lower", lo, t.lower), ("upper", up, t.upper)):
            if not np.array_equal(np.isinf(new), np.isinf(old)):
                raise InputError(
                    f"{where}.{name}",
                    "infinite where the prepared bound is infinite, and only there (which "
                    "bounds exist is the structure: prepare again)",
                    repr(new),
                )
        t.lower, t.upper, t.buffer = lo, up, buf
        for g, sg, fast in zip(self.groups, self._structure, self._fast, strict=True):
            for u, st in zip(g, sg, strict=True):
                if u is t:  # what adopt() compares a new entry's bounds with
                    st.bounds = (lo.tobytes(), up.tobytes(), buf.tobytes())
            if isinstance(fast, _FastInequality) and fast.t is t:
                fast.rows.refresh_bounds()
        if self._flat is not None:
            self._flat.refresh_bounds()

    def _forget_jacobian(self, t: Inequality) -> None:
        """Drop the stacked Jacobian kept for ``t`` (its ``J`` may be the same array,
        changed in place: the NumPy paths kept the old one, dq off by 1.67)."""
        for fast in self._fast:
            if isinstance(fast, _FastInequality) and fast.t is t:
                fast.rows.forget_jacobian()
        if self._flat is not None:
            self._flat.rebind()

    def levels(self, level: Level) -> list[CompiledLevel]:
        """The stack compiled for ``level`` from its current numbers (checked first,
        :meth:`check_numbers`)."""
        self.check_numbers()
        out = []
        for g, fast in zip(self.groups, self._fast, strict=True):
            if fast is not None:
                out.append(fast.level(level))
            else:
                out.append(compile_level(g, self.n, level))
        return out
