"""``config.json`` of a report: versions, seeds, scenario files, solver settings, command."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import os
import platform
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import contopt
from contopt.report.render import GLStatus
from contopt.report.runs import RunRecord, code_fingerprint
from contopt.report.write import status_of
from contopt.runtime.provenance import (
    BASE_PACKAGES,
    git_state,
    load_average,
    machine_info,
    versions,
)
from contopt.sim.control import solver_options
from contopt.solvers import backends

if TYPE_CHECKING:
    from contopt.report.build import Plan


def _versions() -> dict[str, str | None]:
    v: dict[str, str | None] = {
        "contopt": contopt.__version__,
        "code": code_fingerprint(),
        "python": platform.python_version(),
    }
    packages = [*BASE_PACKAGES, *(d for s in backends.specs() for d in s.distributions)]
    v.update(versions(list(dict.fromkeys(packages))))
    try:
        import qpsolvers

        v["qpsolvers backends"] = ", ".join(qpsolvers.available_solvers)
    except ImportError:
        v["qpsolvers backends"] = None
    return v


def _settings(obj: Any, depth: int = 0) -> Any:
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            "class": type(obj).__name__,
            **{k: _settings(v, depth + 1) for k, v in dataclasses.asdict(obj).items()},
        }
    if isinstance(obj, dict):
        return {str(k): _settings(v, depth + 1) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_settings(v, depth + 1) for v in obj][:20]
    if isinstance(obj, np.ndarray):
        return f"array{obj.shape}"
    if depth >= 2 or not hasattr(obj, "__dict__"):
        return type(obj).__name__
    d = {k: _settings(v, depth + 1) for k, v in vars(obj).items() if not k.startswith("_")}
    return {"class": type(obj).__name__, **d}


def solver_settings(name: str) -> Any:
    """The settings of a freshly built solver (public attributes, two levels deep)."""
    try:
        return _settings(contopt.make_solver(name))
    except Exception as exc:  # noqa: BLE001 - recorded
        return f"not available: {exc}"


def _options_json(options: dict[str, Any]) -> dict[str, Any]:
    """Solver options as JSON values (an InverseOptions as its fields)."""
    out: dict[str, Any] = {}
    for k, v in options.items():
        is_instance = dataclasses.is_dataclass(v) and not isinstance(v, type)
        out[k] = dataclasses.asdict(v) if is_instance else v  # type: ignore[arg-type]
    return out


def _git(out: Path | None) -> dict[str, Any] | None:
    state = git_state(exclude=out)
    if state is None:
        return None
    return {"commit": state["commit"], "modified_files": state["modified_files"]}


def make_config(
    plan: Plan,
    records: list[RunRecord],
    command: str,
    jobs: int,
    quick: bool,
    gl: GLStatus | None,
    verify_info: dict[str, Any],
    seconds: float,
    out: Path | None = None,
    load: str | None = None,
) -> dict[str, Any]:
    """Everything needed to reproduce the report (written to ``config.json``); ``out``:
    the report's folder (its own files do not make the tree count as modified)."""
    git = _git(out)
    revision = None  # else the same count as "git": the report's own files left out
    if git is not None:
        revision = git["commit"][:7] + ("+dirty" if git["modified_files"] else "")
    machine = machine_info([], revision)
    return {
        "command": command,
        "argv": sys.argv,
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "seconds_before_writing": round(seconds, 1),
        "quick": quick,
        "jobs": jobs,
        "load_average": load_average() if load is None else load,
        "machine": {**machine, "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE")},
        "versions": _versions(),
        "git": git,
        "scenarios": {
            p.name: {
                "source": p.source,
                "file": p.scenario.source,
                "seed": p.scenario.seed,
                "own_level": p.scenario.level,
                "levels": p.levels,
                "duration_scale": p.duration_scale,
                "duration_s": p.duration,
                "overrides": p.scenario.overrides,
                "solver_options": {
                    s: _options_json(solver_options(s, p.scenario)) for s in plan.solvers
                },
                "text": p.scenario.text,
            }
            for p in plan.scenarios
        },
        "solvers": {s: solver_settings(s) for s in plan.solvers},
        "missing_solvers": plan.missing,
        "runs": [
            {
                "scenario": r.spec.scenario,
                "level": r.spec.level,
                "solver": r.spec.solver,
                "key": r.spec.key(),
                "cached": r.cached,
                "seed": r.metrics.get("seed"),
                "status": status_of(r.metrics) or "ok",
                "folder": None if r.folder is None else r.folder.name,
            }
            for r in records
        ],
        "rendering": None if gl is None else {"backend": gl.backend, "tried": gl.tried},
        "verification": verify_info,
    }
