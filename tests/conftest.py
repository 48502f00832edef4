"""Hypothesis profiles: ``ci`` (deterministic, the default), ``quick`` and ``thorough``.

Select with ``CONTOPT_PROFILE=thorough`` or ``HYPOTHESIS_PROFILE=thorough`` (when both
are set, ``CONTOPT_PROFILE`` wins). The property suite decides the name in
:func:`contopt.verification.suite.active_profile`, and its cases run with those
settings (``tests/test_properties.py``); the profile is also loaded here as hypothesis'
default, so a ``@given`` test would run under it too.
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

from contopt.verification.suite import PROFILES, active_profile  # noqa: E402

for _name, _kw in PROFILES.items():
    settings.register_profile(
        _name,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        **_kw,
    )
settings.load_profile(active_profile())

# the compiled path's kernels: compiled into Numba's cache once, here, so that the
# tests that watch a child process with a short stall timeout load them (0.3 s)
# instead of compiling them (15 s) inside that timeout
from contopt.solvers import compiled as _compiled  # noqa: E402

if _compiled.available():
    _compiled.warm_up()
