"""Where a result comes from: the code's revision, the machine, the packages' versions.

Nothing here imports the packages it reports on (their versions come from their
installed metadata); the callers pass the list, made of :data:`BASE_PACKAGES` and the
distributions the QP backends declare.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contopt.runtime import proxsuite_build
from contopt.runtime.threads import blas_description

#: Packages beside the QP backends whose versions a report or a benchmark records.
BASE_PACKAGES = (
    "numpy",
    "scipy",
    "mujoco",
    "pin",
    "qpsolvers",
    "matplotlib",
    "hypothesis",
    "threadpoolctl",
)

_ROOT = Path(__file__).resolve().parent.parent.parent  # the repository of an editable install


def versions(packages: Sequence[str]) -> dict[str, str | None]:
    """``{package: installed version or None}``, from the packages' metadata."""
    out: dict[str, str | None] = {}
    for p in packages:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = None
    return out


def git_state(exclude: Path | None = None, root: Path = _ROOT) -> dict[str, Any] | None:
    """``{"commit", "short", "modified_files"}`` of the checkout the code runs from, or
    None when it does not run from a git checkout.

    ``exclude``: a folder whose modified files do not count (the output folder of the
    command asking, when it lies inside the checkout: a report rewriting its committed
    example is not a modified tree). ``root``: the checkout (default: this code's).
    """
    spec = []
    if exclude is not None:
        try:
            spec = ["--", ".", f":(exclude){Path(exclude).resolve().relative_to(root)}"]
        except ValueError:  # outside the checkout
            spec = []
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", *spec],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    commit = head.stdout.strip()
    return {"commit": commit, "short": commit[:7], "modified_files": len(dirty.stdout.splitlines())}


def git_revision() -> str:
    """Short revision, ``+dirty`` when tracked files are modified (``unknown`` outside git)."""
    state = git_state()
    if state is None:
        return "unknown"
    return state["short"] + ("+dirty" if state["modified_files"] else "")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), or ``unknown``."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, or ``unknown``."""
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def machine_info(packages: Sequence[str], revision: str | None = None) -> dict[str, str]:
    """Platform, Python, package versions, BLAS, the proxsuite build and the environment
    that changes timings (or, for ProxQP, the last bits). ``revision``: the git revision
    to record (default :func:`git_revision`, which counts every modified file)."""
    found = ", ".join(f"{p} {v}" for p, v in versions(packages).items() if v is not None)
    env = ", ".join(
        f"{k}={os.environ.get(k, '(unset)')}"
        for k in (
            "OPENBLAS_CORETYPE",
            "OPENBLAS_NUM_THREADS",
            "OMP_NUM_THREADS",
            proxsuite_build.ENV,
        )
    )
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu model": cpu_model(),
        "cpus": str(os.cpu_count()),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "BLAS": blas_description(),
        "environment": env,
        "packages": found,
        "proxsuite build in the writing process": proxsuite_build.loaded_build(),
        "load average (1, 5, 15 min) when written": load_average(),
        "git revision": git_revision() if revision is None else revision,
    }
