"""Reproducibility: the same run twice gives the same numbers (up to the timing columns)."""

import math

import pytest

from contopt.sim.runner import simulate

TIMING = ("time", "wall", "realtime", "share")


def _numbers(metrics: dict) -> dict:
    return {
        k: v
        for k, v in metrics.items()
        if not any(t in k for t in TIMING) and isinstance(v, int | float | str | bool | type(None))
    }


@pytest.mark.parametrize("solver", ["continuous", "pinv"])
def test_same_run_twice_same_metrics(solver):
    a = simulate("exp1", solver=solver, duration=0.4, duration_scale=0.3).metrics
    b = simulate("exp1", solver=solver, duration=0.4, duration_scale=0.3).metrics
    na, nb = _numbers(a), _numbers(b)
    assert na.keys() == nb.keys() and len(na) > 5
    for k in na:
        va, vb = na[k], nb[k]
        if isinstance(va, float) and math.isnan(va):
            assert isinstance(vb, float) and math.isnan(vb), k
        else:
            assert va == vb, (k, va, vb)
