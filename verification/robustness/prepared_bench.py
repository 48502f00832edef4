"""Cost of the prepared stack's checks per solve (issue 26, item 7, class 6):
``python -m contopt.verification.robustness.prepared_bench``. Times ``check_numbers``
alone, and one ``update`` of a task's J and ref, on a 3-level stack of 7 joints."""

from __future__ import annotations

import timeit
from typing import Any

import numpy as np

import contopt
from contopt import Inequality, PreparedStack, Task


def main() -> None:
    rng = np.random.default_rng(0)
    n = 7
    stack: list[Any] = [
        Inequality(np.eye(n), rng.uniform(-0.5, 0.5, n), -1.0, 1.0),
        Task(rng.standard_normal((6, n)), rng.standard_normal(6), np.full(6, 0.5)),
        Task(np.eye(n), np.zeros(n)),
    ]
    p = PreparedStack(stack)
    J, r = rng.standard_normal((6, n)), rng.standard_normal(6)
    k = 20000

    def best(f: object) -> float:
        return min(timeit.repeat(f, number=k, repeat=5)) / k * 1e6  # type: ignore[arg-type]

    print(f"check_numbers: {best(p.check_numbers):.2f} us")
    print(f"update(1, J=, ref=): {best(lambda: p.update(1, J=J, ref=r)):.2f} us")
    for law in ("continuous", "pinv"):
        s = contopt.make_solver(law)
        print(f"{law} solve_velocity(prepared): {best(lambda s=s: s.solve_velocity(p)):.2f} us")


if __name__ == "__main__":
    main()
