"""contopt: continuous control laws from unilateral constraints, beside their baselines.

The operators of Mansard & Khatib (ICRA 2008), a controller interface shared by the
continuous law, the pseudo-inverse hierarchy and hierarchical QPs, and the tools to
verify and compare them.
"""

from .activation import bound_activations, joint_limit_activation, transition
from .exceptions import (
    ContoptError,
    EnumerationTooLarge,
    InfeasibleProblem,
    InputError,
    ScenarioError,
    SimulationDiverged,
    SolverError,
    SolverNotAvailable,
)
from .inverse import (
    InverseOptions,
    continuous_inverse,
    continuous_inverse_left,
    continuous_inverse_right,
    null_space_projector,
)

__version__ = "0.1.0"

__all__ = [
    "ContoptError",
    "EnumerationTooLarge",
    "InfeasibleProblem",
    "InputError",
    "InverseOptions",
    "ScenarioError",
    "SimulationDiverged",
    "SolverError",
    "SolverNotAvailable",
    "bound_activations",
    "continuous_inverse",
    "continuous_inverse_left",
    "continuous_inverse_right",
    "joint_limit_activation",
    "null_space_projector",
    "transition",
]
