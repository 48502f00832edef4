"""The supervision module (:mod:`contopt.runtime.processes`): the features its users need.

The crash / timeout / per-case isolation basics are in ``test_robustness.py`` (the
campaigns' use); here: the heartbeat and its idle timeout, a timeout per spec, a spawned
pool, a case that raises, stopping a call, and interrupting the caller.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from contopt.runtime.processes import Outcome, beat, run_isolated

_SEEN_BY_WORKERS = "as imported"


def _hang_at(spec: int) -> int:
    """Case 1 beats 7, then hangs without beating; case 2 beats on for longer than the
    idle timeout; the others return at once."""
    if spec == 1:
        beat(7)
        time.sleep(30)
    if spec == 2:
        for _ in range(8):
            beat(spec)
            time.sleep(0.1)
    return spec


def test_a_case_that_stops_beating_is_killed_and_its_marker_reported() -> None:
    t0 = time.monotonic()
    out, stats = run_isolated(_hang_at, [0, 1, 2, 3], workers=2, timeout_s=None, idle_s=0.4)
    assert time.monotonic() - t0 < 5
    assert [o.status for o in out] == ["done", "idle", "done", "done"]
    assert out[1].marker == 7 and 0.4 <= out[1].seconds < 2.0
    assert out[2].marker == 2 and out[2].seconds > 0.4  # beating, it ran past idle_s
    assert out[0].marker is None  # it never beat
    assert stats.idle == 1 and stats.timeouts == 0 and stats.crashes == 0


def _sleep(spec: float) -> float:
    time.sleep(spec)
    return spec


def test_the_timeout_may_depend_on_the_spec() -> None:
    out, stats = run_isolated(
        _sleep, [0.3, 0.3, 0.0], workers=2, timeout_s=lambda s: 0.1 if s else 5.0
    )
    assert [o.status for o in out] == ["timeout", "timeout", "done"]
    out, _ = run_isolated(_sleep, [0.3], workers=1, timeout_s=lambda s: 5.0)
    assert out[0].status == "done" and out[0].value == 0.3


def _global(spec: int) -> tuple[int, str]:
    return os.getpid(), _SEEN_BY_WORKERS


def test_spawned_workers_are_fresh_interpreters(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(__import__(__name__), "_SEEN_BY_WORKERS", "changed by the caller")
    forked, _ = run_isolated(_global, [0], workers=1, start_method="fork")
    assert forked[0].value[1] == "changed by the caller"
    spawned, stats = run_isolated(_global, [0, 1], workers=1, start_method="spawn")
    assert [o.status for o in spawned] == ["done", "done"]
    assert {o.value for o in spawned} == {(spawned[0].value[0], "as imported")}  # one worker
    assert spawned[0].value[0] != os.getpid() and stats.workers_started == 1


def _raise_on_odd(spec: int) -> int:
    if spec % 2:
        raise ValueError(f"bad {spec}")
    return spec


def test_a_case_that_raises_is_an_error_and_its_worker_goes_on() -> None:
    out, stats = run_isolated(_raise_on_odd, [0, 1, 2, 3], workers=1)
    assert [o.status for o in out] == ["done", "error", "done", "error"]
    assert out[1].error == "ValueError: bad 1" and out[1].value is None
    assert stats.errors == 2 and stats.workers_started == 1 and stats.crashes == 0


def _die_at(spec: int) -> int:
    beat(spec * 10)
    if spec == 1:
        os._exit(3)
    return spec


def test_a_crash_carries_the_marker_and_on_outcome_sees_every_case() -> None:
    seen: list[tuple[int, str]] = []
    out, _ = run_isolated(
        _die_at, [0, 1, 2], workers=1, on_outcome=lambda o: seen.append((o.index, o.status))
    )
    assert [o.status for o in out] == ["done", "crash", "done"]
    assert out[1].exitcode == 3 and out[1].marker == 10
    assert sorted(seen) == [(0, "done"), (1, "crash"), (2, "done")]


def test_on_outcome_can_stop_the_call() -> None:
    def stop_at_error(o: Outcome) -> bool:
        return o.status != "done"

    out, stats = run_isolated(_raise_on_odd, [0, 1, 2, 3], workers=1, on_outcome=stop_at_error)
    assert [o.status for o in out] == ["done", "error", "cancelled", "cancelled"]
    assert stats.cancelled == 2


def test_a_stop_event_ends_the_call_from_another_thread() -> None:
    stop = threading.Event()
    timer = threading.Timer(0.3, stop.set)
    timer.start()
    t0 = time.monotonic()
    try:
        out, _ = run_isolated(_sleep, [30.0, 30.0, 0.0], workers=2, timeout_s=None, stop=stop)
    finally:
        timer.cancel()
    assert time.monotonic() - t0 < 3
    assert [o.status for o in out] == ["cancelled"] * 3
    assert not mp.active_children()


def _record_and_sleep(spec: str) -> None:
    Path(spec, str(os.getpid())).touch()
    time.sleep(30)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait_for(folder: Path, n: int) -> None:
    deadline = time.monotonic() + 5
    while len(list(folder.iterdir())) < n and time.monotonic() < deadline:
        time.sleep(0.02)


def test_interrupting_the_caller_kills_every_worker(tmp_path: Path) -> None:
    """A real SIGINT while supervising (the caller's KeyboardInterrupt), then an exception
    from the caller's own callback: no worker is left either time."""
    spec = [str(tmp_path)] * 3

    def interrupt_once_both_run() -> None:
        _wait_for(tmp_path, 2)
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=interrupt_once_both_run)
    timer.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_isolated(_record_and_sleep, spec, workers=2, timeout_s=None)
    finally:
        timer.join()
    assert time.monotonic() - t0 < 8
    pids = [int(p.name) for p in tmp_path.iterdir()]
    assert len(pids) == 2 and not any(_alive(p) for p in pids)
    assert not mp.active_children()

    class Interrupted(BaseException):
        """Like the command line's ``Terminated``."""

    def interrupted(o: Outcome) -> Any:
        raise Interrupted

    for p in tmp_path.iterdir():
        p.unlink()
    with pytest.raises(Interrupted):
        run_isolated(
            lambda s: _sleep(0.5) if s == "quick" else _record_and_sleep(s),
            [str(tmp_path), "quick"],
            workers=2,
            timeout_s=None,
            on_outcome=interrupted,
        )
    pids = [int(p.name) for p in tmp_path.iterdir()]
    assert not any(_alive(p) for p in pids)
    assert not mp.active_children()


def test_beat_outside_a_worker_does_nothing() -> None:
    beat(3)
    beat()
