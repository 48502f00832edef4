"""Hypothesis profiles: ``ci`` (deterministic, the default) and ``thorough``.

Select with ``CONTOPT_PROFILE=thorough`` (or ``HYPOTHESIS_PROFILE``).
"""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import HealthCheck, settings  # noqa: E402

from contopt.verification.suite import PROFILES  # noqa: E402

for _name, _kw in PROFILES.items():
    settings.register_profile(
        _name,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        **_kw,
    )
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", os.environ.get("CONTOPT_PROFILE", "ci")))
