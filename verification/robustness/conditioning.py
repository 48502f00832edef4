"""Campaign 8 of the robustness suite: every law at any scale and on near-singular stacks.

**Scales.** A level's rows and target multiplied by one factor ``c`` leave the answer of
every law unchanged (the operators are homogeneous; contopt scales each level into range
before factorising and undoes it). Three stacks (a full-rank task over a posture,
the same with duplicate rows, and joint limits with two joints in their bands, whose
activations are fractional, over a task and a posture; every level scaled) at ``c`` from
1e-300 to 1e299 (entries below 1e300, the largest magnitude contopt accepts,
:data:`~contopt._validate.MAX_MAGNITUDE`), and at 1e305, which must be refused with a
named error. For the weighted QPs the posture is scaled too: their levels are weighted
by their scale (the weighted sum is their definition), so only a whole stack's answer is
invariant. Outcomes:
``equal`` (to ``max(1e-12, 10 tol)`` of the law, ``tol`` the backend's declared one),
``refused`` (a contopt error where the entries exceed the accepted range: expected),
``error`` (a contopt error where they do not), ``differs``. The weighted QPs' damping
is absolute (its definition, as pink's), so below ``c = 1`` their answer is the damped
one: counted as ``damped``, not as a failure.

**Near-singular stacks.** A consistent 4 x 7 task of smallest singular value
``sigma`` from 1e-4 to 1e-10 over a posture (:func:`free_near_singular`), and, for the
``hqp-*`` laws, the same under a top inequality that is active at the task's level or
at the posture's (:func:`constrained_near_singular`); the reference is the exact
lexicographic optimum (rank decisions at ``rcond * ||J||_F`` included). Outcomes:
``accurate`` (within ``1e3 eps / sigma`` plus ten times the accuracy the answer states,
``Solution.info["accuracy"]``), ``listed`` (wider, but the level is named in
``info["inaccurate_levels"]``), ``error`` (a named contopt error), ``wrong`` (silent).
The projection laws run with their re-check on (``check=True``: each level's
optimality condition within ``eps * kappa``).
The weighted QPs are not lexicographic: their answers are recorded, not judged.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np

import contopt
from contopt import Inequality, Task
from contopt._validate import MAX_MAGNITUDE

SCALES = (1e-300, 1e-200, 1e-100, 1e-20, 1.0e20, 1e45, 1e100, 1e200, 1e299, 1e305)
SIGMAS = (1e-4, 1e-6, 1e-8, 1e-9, 1e-10)
EPS = float(np.finfo(float).eps)


def _scale_stacks(seed: int, whole: bool) -> dict[str, Any]:
    """``name -> c -> stack``: the three stacks of the scale campaign; ``whole``: the
    posture is scaled too (the weighted QPs: a level's scale is its weight there)."""
    rng = np.random.default_rng([seed, 8])
    J, R = rng.normal(size=(3, 7)), rng.normal(size=3)
    p = 0.1 * rng.normal(size=7)

    def post(c: float) -> Task:
        return Task(c * np.eye(7), c * p) if whole else Task(np.eye(7), p)

    q = np.r_[0.95, -0.93, rng.uniform(-0.5, 0.5, 5)]  # two joints in their bands
    dup = np.vstack([J[:2], J[:1]]), np.r_[R[:2], R[:1]]

    def limits(c: float) -> list[Any]:
        lo, hi = -1.1 * np.ones(7), 1.1 * np.ones(7)
        return [
            Inequality(c * np.eye(7), c * q, c * lo, c * hi, buffer=c * 0.3, gain=10.0),
            Task(c * J, c * R),
            Task(c * np.eye(7), c * 0.1 * q),
        ]

    return {
        "full rank": lambda c: [Task(c * J, c * R), post(c)],
        "duplicate rows": lambda c: [Task(c * dup[0], c * dup[1]), post(c)],
        "fractional activations": limits,
    }


class _NearSingular(NamedTuple):
    """A consistent 4 x 7 task ``J x = r`` of smallest singular value ``sigma``, a posture
    target ``p``, the task's least-norm solution ``x1`` at the laws' rank, the orthonormal
    basis ``N`` of the freedom it leaves and the right singular vectors ``V``."""

    J: Any
    r: Any
    p: Any
    x1: Any
    N: Any
    V: Any


def _near_singular(sigma: float, seed: int) -> _NearSingular:
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    s = np.array([1.0, 0.5, 0.1, sigma])
    J = U @ np.diag(s) @ V[:, :4].T
    r = J @ rng.normal(size=7)
    p = rng.normal(size=7)
    # singular values at or below the rank tolerance are every law's rank decision
    k = int((s > contopt.InverseOptions().rcond * np.linalg.norm(J)).sum())
    x1 = V[:, :k] @ ((U[:, :k].T @ r) / s[:k])
    return _NearSingular(J, r, p, x1, V[:, k:], V)


def free_near_singular(sigma: float, seed: int = 1) -> tuple[list[Any], Any]:
    """The task of :func:`_near_singular` on top of a posture, and the lexicographic
    optimum (the task's least-norm solution, then the posture in its null space)."""
    t = _near_singular(sigma, seed)
    return [Task(t.J, t.r), Task(np.eye(7), t.p)], t.x1 + t.N @ (t.N.T @ (t.p - t.x1))


def constrained_near_singular(sigma: float, variant: str, seed: int = 1) -> tuple[list, Any]:
    """The task of :func:`_near_singular` under a top inequality ``c dq <= u`` and over a
    posture, and its lexicographic optimum. ``variant``: ``"task"``, ``dq = 0`` meets
    ``c`` and the task's least-norm solution does not (the near-singular level is solved
    by a QP backend, the constraint active there); ``"posture"``, the task's solution
    meets it and the posture's does not."""
    J, r, p, x1, N, V = _near_singular(sigma, seed)
    c = N[:, 0] + 0.3 * V[:, 3] + 0.2 * V[:, 0]
    c /= np.linalg.norm(c)
    y0 = N.T @ (p - x1)
    xp = x1 + N @ y0  # the posture's optimum without the constraint
    if variant == "task":
        c = c * np.sign(c @ x1)
        u = 0.5 * (c @ x1)
    else:
        c = c * np.sign(c @ (xp - x1))
        u = c @ x1 + 0.5 * (c @ (xp - x1))
    Nc = N.T @ c
    ref = x1 + N @ (y0 - max(0.0, c @ xp - u) / (Nc @ Nc) * Nc)
    stack = [
        Inequality(c[None], [0.0], -np.inf, [u], buffer=0.1, gain=1.0),
        Task(J, r),
        Task(np.eye(7), p),
    ]
    return stack, ref


def _solver(name: str) -> Any:
    """The law with its re-checks on (``check=True`` for the projection laws; the QP
    laws check every answer anyway)."""
    if name in ("continuous", "pinv"):
        return contopt.make_solver(name, check=True)
    return contopt.make_solver(name)


def _scale_rows(name: str, seed: int) -> list[dict[str, Any]]:
    solver = _solver(name)
    tol = max(1e-12, 10.0 * getattr(solver, "tol", 0.0))
    rows = []
    for case, make in _scale_stacks(seed, whole=name.startswith("wqp-")).items():
        ref = solver.solve_velocity(make(1.0)).command
        for c in SCALES:
            row: dict[str, Any] = {"law": name, "stack": case, "scale": c, "error": None}
            try:
                dq = solver.solve_velocity(make(c)).command
            except contopt.ContoptError as exc:
                row["outcome"] = "refused" if c > MAX_MAGNITUDE else "error"
                row["message"] = str(exc)[:160]
                rows.append(row)
                continue
            err = float(np.abs(dq - ref).max())
            row["error"] = err
            if err <= tol * max(1.0, float(np.abs(ref).max())) and c <= MAX_MAGNITUDE:
                row["outcome"] = "equal"
            elif name.startswith("wqp-") and c < 1.0:
                row["outcome"] = "damped"
            else:
                row["outcome"] = "differs"
            rows.append(row)
    return rows


def _singular_rows(name: str, seed: int) -> list[dict[str, Any]]:
    solver = _solver(name)
    variants = ["free"] + (["task", "posture"] if name.startswith("hqp-") else [])
    rows = []
    for variant in variants:
        for sigma in SIGMAS:
            stack, ref = (
                free_near_singular(sigma, seed)
                if variant == "free"
                else constrained_near_singular(sigma, variant, seed)
            )
            row: dict[str, Any] = {"law": name, "variant": variant, "sigma": sigma}
            try:
                sol = solver.solve_velocity(stack)
            except contopt.ContoptError as exc:
                row.update(outcome="error", error=None, message=str(exc)[:160])
                rows.append(row)
                continue
            err = float(np.linalg.norm(sol.dq - ref) / np.linalg.norm(ref))
            stated = [a for a in sol.info.get("accuracy", []) if a is not None]
            bound = 1e3 * EPS / sigma + 10.0 * max(stated, default=0.0)
            row["error"], row["bound"] = err, bound
            if name.startswith("wqp-"):
                row["outcome"] = "weighted"
            elif sol.info.get("inaccurate_levels"):  # named, whatever its error
                row["outcome"] = "listed"
            elif err <= bound:
                row["outcome"] = "accurate"
            else:
                row["outcome"] = "wrong"
            rows.append(row)
    return rows


def law_rows(spec: tuple[str, int]) -> dict[str, Any]:
    """The scale and near-singular rows of one law (a worker's case)."""
    name, seed = spec
    return {"scale": _scale_rows(name, seed), "singular": _singular_rows(name, seed)}


#: Outcomes that fail the campaign.
BAD = {"scale": ("error", "differs"), "singular": ("wrong",)}


def summarise(per_law: list[dict[str, Any]], seconds: float) -> dict[str, Any]:
    """Counts per outcome, the failing rows, and the verdict."""
    out: dict[str, Any] = {"seconds": seconds}
    for part, bad in BAD.items():
        rows = [r for law in per_law for r in law[part]]
        counts: dict[str, int] = {}
        for r in rows:
            counts[r["outcome"]] = counts.get(r["outcome"], 0) + 1
        out[part] = {
            "cases": len(rows),
            "outcomes": counts,
            "non_ok": [r for r in rows if r["outcome"] in bad],
            "rows": rows,
        }
    # a refused scale is right only beyond the accepted range; every law must refuse it
    out["ok"] = not any(out[p]["non_ok"] for p in BAD)
    return out


def conditioning_campaign(solvers: list[str], seed: int = 0) -> dict[str, Any]:
    """Every law of ``solvers`` in this process (see the module docstring)."""
    t0 = time.perf_counter()
    per_law = [law_rows((name, seed)) for name in solvers]
    return summarise(per_law, time.perf_counter() - t0)
