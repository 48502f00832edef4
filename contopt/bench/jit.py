"""The one-time cost of the compiled path: compiling its kernels, loading them cached.

Measured in fresh interpreters (the cost a user pays on the first control step of a
process): once with an empty Numba cache (compilation), once again with the cache that
run wrote (loading). ``import contopt`` itself does not import Numba.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
import contopt
t1 = time.perf_counter()
s = contopt.make_solver("continuous", path="compiled")
s.solve_velocity([contopt.Task(np.eye(2, 3), np.ones(2), np.array([0.5, 1.0])),
                  contopt.Task(np.eye(3), np.zeros(3))])
t2 = time.perf_counter()
print(f"{t1 - t0:.4f} {t2 - t1:.4f}")
"""


def compile_cost() -> dict[str, float] | None:
    """``{"import_s", "first_step_cold_s", "first_step_cached_s"}``, or None without
    Numba."""
    from contopt.solvers import compiled

    if not compiled.available():
        return None
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        runs = []
        for _ in range(2):
            out = subprocess.run(
                [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
            )
            runs.append([float(x) for x in out.stdout.split()[-2:]])
    return {
        "import_s": runs[1][0],
        "first_step_cold_s": runs[0][1],
        "first_step_cached_s": runs[1][1],
    }


def compile_note() -> str:
    """The cost as a line of the benchmark's notes."""
    cost = compile_cost()
    if cost is None:
        return "compiled path: numba not installed (the continuous law runs on NumPy)"
    return (
        f"compiled path (Numba): the first step of a process compiles the kernels in "
        f"{cost['first_step_cold_s']:.1f} s with an empty cache, loads them in "
        f"{cost['first_step_cached_s']:.2f} s from the cache; import contopt "
        f"{cost['import_s']:.2f} s (Numba is imported on first use only)"
    )
