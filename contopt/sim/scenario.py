r"""Scenario files: a TOML description of one simulated experiment, read and checked.

A scenario names the robot, its initial configuration, the control level, the duration
and control period, the stack (an ordered list of priority levels, highest first) and
timed events. Built-in scenarios (``contopt/sim/scenarios/*.toml``) load by name, any other
path loads a user's file; :func:`load_scenario` also accepts overrides of top-level
options written ``"NAME:key=value,key=value"`` (values in TOML syntax), for example
``"exp2:limits_priority='bottom'"``.

Every field is checked when the file is read; a malformed file raises
:class:`~contopt.exceptions.ScenarioError` naming the file, the field and what was
expected. Unknown fields are refused (a typo is an error, not a silent default).

Layout (every key except ``stack`` has a default)::

    name = "exp1"                 # default: the file's stem
    description = "..."
    robot = "pa10"                # "pa10" | "puma560" | "ur5" (contopt.robot.load_robot)
                                  # or a path to an MJCF / URDF file (relative to the TOML)
    robot_specific = "..."        # why q0 / targets / bodies hold for this robot only: the
                                  # robot override (NAME:robot='ur5', --robot) is refused
    level = "velocity"            # "velocity" | "torque"
    duration = 10.0               # [s]
    control_period = 0.001        # [s], a multiple of the model's timestep
    timestep = 0.0005             # [s], MuJoCo's step (default: the model's, 1 ms for the
                                  # bundled robots); a control period below 1 ms needs it
    angle_unit = "deg"            # unit of q0 and posture q_ref: "deg" | "rad"
    q0 = [0, 30, 0, 60, 0, 45, 0]  # or "neutral" (mid-range) / "random" (seeded, in the
                                  # middle 60 % of each range): any robot's
    seed = 0                      # recorded; drives q0 = "random"
    limits_priority = "as_written" # "top" | "bottom" | "as_written" | "none" (no limits)
    max_joint_speed = 50.0        # [rad/s] divergence bound
    hard_stops = false            # keep MuJoCo's joint-range constraints (mechanical stops)

    [servo]                       # velocity level only
    kind = "dynamic"              # "dynamic" (torque servo in MuJoCo) | "kinematic"
    gain = 200.0                  # kv [1/s]

    [solver]                      # the same for every law (sim.control.solver_options)
    damping = 0.0                 # lam of the damped least-squares inverse / increment
    rcond = 1e-10                 # rank tolerance, relative to ||J||_F

    [quick]
    duration_scale = 0.5          # time scale of the quick variant (see Scenario.time_scaled)

    [[stack]]                     # one table per level; several tasks share a level
    kind = "joint_limits"         #   with [[stack.tasks]] sub-tables instead of kind
    buffer = 0.1
    gain = 10.0

    [[events]]
    kind = "move_target"          # translate the main task's target
    at = 1.0
    offset = [0.0, 0.3, 0.0]      # [m] from the initial target

    [[events]]
    kind = "force"                # external wrench on a body, MuJoCo xfrc_applied
    body = "link4"
    start = 10.2
    stop = 12.4
    force = [0.0, 40.0, 0.0]      # [N], world axes, at the body's centre of mass
    torque = [0.0, 0.0, 0.0]      # [N m]

    [paper]                       # optional: where this scenario departs from the paper
    departures = [                # each a measured departure, with its numbers; a string,
      "J1 keeps moving ...",      #   or a table naming the claim rows it concerns (each
      { text = "...", claims = ["puma-takeover"] },  # needs an explanation below)
    ]

    [paper.explanations]          # why a claim row reads as it does, by claim key
    puma-takeover = "..."         #   (a key of contopt.report.claims.CLAIMS)

    [[paper.searches]]            # every search that chose a part of the set-up
    what = "static screening of postures ..."
    size = 1774                   # how many were tried (omitted: not recorded)
    unit = "configurations"       # "simulations" | "configurations"

The ``[paper]`` table is prose, not set-up: ``contopt report`` lists it in its section
"Departures from the paper". A departure that names a claim needs that claim's
explanation; the report refuses a claim key (in ``explanations`` or in a departure's
``claims``) that is not one of :data:`contopt.report.claims.CLAIMS`
(:func:`contopt.report.departures.check_claim_keys`, when it loads the scenario).

Task kinds are a registry (:mod:`contopt.robot.tasks.kinds`): each kind declares its
parameters next to its builder, and this reader checks a ``[[stack]]`` table against
them. The built-in kinds and their parameters (gains are :math:`\lambda` [1/s]; at
torque level :math:`k_p = \lambda^2`, :math:`k_d = 2\lambda`):

* ``joint_limits``: ``buffer`` (:math:`\beta` of eq. (33), fraction of half the range),
  ``gain``;
* ``visual``: ``points`` (N >= 4 world points [m]), ``desired`` (:math:`x_g^*, y_g^*,
  a_n^*`; :math:`a_n^*` is the desired depth [m]), ``gain``, ``frame`` (default the
  ``"camera"`` site), optional ``a_star``;
* ``frame_position``: ``frame``, ``target`` [m], ``gain``;
* ``posture``: ``q_ref`` (default q0, in ``angle_unit``), ``gain``;
* ``obstacle``: ``spheres`` (tables ``{center, radius}``), ``margin``, ``buffer`` [m],
  ``gain``, optional ``bodies``.
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from contopt.exceptions import ScenarioError
from contopt.robot.catalog import is_builtin, robot_names
from contopt.robot.tasks.kinds import Param, TaskKind, task_kinds
from contopt.sim.reader import TableReader, show

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

LEVELS = ("velocity", "torque")
LIMITS_PRIORITIES = ("as_written", "top", "bottom", "none")
SERVO_KINDS = ("dynamic", "kinematic")
Q0_RULES = ("neutral", "random")

_TOP_KEYS = {
    "name",
    "description",
    "robot",
    "robot_specific",
    "level",
    "duration",
    "control_period",
    "timestep",
    "angle_unit",
    "q0",
    "seed",
    "limits_priority",
    "max_joint_speed",
    "hard_stops",
    "servo",
    "solver",
    "quick",
    "stack",
    "events",
    "notes",
    "paper",
}
SEARCH_UNITS = ("simulations", "configurations")
_EVENT_KEYS = {
    "move_target": {"kind", "at", "offset", "task"},
    "force": {"kind", "body", "start", "stop", "force", "torque"},
}


# ---------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class TaskSpec:
    """One stack entry as read from the file: ``kind`` and its checked parameters."""

    kind: str
    name: str
    params: dict[str, Any]


@dataclass(frozen=True)
class MoveTarget:
    """At time ``at`` [s], the main task's target becomes its initial value + ``offset``."""

    at: float
    offset: tuple[float, float, float]
    task: str | None = None


@dataclass(frozen=True)
class Force:
    """External wrench on ``body`` from ``start`` to ``stop`` [s] (world axes, at the CoM)."""

    body: str
    start: float
    stop: float
    force: tuple[float, float, float]
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Departure:
    """A measured departure from the paper (``text``, with its numbers) and the keys of
    the claim rows it concerns (:data:`contopt.report.claims.CLAIMS`)."""

    text: str
    claims: tuple[str, ...] = ()


@dataclass(frozen=True)
class Search:
    """A search that chose part of the set-up: what was searched and how many
    ``unit`` (``"simulations"`` or ``"configurations"``) were tried; ``size`` None: the
    count was not recorded."""

    what: str
    size: int | None
    unit: str

    def describe(self) -> str:
        """``"1774 configurations"``, or ``"size not recorded"``."""
        return "size not recorded" if self.size is None else f"{self.size} {self.unit}"


@dataclass(frozen=True)
class PaperNotes:
    """The ``[paper]`` table of a scenario file: its departures from the paper, the
    explanation of claim rows by claim key, and the searches that chose the set-up."""

    departures: tuple[Departure, ...] = ()
    explanations: dict[str, str] = field(default_factory=dict)
    searches: tuple[Search, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.departures or self.explanations or self.searches)


@dataclass(frozen=True)
class Scenario:
    """A checked scenario. Build it with :func:`load_scenario` (or :func:`parse_scenario`).

    Angles are stored in radians whatever the file's ``angle_unit``. ``text`` is the TOML
    text it was read from, ``source`` the file (``None`` for text given directly).
    """

    name: str
    description: str
    robot: str
    level: str
    duration: float
    control_period: float
    q0: tuple[float, ...]
    seed: int
    limits_priority: str
    max_joint_speed: float
    hard_stops: bool
    servo_kind: str
    servo_gain: float
    damping: float
    rcond: float
    quick_scale: float
    levels: tuple[tuple[TaskSpec, ...], ...]
    q0_rule: str = ""  # "" (q0 written out), "neutral" or "random"
    robot_specific: str = ""
    moves: tuple[MoveTarget, ...] = ()
    forces: tuple[Force, ...] = ()
    text: str = ""
    source: str | None = None
    time_scale: float = 1.0
    overrides: dict[str, Any] = field(default_factory=dict)
    #: MuJoCo's step [s]; None: the model's own (1 ms for the bundled robots).
    timestep: float | None = None
    paper: PaperNotes = field(default_factory=PaperNotes)

    # -------------------------------------------------------------- variants
    def time_scaled(self, scale: float) -> Scenario:
        r"""The same experiment run ``scale`` times faster or slower (``scale < 1``: shorter).

        The duration and every event time are multiplied by ``scale``, every task gain
        is divided by it and every external force and torque divided by ``scale**2``.
        With a perfect servo the closed loop :math:`\dot e = -\lambda e` (velocity) and
        :math:`\ddot e = -k_p e - k_d \dot e + J A^{-1} J_f^T f` (torque, model-based
        compensation) then follow the same path in configuration space, in ``scale``
        times the time: the claims of the full scenario are kept. The control period
        and the velocity servo's gain are those of the robot and are not scaled.
        """
        s = float(scale)
        if not (np.isfinite(s) and s > 0):
            raise ScenarioError(
                f"{self.name}: duration_scale: expected a number > 0, got {scale!r}"
            )
        if s == 1.0:
            return self
        kinds = task_kinds()

        def scaled(t: TaskSpec) -> TaskSpec:
            rates = {p.name for p in kinds[t.kind].params if p.rate}
            return dataclasses.replace(
                t, params={k: v / s if k in rates else v for k, v in t.params.items()}
            )

        levels = tuple(tuple(scaled(t) for t in lv) for lv in self.levels)
        moves = tuple(dataclasses.replace(m, at=m.at * s) for m in self.moves)
        forces = tuple(
            dataclasses.replace(
                f,
                start=f.start * s,
                stop=f.stop * s,
                force=tuple(x / (s * s) for x in f.force),  # type: ignore[arg-type]
                torque=tuple(x / (s * s) for x in f.torque),  # type: ignore[arg-type]
            )
            for f in self.forces
        )
        return dataclasses.replace(
            self,
            duration=self.duration * s,
            levels=levels,
            moves=moves,
            forces=forces,
            time_scale=self.time_scale * s,
        )

    def with_options(self, **options: Any) -> Scenario:
        """A copy with top-level options replaced (``level``, ``limits_priority``, ...)."""
        if not options:
            return self
        return _apply_overrides(self, options, self.source or self.name)

    def initial_configuration(self, robot: Any) -> np.ndarray:
        """``q0`` for ``robot`` (a :class:`~contopt.robot.RobotModel`): as written, the
        middle of its ranges (``q0 = "neutral"``) or drawn with ``seed`` in the middle 60 %
        of each range (``q0 = "random"``), shape (n,).

        Raises
        ------
        ScenarioError
            A written ``q0`` whose length is not the robot's number of joints.
        """
        if self.q0_rule == "neutral":
            return robot.neutral()
        if self.q0_rule == "random":
            return robot.random_configuration(np.random.default_rng(self.seed), margin=0.2)
        q0 = np.array(self.q0, dtype=float)
        if q0.shape != (robot.n,):
            raise ScenarioError(
                f"{self.source or self.name}: q0: expected {robot.n} joint values (robot "
                f"{self.robot}), got {q0.size}"
            )
        return q0

    @property
    def main_task(self) -> TaskSpec | None:
        """The first entry whose kind has a target (visual, frame position): the task
        that ``move_target`` events move."""
        kinds = task_kinds()
        for lv in self.levels:
            for t in lv:
                if kinds[t.kind].main:
                    return t
        return None

    def ordered_levels(self) -> tuple[tuple[TaskSpec, ...], ...]:
        """The levels with ``limits_priority`` applied.

        ``"top"`` moves the level holding ``joint_limits`` first; ``"bottom"`` moves it
        under every other level except a final ``posture``-only level, which stays last:
        a full-rank posture leaves no freedom to anything below it (P = 0), so "bottom"
        means the lowest level at which the limits still act. ``"as_written"`` keeps the
        file's order. ``"none"`` leaves the joint limits out (the paper's Fig. 1: the
        task without them); the other entries of their level stay, at its place.
        """
        levels = list(self.levels)
        idx = [i for i, lv in enumerate(levels) if any(t.kind == "joint_limits" for t in lv)]
        if self.limits_priority == "as_written" or not idx:
            return tuple(levels)
        if self.limits_priority == "none":
            kept = [tuple(t for t in lv if t.kind != "joint_limits") for lv in levels]
            return tuple(lv for lv in kept if lv)
        lim = levels.pop(idx[0])
        if self.limits_priority == "top":
            levels.insert(0, lim)
        else:
            last_is_posture = bool(levels) and all(t.kind == "posture" for t in levels[-1])
            levels.insert(len(levels) - 1 if last_is_posture else len(levels), lim)
        return tuple(levels)


# ---------------------------------------------------------------------- loading
def scenario_dir() -> Path:
    """Folder of the built-in scenarios."""
    return Path(str(files("contopt.sim") / "scenarios"))


def list_scenarios() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def load_scenario(scenario: str | Path | Scenario, **overrides: Any) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path, and check it.

    Parameters
    ----------
    scenario : str, Path or Scenario
        ``"exp1"`` (built-in), ``"path/to/file.toml"``, optionally followed by
        ``":key=value,..."`` overrides of top-level options in TOML syntax. A
        :class:`Scenario` is returned as it is (with ``overrides`` applied).
    **overrides
        Top-level options to replace, e.g. ``limits_priority="bottom"``.

    Raises
    ------
    ScenarioError
        If the file is missing or malformed (the message names the file and the field).
    """
    if isinstance(scenario, Scenario):
        return scenario.with_options(**overrides)
    spec = str(scenario)
    if "\x00" in spec or len(spec) > 4096:
        shown = spec[:60].replace("\x00", "\\0") + ("..." if len(spec) > 60 else "")
        raise ScenarioError(
            f"{shown}: expected a scenario name or a path (no NUL character, at most 4096 "
            f"characters; got {len(spec)})"
        )
    text_overrides: dict[str, Any] = {}
    base = spec
    if ":" in spec and not _is_file(Path(spec)):
        base, _, rest = spec.partition(":")
        if len(base) == 1 and rest.startswith(("\\", "/")):  # a Windows drive letter
            base, rest = spec, ""
        if rest:
            try:
                text_overrides = tomllib.loads("\n".join(p.strip() for p in rest.split(",")))
            except tomllib.TOMLDecodeError as exc:
                raise ScenarioError(
                    f"{spec}: overrides: expected key=value pairs in TOML syntax "
                    f"separated by commas ({exc})"
                ) from exc
    path = _resolve(base)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: expected a UTF-8 text file, got byte 0x{exc.object[exc.start]:02x} at "
            f"position {exc.start} ({exc.reason})"
        ) from exc
    sc = parse_scenario(text, source=path)
    return sc.with_options(**{**text_overrides, **overrides})


def _is_file(p: Path) -> bool:
    """``p.is_file()``, False where the name itself is unusable (too long for the system)."""
    try:
        return p.is_file()
    except OSError:
        return False


def _resolve(spec: str) -> Path:
    p = Path(spec)
    if p.suffix == ".toml" or p.parent != Path(".") or _is_file(p):
        if not _is_file(p):
            raise ScenarioError(f"{p}: scenario file not found")
        return p
    builtin = scenario_dir() / f"{spec}.toml"
    if _is_file(builtin):
        return builtin
    raise ScenarioError(
        f"{spec}: no such built-in scenario (built-in: {', '.join(list_scenarios())}) "
        "and no such file"
    )


def parse_scenario(text: str, source: str | Path | None = None) -> Scenario:
    """Check a scenario given as TOML text (``source`` names it in error messages)."""
    where = str(source) if source is not None else "<scenario>"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML ({exc})") from exc
    r = TableReader(where, data, "")
    r.only(_TOP_KEYS)
    default_name = Path(source).stem if source is not None else "scenario"
    name = r.string("name", default_name)
    level = r.choice("level", LEVELS, "velocity")
    unit = r.choice("angle_unit", ("deg", "rad"), "rad")
    to_rad = np.pi / 180.0 if unit == "deg" else 1.0
    q0_rule = r.get("q0") if isinstance(r.get("q0"), str) else ""
    if q0_rule:
        q0_rule = r.choice("q0", Q0_RULES, None)
        q0: tuple[float, ...] = ()
    else:
        q0 = tuple(float(x) * to_rad for x in r.vector("q0", None))
    servo = r.table("servo")
    servo.only({"kind", "gain"})
    solver = r.table("solver")
    # one set of numerical settings for every law: no per-solver table (a comparison
    # of laws that run with different damping is not one)
    solver.only({"damping", "rcond"})
    quick = r.table("quick")
    quick.only({"duration_scale"})
    levels = _read_stack(r, to_rad, len(q0) if q0 else None)
    moves, forces = _read_events(r)
    period = r.number("control_period", 0.001, positive=True)
    paper = _read_paper(r)
    sc = Scenario(
        name=name,
        description=r.string("description", ""),
        robot=r.string("robot", "pa10"),
        robot_specific=r.string("robot_specific", ""),
        q0_rule=q0_rule,
        level=level,
        duration=r.number("duration", None, positive=True),
        control_period=period,
        timestep=r.number("timestep", None, positive=True, optional=True),
        q0=q0,
        seed=r.integer("seed", 0),
        limits_priority=r.choice("limits_priority", LIMITS_PRIORITIES, "as_written"),
        max_joint_speed=r.number("max_joint_speed", 50.0, positive=True),
        hard_stops=r.boolean("hard_stops", False),
        servo_kind=servo.choice("kind", SERVO_KINDS, "dynamic"),
        servo_gain=servo.number("gain", 200.0, positive=True),
        damping=solver.number("damping", 0.0, nonneg=True),
        rcond=solver.number("rcond", 1e-10, nonneg=True),
        quick_scale=quick.number("duration_scale", 0.5, positive=True),
        levels=levels,
        moves=moves,
        forces=forces,
        text=text,
        source=None if source is None else str(source),
        paper=paper,
    )
    _check_whole(sc, where)
    if not is_builtin(sc.robot) and source is not None and not Path(sc.robot).is_absolute():
        sc = dataclasses.replace(sc, robot=str(Path(source).parent / sc.robot))
    return sc


def _check_whole(sc: Scenario, where: str) -> None:
    """The checks on the scenario as a whole, run on the file and again after overrides
    (``exp1:servo_gain=1e9`` is refused as the same gain in the file is)."""
    if sc.servo_kind == "dynamic" and sc.servo_gain * sc.control_period >= 1.0:
        raise ScenarioError(
            f"{where}: servo.gain: expected gain * control_period < 1 for a stable servo, "
            f"got {sc.servo_gain:g} * {sc.control_period:g}"
        )
    if sc.moves and sc.main_task is None:
        raise ScenarioError(
            f"{where}: events: a move_target event needs a visual or frame_position task"
        )


def _read_stack(
    r: TableReader, to_rad: float, n_q0: int | None
) -> tuple[tuple[TaskSpec, ...], ...]:
    raw = r.get("stack")
    if raw is None:
        raise ScenarioError(f"{r.where}: stack: expected a list of [[stack]] levels, got nothing")
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(
            f"{r.where}: stack: expected a non-empty list of [[stack]] tables, got {show(raw)}"
        )
    levels = []
    for i, lv in enumerate(raw):
        lr = TableReader(r.where, lv, f"stack[{i}]")
        if not isinstance(lv, dict):
            raise ScenarioError(f"{r.where}: stack[{i}]: expected a table, got {show(lv)}")
        if "tasks" in lv:
            lr.only({"tasks"})
            tasks = lv["tasks"]
            if not isinstance(tasks, list) or not tasks:
                raise ScenarioError(
                    f"{r.where}: stack[{i}].tasks: expected a non-empty list of tables, "
                    f"got {show(tasks)}"
                )
            entries = [
                _read_task(TableReader(r.where, t, f"stack[{i}].tasks[{j}]"), to_rad, n_q0)
                for j, t in enumerate(tasks)
            ]
        else:
            entries = [_read_task(lr, to_rad, n_q0)]
        levels.append(tuple(entries))
    names = [t.name for lv in levels for t in lv]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise ScenarioError(f"{r.where}: stack: expected distinct task names, got {dup} twice")
    return tuple(levels)


def _read_task(r: TableReader, to_rad: float, n_q0: int | None) -> TaskSpec:
    if not isinstance(r.data, dict):
        raise ScenarioError(f"{r.where}: {r.prefix}: expected a table, got {show(r.data)}")
    kinds = task_kinds()
    kind: TaskKind = kinds[r.choice("kind", tuple(kinds), None)]
    r.only(kind.keys)
    name = r.string("name", kind.name)
    p = {param.name: _read_param(r, param, to_rad, n_q0) for param in kind.params}
    bad = None if kind.check is None else kind.check(p)
    if bad is not None:
        field, expected, got = bad
        shown = f"{got:g}" if isinstance(got, float) else show(got)
        raise ScenarioError(f"{r.where}: {r.field(field)}: expected {expected}, got {shown}")
    return TaskSpec(kind.name, name, p)


def _read_param(r: TableReader, param: Param, to_rad: float, n_q0: int | None) -> Any:
    """One parameter of a task table, checked against its declaration: a field that is
    absent takes the declared default (a required one is an error naming the field)."""
    key = param.name
    if r.get(key) is None and not param.required:
        return param.default
    if param.type == "number":
        return r.number(
            key, None, positive=param.positive, nonneg=param.nonneg, maximum=param.maximum
        )
    if param.type in ("vector", "angles"):
        per_joint = param.type == "angles" or param.size == "n"
        if per_joint and n_q0 is None:
            raise r.fail(key, "no per-joint value in a scenario whose q0 is a rule", r.get(key))
        size = n_q0 if per_joint else param.size
        v = r.vector(key, size)  # type: ignore[arg-type]
        return tuple(x * to_rad for x in v) if param.type == "angles" else v
    if param.type == "points":
        return r.points(key, 3, at_least=param.at_least)
    if param.type == "string":
        return r.string(key, None)
    if param.type == "strings":
        v = r.get(key)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise r.fail(key, param.expected or "a list of names", v)
        return tuple(v)
    raw = r.get(key)  # spheres
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(
            f"{r.where}: {r.field(key)}: expected a non-empty list of "
            f"{{center = [x, y, z], radius = r}} tables, got {show(raw)}"
        )
    spheres = []
    for k, s in enumerate(raw):
        sr = TableReader(r.where, s, f"{r.field(key)}[{k}]")
        if not isinstance(s, dict):
            raise ScenarioError(f"{r.where}: {sr.prefix}: expected a table, got {show(s)}")
        sr.only({"center", "radius"})
        spheres.append((sr.vector("center", 3), sr.number("radius", None, nonneg=True)))
    return tuple(spheres)


def _read_events(r: TableReader) -> tuple[tuple[MoveTarget, ...], tuple[Force, ...]]:
    raw = r.get("events")
    if raw is None:
        return (), ()
    if not isinstance(raw, list):
        raise ScenarioError(
            f"{r.where}: events: expected a list of [[events]] tables, got {show(raw)}"
        )
    moves, forces = [], []
    for i, ev in enumerate(raw):
        er = TableReader(r.where, ev, f"events[{i}]")
        if not isinstance(ev, dict):
            raise ScenarioError(f"{r.where}: events[{i}]: expected a table, got {show(ev)}")
        kind = er.choice("kind", tuple(_EVENT_KEYS), None)
        er.only(_EVENT_KEYS[kind])
        if kind == "move_target":
            task = er.get("task")
            if task is not None and not isinstance(task, str):
                raise ScenarioError(f"{r.where}: {er.field('task')}: expected a task name")
            moves.append(
                MoveTarget(er.number("at", None, nonneg=True), er.vector("offset", 3), task)
            )
        else:
            start = er.number("start", None, nonneg=True)
            stop = er.number("stop", None, nonneg=True)
            if stop <= start:
                raise er.fail("stop", f"stop > start ({start:g})", stop)
            forces.append(
                Force(
                    er.string("body", None),
                    start,
                    stop,
                    er.vector("force", 3),
                    er.vector("torque", 3, optional=True) or (0.0, 0.0, 0.0),
                )
            )
    moves.sort(key=lambda m: m.at)
    return tuple(moves), tuple(forces)


def _prose(r: TableReader, key: str, v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise r.fail(key, "a non-empty string", v)
    return " ".join(v.split())


def _read_paper(r: TableReader) -> PaperNotes:
    """The ``[paper]`` table: departures, explanations by claim key, searches."""
    p = r.table("paper")
    p.only({"departures", "explanations", "searches"})
    if not p.data:
        return PaperNotes()

    def claim_key(reader: TableReader, key: str, k: Any) -> str:
        # the keys themselves are checked against the claims by the report
        # (contopt.report.departures.check_claim_keys): the claims are a higher layer
        if not isinstance(k, str) or not k:
            raise reader.fail(key, "a claim key (a string)", k)
        return k

    raw = p.get("explanations")
    if raw is not None and not isinstance(raw, dict):
        raise p.fail("explanations", "a table of claim key = explanation", raw)
    ex = p.table("explanations")
    explanations = {claim_key(ex, k, k): _prose(ex, k, text) for k, text in (raw or {}).items()}

    raw = p.get("departures")
    if raw is not None and not isinstance(raw, list):
        raise p.fail("departures", "a list of strings or {text, claims} tables", raw)
    departures = []
    for i, d in enumerate(raw or []):
        key = f"departures[{i}]"
        if isinstance(d, str):
            departures.append(Departure(_prose(p, key, d)))
            continue
        if not isinstance(d, dict):
            raise p.fail(key, "a string or a {text, claims} table", d)
        dr = TableReader(r.where, d, p.field(key))
        dr.only({"text", "claims"})
        claims = dr.get("claims")
        if claims is None:
            claims = []
        if not isinstance(claims, list):
            raise dr.fail("claims", "a list of claim keys", claims)
        keys = tuple(claim_key(dr, f"claims[{j}]", k) for j, k in enumerate(claims))
        for j, k in enumerate(keys):
            if k not in explanations:
                raise dr.fail(
                    f"claims[{j}]",
                    "a claim with an entry in paper.explanations (why its row reads as it does)",
                    k,
                )
        departures.append(Departure(_prose(dr, "text", d.get("text")), keys))

    raw = p.get("searches")
    if raw is not None and not isinstance(raw, list):
        raise p.fail("searches", "a list of [[paper.searches]] tables", raw)
    searches = []
    for i, s in enumerate(raw or []):
        sr = TableReader(r.where, s, p.field(f"searches[{i}]"))
        sr.only({"what", "size", "unit"})
        size = sr.get("size")
        if size is not None and (isinstance(size, bool) or not isinstance(size, int) or size < 1):
            raise sr.fail("size", "an integer >= 1 (how many were tried)", size)
        # a count needs its unit; a search whose count was not recorded may name one
        unit = sr.choice("unit", SEARCH_UNITS, None if size is not None else "")
        searches.append(Search(_prose(sr, "what", s.get("what")), size, unit))
    return PaperNotes(tuple(departures), explanations, tuple(searches))


def _apply_overrides(sc: Scenario, options: dict[str, Any], where: str) -> Scenario:
    allowed = {
        "level": ("level", lambda v: _choice(v, LEVELS)),
        "limits_priority": ("limits_priority", lambda v: _choice(v, LIMITS_PRIORITIES)),
        "duration": ("duration", _positive),
        "control_period": ("control_period", _positive),
        "timestep": ("timestep", _positive),
        "damping": ("damping", _nonneg),
        "servo": ("servo_kind", lambda v: _choice(v, SERVO_KINDS)),
        "servo_gain": ("servo_gain", _positive),
        "max_joint_speed": ("max_joint_speed", _positive),
        "hard_stops": ("hard_stops", lambda v: v if isinstance(v, bool) else None),
        "seed": ("seed", lambda v: v if isinstance(v, int) and not isinstance(v, bool) else None),
        "robot": ("robot", lambda v: _robot_override(sc, v, where)),
    }
    changes: dict[str, Any] = {}
    for key, value in options.items():
        if key not in allowed:
            raise ScenarioError(f"{where}: override {key!r}: expected one of {sorted(allowed)}")
        attr, check = allowed[key]
        v = check(value)
        if v is None:
            raise ScenarioError(f"{where}: override {key}: unexpected value {value!r}")
        changes[attr] = v
    out = dataclasses.replace(sc, **changes, overrides={**sc.overrides, **options})
    _check_whole(out, f"{where} (with the overrides {options})")
    return out


def _robot_override(sc: Scenario, value: Any, where: str) -> str:
    """The robot of ``robot=...``, refused where the scenario is written for its own."""
    if not isinstance(value, str) or not value:
        raise ScenarioError(
            f"{where}: override robot: expected one of {robot_names()} or a model file path, "
            f"got {value!r}"
        )
    if value == sc.robot:
        return value
    if sc.robot_specific:
        raise ScenarioError(
            f"{where}: override robot={value!r} refused: the scenario is written for robot "
            f"{sc.robot!r} ({sc.robot_specific}); run a portable scenario on other robots"
        )
    if not sc.q0_rule:
        raise ScenarioError(
            f"{where}: override robot={value!r} refused: its q0 is written for robot "
            f'{sc.robot!r}\'s joints (a portable scenario says q0 = "neutral" or "random")'
        )
    if not is_builtin(value):
        p = Path(value)
        if p.suffix.lower() not in (".xml", ".urdf") or not _is_file(p):
            raise ScenarioError(
                f"{where}: override robot: expected one of {robot_names()} or an existing "
                f".xml / .urdf file, got {value!r}"
            )
    return value


def _choice(v: Any, options: tuple[str, ...]) -> str | None:
    return v if isinstance(v, str) and v in options else None


def _positive(v: Any) -> float | None:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) and v > 0
    return float(v) if ok else None


def _nonneg(v: Any) -> float | None:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) and v >= 0
    return float(v) if ok else None
