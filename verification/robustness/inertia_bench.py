"""Cost of the inertia check (issue 26, item 7, class 5):
``python -m contopt.verification.robustness.inertia_bench``."""

from __future__ import annotations

import timeit

import numpy as np

from contopt.interface import inertia_factor


def main() -> None:
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((7, 7)))
    A = Q @ np.diag(np.linspace(1.0, 10.0, 7)) @ Q.T
    n = 20000
    t = min(timeit.repeat(lambda: inertia_factor(A), number=n, repeat=5)) / n
    print(f"inertia_factor, 7 x 7: {t * 1e6:.2f} us per call")


if __name__ == "__main__":
    main()
