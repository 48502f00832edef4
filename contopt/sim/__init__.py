"""Simulated experiments of Mansard & Khatib (ICRA 2008, section VI) in MuJoCo.

``scenario -> simulate -> metrics``: :mod:`contopt.sim.scenario` reads and checks the
TOML scenario files (the built-in ones are in ``contopt/sim/scenarios/``),
:mod:`contopt.sim.control` turns a scenario's stack into task builders and a solver,
:mod:`contopt.sim.loop` runs MuJoCo and the controller, :mod:`contopt.sim.metrics`
reduces a trace to numbers and :mod:`contopt.sim.runner` ties them together.
"""

from contopt.sim.budget import Budget, BudgetExceeded
from contopt.sim.runner import (
    METRIC_KEYS,
    RunResult,
    Scenario,
    Trace,
    list_scenarios,
    load_scenario,
    parse_scenario,
    quick,
    simulate,
    simulate_many,
    write_outputs,
)

__all__ = [
    "METRIC_KEYS",
    "Budget",
    "BudgetExceeded",
    "RunResult",
    "Scenario",
    "Trace",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "quick",
    "simulate",
    "simulate_many",
    "write_outputs",
]
