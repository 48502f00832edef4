r"""Scenario task kinds: a registry mapping a kind's name to its builder and parameters.

A scenario file (:mod:`contopt.sim.scenario`) names each stack entry by its ``kind``;
the kind's :class:`TaskKind` says which parameters the entry takes (a :class:`Param`
each: its type, default and range, which the scenario reader checks, naming the file
and the field on error) and how to build the :class:`~contopt.robot.tasks.base.Builder`
from them. A kind is declared next to its builder, in the builder's own module of
:mod:`contopt.robot.tasks`, with :func:`register_kind`. The package imports every
module of its folder when it is imported (:func:`contopt.robot.tasks.discover`), so
that a new kind is one new file there.

Parameter types (``Param.type``): ``"number"`` (a finite float), ``"vector"`` (``size``
finite floats; ``size = "n"``: one per joint), ``"angles"`` (one per joint, in the
scenario's ``angle_unit``, stored in radians), ``"points"`` (a list of at least
``at_least`` points ``[x, y, z]``), ``"string"``, ``"strings"`` (a list of names) and
``"spheres"`` (a list of ``{center = [x, y, z], radius = r}`` tables). A parameter
with ``rate = True`` is a gain in 1/s: a time-scaled scenario
(:meth:`~contopt.sim.scenario.Scenario.time_scaled`) divides it by the scale.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from contopt._validate import FloatArray
from contopt.robot.model import RobotModel
from contopt.robot.tasks.base import Builder

#: Default of a parameter that must be given.
REQUIRED: Any = object()

PARAM_TYPES = ("number", "vector", "angles", "points", "string", "strings", "spheres")


@dataclass(frozen=True)
class Param:
    """One parameter of a task kind (see the module docstring for the types)."""

    name: str
    type: str
    default: Any = REQUIRED
    positive: bool = False
    nonneg: bool = False
    maximum: float | None = None
    size: int | str | None = None
    at_least: int = 1
    rate: bool = False
    doc: str = ""
    expected: str = ""  # what an error message says was expected (default: from ``type``)

    def __post_init__(self) -> None:
        if self.type not in PARAM_TYPES:
            raise TypeError(f"parameter {self.name!r}: type {self.type!r} not in {PARAM_TYPES}")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


#: ``build(robot, params, q0, name) -> Builder``; ``params`` hold every declared
#: parameter, checked (defaults filled in), ``q0`` the scenario's initial configuration.
BuildFunction = Callable[[RobotModel, dict[str, Any], FloatArray, str], Builder]
#: ``check(params) -> None or (parameter, expected, got)``: a check across parameters.
CheckFunction = Callable[[dict[str, Any]], tuple[str, str, Any] | None]


@dataclass(frozen=True)
class TaskKind:
    """A scenario task kind: its parameters and how to build it.

    Attributes
    ----------
    name : str
        The ``kind`` written in scenario files.
    builder : type
        The :class:`~contopt.robot.tasks.base.Builder` subclass that ``build`` returns.
    params : tuple of Param
    build : callable
        ``build(robot, params, q0, name) -> Builder``; may raise ``ValueError`` (an
        :class:`~contopt.exceptions.InputError`), reported with the scenario file.
    check : callable, optional
        ``check(params)`` returning ``(parameter, expected, got)`` when the values do not
        go together, else None.
    doc : str
        One line for the documentation of scenario files.
    """

    name: str
    builder: type[Builder]
    params: tuple[Param, ...]
    build: BuildFunction
    check: CheckFunction | None = None
    doc: str = ""

    @property
    def main(self) -> bool:
        """Its builder has a target that ``move_target`` events move (``has_target``; the
        first such entry of a stack is the scenario's main task)."""
        return self.builder.has_target

    @property
    def keys(self) -> set[str]:
        """The fields a scenario table of this kind may hold."""
        return {"kind", "name"} | {p.name for p in self.params}


_KINDS: dict[str, TaskKind] = {}


def register_kind(kind: TaskKind) -> TaskKind:
    """Add ``kind`` to the registry (a name declared twice is an error)."""
    if not (isinstance(kind.builder, type) and issubclass(kind.builder, Builder)):
        raise TypeError(f"task kind {kind.name!r}: builder must be a Builder subclass")
    if kind.name in _KINDS and _KINDS[kind.name] is not kind:
        raise TypeError(f"task kind {kind.name!r} is declared twice")
    if not any(p.name == "gain" and p.rate for p in kind.params):
        raise TypeError(f"task kind {kind.name!r}: expected a rate parameter 'gain' [1/s]")
    _KINDS[kind.name] = kind
    return kind


def task_kinds() -> dict[str, TaskKind]:
    """Every registered kind, by name (importing this module imports its package, which
    has registered every kind of its folder)."""
    return dict(_KINDS)


def describe() -> str:
    """A Markdown list of the kinds and their parameters (for the documentation)."""
    lines = []
    for kind in task_kinds().values():
        params = ", ".join(
            f"``{p.name}``" + ("" if p.required else f" (default {p.default!r})")
            for p in kind.params
        )
        lines.append(f"* ``{kind.name}``: {kind.doc} Parameters: {params}.")
    return "\n".join(lines)
