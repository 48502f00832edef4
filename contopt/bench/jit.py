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
stack = [contopt.Inequality(np.eye(3), np.zeros(3), -np.ones(3), np.ones(3), buffer=0.2),
         contopt.Task(np.eye(2, 3), np.ones(2), np.array([0.5, 1.0])),
         contopt.Task(np.eye(3), np.zeros(3))]
s.solve_velocity(stack)
s.solve_velocity(contopt.PreparedStack(stack))
t2 = time.perf_counter()
if "hqp-daqp" in contopt.available_solvers():
    contopt.make_solver("hqp-daqp", path="compiled").solve_velocity(stack)
t3 = time.perf_counter()
from contopt.robot.tasks._visual_kernel import features_jacobian
features_jacobian(np.array([[0.1, 0.0, 1.0], [0.0, 0.1, 1.0], [-0.1, 0.0, 1.0]]),
                  np.eye(3), np.zeros(3), np.zeros((6, 2)), 1.0, 1.0)
t4 = time.perf_counter()
print(f"{t1 - t0:.4f} {t2 - t1:.4f} {t3 - t2:.4f} {t4 - t3:.4f}")
"""


def compile_cost() -> dict[str, float] | None:
    """``{"import_s", "first_step_cold_s", "first_step_cached_s"}`` and the cold cost
    of each group of kernels, or None without Numba."""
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
            runs.append([float(x) for x in out.stdout.split()[-4:]])
    return {
        "import_s": runs[1][0],
        "first_step_cold_s": runs[0][1] + runs[0][2] + runs[0][3],
        "first_step_cached_s": runs[1][1] + runs[1][2] + runs[1][3],
        "continuous_cold_s": runs[0][1],
        "hqp_cold_s": runs[0][2],
        "visual_cold_s": runs[0][3],
    }


def compile_note() -> str:
    """The cost as a line of the benchmark's notes."""
    cost = compile_cost()
    if cost is None:
        return "compiled path: numba not installed (the continuous law runs on NumPy)"
    return (
        f"compiled path (Numba): the first use in a process compiles the kernels in "
        f"{cost['first_step_cold_s']:.1f} s with an empty cache (continuous law "
        f"{cost['continuous_cold_s']:.1f} s, hqp cascade {cost['hqp_cold_s']:.1f} s, "
        f"visual task {cost['visual_cold_s']:.1f} s), loads them in "
        f"{cost['first_step_cached_s']:.2f} s from the cache; import contopt "
        f"{cost['import_s']:.2f} s (Numba is imported on first use only)"
    )
