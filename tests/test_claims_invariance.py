"""The claims' verdicts do not depend on how the runs were shortened or sampled.

exp1 and exp2 (and their ``limits_priority`` variants) are run with ``continuous`` and
``pinv`` at time scales 1 and 0.5 and control periods 1 ms and 0.5 ms (MuJoCo's step
set with it), and every claim of the report on them is tested with the report's own
:func:`contopt.report.claims.verdict`: each claim's verdict is the same in the four
runs. The variants whose only claim is a limit violation are cut after the violation
(``duration`` override: exp1 without limits peaks at 2.0 s, exp2 with the limits at the
bottom passes 0.9 of its peak at 4.1 s); exp1 and exp2 run at their full length, since
their claims read the final task errors. About a minute of simulation in all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from contopt.report.claims import CLAIMS, Verdict, verdict
from contopt.report.runs import RunRecord, RunSpec
from contopt.sim.runner import simulate
from contopt.sim.scenario import load_scenario

#: (time scale, control period [s]).
CONFIGS = ((1.0, 0.001), (1.0, 0.0005), (0.5, 0.001), (0.5, 0.0005))
SOLVERS = ("continuous", "pinv")
#: A claim's scenario -> what is run (TOML values quoted, the cut of the variants).
RUNS = {
    "exp1": "exp1",
    "exp2": "exp2",
    "exp1:limits_priority=none": "exp1:limits_priority='none',duration=3.0",
    "exp2:limits_priority=bottom": "exp2:limits_priority='bottom',duration=4.0",
}


def _verdicts(
    scenario: str, solver: str, scale: float, period: float, out: Path
) -> tuple[dict[str, Verdict], dict[str, Any]]:
    ov = f"control_period={period}" + (f",timestep={period}" if period < 1e-3 else "")
    sep = "," if ":" in RUNS[scenario] else ":"
    sc = load_scenario(f"{RUNS[scenario]}{sep}{ov}")
    res = simulate(sc, solver, duration_scale=scale, out=out)
    m = res.metrics
    spec = RunSpec(sc.name, RUNS[scenario], solver, "velocity", m["duration"], scale, sc.text)
    rec = RunRecord(spec, m, out)
    # the velocity-level claims of one run (those read off other runs, the hierarchical
    # QPs' optimum or a counterfactual run, are judged by evaluate over the report)
    mine = [
        c
        for c in CLAIMS
        if c.scenario == scenario
        and c.level == "velocity"
        and not c.optimum
        and c.counterfactual is None
    ]
    return {c.key: verdict(c, rec) for c in mine}, m


@pytest.mark.parametrize("scenario", sorted(RUNS))
def test_every_verdict_is_the_same_at_two_scales_and_two_periods(
    scenario: str, tmp_path: Path
) -> None:
    for solver in SOLVERS:
        seen: dict[tuple[float, float], dict[str, Verdict]] = {}
        metrics: dict[tuple[float, float], dict[str, Any]] = {}
        for s, dt in CONFIGS:
            out = tmp_path / f"{solver}-{s}-{dt}"
            seen[(s, dt)], metrics[(s, dt)] = _verdicts(scenario, solver, s, dt, out)
        first = seen[CONFIGS[0]]
        assert first and all(v.holds is not None for v in first.values()), (solver, first)
        expected = {k: v.holds for k, v in first.items()}
        for cfg, got in seen.items():
            assert {k: v.holds for k, v in got.items()} == expected, (solver, cfg, got)
        for key, v in first.items():  # the jump claims agree with the paper
            claim = next(c for c in CLAIMS if c.key == key)
            if claim.aside is not None:
                assert v.holds is claim.paper[solver], (key, solver)
        if scenario == "exp2" and solver == "continuous":
            # the one-step change would have flipped: its value x s follows dt / s
            # (0.12 at 0.5 ms, 0.53 at 2 ms against 0.25), the discontinuity does not
            one = {c: m["max_command_jump_outside_events"] * c[0] for c, m in metrics.items()}
            assert one[(1.0, 0.0005)] < 0.25 < one[(0.5, 0.001)]
