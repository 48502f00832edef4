"""Exceptions of contopt, all under one root, :class:`ContoptError`; its warnings under
:class:`ContoptWarning` (itself under that root, so that ``except ContoptError`` also
catches a warning raised as an error, ``-W error``)."""

from __future__ import annotations

from typing import Any


class ContoptError(Exception):
    """Root of every error raised by contopt."""


class InputError(ContoptError, ValueError):
    """An argument has the wrong shape, value or type.

    The message names the argument and what was expected.
    """

    def __init__(self, argument: str, expected: str, got: str | None = None) -> None:
        self.argument = argument
        self.expected = expected
        self.got = got
        msg = f"{argument}: expected {expected}"
        if got is not None:
            msg += f", got {got}"
        super().__init__(msg)

    def __reduce__(self) -> tuple[Any, ...]:
        # rebuilt from the constructor's arguments (``args`` holds the message only), so
        # that the error crosses a process pool's pipe
        return (type(self), (self.argument, self.expected, self.got))


class ArgumentError(InputError, TypeError):
    """A call does not match a public signature (an argument missing, unknown or in
    surplus): ``argument`` names the entry point, ``expected`` its signature, ``got``
    what did not match. Also a ``TypeError``, as Python's own error for such a call."""

    def __init__(self, entry: str, signature: str, why: str) -> None:
        super().__init__(entry, signature, why)
        self.args = (f"{entry}: {why}; its signature is {signature}",)

    def __str__(self) -> str:
        return str(self.args[0])


class SolverNotAvailable(ContoptError, LookupError):
    """A solver was asked for that is not registered or not installed."""


class EnumerationTooLarge(ContoptError):
    """The continuous inverse would need more subset factorisations than allowed."""


class SolverError(ContoptError):
    """A solver failed; ``problem`` keeps what is needed to debug it."""

    def __init__(self, message: str, problem: Any = None, result: Any = None) -> None:
        super().__init__(message)
        self.problem = problem
        self.result = result


class InfeasibleProblem(SolverError):
    """A level of a hierarchy (or a weighted QP) has no feasible point.

    ``level`` is the index (0 = highest priority) of the level that failed.
    """

    def __init__(
        self, message: str, level: int | None = None, problem: Any = None, result: Any = None
    ) -> None:
        super().__init__(message, problem=problem, result=result)
        self.level = level


class ScenarioError(ContoptError):
    """A scenario file is missing or malformed (names the file and the field)."""


class SimulationDiverged(ContoptError):
    """The simulation produced non-finite values or left the model's range of sense."""


class MissingDependency(ContoptError, ImportError):
    """An optional package that a feature needs is not installed; the message names the
    extra of contopt that installs it."""

    def __init__(self, what: str, module: str, extra: str) -> None:
        self.what = what
        self.module = module
        self.extra = extra
        super().__init__(f"{what} needs {module}: pip install contopt[{extra}]")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.what, self.module, self.extra))


class ContoptWarning(ContoptError, UserWarning):
    """Root of every warning contopt emits (a :class:`ContoptError` and a
    ``UserWarning``: filter it with ``warnings.simplefilter("error", ContoptWarning)``)."""


class InertLevelWarning(ContoptWarning):
    r"""A level of a strict hierarchy leaves no freedom to the levels below it because of
    a Levenberg-Marquardt term, so that they cannot move the answer.

    A term :math:`\mu\|v\|^2` (``Task(sqrt(mu) I, 0)``) makes its level's rows full rank:
    the level has one minimiser and, under a strict-priority law (``hqp-*``,
    ``continuous``, ``pinv``), every level below is solved in the null space of a full
    rank matrix, ``{0}``. ``argument`` names the task, ``level`` is its level's index
    (0 = highest) among the caller's levels.
    """

    def __init__(self, message: str, argument: str = "", level: int | None = None) -> None:
        super().__init__(message)
        self.argument = argument
        self.level = level

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (str(self), self.argument, self.level))
