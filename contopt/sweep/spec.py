"""Sweep files: a base scenario, the parameters to draw, the samples, the seed, the solvers.

A sweep file is TOML; every field is checked when it is read and a malformed one raises
:class:`SweepError` naming the file and the field (``sweeps/x.toml: draw.gain.visual:
expected ...``). Layout::

    name = "exp1-targets"         # default: the file's stem
    scenario = "exp1"             # built-in name or path (relative to this file)
    duration_scale = "quick"      # "quick" (the scenario's [quick] duration_scale), or a
                                  # number (1: the full-length experiment)
    duration = 2.0                # optional: simulated time [s], after the time scale
    samples = 200                 # draws per cell of the grid (every grid value); at
                                  # most MAX_RUNS = 100,000 runs (samples x cells x solvers)
    seed = 1                      # >= 0
    solvers = ["continuous", "pinv", "hqp-daqp"]
    retries = 1                   # Dask retries of a run that raises (default 1)

    [draw]                        # name = a distribution table, a grid, or a constant
    target = {kind = "uniform", low = [-0.05, -0.05, 0.0], high = [0.05, 0.05, 0.0]}
    q0 = {kind = "normal", std = 3.0}
    gain.visual = {kind = "loguniform", low = 0.5, high = 2.0}
    buffer = {kind = "uniform", low = 0.05, high = 0.2}
    damping = {kind = "grid", values = [0.0, 0.02]}

Parameters (:data:`PARAMS`), every value in the units of the full-length scenario file
(the time scale is applied after the draw, as :meth:`Scenario.time_scaled` does):

* ``target`` [m], 3: added to the main task's target (the visual task's points, a
  frame task's ``target`` or ``offset``);
* ``q0`` [deg], one per joint (or a scalar for all): added to the scenario's ``q0``;
* ``<param>.<task>``: a number parameter of the stack entry named ``<task>`` (its kind's
  name unless the file names it), e.g. ``gain.visual``, ``buffer.joint_limits``;
  ``gain`` and ``buffer`` alone are ``gain.visual`` and ``buffer.joint_limits``;
* ``damping`` (``[solver] damping``), ``level``, ``robot`` (portable scenarios only),
  ``limits_priority``, ``seed`` (the scenario's, which draws ``q0 = "random"``);
* ``force.magnitude`` [N] (each push's force rescaled to this norm), ``force.start``
  [s] (its length kept), ``force.length`` [s].

Distributions (``kind``): ``uniform`` (``low``, ``high``), ``loguniform`` (``low``,
``high`` > 0), ``normal`` (``mean`` default 0, ``std``), ``integers`` (``low``, ``high``,
both included), ``choice`` (``values``: drawn with equal probability), ``grid``
(``values``: every value is a cell; the sweep runs ``samples`` draws in each cell, the
cells' product for several grids). For a vector parameter, ``low``, ``high``, ``mean``
and ``std`` are a number (every component) or a list of its size. A bare value is a
constant. Draws are reproducible: the draw of parameter ``p`` in sample ``i`` uses the
random generator seeded by ``(seed, i, p)``, so it does not depend on the other
parameters, on the number of samples, nor on the grid cell (sample ``i`` of every cell
draws the same numbers: the cells are compared on common draws too).
"""

from __future__ import annotations

import itertools
import math
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contopt.exceptions import ContoptError, ScenarioError
from contopt.sim.reader import TableReader, show
from contopt.sim.scenario import LEVELS, LIMITS_PRIORITIES, Scenario, load_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class SweepError(ScenarioError):
    """A malformed sweep file, or a draw the scenario reader refuses (names file and field).

    A :class:`~contopt.exceptions.ScenarioError`, so the command line reports it as one.
    """


class FolderMismatch(SweepError):
    """A sweep that does not match the rows already in its folder (another ``seed``,
    rows made by other code): ``argument`` names what differs, ``folder`` is the value
    (or values) of the folder's rows, ``got`` this sweep's."""

    def __init__(self, argument: str, message: str, folder: Any, got: Any) -> None:
        super().__init__(message)
        self.argument = argument
        self.folder = folder
        self.got = got

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.argument, str(self), self.folder, self.got))


_TOP_KEYS = {
    "name",
    "description",
    "scenario",
    "duration_scale",
    "duration",
    "samples",
    "seed",
    "solvers",
    "retries",
    "draw",
}
DISTRIBUTIONS = {
    "uniform": {"low", "high"},
    "loguniform": {"low", "high"},
    "normal": {"mean", "std"},
    "integers": {"low", "high"},
    "choice": {"values"},
    "grid": {"values"},
}
#: Parameters with a fixed meaning: name -> (type, size). ``size`` "n" is one per joint.
PARAMS: dict[str, tuple[str, int | str | None]] = {
    "target": ("number", 3),
    "q0": ("number", "n"),
    "damping": ("number", None),
    "level": ("string", None),
    "robot": ("string", None),
    "limits_priority": ("string", None),
    "seed": ("integer", None),
    "force.magnitude": ("number", None),
    "force.start": ("number", None),
    "force.length": ("number", None),
}
ALIASES = {"gain": "gain.visual", "buffer": "buffer.joint_limits"}
#: The most runs one sweep plans: every sample is drawn and its scenario written out
#: before the first run (about 1 ms and a few kB per sample here), so a larger sweep
#: would spend minutes and gigabytes before showing anything. Split it by seed.
MAX_RUNS = 100_000


@dataclass(frozen=True)
class Draw:
    """How one parameter is drawn: ``kind`` (a distribution, ``grid`` or ``constant``)
    and its arguments (numbers or arrays of the parameter's size)."""

    name: str
    kind: str
    args: dict[str, Any]
    size: int | None  # None: a scalar
    type: str  # "number" | "integer" | "string"
    written: str = ""  # the name in the file (``gain`` for ``gain.visual``)

    @property
    def field(self) -> str:
        return f"draw.{self.written or self.name}"

    def sample(self, rng: np.random.Generator) -> Any:
        """One random draw (not for ``grid``, whose value comes from the cell)."""
        a = self.args
        shape = None if self.size is None else (self.size,)
        if self.kind == "constant":
            return a["value"]
        if self.kind == "uniform":
            x = rng.uniform(a["low"], a["high"], size=shape)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(np.log(a["low"]), np.log(a["high"]), size=shape))
        elif self.kind == "normal":
            x = rng.normal(a["mean"], a["std"], size=shape)
        elif self.kind == "integers":
            return int(rng.integers(a["low"], a["high"], endpoint=True))
        elif self.kind == "choice":
            return a["values"][int(rng.integers(len(a["values"])))]
        else:  # pragma: no cover - grid is not drawn
            raise AssertionError(self.kind)
        return float(x) if self.size is None else [float(v) for v in x]


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file."""

    name: str
    description: str
    source: str
    text: str
    base: Scenario
    duration_scale: float
    duration: float | None
    samples: int
    seed: int
    solvers: tuple[str, ...]
    retries: int
    draws: tuple[Draw, ...]

    @property
    def grids(self) -> tuple[Draw, ...]:
        return tuple(d for d in self.draws if d.kind == "grid")

    def cells(self) -> list[dict[str, Any]]:
        """The grid's cells (the product of every grid's values): one dict each."""
        grids = self.grids
        combos = itertools.product(*(d.args["values"] for d in grids))
        return [dict(zip((d.name for d in grids), c, strict=True)) for c in combos]

    def draw(self, index: int, cell: dict[str, Any]) -> dict[str, Any]:
        """The values of sample ``index`` in ``cell``, by parameter name."""
        out: dict[str, Any] = {}
        for d in self.draws:
            if d.kind == "grid":
                out[d.name] = cell[d.name]
                continue
            key = zlib.crc32(d.name.encode())
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, index, key]))
            out[d.name] = d.sample(rng)
        return out

    @property
    def n_samples(self) -> int:
        return self.samples * len(self.cells())

    @property
    def n_runs(self) -> int:
        return self.n_samples * len(self.solvers)


def read_sweep(path: str | Path) -> SweepSpec:
    """Read and check the sweep file at ``path`` (see the module docstring).

    Raises
    ------
    SweepError
        The file is missing, not TOML, or a field is malformed: the message names the
        file and the field.
    """
    p = Path(path)
    where = str(p)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{where}: cannot read the sweep file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise SweepError(f"{where}: expected a UTF-8 text file ({exc.reason})") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{where}: not valid TOML ({exc})") from exc
    try:
        return _read(data, text, p, where)
    except SweepError:
        raise
    except ScenarioError as exc:  # a TableReader's message: the file and the field
        raise SweepError(str(exc)) from exc


def _read(data: dict[str, Any], text: str, p: Path, where: str) -> SweepSpec:
    r = TableReader(where, data, "")
    r.only(_TOP_KEYS)
    name = r.string("name", p.stem)
    scen = r.string("scenario", None)
    rel = p.parent / scen
    target = str(rel) if (scen.endswith(".toml") or "/" in scen) else scen
    try:
        base = load_scenario(target)
    except ContoptError as exc:
        raise SweepError(f"{where}: scenario: {exc}") from exc
    raw_scale = r.get("duration_scale")
    if raw_scale is None or raw_scale == "quick":
        scale = base.quick_scale
    else:
        scale = r.number("duration_scale", None, positive=True)
    duration = r.number("duration", None, positive=True, optional=True)
    samples = r.integer("samples", 0)
    if samples < 1:
        raise r.fail("samples", "an integer >= 1", r.get("samples"))
    seed = r.integer("seed", 0)
    if seed < 0:
        raise r.fail("seed", "an integer >= 0 (numpy's SeedSequence)", seed)
    solvers = r.get("solvers")
    if not (
        isinstance(solvers, list)
        and solvers
        and all(isinstance(s, str) and s for s in solvers)
        and len(set(solvers)) == len(solvers)
    ):
        raise r.fail("solvers", "a non-empty list of distinct solver names", solvers)
    _check_solvers(solvers, where)
    retries = r.integer("retries", 1)
    if retries < 0:
        raise r.fail("retries", "an integer >= 0", retries)
    draws = _read_draws(r, base, where)
    cells = math.prod(len(d.args["values"]) for d in draws if d.kind == "grid")
    runs = samples * cells * len(solvers)
    if runs > MAX_RUNS:
        raise SweepError(
            f"{where}: samples: expected at most {MAX_RUNS:,} runs in one sweep (samples x "
            f"grid cells x solvers), got {samples:,} x {cells:,} x {len(solvers)} = "
            f"{runs:,}; split it into sweeps of different seeds"
        )
    return SweepSpec(
        name=name,
        description=r.string("description", ""),
        source=where,
        text=text,
        base=base,
        duration_scale=float(scale),
        duration=duration,
        samples=samples,
        seed=seed,
        solvers=tuple(solvers),
        retries=retries,
        draws=draws,
    )


def _check_solvers(solvers: list[str], where: str) -> None:
    """Every name must be a known solver (installed here or not: the workers may have
    packages that this machine has not; a missing one is a failed run, with its reason)."""
    from contopt.solvers import available_solvers, missing_solvers

    known = [*available_solvers(), *missing_solvers()]
    for i, s in enumerate(solvers):
        if s not in known:
            raise SweepError(
                f"{where}: solvers[{i}]: expected one of {', '.join(known)}, got {s!r}"
            )


def _flatten(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and "kind" not in v:
            out += _flatten(v, name + ".")
        else:
            out.append((name, v))
    return out


def _read_draws(r: TableReader, base: Scenario, where: str) -> tuple[Draw, ...]:
    raw = r.get("draw")
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise r.fail("draw", "a table of parameters", raw)
    draws = []
    seen: set[str] = set()
    for written, spec in _flatten(raw):
        name = ALIASES.get(written, written)
        if name in seen:
            raise SweepError(f"{where}: draw.{written}: the parameter {name} is drawn twice")
        seen.add(name)
        kind, size = _param_type(name, base, f"{where}: draw.{written}")
        draws.append(_read_draw(name, written, spec, kind, size, base, where))
    return tuple(draws)


def _task_names(base: Scenario) -> dict[str, Any]:
    return {t.name: t for lv in base.levels for t in lv}


def _param_type(name: str, base: Scenario, at: str) -> tuple[str, int | None]:
    """The type and size of parameter ``name`` on ``base``, or a SweepError at ``at``."""
    if name in PARAMS:
        typ, size = PARAMS[name]
        if name == "q0":
            if base.q0_rule:
                raise SweepError(f'{at}: q0 is drawn by the scenario (q0 = "{base.q0_rule}")')
            return typ, len(base.q0)
        if name == "target" and base.main_task is None:
            raise SweepError(f"{at}: the scenario has no task with a target to move")
        if name.startswith("force.") and not base.forces:
            raise SweepError(f"{at}: the scenario has no force event")
        if name == "robot" and base.robot_specific:
            raise SweepError(
                f"{at}: the scenario is written for robot {base.robot!r} ({base.robot_specific})"
            )
        return typ, size if isinstance(size, int) else None
    param, dot, task = name.partition(".")
    tasks = _task_names(base)
    if not dot or task not in tasks:
        raise SweepError(
            f"{at}: unknown parameter (expected one of {', '.join(sorted(PARAMS))}, "
            f"gain, buffer, or <param>.<task> with a task of {', '.join(tasks)})"
        )
    from contopt.robot.tasks.kinds import task_kinds

    types = {p.name: p.type for p in task_kinds()[tasks[task].kind].params}
    if types.get(param) != "number":
        numbers = sorted(k for k, t in types.items() if t == "number")
        raise SweepError(
            f"{at}: {tasks[task].kind} task {task!r} has no number parameter {param!r} "
            f"(its number parameters: {', '.join(numbers)})"
        )
    return "number", None


def _read_draw(
    name: str,
    written: str,
    spec: Any,
    typ: str,
    size: int | None,
    base: Scenario,
    where: str,
) -> Draw:
    field = f"draw.{written}"
    if not isinstance(spec, dict):
        value = _constant(spec, typ, size, where, field)
        return Draw(name, "constant", {"value": value}, size, typ, written)
    tr = TableReader(where, spec, field)
    kind = tr.choice("kind", tuple(DISTRIBUTIONS), None)
    tr.only({"kind"} | DISTRIBUTIONS[kind])
    args: dict[str, Any] = {}
    if kind in ("choice", "grid"):
        values = tr.get("values")
        if not isinstance(values, list) or not values:
            raise tr.fail("values", "a non-empty list of values", values)
        args["values"] = [
            _constant(v, typ, size, where, f"{field}.values[{i}]") for i, v in enumerate(values)
        ]
    elif typ == "string":
        raise tr.fail("kind", "choice or grid for a parameter whose values are names", kind)
    elif kind == "integers":
        if typ != "integer":
            raise tr.fail("kind", "a distribution of numbers (uniform, loguniform, normal)", kind)
        lo, hi = tr.integer("low", 0), tr.integer("high", 0)
        if tr.get("low") is None or tr.get("high") is None or hi < lo:
            raise tr.fail("high", f"integers low and high with high >= low ({lo})", tr.get("high"))
        args = {"low": lo, "high": hi}
    else:
        if typ != "number":
            raise tr.fail("kind", "integers, choice or grid for an integer parameter", kind)
        names = ("mean", "std") if kind == "normal" else ("low", "high")
        for key in names:
            if key == "mean" and tr.get(key) is None:
                args[key] = 0.0 if size is None else np.zeros(size)
                continue
            args[key] = _numbers(tr, key, size)
        if kind == "normal" and np.any(np.asarray(args["std"]) < 0):
            raise tr.fail("std", "numbers >= 0", tr.get("std"))
        if kind in ("uniform", "loguniform") and np.any(
            np.asarray(args["high"]) < np.asarray(args["low"])
        ):
            raise tr.fail("high", "numbers >= low", tr.get("high"))
        if kind == "loguniform" and np.any(np.asarray(args["low"]) <= 0):
            raise tr.fail("low", "numbers > 0 (a log-uniform distribution)", tr.get("low"))
    return Draw(name, kind, args, size, typ, written)


def _numbers(tr: TableReader, key: str, size: int | None) -> Any:
    v = tr.get(key)
    if size is not None and isinstance(v, list):
        return np.array(tr.vector(key, size))
    x = tr.number(key, None)
    return x if size is None else np.full(size, x)


def _constant(v: Any, typ: str, size: int | None, where: str, field: str) -> Any:
    def bad(expected: str) -> SweepError:
        return SweepError(f"{where}: {field}: expected {expected}, got {show(v)}")

    if typ == "string":
        if not isinstance(v, str):
            raise bad("a string")
        return v
    if typ == "integer":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad("an integer")
        return v

    def num(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and bool(np.isfinite(x))

    if size is None:
        if not num(v):
            raise bad("a finite number, or a table with kind = one of " + ", ".join(DISTRIBUTIONS))
        return float(v)
    if num(v):
        return [float(v)] * size
    if not (isinstance(v, list) and len(v) == size and all(num(x) for x in v)):
        raise bad(f"a number or a list of {size} finite numbers")
    return [float(x) for x in v]


def check_choice(name: str, value: Any) -> str | None:
    """What is wrong with a drawn value of a top-level choice (None: fine)."""
    options = {"level": LEVELS, "limits_priority": LIMITS_PRIORITIES}.get(name)
    if options is not None and value not in options:
        return f"one of {', '.join(options)}"
    return None
