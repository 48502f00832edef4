"""The result of one control step, shared by every solver."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contopt._validate import FloatArray


@dataclass
class Solution:
    """One control step's answer.

    Attributes
    ----------
    solver : str
        Registered name of the solver.
    level : str
        ``"velocity"`` or ``"torque"``.
    dq : ndarray (n,) or None
        Joint velocity command (velocity level).
    tau : ndarray (n,) or None
        Joint torque command (torque level), ``A qdd + bias``.
    qdd : ndarray (n,) or None
        Joint acceleration realised by ``tau`` (torque level).
    projectors : list of ndarray (n, n)
        Null-space projector after each level, where the method has one (continuous,
        pinv); at torque level they live in the mass-normalised coordinates.
    activations : list of ndarray
        Activations of the rows of each level as the method used them.
    time_s : float
        Compute time of the control law [s].
    info : dict
        Solver-specific details (QP iterations, residuals, ...).
    """

    solver: str
    level: str
    dq: FloatArray | None = None
    tau: FloatArray | None = None
    qdd: FloatArray | None = None
    projectors: list[FloatArray] = field(default_factory=list)
    activations: list[FloatArray | None] = field(default_factory=list)
    time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def command(self) -> FloatArray:
        """The command sent to the robot: ``dq`` at velocity level, ``tau`` at torque level."""
        out = self.dq if self.level == "velocity" else self.tau
        assert out is not None
        return out

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.command).all())
