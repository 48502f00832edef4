r"""The activated rows of a prepared stack in one block (the projection laws' fast path).

The continuous law reads every level as activated-task rows :math:`(J, r, h)` (eqs. (2),
(33)). :class:`FlatRows` keeps them for a :class:`~contopt.prepared.PreparedStack` in three
arrays allocated once -- ``J`` (M, n), ``ref`` (M,), ``h`` (M,), the levels' rows one after
the other -- and refreshes them in place from the entries' current numbers
(:meth:`FlatRows.fill`), so that one compiled call can take the whole stack. No
:class:`~contopt.compile.CompiledLevel` is built, and nothing is checked: the prepared
stack checked the structure once and checks each update.

The rows are those of :func:`~contopt.compile.compile_stack`, in its order:

- a task alone on its level: its ``J``, ``ref`` and activation;
- an inequality alone on its level, bounded on both sides: ``[J; J]``, the reference
  :math:`k(\text{target} - e) - v` and the activation of eq. (33) of the lower then the
  upper rows, with :math:`k = \lambda` at velocity level and :math:`k = \lambda^2`,
  :math:`v = 2\lambda\dot e + \text{drift}` at torque level (a compiled kernel when
  ``rows_kernel`` is given, the NumPy of :class:`~contopt.compile.InequalityRows`
  otherwise);
- any other level (shared, or a one-sided inequality): the rows of
  :func:`~contopt.compile.compile_level`, copied.

Tests: ``tests/test_prepared.py`` compares the blocks with :func:`compile_stack`'s levels
and the fast path's answers with the reference's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from contopt._validate import FloatArray
from contopt.compile import InequalityRows, compile_level
from contopt.stack import Inequality, Level, Task

_TASK, _BOUNDED, _GENERIC = 0, 1, 2


class FlatRows:
    """The activated rows of ``groups`` (a prepared stack's levels) in one block.

    Attributes
    ----------
    J, ref, h : ndarray
        The rows of every level, refreshed by :meth:`fill` (h is 1 on a level without
        activations).
    sizes : list of int
        Rows per level.
    has_h : list of bool
        Whether a level has activations (a task without one reads ``h = None``).
    """

    def __init__(
        self, groups: list[list[Any]], n: int, rows_kernel: Callable[..., None] | None = None
    ) -> None:
        self.groups = groups
        self.n = n
        self.rows_kernel = rows_kernel
        self.slots: list[tuple[int, int, int, Any]] = []
        self.sizes: list[int] = []
        self.has_h: list[bool] = []
        uni: list[np.ndarray] = []
        off = 0
        for g in groups:
            t = g[0]
            if len(g) == 1 and isinstance(t, Task):
                kind, m, has_h, extra = _TASK, t.J.shape[0], t.activation is not None, None
            elif len(g) == 1 and isinstance(t, Inequality) and InequalityRows(t).finite:
                rows = InequalityRows(t)
                kind, m, has_h, extra = _BOUNDED, 2 * t.value.size, True, rows
            else:
                lv = compile_level(g, n, "velocity")
                kind, m, has_h, extra = _GENERIC, lv.J.shape[0], lv.h is not None, None
            self.slots.append((kind, off, m, extra))
            self.sizes.append(m)
            self.has_h.append(has_h)
            uni.append(
                np.full(m, kind == _BOUNDED)
                if kind != _GENERIC
                else compile_level(g, n, "velocity").unilateral
            )
            off += m
        #: Which rows come from inequalities (:attr:`CompiledLevel.unilateral`).
        self.unilateral = np.concatenate(uni) if uni else np.zeros(0, dtype=bool)
        #: What a kernel keeps per set of options (its integer layout of the rows).
        self.layouts: dict[Any, Any] = {}
        self.J = np.zeros((off, n))
        self.ref = np.zeros(off)
        self.h = np.ones(off)

    def rebind(self) -> None:
        """Point the kept inequality rows at the groups' current entries (after
        :meth:`~contopt.prepared.PreparedStack.adopt` replaced them)."""
        for g, (kind, _, _, rows) in zip(self.groups, self.slots, strict=True):
            if kind == _BOUNDED:
                rows.t = g[0]
                rows.forget_jacobian()

    def refresh_bounds(self) -> None:
        """Take the kept inequalities' current bounds and bands (after
        :meth:`~contopt.prepared.PreparedStack.update` gave new ones)."""
        for kind, _, _, rows in self.slots:
            if kind == _BOUNDED:
                rows.refresh_bounds()

    def fill(self, level: Level) -> None:
        """Refresh :attr:`J`, :attr:`ref`, :attr:`h` from the entries' current numbers."""
        J, ref, h = self.J, self.ref, self.h
        for g, (kind, off, m, rows) in zip(self.groups, self.slots, strict=True):
            end = off + m
            if kind == _TASK:
                t = g[0]
                J[off:end] = t.J
                ref[off:end] = t.ref
                if t.activation is not None:
                    h[off:end] = t.activation
            elif kind == _BOUNDED:
                t = rows.t
                half = off + m // 2
                J[off:half] = t.J
                J[half:end] = t.J
                self._bounded(rows, level, ref[off:end], h[off:end])
            else:
                lv = compile_level(g, self.n, level)
                J[off:end] = lv.J
                ref[off:end] = lv.ref
                if lv.h is not None:
                    h[off:end] = lv.h

    def _bounded(self, rows: InequalityRows, level: Level, ref: FloatArray, h: FloatArray) -> None:
        t = rows.t
        lam = t.gain
        torque = level != "velocity"
        k = lam * lam if torque else lam
        v: FloatArray | None = None
        if torque:
            if t.velocity is not None:
                v = (2.0 * lam) * t.velocity
            if t.drift is not None:
                v = t.drift if v is None else v + t.drift
        if self.rows_kernel is not None:
            self.rows_kernel(
                t.value, t.lower, t.upper, t.buffer, rows.lo_t, rows.up_t, k,
                _EMPTY if v is None else v, v is not None, ref, h,
            )  # fmt: skip
            return
        J2, r2, h2 = rows.rows(level)[:3]
        ref[:] = r2
        h[:] = h2

    def activations(self, h: FloatArray | None = None) -> list[FloatArray | None]:
        """Each level's activations, from ``h`` (default :attr:`h`) copied, so that a kept
        Solution does not change; None for a level without them."""
        hc = (self.h if h is None else h).copy()
        out: list[FloatArray | None] = []
        off = 0
        for m, has in zip(self.sizes, self.has_h, strict=True):
            out.append(hc[off : off + m] if has else None)
            off += m
        return out


_EMPTY = np.zeros(0)
_EMPTY.flags.writeable = False
