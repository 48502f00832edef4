"""Confidence intervals for the sweep's page: rates (Wilson), means, medians, paired
differences (bootstrap).

A rate ``k / n`` gets the Wilson score interval (:func:`wilson`): the proportions ``p``
that a two-sided score test at ``level`` does not reject. Unlike a bootstrap interval,
which has zero width at ``k = 0`` and ``k = n`` (every resample then gives the same
rate), it is never of zero width for ``n >= 1``: at ``0 / n`` it is
``[0, z^2 / (n + z^2)]`` (about ``3.84 / (n + 3.84)`` at 95 %, close to the rule of
three's ``3 / n``).

Means, medians and paired differences: percentile bootstrap (Efron), the statistic on
``n_boot`` resamples of the samples with replacement, the interval between the
``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of those. Paired differences
resample *samples*: each resample keeps the two laws' values of one draw together. The
generator is seeded, so a page is reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from statistics import NormalDist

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
        """``94 % (91-96 %), 188/200``; with as many decimals (up to 2) as keep the
        interval's bounds apart (``0.0 % (0.0-0.4 %), 0/1000``, not ``0 % (0-0 %)``)."""
        if self.n == 0:
            return "-"
        count = f", {self.k}/{self.n}" if self.k is not None else ""
        digits = 0
        while digits < 2 and _pct(self.low, digits) == _pct(self.high, digits):
            digits += 1
        lo, hi = _pct(self.low, digits), _pct(self.high, digits)
        return f"{_pct(self.value, digits)} % ({lo}-{hi} %){count}"


def _pct(x: float, digits: int) -> str:
    return f"{100 * x:.{digits}f}"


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


def wilson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials at ``level``
    (``(nan, nan)`` for ``n = 0``); its bounds are exactly 0 at ``k = 0`` and 1 at
    ``k = n``, and its width is > 0 for every ``n >= 1``."""
    if n <= 0:
        return float("nan"), float("nan")
    if not 0 <= k <= n:
        raise ValueError(f"k: expected 0 <= k <= n = {n}, got {k}")
    z = NormalDist().inv_cdf((1 + level) / 2)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def rate(flags: FloatArray, level: float = LEVEL) -> Estimate:
    """The fraction of true values of ``flags`` (n,) and its Wilson score interval."""
    f = np.asarray(flags, dtype=bool)
    n, k = int(f.size), int(f.sum())
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0, 0)
    low, high = wilson(k, n, level)
    return Estimate(k / n, low, high, n, k)


def mean(x: FloatArray, **kw: float) -> Estimate:
    return bootstrap(x, lambda a: a.mean(axis=1), **kw)  # type: ignore[arg-type]


def median(x: FloatArray, **kw: float) -> Estimate:
    return bootstrap(x, lambda a: np.median(a, axis=1), **kw)  # type: ignore[arg-type]
