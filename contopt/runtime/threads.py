"""BLAS thread pools: limit them while timing or simulating, and say what is in use.

At the sizes of a control step (n <= 56) threads never pay, and on cores shared with
other work a multi-threaded OpenBLAS call can take milliseconds instead of microseconds
(PITFALLS.md, multi-threaded OpenBLAS under load): the simulation and the
benchmarks run one-thread BLAS, like a control loop pinned to one core.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

_OPENBLAS_SET = (
    "openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
)


def _openblas_libraries() -> list[tuple[str, Any, Any]]:
    """``(path, set, get)`` of every OpenBLAS loaded in this process (Linux only)."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted(
                {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ".so" in ln}
            )
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _OPENBLAS_SET:
            setter = getattr(lib, name, None)
            getter = getattr(lib, name.replace("_set_", "_get_"), None)
            if setter is not None and getter is not None:
                out.append((path, setter, getter))
                break
    return out


@contextlib.contextmanager
def blas_threads(n: int | None) -> Iterator[str]:
    """Limit the BLAS thread pools to ``n`` threads inside the block (``None``: leave them).

    At the sizes benchmarked here (n <= 56) threads do not pay, and with the cores
    shared with other work a multi-threaded OpenBLAS call can take milliseconds instead
    of microseconds (PITFALLS.md): the
    benchmarks time one-thread BLAS, like a control loop pinned to one core. Uses
    threadpoolctl when installed, else OpenBLAS's own ``*_set_num_threads`` through
    ctypes. Yields a description of what was done, for the report.
    """
    if n is None:
        yield "left as found"
        return
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-not-found]
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(limits=n, user_api="blas"):
            yield f"limited to {n} (threadpoolctl)"
        return
    libs = _openblas_libraries()
    before = [int(get()) for _, _, get in libs]
    for _, setter, _ in libs:
        setter(ctypes.c_int(n))
    try:
        names = ", ".join(Path(p).name for p, _, _ in libs) or "no OpenBLAS found"
        was = "/".join(str(b) for b in before) or "?"
        yield f"limited to {n} (was {was}; openblas_set_num_threads on {names})"
    finally:
        for (_, setter, _), b in zip(libs, before, strict=True):
            setter(ctypes.c_int(b))


def blas_description() -> str:
    """BLAS in use: threadpoolctl's view if installed, else numpy's build configuration."""
    try:
        from threadpoolctl import threadpool_info  # type: ignore[import-not-found]

        libs = [
            f"{d.get('internal_api')} {d.get('version')} ({d.get('architecture')}, "
            f"{d.get('num_threads')} threads)"
            for d in threadpool_info()
            if d.get("user_api") == "blas"
        ]
        if libs:
            return "; ".join(libs) + " [threadpoolctl]"
    except ImportError:
        pass
    try:
        cfg = np.show_config(mode="dicts")  # type: ignore[call-arg]
        blas = cfg["Build Dependencies"]["blas"]
        extra = blas.get("openblas configuration", "")
        return f"{blas.get('name')} {blas.get('version')} {extra}".strip() + " [numpy.show_config]"
    except Exception as exc:  # noqa: BLE001  (numpy's config layout varies by version)
        return f"unknown ({type(exc).__name__})"
