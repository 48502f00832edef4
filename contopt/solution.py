"""The result of one control step, shared by every solver."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contopt._validate import FloatArray


@dataclass
class Solution:
    r"""One control step's answer.

    Accuracy, law by law (``tests/test_scale.py`` checks each on near-singular stacks,
    smallest singular values 1e-4 to 1e-10):

    * ``continuous`` and ``pinv``: each level's inverse and projector come from an SVD
      (or a Cholesky factor accepted only when well conditioned) at the rank tolerance
      ``rcond * ||J||_F``, the projector from the orthonormal basis of the kept rows; the
      answer is the law's exact value to about ``eps * kappa`` per level. Near a
      singularity whose singular value :math:`\sigma` is still above the tolerance,
      ``pinv``'s command grows as :math:`1/\sigma` (a top task of
      :math:`\sigma = 10^{-7}` asks for joint rates of order :math:`10^7` times its
      error): that is the baseline's own defect, which contopt keeps and the reports show,
      not a numerical error; below the tolerance the direction is dropped (a rank
      decision). ``damping`` (:class:`~contopt.InverseOptions`) is the remedy the field
      uses, available to both laws. With ``check=True`` every answer is re-checked against
      each level's optimality condition within that accuracy
      (:func:`~contopt.solvers.projection.optimality_ratios`, ``info["optimality"]``; a
      failure is a :class:`~contopt.SolverError`); ``pinv`` has it at every level,
      ``continuous`` at the levels whose activations (and those above) are binary.
    * ``hqp-*``: ``info["conditioning"]``, ``info["accuracy"]`` and
      ``info["inaccurate_levels"]`` per level (:mod:`contopt.solvers.hqp`): every level
      within the backend's tolerance times its condition number of the lexicographic
      optimum, and to ``eps * kappa`` on the ill-conditioned levels (refined) not listed
      as inaccurate.
    * ``wqp-*``: one weighted QP, whose optimum approximates the hierarchy by the ratio of
      its weights (:mod:`contopt.solvers.wqp`); the backend's answer is checked against
      its constraints to its tolerance (and with ``check_kkt=True`` its optimality).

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
        Solver-specific details (QP iterations, residuals, ...). A law's fast path may
        leave it to be built on first read (:meth:`defer_info`): the same dict, paid for
        only by a caller who reads it.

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

    def defer_info(self, build: Callable[[], dict[str, Any]]) -> None:
        """Let ``info`` be ``build()``, called at its first read (keys set before that
        read are kept on top of it). ``build`` must only read numbers this step owns."""
        self.__dict__["_build_info"] = build

    def __getstate__(self) -> dict[str, Any]:
        self.info  # noqa: B018 -- builds a deferred info: a builder is not picklable
        return self.__dict__


class _Info:
    """``Solution.info``: the dict set, or the one a deferred builder gives at its first
    read (:meth:`Solution.defer_info`)."""

    def __get__(self, obj: Solution | None, owner: type | None = None) -> Any:
        if obj is None:
            return self
        d = obj.__dict__
        build = d.pop("_build_info", None)
        if build is not None:
            info = build()
            info.update(d["_info"])  # keys set before the first read
            d["_info"] = info
        return d["_info"]

    def __set__(self, obj: Solution, value: dict[str, Any]) -> None:
        obj.__dict__["_info"] = value
        obj.__dict__.pop("_build_info", None)


# after the dataclass is made: its __init__ then sets ``info`` through the descriptor
Solution.info = _Info()  # type: ignore[assignment]
