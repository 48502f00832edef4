"""contopt.report.push: the Fig. 4 / Fig. 8 sequence read off synthetic traces, where the
answer is known by construction (each measure also on a trace where the claim fails)."""

from __future__ import annotations

import math

import numpy as np

from contopt.report import push

JOINTS = ["J1", "J2", "J3", "J4", "J5", "J6"]
ROWS = [f"{j}_min" for j in JOINTS] + [f"{j}_max" for j in JOINTS]


def _trace(j4_band: bool = True, j6_band: bool = True, j3_stops: bool = True):
    """1 kHz, a push from 1 s to 3 s. J3 yields at 0.5 rad/s (stops at 2.2 s if
    ``j3_stops``), J6 moves until it enters its band at 1.5 s, J4 moves after that and
    enters its band at 2.0 s; J3 enters its band at 2.1 s."""
    t = np.arange(0, 4.0, 0.001)
    T = t.size
    dq = np.zeros((T, 6))
    push_on = (t >= 1.0) & (t < 3.0)
    dq[push_on, 2] = 0.5
    if j3_stops:
        dq[t >= 2.2, 2] = 0.0
    dq[(t >= 1.0) & (t < 1.5), 5] = 0.4
    dq[(t >= 1.5) & (t < 2.0), 3] = 0.3
    q = np.cumsum(dq, axis=0) * 0.001
    a = np.zeros((T, len(ROWS)))
    if j6_band:
        a[t >= 1.5, ROWS.index("J6_max")] = 0.6  # held (h > 0.5) from 1.5 s
    if j4_band:
        a[t >= 2.0, ROWS.index("J4_min")] = 0.3
    a[t >= 2.1, ROWS.index("J3_max")] = 0.4
    arrays = {"t": t, "q": q, "dq": dq, "activations": a}
    meta = {
        "joint_names": JOINTS,
        "row_names": ROWS,
        "events": {"force": [{"start": 1.0, "stop": 3.0}], "move_target": []},
    }
    return arrays, meta


def test_the_sequence_is_read_in_order() -> None:
    tr = _trace()
    assert push.push_window(tr) == (1000, 3000, 2000)
    assert math.isclose(push.free_motion("J3")({}, tr), np.degrees(0.5 * 1.0), rel_tol=1e-2)
    assert math.isclose(push.free_motion("J6")({}, tr), np.degrees(0.2), rel_tol=1e-2)
    assert math.isclose(push.band_in_push("J6")({}, tr), 0.6, rel_tol=1e-9)
    # J4 still before J6 enters its band, moving after: it takes over
    assert push.takeover("J4", after="J6")({}, tr) > 100.0
    assert push.slowdown("J3")({}, tr) == 0.0
    assert push.in_band_at_end(("J3", "J4"))({}, tr) is True
    assert push.in_band_at_end()({}, tr) is True


def test_each_measure_fails_where_the_story_does() -> None:
    # J4 never enters its band: J3 stops (the value), but not held by J3 and J4
    tr = _trace(j4_band=False)
    assert push.slowdown("J3")({}, tr) == 0.0
    assert push.in_band_at_end(("J3", "J4"))({}, tr) is False
    assert push.in_band_at_end(("J3",))({}, tr) is True
    # J3 keeps moving to the end of the push: the ratio is 1, not a lock
    assert push.slowdown("J3")({}, _trace(j3_stops=False)) == 1.0
    # no row in its band at the end: the mechanism is missing, whatever the speed
    arrays, meta = _trace()
    arrays["activations"][:] = 0.0
    assert push.in_band_at_end()({}, (arrays, meta)) is False
    # in band at one sample only is not in band over the window (one definition)
    arrays["activations"][2990, ROWS.index("J3_max")] = 0.4
    assert push.in_band_at_end(("J3",))({}, (arrays, meta)) is False
    # J6 only at its band's edge (h <= 0.5): not held, nothing to take over
    arrays, meta = _trace()
    arrays["activations"][:, ROWS.index("J6_max")] *= 0.5
    assert push.takeover("J4", after="J6")({}, (arrays, meta)) == 0.0
    # J4 moving at one speed all along: it does not take over
    arrays, meta = _trace()
    arrays["dq"][1000:3000, 3] = 0.3
    assert math.isclose(push.takeover("J4", after="J6")({}, (arrays, meta)), 1.0)
    # J6 never enters its band: nothing to take over, and J6 moves through the push
    tr = _trace(j6_band=False)
    assert push.takeover("J4", after="J6")({}, tr) == 0.0
    assert push.band_in_push("J6")({}, tr) == 0.0
    # a joint the robot does not have
    assert push.free_motion("E1")({}, tr) is None


def test_no_push_no_measure() -> None:
    arrays, meta = _trace()
    meta = {**meta, "events": {"force": [], "move_target": []}}
    for m in (push.free_motion("J3"), push.slowdown("J3"), push.band_in_push("J6")):
        assert m({}, (arrays, meta)) is None
    assert push.in_band_at_end(("J3",))({}, (arrays, meta)) is None


def test_task_kept_band_left_and_resistance_after_the_wrist() -> None:
    """The measures of the claims added for Figs. 4 and 8: the task error during the
    push, a joint's activation at the end, and when J3 stops against when J6 is held."""
    arrays, meta = _trace()
    e = np.zeros((arrays["t"].size, 2))
    e[1500, 1] = 0.07
    e[3500, 1] = 0.9  # after the push: not counted
    arrays["task_error"] = e
    tr = (arrays, meta)
    assert push.task_error_in_push({"main_level": 1}, tr) == 0.07
    assert push.task_error_in_push({"main_level": None}, tr) is None
    assert push.activation_at_end("J3")({}, tr) == 0.4  # still in its band at the end
    arrays["activations"][-1, ROWS.index("J3_max")] = 0.0
    assert push.activation_at_end("J3")({}, tr) == 0.0
    # J3 stops at 2.2 s, J6 held from 1.5 s: the resistance follows the wrist's limit
    assert math.isclose(push.stop_after_held("J3", after="J6")({}, tr), 0.7, abs_tol=2e-3)
    # J6 never held, or J3 never stops: -inf (no resistance after the wrist's limit)
    assert push.stop_after_held("J3", after="J6")({}, _trace(j6_band=False)) == -math.inf
    assert push.stop_after_held("J3", after="J6")({}, _trace(j3_stops=False)) == -math.inf
