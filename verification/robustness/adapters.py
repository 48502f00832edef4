"""The malformed-input probes of the pink and mink adapters (:mod:`contopt.interop`).

Each probe is a well-formed call of ``contopt.interop.<peer>.solve_ik`` on the PA-10 (a
frame task towards the pose of another configuration and a posture task, the peer's
flat list) with one thing spoilt the way a porting user meets it: a list mixing tasks
and levels, a task's ``cost`` / ``gain`` / ``lm_damping`` out of range, a limit whose
``compute_qp_inequalities`` returns a malformed pair, the peer's ``barriers`` /
``constraints``, a backend's bare name with levels or an unknown one. A control per
peer is the call left well-formed. The peers are imported when a probe is built, and a
peer that is not installed has no probe.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np

Rng = np.random.Generator
Thunk = Callable[[], Any]
#: (kw of the call, the peer's module) -> None, spoiling kw in place.
Spoil = Callable[[dict[str, Any], Any], None]
#: (entry, argument, defect, build(rng) -> thunk, control)
Row = tuple[str, str, str, Callable[[Rng], Thunk], bool]


@lru_cache(maxsize=1)
def _pa10() -> Any:
    from contopt.robot import RobotModel

    return RobotModel.pa10()


def _call(peer: str, r: Rng) -> tuple[dict[str, Any], Any]:
    """The well-formed call's keyword arguments, and the peer's module."""
    module = importlib.import_module(peer)
    robot = _pa10()
    q = robot.random_configuration(r, 0.05)
    R, t = robot.frame_placement(robot.random_configuration(r, 0.05), "ee")
    if peer == "pink":
        import pinocchio as pin

        conf = module.Configuration(robot.pin_model, robot.pin_model.createData(), q)
        frame = module.tasks.FrameTask("ee", position_cost=1.0, orientation_cost=0.5)
        frame.set_target(pin.SE3(R, t))
        posture = module.tasks.PostureTask(cost=0.1)
    else:
        conf = module.Configuration(robot.mj_model, q)
        frame = module.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.5)
        frame.set_target(module.SE3.from_rotation_and_translation(module.SO3.from_matrix(R), t))
        posture = module.PostureTask(robot.mj_model, cost=0.1)
    posture.set_target(robot.neutral())
    return {"configuration": conf, "tasks": [frame, posture], "dt": 0.01}, module


class _Rows:
    """A limit whose ``compute_qp_inequalities`` returns what it is given."""

    def __init__(self, res: Any) -> None:
        self.res = res

    def compute_qp_inequalities(self, configuration: Any, dt: float) -> Any:
        return self.res


def _attr(index: int, name: str, value: Any) -> Spoil:
    def spoil(kw: dict[str, Any], module: Any) -> None:
        setattr(kw["tasks"][index], name, value)

    return spoil


def _limit(res: Callable[[int], Any]) -> Spoil:
    def spoil(kw: dict[str, Any], module: Any) -> None:
        kw["limits"] = [_Rows(res(int(kw["configuration"].model.nv)))]

    return spoil


def _set(**values: Any) -> Spoil:
    def spoil(kw: dict[str, Any], module: Any) -> None:
        kw.update(values)

    return spoil


def _levels_and(solver: str) -> Spoil:
    def spoil(kw: dict[str, Any], module: Any) -> None:
        kw["tasks"] = [[t] for t in kw["tasks"]]
        kw["solver"] = solver

    return spoil


def _mixed(kw: dict[str, Any], module: Any) -> None:
    kw["tasks"] = [kw["tasks"][0], [kw["tasks"][1]]]


def _same_task(argument: str) -> Spoil:
    def spoil(kw: dict[str, Any], module: Any) -> None:
        kw[argument] = [kw["tasks"][0]]

    return spoil


def _defects(peer: str) -> list[tuple[str, str, Spoil]]:
    out: list[tuple[str, str, Spoil]] = [
        ("tasks", "a task beside a level (mixed)", _mixed),
        ("tasks", "an empty list", _set(tasks=[])),
        ("tasks[1].cost", "the string '2'", _attr(1, "cost", "2")),
        ("tasks[1].cost", "negative", _attr(1, "cost", -1.0)),
        ("tasks[1].cost", "True", _attr(1, "cost", True)),
        ("tasks[1].gain", "1.5 (outside [0, 1])", _attr(1, "gain", 1.5)),
        ("tasks[1].lm_damping", "-1", _attr(1, "lm_damping", -1.0)),
        ("tasks[1].lm_damping", "NaN", _attr(1, "lm_damping", float("nan"))),
        ("limits[0]", "a 3-tuple", _limit(lambda n: (np.eye(n), np.ones(n), 1.0))),
        ("limits[0]", "(None, h)", _limit(lambda n: (None, np.ones(n)))),
        ("limits[0]", "NaN in G", _limit(lambda n: (np.full((n, n), np.nan), np.ones(n)))),
        ("limits[0]", "h of the wrong size", _limit(lambda n: (np.eye(n), np.ones(n + 1)))),
        ("limits[0]", "a float", _limit(lambda n: 3.0)),
        ("constraints", "a task (not supported)", _same_task("constraints")),
        ("solver", "a backend's bare name with levels", _levels_and("daqp")),
        ("solver", "an unknown backend 'cvxopt'", _set(solver="cvxopt")),
    ]
    if peer == "pink":
        out.append(("barriers", "a task (not supported)", _same_task("barriers")))
    return out


def _thunk(peer: str, spoil: Spoil | None) -> Callable[[Rng], Thunk]:
    def build(r: Rng) -> Thunk:
        kw, _module = _call(peer, r)
        if spoil is not None:
            spoil(kw, _module)
        adapter = importlib.import_module(f"contopt.interop.{peer}")
        conf, tasks, dt = kw.pop("configuration"), kw.pop("tasks"), kw.pop("dt")
        return lambda: adapter.solve_ik(conf, tasks, dt, **kw)  # the peer's positions

    return build


def adapter_rows() -> list[Row]:
    """The probes of every installed peer, in a fixed order (none for a missing one)."""
    out: list[Row] = []
    for peer in ("pink", "mink"):
        if importlib.util.find_spec(peer) is None:
            continue
        entry = f"interop.{peer}.solve_ik"
        out.append((entry, "-", "well-formed (control)", _thunk(peer, None), True))
        for argument, defect, spoil in _defects(peer):
            out.append((entry, argument, defect, _thunk(peer, spoil), False))
    return out
