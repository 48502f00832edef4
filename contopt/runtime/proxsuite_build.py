"""Which of proxsuite's compiled builds ProxQP runs on: ``portable`` for bit-reproducible runs.

The proxsuite wheel ships three builds of the same solver and its package picks the
widest one the CPU runs when it is first imported: ``proxsuite_pywrap_avx512``,
``proxsuite_pywrap_avx2``, else the portable ``proxsuite_pywrap`` (SSE2). The AVX builds'
answers depend on where the heap put ProxQP's workspace: Eigen's vectorised reductions
split a vector into an unaligned head and aligned packets, so the order of the sums, and
the last bits of the answer, follow the address. Measured on this project's machine
(proxsuite 0.8.0, PITFALLS.md, "Reproducibility"): eight fresh ``dense.QP`` objects on one
QP in one process gave two different objectives under AVX-512 (alternating as the heap
reused blocks) and two under AVX2, and the portable build gave one; three processes of
exp2 with the limits at the bottom at torque level gave three different runs under
AVX-512 (the simulation amplifies the last bits where the laws diverge) and the same
bits every time on the portable build, at the same step time.

``CONTOPT_PROXSUITE_BUILD`` chooses, and is read when contopt is imported:

- ``portable``: load the portable build; the commands that simulate (``contopt run``,
  ``report``, ``sweep``) set it unless it is set already, so their ProxQP runs are the
  same from one process, and one machine's load, to the next;
- ``native`` (or unset): proxsuite's own choice.

The choice can only be made before proxsuite is first imported in the process (``import
qpsolvers`` imports it): after that the build in use stays, and :func:`loaded_build`
says which one it is, for the report's provenance.
"""

from __future__ import annotations

import os
import sys
import types

ENV = "CONTOPT_PROXSUITE_BUILD"
CHOICES = ("portable", "native")


def _no() -> bool:
    return False


def requested_build() -> str | None:
    """The build ``CONTOPT_PROXSUITE_BUILD`` asks for, or None when it is unset.

    Raises
    ------
    ValueError
        A value other than ``portable`` or ``native``, naming the variable.
    """
    value = os.environ.get(ENV, "").strip().lower()
    if not value:
        return None
    if value not in CHOICES:
        raise ValueError(
            f"{ENV}={os.environ[ENV]!r}: expected one of {', '.join(CHOICES)} "
            "(portable: proxsuite's SSE2 build, bit-reproducible; native: its own choice)"
        )
    return value


def select_build() -> bool:
    """Apply ``CONTOPT_PROXSUITE_BUILD`` if proxsuite is not imported yet; True if applied.

    ``portable`` answers proxsuite's instruction-set probe with "no AVX", so the package
    loads ``proxsuite_pywrap`` when it is imported; the probe is the only thing the
    package reads from ``proxsuite.instructionset``.
    """
    if requested_build() != "portable" or "proxsuite" in sys.modules:
        return False
    probe = types.ModuleType("proxsuite.instructionset")
    probe.__doc__ = f"contopt's answer to proxsuite's CPU probe ({ENV}=portable)"
    for name in ("has_AVX512F", "has_AVX2"):
        setattr(probe, name, _no)
    sys.modules.setdefault("proxsuite.instructionset", probe)
    return True


def loaded_build() -> str:
    """The proxsuite build of this process: ``portable``, ``native (avx512)``, ``native
    (avx2)``, ``not loaded`` or ``not installed`` (found without importing it)."""
    pkg = sys.modules.get("proxsuite")
    if pkg is None:
        from importlib.util import find_spec

        return "not loaded" if find_spec("proxsuite") is not None else "not installed"
    sub = getattr(pkg, "_submodule", None)
    name = getattr(sub, "__name__", "").rsplit(".", 1)[-1]
    if name == "proxsuite_pywrap":
        return "portable"
    if name.startswith("proxsuite_pywrap_"):
        return f"native ({name.removeprefix('proxsuite_pywrap_')})"
    return "unknown"
