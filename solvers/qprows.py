r"""The QP rows of a prepared stack in one block, refreshed in place (the QP laws' fast path).

:class:`~contopt.solvers.qpstack.StackRows` stacks the rows of compiled levels,
:math:`W = [E_0; \dots; E_K; C_0; \dots; C_K]` with the bounds ``lo``, ``up`` (``e`` for
the equality rows), each level scaled by its root-mean-square factor. Built at every
step, it costs the compilation of the levels -- including the activations of eq. (33),
which no QP uses -- and a dozen allocations. :class:`QPRows` keeps the same block for a
:class:`~contopt.prepared.PreparedStack`, allocated once, and refreshes it from the
entries' current numbers:

- a task alone on its level: :math:`E = \mathrm{diag}(w)J`, :math:`e = \mathrm{diag}(w)r`
  (``w`` its activation, none when it is all ones);
- an inequality alone on its level, bounded on both sides: :math:`C = J`,
  :math:`lo = k(l - e) - v`, :math:`up = k(u - e) - v` with :math:`k = \lambda`, :math:`v = 0`
  at velocity level and :math:`k = \lambda^2`, :math:`v = 2\lambda\dot e + \text{drift}` at
  torque level (the velocity damper and its PD form, as
  :meth:`~contopt.compile.InequalityRows.rows` computes them, in the same order);
- a level of several tasks, none with an activation: their :math:`J` and :math:`r`
  stacked, and a level of several inequalities, each bounded on both sides: their
  rows as above, stacked (the rows :func:`~contopt.compile.compile_level` gives them,
  written in place: a pink or mink user's one task level and one limits level);
- any other level: the rows of :func:`~contopt.compile.compile_level`, as
  :class:`~contopt.solvers.qpstack.StackRows` takes them (:func:`level_rows`).

The block is the one ``StackRows(compile_stack(stack), normalise=...)`` builds, bit for
bit (``tests/test_qprows.py``): normalised for the ``hqp-*`` cascade, as defined for the
``wqp-*`` QP. It has the attributes the laws read (``W``, ``E``, ``C``, ``lo``, ``up``,
``offsets``, ``me``, ``factors``, :meth:`evaluate`, :meth:`level_activations`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contopt._validate import FloatArray
from contopt.compile import InequalityRows, compile_level
from contopt.solvers.qpstack import LevelViews
from contopt.stack import Inequality, Level, Task

_TASK, _BOUNDED, _GENERIC, _TASKS, _BOUNDS = 0, 1, 2, 3, 4
_NO_ROWS = np.zeros((0, 1))


class QPRows(LevelViews):
    """The normalised QP rows of ``groups`` (a prepared stack's levels) in one block.

    Attributes
    ----------
    W, lo, up : ndarray
        As :class:`~contopt.solvers.qpstack.StackRows`' (refreshed by :meth:`fill`).
    factors : ndarray
        Each level's normalisation factor.
    me : int
        Number of equality rows (the first rows of ``W``).
    """

    def __init__(self, groups: list[list[Any]], n: int, normalise: bool = True) -> None:
        from contopt.solvers.qpstack import level_rows

        self.groups = groups
        self.n = n
        #: Whether each level is scaled by its factor (the cascade's rows) or left as
        #: defined (the weighted QP's: ``StackRows(levels)``).
        self.normalise = normalise
        kinds: list[int] = []
        me_k: list[int] = []
        mc_k: list[int] = []
        #: Per level: the rows of its CompiledLevel.C (for the activations) and the mask
        #: of those kept (None: all).
        self.c_rows: list[int] = []
        self.keep: list[np.ndarray | None] = []
        for g in groups:
            t = g[0]
            if len(g) == 1 and isinstance(t, Task):
                kinds.append(_TASK)
                me_k.append(t.J.shape[0])
                mc_k.append(0)
                self.c_rows.append(0)
                self.keep.append(None)
            elif len(g) == 1 and isinstance(t, Inequality) and InequalityRows(t).finite:
                kinds.append(_BOUNDED)
                me_k.append(0)
                mc_k.append(t.J.shape[0])
                self.c_rows.append(t.J.shape[0])
                self.keep.append(None)
            elif all(isinstance(u, Task) and u.activation is None for u in g):
                kinds.append(_TASKS)  # several tasks, none activated
                rows = sum(u.J.shape[0] for u in g)
                me_k.append(rows)
                mc_k.append(0)
                self.c_rows.append(0)
                self.keep.append(None)
            elif all(isinstance(u, Inequality) and InequalityRows(u).finite for u in g):
                kinds.append(_BOUNDS)  # several inequalities, each bounded on both sides
                rows = sum(u.J.shape[0] for u in g)
                me_k.append(0)
                mc_k.append(rows)
                self.c_rows.append(rows)
                self.keep.append(None)
            else:
                lv = compile_level(g, n, "velocity")
                E, _, C, _, _, keep = level_rows(lv)
                kinds.append(_GENERIC)
                me_k.append(E.shape[0])
                mc_k.append(C.shape[0])
                self.c_rows.append(lv.C.shape[0])
                self.keep.append(keep)
        self.kinds = kinds
        self.e_off = np.concatenate(([0], np.cumsum(me_k))).astype(np.int64)
        self.c_off = np.concatenate(([0], np.cumsum(mc_k))).astype(np.int64)
        self.me = me = int(self.e_off[-1])
        mc = int(self.c_off[-1])
        self.W = np.zeros((me + mc, n))
        self.lo = np.zeros(me + mc)
        self.up = np.zeros(me + mc)
        self.factors = np.ones(len(groups))
        #: The equality rows and the inequality rows (views of ``W``).
        self.E, self.C = self.W[:me], self.W[me:]
        self._e_off = [int(i) for i in self.e_off]
        self._c_off = [int(i) for i in self.c_off]
        #: Per level, the bytes of the Jacobian whose scaled rows the block holds.
        self._raw: list[bytes | None] = [None] * len(groups)
        #: Per level, its views ``(E, e, e in up, C, lo, up)`` of the block (fixed: the
        #: arrays are allocated once).
        self._views = []
        for k in range(len(groups)):
            e0, e1 = self._e_off[k], self._e_off[k + 1]
            c0, c1 = me + self._c_off[k], me + self._c_off[k + 1]
            W, lo, up = self.W, self.lo, self.up
            self._views.append((W[e0:e1], lo[e0:e1], up[e0:e1], W[c0:c1], lo[c0:c1], up[c0:c1]))

    @property
    def offsets(self) -> tuple[np.ndarray, np.ndarray]:
        """``(e_off, c_off)`` as integer arrays (what the kernels take)."""
        return self.e_off, self.c_off

    def fill(self, level: Level) -> bool:
        """Refresh the block from the entries' current numbers; False when a level's
        rows no longer fit the block (a generic level whose bounds became infinite:
        the caller then takes the general path).

        A level whose Jacobian has the bytes it had at the last fill (a constant
        Jacobian: joint limits, a posture) keeps its scaled rows and its factor, and
        only its references or bounds are written (compared by content, not identity:
        an array changed in place is seen)."""
        from contopt.solvers.qpstack import _rms_factor, level_rows

        raw = self._raw
        factors = self.factors
        torque = level != "velocity"
        norm = self.normalise
        for k, (g, kind, views) in enumerate(
            zip(self.groups, self.kinds, self._views, strict=True)
        ):
            E, e, eu, C, cl, cu = views
            if kind == _TASK:
                t = g[0]
                w = t.activation
                if w is None or (w == 1.0).all():
                    key = t.J.tobytes() if w is None else None
                    if key is not None and key == raw[k]:
                        f = factors[k]
                        if f != 1.0:
                            np.multiply(t.ref, f, out=e)
                        else:
                            e[:] = t.ref
                        eu[:] = e
                        continue
                    raw[k] = key
                    E[:] = t.J
                    e[:] = t.ref
                else:
                    raw[k] = None
                    np.multiply(w[:, None], t.J, out=E)
                    np.multiply(w, t.ref, out=e)
                f = factors[k] = _rms_factor(E, _NO_ROWS) if norm else 1.0
                if f != 1.0:
                    E *= f
                    e *= f
                eu[:] = e
            elif kind == _BOUNDED:
                t = g[0]
                _bounds(t, torque, cl, cu)
                key = t.J.tobytes()
                if key != raw[k]:
                    raw[k] = key
                    C[:] = t.J
                    f = factors[k] = _rms_factor(_NO_ROWS, C) if norm else 1.0
                    if f != 1.0:
                        C *= f
                f = factors[k]
                if f != 1.0:
                    cl *= f
                    cu *= f
            elif kind == _TASKS or kind == _BOUNDS:
                r = 0
                for t in g:
                    m = t.J.shape[0]
                    if kind == _TASKS:
                        E[r : r + m] = t.J
                        e[r : r + m] = t.ref
                    else:
                        C[r : r + m] = t.J
                        _bounds(t, torque, cl[r : r + m], cu[r : r + m])
                    r += m
                f = factors[k] = _rms_factor(E, C) if norm else 1.0
                if f != 1.0:
                    E *= f
                    e *= f
                    C *= f
                    cl *= f
                    cu *= f
                eu[:] = e
            else:
                lv = compile_level(g, self.n, level)
                Eg, eg, Cg, lg, ug, keep = level_rows(lv)
                if Eg.shape[0] != E.shape[0] or Cg.shape[0] != C.shape[0]:
                    return False
                self.keep[k] = keep
                E[:], e[:], C[:], cl[:], cu[:] = Eg, eg, Cg, lg, ug
                f = factors[k] = _rms_factor(E, C) if norm else 1.0
                if f != 1.0:
                    E *= f
                    e *= f
                    C *= f
                    cl *= f
                    cu *= f
                eu[:] = e
        return True

    def evaluate(
        self, x: FloatArray, tol: float
    ) -> tuple[FloatArray, FloatArray, FloatArray, list[FloatArray | None]]:
        """:meth:`~contopt.solvers.qpstack.StackRows.evaluate` by its compiled kernel
        (the laws take this block only on their compiled path)."""
        from contopt.solvers import _hqp_kernel

        eq, vi, scale, act = _hqp_kernel.evaluate(
            self.W, self.lo, self.up, self.e_off, self.c_off, self.me, x, tol
        )
        return eq, vi, scale, self.level_activations(act)

    def level_activations(self, act: FloatArray) -> list[FloatArray | None]:
        """The indicators ``act`` of the rows of ``C`` split by level, as
        :meth:`~contopt.solvers.qpstack.StackRows.level_activations` splits them."""
        acts: list[FloatArray | None] = [None] * len(self.groups)
        for k, rows in enumerate(self.c_rows):
            if rows == 0:
                continue
            a = act[int(self.c_off[k]) : int(self.c_off[k + 1])]
            keep = self.keep[k]
            if keep is not None:
                a, full = np.zeros(rows), a
                a[keep] = full
            acts[k] = a
        return acts


def _bounds(t: Inequality, torque: bool, cl: FloatArray, cu: FloatArray) -> None:
    """The damper's bounds of ``t`` into ``cl``, ``cu``: :math:`k(l - e) - v`,
    :math:`k(u - e) - v`, in the order of :meth:`~contopt.compile.InequalityRows.rows`."""
    lam = t.gain
    kk = lam * lam if torque else lam
    np.subtract(t.lower, t.value, out=cl)
    np.subtract(t.upper, t.value, out=cu)
    cl *= kk
    cu *= kk
    if torque:
        for v in (None if t.velocity is None else (2.0 * lam) * t.velocity, t.drift):
            if v is not None:
                cl -= v
                cu -= v
