"""Bootstrap confidence intervals for the sweep's page: rates, quantiles, paired differences.

Percentile bootstrap (Efron): the statistic on ``n_boot`` resamples of the samples with
replacement, the interval between the ``(1 - level) / 2`` and ``(1 + level) / 2``
quantiles of those. Paired differences resample *samples*: each resample keeps the two
laws' values of one draw together. The generator is seeded, so a page is reproducible.

A rate of 0 or 1 has a bootstrap interval of zero width (every resample gives the same
rate): the page shows the count beside it (``0/200``) and says so; the rule of three
(a rate below ``3 / n`` at 95 %) is the usual bound then.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from contopt._validate import FloatArray

N_BOOT = 2000
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A statistic and its bootstrap interval on ``n`` values (``k``: the count, for rates)."""

    value: float
    low: float
    high: float
    n: int
    k: int | None = None

    def percent(self) -> str:
        """``94 % (91-96 %), 188/200``."""
        if self.n == 0:
            return "-"
        count = f", {self.k}/{self.n}" if self.k is not None else ""
        return f"{100 * self.value:.0f} % ({100 * self.low:.0f}-{100 * self.high:.0f} %){count}"


def bootstrap(
    x: FloatArray,
    stat: Callable[[FloatArray], FloatArray],
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
) -> Estimate:
    """``stat`` of ``x`` (n,) and its percentile interval; ``stat`` maps (B, n) to (B,)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    boots = stat(x[idx])
    value = float(stat(x[None, :])[0])
    lo, hi = np.quantile(boots, [(1 - level) / 2, (1 + level) / 2])
    return Estimate(value, float(lo), float(hi), n)


def rate(flags: FloatArray, **kw: float) -> Estimate:
    """The fraction of true values of ``flags`` (n,) and its interval."""
    f = np.asarray(flags, dtype=float)
    e = bootstrap(f, lambda a: a.mean(axis=1), **kw)  # type: ignore[arg-type]
    return Estimate(e.value, e.low, e.high, e.n, int(f.sum()))


def mean(x: FloatArray, **kw: float) -> Estimate:
    return bootstrap(x, lambda a: a.mean(axis=1), **kw)  # type: ignore[arg-type]


def median(x: FloatArray, **kw: float) -> Estimate:
    return bootstrap(x, lambda a: np.median(a, axis=1), **kw)  # type: ignore[arg-type]
