"""Measures of a push experiment on a run's trace (Figs. 4 and 8 of the paper).

A push scenario applies one external force from ``start`` to ``stop`` (its first
``force`` event); the paper's story is a sequence on named joints: the pushed joint moves
freely, another joint moves to keep the task, reaches its activation band, a third one
takes over, and once the freedom is gone the pushed joint stops although the push goes
on. The functions here read that sequence off a trace ``(arrays, meta)`` (arrays ``t``,
``q``, ``dq``, ``activations``; meta ``joint_names``, ``row_names``, ``events``); each
returns None where the run does not allow the measure (no push, a run stopped early).
The claim rows of :mod:`contopt.report.claims` are built from them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Trace = tuple[dict[str, np.ndarray], dict[str, Any]]


def push_window(tr: Trace) -> tuple[int, int, int] | None:
    """Sample indices ``(k0, k1, half)`` of the first push: its start, its end and the
    middle (from the trace's times, not the control period: a report's kept traces are
    decimated); None without a push of at least 5 samples."""
    forces = tr[1]["events"]["force"]
    if not forces:
        return None
    t = tr[0]["t"]
    k0 = int(np.searchsorted(t, forces[0]["start"] - 1e-9))
    k1 = int(np.searchsorted(t, forces[0]["stop"] - 1e-9))
    return (k0, k1, (k0 + k1) // 2) if k1 > k0 + 4 else None


def joint_index(meta: dict[str, Any], joint: str) -> int | None:
    names = meta["joint_names"]
    return names.index(joint) if joint in names else None


def joint_rows(meta: dict[str, Any], joint: str) -> list[int]:
    """Indices of the activation rows of ``joint``'s limits (``<joint>_min``, ``_max``)."""
    names = meta.get("row_names") or []
    return [i for i, r in enumerate(names) if r in (f"{joint}_min", f"{joint}_max")]


def activation_of(tr: Trace, joint: str) -> np.ndarray | None:
    """The larger activation of ``joint``'s two limit rows at every sample, (T,)."""
    rows = joint_rows(tr[1], joint)
    a = tr[0].get("activations")
    if not rows or a is None or a.size == 0:
        return None
    return np.nan_to_num(a[:, rows], nan=0.0).max(axis=1)


def band_entry(tr: Trace, joint: str, level: float = 0.0) -> int | None:
    """First sample of the push at which ``joint``'s activation exceeds ``level`` (0: it
    is in its band; 0.5: it is held, halfway into the band)."""
    w = push_window(tr)
    h = activation_of(tr, joint)
    if w is None or h is None:
        return None
    k0, k1, _ = w
    hits = np.flatnonzero(h[k0:k1] > level)
    return k0 + int(hits[0]) if hits.size else None


def motion_deg(tr: Trace, joint: str, start: int, stop: int) -> float | None:
    """Largest excursion of ``joint`` from its value at ``start`` over ``[start, stop]``
    [deg]."""
    j = joint_index(tr[1], joint)
    q = tr[0]["q"]
    if j is None or stop > q.shape[0] or stop <= start:
        return None
    return float(np.degrees(np.abs(q[start:stop, j] - q[start, j]).max()))


def free_motion(joint: str) -> Any:
    """``measure``: how far ``joint`` moves in the first half of the push [deg]."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        k0, _, half = w
        return motion_deg(tr, joint, k0, half + 1)

    measure.__doc__ = f"{joint}'s motion in the first half of the push [deg]"
    return measure


def band_in_push(joint: str) -> Any:
    """``measure``: the largest activation of ``joint``'s limit rows during the push."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        h = activation_of(tr, joint)
        if h is None or w[1] > h.size:
            return None
        return float(h[w[0] : w[1]].max())

    return measure


#: Activation above which a joint is in its band (the one definition of every row).
IN_BAND = 0.0
#: Activation from which a joint counts as held by its limit (``takeover``).
HELD = 0.5


def takeover(joint: str, after: str) -> Any:
    """``measure``: the mean speed of ``joint`` during the push once ``after`` is held
    by its limit (activation above :data:`HELD`), over its mean speed from the push's
    start to then: above 1 when ``joint`` is used instead of ``after``; 0 when ``after``
    is never held (nothing to take over).

    Held, not merely in its band: a joint that starts at its band's edge enters it at
    once, and the speed before would then be the push's first instants (a search found
    pushes that passed a first-entry version of this measure with J4 speeding up for
    another reason, see puma_force.toml)."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        k0, k1, _ = w
        k = band_entry(tr, after, HELD)
        if k is None:
            return 0.0
        j = joint_index(tr[1], joint)
        dq = tr[0]["dq"]
        if j is None or k1 > dq.shape[0] or not (k0 < k < k1):
            return None
        before = float(np.abs(dq[k0:k, j]).mean())
        after_ = float(np.abs(dq[k:k1, j]).mean())
        return after_ / before if before > 0 else math.inf

    return measure


def _tail(k0: int, k1: int) -> slice:
    """The push's last fifth, where a lock is read."""
    return slice(k1 - (k1 - k0) // 5, k1)


def slowdown(joint: str) -> Any:
    """``measure``: speed of ``joint`` over the last fifth of the push over its peak in
    the first half (the physical value of a lock, whatever holds the joint)."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        k0, k1, half = w
        dq = tr[0]["dq"]
        j = joint_index(tr[1], joint)
        if j is None or k1 > dq.shape[0]:
            return None
        peak = float(np.abs(dq[k0:half, j]).max())
        end = float(np.abs(dq[_tail(k0, k1), j]).mean())
        return end / peak if peak > 0 else None

    measure.__doc__ = f"{joint}'s speed at the end of the push over its peak before"
    return measure


def in_band_at_end(joints: tuple[str, ...] = ()) -> Any:
    """``test``: the joints ``joints`` (default: any limit row) are in their bands
    (activation > 0, :data:`IN_BAND`) at every sample of the push's last fifth; None
    without a push."""

    def test(m: dict[str, Any], tr: Trace | None) -> bool | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        tail = _tail(w[0], w[1])
        if joints:
            for other in joints:
                h = activation_of(tr, other)
                if h is None or w[1] > h.size:
                    return None
                if not bool(np.all(h[tail] > IN_BAND)):
                    return False
            return True
        a = tr[0]["activations"][tail]
        return bool(a.size) and bool(np.all(np.nan_to_num(a, nan=0.0).max(axis=1) > IN_BAND))

    return test


def task_error_in_push(m: dict[str, Any], tr: Trace | None) -> float | None:
    """``measure``: the main task's largest error during the push (the task is kept)."""
    if tr is None or (w := push_window(tr)) is None or m.get("main_level") is None:
        return None
    e = tr[0].get("task_error")
    if e is None or w[1] > e.shape[0]:
        return None
    return float(np.nanmax(e[w[0] : w[1], int(m["main_level"])]))


def activation_at_end(joint: str) -> Any:
    """``measure``: ``joint``'s activation at the last sample of the run (0: it has left
    its band)."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or push_window(tr) is None:
            return None
        h = activation_of(tr, joint)
        return None if h is None or h.size == 0 else float(h[-1])

    return measure


#: Fraction of its peak speed under which a pushed joint counts as stopped.
STOPPED = 0.1


def stop_after_held(joint: str, after: str) -> Any:
    """``measure``: when ``joint`` stops (its speed under :data:`STOPPED` of its peak in
    the push, for good) minus when ``after`` is held by its limit (activation above
    :data:`HELD`) [s]: >= 0 when the resistance starts once ``after`` is at its limit;
    -inf when ``after`` is never held or ``joint`` never stops (no resistance: the claim
    fails); None without a push."""

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        if tr is None or (w := push_window(tr)) is None:
            return None
        k0, k1, _ = w
        j = joint_index(tr[1], joint)
        dq = tr[0]["dq"]
        if j is None or k1 > dq.shape[0]:
            return None
        speed = np.abs(dq[k0:k1, j])
        peak = float(speed.max())
        if peak <= 0:
            return None
        moving = np.flatnonzero(speed >= STOPPED * peak)
        stop = k0 + int(moving[-1]) + 1
        if stop >= k1:
            return -math.inf  # it never stops: no resistance
        k = band_entry(tr, after, HELD)
        if k is None:
            return -math.inf
        t = tr[0]["t"]
        return float(t[stop] - t[k])

    return measure


def relative_motion(joint: str, pushed: str) -> Any:
    """``measure``: ``joint``'s motion in the first half of the push over the pushed
    joint's (both [deg]): how much of the push's motion ``joint`` takes up, whatever the
    push's size."""
    own, ref = free_motion(joint), free_motion(pushed)

    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        a, b = own(m, tr), ref(m, tr)
        if a is None or b is None or b <= 0.0:
            return None
        return a / b

    return measure
