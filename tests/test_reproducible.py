"""Reproducibility: the same run twice gives the same numbers (up to the wall-clock timings)."""

import math

import pytest

from contopt.sim.metrics import METRIC_KEYS, WALL_CLOCK_KEYS
from contopt.sim.runner import simulate

#: The metrics measured on the wall clock; every other one, the simulated times
#: included, must repeat exactly.
WALL_CLOCK = frozenset(WALL_CLOCK_KEYS)


def _numbers(metrics: dict) -> dict:
    return {
        k: v
        for k, v in metrics.items()
        if k not in WALL_CLOCK and isinstance(v, int | float | str | bool | type(None))
    }


def test_wall_clock_keys_are_metrics():
    # a wall-clock metric renamed in metrics.py would be compared, and fail at random
    assert WALL_CLOCK <= set(METRIC_KEYS)


@pytest.mark.parametrize("solver", ["continuous", "pinv"])
def test_same_run_twice_same_metrics(solver):
    a = simulate("exp1", solver=solver, duration=0.4, duration_scale=0.3).metrics
    b = simulate("exp1", solver=solver, duration=0.4, duration_scale=0.3).metrics
    na, nb = _numbers(a), _numbers(b)
    assert na.keys() == nb.keys() and len(na) > 5
    # the deterministic times are compared too
    assert {"simulated_time", "time_scale", "diverged_time", "failed_time"} <= na.keys()
    for k in na:
        va, vb = na[k], nb[k]
        if isinstance(va, float) and math.isnan(va):
            assert isinstance(vb, float) and math.isnan(vb), k
        else:
            assert va == vb, (k, va, vb)
