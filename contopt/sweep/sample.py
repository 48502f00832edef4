"""A drawn sample as a scenario: the base scenario's TOML with the draws applied, time-
scaled, written back as TOML text and read again by the scenario reader.

Going through the text (rather than ``dataclasses.replace`` on the loaded scenario) runs
every check of :func:`~contopt.sim.scenario.parse_scenario` on every drawn value, and
gives each sample a scenario file that ``contopt run`` runs alone: a failing sample's
file is written to ``DIR/samples/<sample_id>.toml``. The time scale is written into the
file (duration and event times multiplied by the scale, every gain (``rate``
parameter) divided by it, forces by its square, as :meth:`Scenario.time_scaled` does),
so that the file is the run, with nothing to add on the command line.

``sample_id`` is a hash of the file's TOML body (not its comment header): two samples
with the same scenario are the same sample, whatever sweep drew them.
"""

from __future__ import annotations

import copy
import hashlib
import math
import sys
from dataclasses import dataclass
from typing import Any

from contopt.exceptions import ScenarioError
from contopt.robot.catalog import is_builtin
from contopt.robot.tasks.kinds import REQUIRED, task_kinds
from contopt.sim.scenario import Scenario, parse_scenario
from contopt.sweep import toml
from contopt.sweep.spec import SweepError, SweepSpec, check_choice

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class Sample:
    """One draw of a sweep: its index, grid cell, the values drawn and its scenario text."""

    index: int  # draw index within the cell (the random stream)
    cell: int  # grid cell
    values: dict[str, Any]
    text: str  # the scenario file, header included
    sample_id: str
    level: str  # the scenario's control level (drawn or the base's)

    @property
    def number(self) -> str:
        return f"{self.cell}:{self.index}"


def make_samples(spec: SweepSpec) -> list[Sample]:
    """Every sample of ``spec``, in order (cell by cell), each checked by the scenario
    reader (a drawn value it refuses raises :class:`SweepError` naming the draw)."""
    base = tomllib.loads(spec.base.text)
    out = []
    for c, cell in enumerate(spec.cells()):
        for i in range(spec.samples):
            values = spec.draw(i, cell)
            out.append(build_sample(spec, base, c, i, values))
    return out


def build_sample(
    spec: SweepSpec, base: dict[str, Any], cell: int, index: int, values: dict[str, Any]
) -> Sample:
    """The sample of ``values`` on the base scenario's TOML table ``base``.

    Raises
    ------
    SweepError
        A drawn value that cannot be applied or that the scenario reader refuses: the
        message names the sweep file, the draw's field, the sample and the value, and the
        scenario reader's own message.
    """
    text, body = _text(spec, base, cell, index, values)
    where = f"{spec.source} sample {cell}:{index}"
    try:
        sc = parse(text, where)
    except ScenarioError as exc:
        raise _refused(spec, base, cell, index, values, exc, where) from exc
    sample_id = hashlib.sha256(body.encode()).hexdigest()[:16]
    return Sample(
        index, cell, values, text.replace("{sample_id}", sample_id, 1), sample_id, sc.level
    )


def _text(
    spec: SweepSpec, base: dict[str, Any], cell: int, index: int, values: dict[str, Any]
) -> tuple[str, str]:
    """(the sample's file, its body): the draws applied to ``base``, time-scaled."""
    fields = {d.name: d.field for d in spec.draws}
    data = copy.deepcopy(base)
    for name, v in values.items():
        try:
            apply(data, spec.base, name, v)
        except (ValueError, KeyError, TypeError) as exc:
            raise SweepError(
                f"{spec.source}: {fields.get(name, name)}: sample {cell}:{index} drew {v!r}: {exc}"
            ) from exc
    bake_time_scale(data, spec.duration_scale, spec.duration)
    data["name"] = spec.base.name  # the claims and the metrics name the base scenario
    if not is_builtin(spec.base.robot):
        data["robot"] = str(spec.base.robot)  # the resolved path, from anywhere
    body = toml.dumps(data)
    drawn = ", ".join(f"{k} = {toml.value(v)}" for k, v in values.items()) or "nothing"
    header = (
        f"sample {cell}:{index} ({{sample_id}}) of sweep {spec.name!r} ({spec.source})\n"
        f"base scenario {spec.base.name!r} time-scaled by {spec.duration_scale:g}\n"
        f"drawn: {drawn}"
    )
    return toml.dumps(data, header=header), body


def _refused(
    spec: SweepSpec,
    base: dict[str, Any],
    cell: int,
    index: int,
    values: dict[str, Any],
    exc: ScenarioError,
    where: str,
) -> SweepError:
    """The error of a sample the scenario reader refuses, naming the draw that makes it
    so (each drawn value is tried alone on the base scenario to find it)."""
    reason = str(exc).removeprefix(f"{where}: ")
    fields = {d.name: d.field for d in spec.draws}
    for name, v in values.items():
        try:
            parse(_text(spec, base, cell, index, {name: v})[0], where)
        except ScenarioError:
            return SweepError(
                f"{spec.source}: {fields.get(name, name)}: sample {cell}:{index} drew "
                f"{toml.value(v)}, which the scenario refuses ({reason})"
            )
    drawn = ", ".join(f"{k} = {toml.value(v)}" for k, v in values.items())
    return SweepError(
        f"{spec.source}: draw: sample {cell}:{index} ({drawn}): the scenario refuses these "
        f"values together ({reason})"
    )


def parse(text: str, source: str) -> Scenario:
    """A sample's scenario from its text."""
    return parse_scenario(text, source=source)


def _entries(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Every stack entry's table (the tasks of a shared level too), in order."""
    out = []
    for lv in data.get("stack", []):
        out += list(lv["tasks"]) if "tasks" in lv else [lv]
    return out


def _entry(data: dict[str, Any], task: str) -> dict[str, Any]:
    for e in _entries(data):
        if e.get("name", e.get("kind")) == task:
            return e
    raise KeyError(f"no stack entry named {task!r}")


def apply(data: dict[str, Any], base: Scenario, name: str, v: Any) -> None:
    """Write the drawn value ``v`` of parameter ``name`` into the scenario table ``data``."""
    if name in ("level", "limits_priority"):
        bad = check_choice(name, v)
        if bad:
            raise ValueError(f"expected {bad}")
        data[name] = v
    elif name in ("robot", "seed"):
        data[name] = v
    elif name == "damping":
        if v < 0:
            raise ValueError("expected a damping >= 0")
        data.setdefault("solver", {})["damping"] = float(v)
    elif name == "q0":
        to_unit = math.pi / 180.0 if data.get("angle_unit", "rad") == "rad" else 1.0
        data["q0"] = [float(q) + float(d) * to_unit for q, d in zip(data["q0"], v, strict=True)]
    elif name == "target":
        main = base.main_task
        assert main is not None
        e = _entry(data, main.name)
        if "points" in e:
            e["points"] = [[p + d for p, d in zip(pt, v, strict=True)] for pt in e["points"]]
        else:
            key = "target" if "target" in e else "offset"
            e[key] = [p + d for p, d in zip(e.get(key, [0.0, 0.0, 0.0]), v, strict=True)]
    elif name.startswith("force."):
        for ev in data.get("events", []):
            if ev.get("kind") != "force":
                continue
            if name == "force.magnitude":
                norm = math.sqrt(sum(x * x for x in ev["force"]))
                if norm == 0:
                    raise ValueError("the push's force is zero: no direction to scale")
                ev["force"] = [x * float(v) / norm for x in ev["force"]]
            elif name == "force.start":
                length = ev["stop"] - ev["start"]
                ev["start"], ev["stop"] = float(v), float(v) + length
            else:
                if v <= 0:
                    raise ValueError("expected a length > 0")
                ev["stop"] = ev["start"] + float(v)
    else:
        param, _, task = name.partition(".")
        _entry(data, task)[param] = float(v)


def bake_time_scale(data: dict[str, Any], s: float, duration: float | None) -> None:
    """Time-scale the scenario table ``data`` by ``s`` in place (what
    :meth:`Scenario.time_scaled` does to a loaded scenario), then set ``duration``."""
    if s != 1.0:
        kinds = task_kinds()
        data["duration"] = float(data["duration"]) * s
        for e in _entries(data):
            for p in kinds[e["kind"]].params:
                if not p.rate:
                    continue
                value = e.get(p.name, p.default)
                if value is REQUIRED or value is None:
                    continue
                e[p.name] = float(value) / s
        for ev in data.get("events", []):
            if ev.get("kind") == "move_target":
                ev["at"] = float(ev["at"]) * s
            elif ev.get("kind") == "force":
                ev["start"], ev["stop"] = float(ev["start"]) * s, float(ev["stop"]) * s
                for key in ("force", "torque"):
                    if key in ev:
                        ev[key] = [float(x) / (s * s) for x in ev[key]]
    if duration is not None:
        data["duration"] = float(duration)
