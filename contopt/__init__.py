"""contopt: continuous control laws from unilateral constraints, beside their baselines.

The operators of Mansard & Khatib (ICRA 2008), a controller interface shared by the
continuous law, the pseudo-inverse hierarchy and hierarchical QPs, and the tools to
verify and compare them.
"""

import os as _os

from contopt.activation import bound_activations, joint_limit_activation, transition
from contopt.exceptions import (
    ArgumentError,
    ContoptError,
    EnumerationTooLarge,
    InfeasibleProblem,
    InputError,
    MissingDependency,
    ScenarioError,
    SimulationDiverged,
    SolverError,
    SolverNotAvailable,
)
from contopt.inverse import (
    InverseOptions,
    continuous_inverse,
    continuous_inverse_left,
    continuous_inverse_right,
    null_space_projector,
)
from contopt.prepared import PreparedStack
from contopt.runtime import proxsuite_build as _proxsuite_build
from contopt.solution import Solution
from contopt.solvers import available_solvers as _available_solvers
from contopt.solvers import make_solver, solve_torque, solve_velocity
from contopt.stack import Inequality, Task, VelocityLimit

# none of the imports above loads proxsuite: CONTOPT_PROXSUITE_BUILD can still choose
try:
    _proxsuite_build.select_build()
except ValueError:
    raise InputError(
        _proxsuite_build.ENV,
        "'portable' (bit-reproducible ProxQP) or 'native'",
        repr(_os.environ.get(_proxsuite_build.ENV)),
    ) from None

__version__ = "0.1.0"


def available_solvers() -> list[str]:
    """Names of the solvers whose packages are installed here (found without importing
    them; a package that is present but broken fails when its solver is built, with
    :class:`SolverNotAvailable`)."""
    return _available_solvers()


__all__ = [
    "ArgumentError",
    "ContoptError",
    "EnumerationTooLarge",
    "InfeasibleProblem",
    "Inequality",
    "InputError",
    "MissingDependency",
    "InverseOptions",
    "PreparedStack",
    "ScenarioError",
    "SimulationDiverged",
    "Solution",
    "SolverError",
    "SolverNotAvailable",
    "Task",
    "VelocityLimit",
    "available_solvers",
    "bound_activations",
    "continuous_inverse",
    "continuous_inverse_left",
    "continuous_inverse_right",
    "joint_limit_activation",
    "make_solver",
    "null_space_projector",
    "solve_torque",
    "solve_velocity",
    "transition",
]
