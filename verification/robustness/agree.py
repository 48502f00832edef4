"""Cross-solver agreement of the ``hqp-*`` backends on seeded random feasible stacks.

Each stack has 3 levels over 7 joints. Even-numbered stacks hold tasks only (some
rank deficient, some with row activations): their lexicographic least-norm optimum is
the ``pinv`` hierarchy's answer, computed exactly. Odd-numbered stacks mix tasks and
inequalities whose current value lies strictly inside the bounds, so that ``dq = 0``
meets every inequality (the stack is feasible); their optimum is unique too (the
cascade ends with a least-norm level), and the reference is the entry-wise median of
the backends' high-accuracy answers (at least three must have answered; otherwise the
median of every answer).

Every backend is run at its default settings and at the high-accuracy settings it
declares (``high_accuracy`` of :class:`~contopt.solvers.backends.base.BackendSpec`;
quadprog, an exact active-set method, has no accuracy setting: default only). contopt's
own re-checks stay at their default tolerance. An answer *agrees* when ``|x - ref|_inf
<= tol * (1 + |ref|_inf)`` with ``tol`` from :data:`AGREEMENT` (the tolerances of
``tests/test_hqp.py``: the backend's own on task stacks, ten times it on stacks with
inequalities). The counts also say how many QP
answers contopt's re-check rejected although the backend reported success (the retry
may then have saved the step), how many of the accepted ones the optional KKT check
(``check_kkt``, off by default) would have refused, and how many steps ended in an
error.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import contopt
from contopt import Inequality, Task
from contopt.solvers import backends as qp_backends
from contopt.solvers import compiled
from contopt.solvers.backends import AGREEMENT
from contopt.solvers.qp import kkt_error

N = 7
LEVELS = 3

#: Agreement expected with the reference, per backend (first-order methods are looser).
#: Multiplier of :data:`AGREEMENT` on stacks with inequalities (as in the tests).
INEQUALITY_FACTOR = 10.0

#: Messages of the level checks of :mod:`contopt.solvers.hqp` (re-check rejections that
#: end the step rather than a single QP).
_LEVEL_CHECKS = ("more than the feasible point", "worse than its optimum", "above that of a")


def is_equality(index: int) -> bool:
    """Whether stack ``index`` holds tasks only."""
    return index % 2 == 0


def random_stack(seed: int, index: int) -> list[Any]:
    """Stack ``index`` of the seeded family (3 levels, 7 joints; see the module notes)."""
    rng = np.random.default_rng([seed, 7, index])
    out: list[Any] = []
    if is_equality(index):
        for k in range(LEVELS):
            m = int(rng.integers(1, 5))
            if rng.random() < 0.3 and m > 1:  # rank deficient and inconsistent
                J = rng.standard_normal((m, 1)) @ rng.standard_normal((1, N))
            else:
                J = rng.standard_normal((m, N))
            act = rng.choice([0.0, 0.4, 1.0], m) if k and rng.random() < 0.3 else None
            out.append(Task(J, rng.standard_normal(m), act))
        return out
    kinds = rng.choice(["task", "ineq", "mixed"], size=LEVELS)
    if "task" not in kinds[1:] and "mixed" not in kinds:
        kinds[-1] = "task"
    if "ineq" not in kinds and "mixed" not in kinds:
        kinds[0] = "ineq"
    for kind in kinds:
        m = int(rng.integers(1, 4))
        task = Task(rng.standard_normal((m, N)), 3.0 * rng.standard_normal(m))
        lo = np.where(rng.random(m) < 0.3, -np.inf, -1.0)
        ineq = Inequality(
            rng.standard_normal((m, N)), rng.uniform(-0.9, 0.9, m), lo, 1.0, buffer=0.1, gain=10.0
        )
        out.append({"task": task, "ineq": ineq, "mixed": [task, ineq]}[kind])
    return out


def backends() -> list[str]:
    """Backends of the registered ``hqp-*`` solvers."""
    return [s.split("-", 1)[1] for s in contopt.available_solvers() if s.startswith("hqp-")]


def settings_of(backend: str, accuracy: str) -> dict[str, Any] | None:
    """Backend settings of a run (``None``: that run does not exist for the backend)."""
    if accuracy == "default":
        return {}
    return qp_backends.get(backend).high_accuracy


def solve_case(spec: tuple[int, int, str, str]) -> dict[str, Any]:
    """Case function of the pool: ``(seed, index, backend, accuracy)`` -> the answer."""
    seed, index, backend, accuracy = spec
    settings = settings_of(backend, accuracy) or {}
    counts = {"attempts": 0, "rejected": 0, "backend_failed": 0, "kkt_flagged": 0}
    t0 = time.perf_counter()
    try:
        solver = contopt.make_solver(f"hqp-{backend}", **settings)
        inner = solver._attempt  # type: ignore[attr-defined]

        def counting(slot: Any, qp: Any, what: str, retry: bool) -> Any:
            res, reason = inner(slot, qp, what, retry)
            counts["attempts"] += 1
            if reason is not None:
                counts["rejected" if res.ok else "backend_failed"] += 1
            elif kkt_error(qp, res.z, solver.tol) > solver.tol:  # type: ignore[attr-defined]
                counts["kkt_flagged"] += 1  # accepted, but the optional KKT check would refuse
            return res, reason

        solver._attempt = counting  # type: ignore[attr-defined]
        sol = solver.solve_velocity(random_stack(seed, index))
        x, error, message = sol.command.tolist(), None, ""
    except contopt.ContoptError as exc:
        x, error, message = None, type(exc).__name__, str(exc)[:300]
        if any(s in message for s in _LEVEL_CHECKS):
            counts["rejected"] += 1
    except Exception as exc:  # noqa: BLE001  (a foreign exception is a finding)
        x, error, message = None, f"foreign {type(exc).__name__}", str(exc)[:300]
    return {
        "x": x,
        "error": error,
        "message": message,
        "seconds": time.perf_counter() - t0,
        **counts,
    }


def reference(seed: int, index: int, answers: dict[tuple[str, str], list[float] | None]) -> Any:
    """The reference answer of stack ``index`` (see the module notes), or None."""
    if is_equality(index):
        return contopt.solve_velocity(random_stack(seed, index), "pinv").command
    high = [np.array(x) for (_, acc), x in answers.items() if acc == "high" and x is not None]
    if len(high) < 3:
        high = [np.array(x) for x in answers.values() if x is not None]
    if not high:
        return None
    return np.median(np.vstack(high), axis=0)


def summarise(
    seed: int, n_stacks: int, results: dict[tuple[int, str, str], dict[str, Any]]
) -> dict[str, Any]:
    """Per backend and accuracy: agreement rate, errors, re-check rejections, times."""
    names = sorted({(b, a) for (_, b, a) in results})
    refs: dict[int, Any] = {}
    for i in range(n_stacks):
        answers = {(b, a): results[(i, b, a)].get("x") for (b, a) in names if (i, b, a) in results}
        refs[i] = reference(seed, i, answers)
    table: dict[str, dict[str, Any]] = {}
    for b, a in names:
        rows = [(i, results[(i, b, a)]) for i in range(n_stacks) if (i, b, a) in results]
        errs: list[float] = []
        agree = mismatch = failed = 0
        worst: list[dict[str, Any]] = []
        for i, r in rows:
            ref = refs[i]
            if r.get("x") is None or ref is None:
                failed += r.get("x") is None
                if r.get("x") is None:
                    worst.append({"stack": i, "error": r.get("error"), "message": r.get("message")})
                continue
            tol = AGREEMENT[b] * (1.0 if is_equality(i) else INEQUALITY_FACTOR)
            err = float(np.abs(np.array(r["x"]) - ref).max() / (1.0 + np.abs(ref).max()))
            errs.append(err)
            if err <= tol:
                agree += 1
            else:
                mismatch += 1
                worst.append({"stack": i, "relative_error": err, "tolerance": tol})
        n = len(rows)
        table.setdefault(b, {})[a] = {
            "stacks": n,
            "agree": agree,
            "mismatch": mismatch,
            "errors": failed,
            "pass_rate": agree / n if n else None,
            "median_error": float(np.median(errs)) if errs else None,
            "max_error": float(np.max(errs)) if errs else None,
            "qp_attempts": sum(r.get("attempts", 0) for _, r in rows),
            "recheck_rejected": sum(r.get("rejected", 0) for _, r in rows),
            "backend_failed": sum(r.get("backend_failed", 0) for _, r in rows),
            "kkt_flagged": sum(r.get("kkt_flagged", 0) for _, r in rows),
            "max_seconds": max((r.get("seconds", 0.0) for _, r in rows), default=0.0),
            "mean_seconds": float(np.mean([r.get("seconds", 0.0) for _, r in rows]))
            if rows
            else 0.0,
            "not_ok": worst[:10],
            "settings": settings_of(b, a),
        }
    for b in table:
        if "high" not in table[b]:
            table[b]["high"] = {"note": "no accuracy setting: default only"}
    return table


# ------------------------------------------------------------------ duplicated rows

#: Noise added to the repeated rows of the duplicated-row stacks, by ``index % 4``
#: (0: the rows repeated exactly; 1e-13 lies below the rank cut-off of 1e-10 ||J||_F, 1e-7
#: and 1e-5 above it: none near it, where a rank decision could go either way).
DUPLICATE_NOISE = (0.0, 1e-13, 1e-7, 1e-5)

#: Multiplier of the conditioning bound of :func:`duplicated_agrees`, per law: the
#: continuous law's reference sums up to 2^10 subset inverses, each weighted, whose
#: round-off adds (its largest ratio to eps * kappa on determined stacks was 2.4e4).
DUPLICATE_FACTOR = {"pinv": 1e3, "continuous": 1e5}


def duplicated_stack(seed: int, index: int, law: str) -> list[Any]:
    """Stack ``index`` of the duplicated-row family (7 joints) for ``law``; the repeated
    rows carry the noise :data:`DUPLICATE_NOISE` ``[index % 4]``.

    ``pinv``: a 3-row task, a level repeating two or three of its rows plus an extra
    row, a posture; the second level has fractional activations (``pinv(HJ)H``, the
    NumPy path) on odd ``index // 4``. ``continuous``: joint limits with one to three
    joints in their bands (fractional activations, some near the band's edges), then by
    ``(index // 4) % 4``: a level repeating some of the limits' rows (0); a 3-row task
    and a level repeating its rows as a task (1; fractional activations on the task
    too: 2) or as an inequality in its band (3); a posture last."""
    rng = np.random.default_rng([seed, 26, index, law == "pinv"])
    noise = DUPLICATE_NOISE[index % len(DUPLICATE_NOISE)]
    variant = (index // len(DUPLICATE_NOISE)) % 4
    J1 = rng.standard_normal((3, N))
    posture = Task(np.eye(N), rng.standard_normal(N))

    def repeat(above: Any, extra: int) -> Any:
        rep = above[
            rng.choice(above.shape[0], int(rng.integers(1, above.shape[0] + 1)), replace=False)
        ]
        J2 = np.vstack([rep, rng.standard_normal((extra, N))])
        return J2 + noise * rng.standard_normal(J2.shape)

    if law == "pinv":
        J2 = repeat(J1, 1)
        m2 = J2.shape[0]
        h2 = rng.uniform(0.2, 0.9, m2) if variant % 2 else None
        return [Task(J1, rng.standard_normal(3)), Task(J2, rng.standard_normal(m2), h2), posture]
    q = rng.uniform(-0.95, 0.95, N)
    band = rng.choice(N, int(rng.integers(1, 4)), replace=False)
    q[band] = rng.choice([-1.0, 1.0], band.size) * rng.uniform(0.9, 0.9999, band.size)
    out: list[Any] = [Inequality(np.eye(N), q, -1.0, 1.0, buffer=0.1)]
    if variant == 0:
        above = np.eye(N)[band]
    else:
        h1 = rng.uniform(0.1, 0.9, 3) if variant == 2 else None
        out.append(Task(J1, rng.standard_normal(3), h1))
        above = J1
    J2 = repeat(above, int(rng.integers(0, 3)))
    m2 = J2.shape[0]
    if variant == 3:
        out.append(Inequality(J2, rng.uniform(0.85, 0.99, m2), -1.0, 1.0, buffer=0.2))
    else:
        h2 = rng.uniform(0.1, 0.9, m2) if rng.random() < 0.7 else None
        out.append(Task(J2, rng.standard_normal(m2), h2))
    return [*out, posture]


def duplicated_reference(stack: list[Any], law: str) -> tuple[Any, float, float]:
    """The reference answer of a stack, its condition number and the margin of its rank
    decisions (``kappa``, ``margin`` of :func:`~contopt.verification.reference._svd_inverse`):
    :func:`~contopt.verification.reference.nullspace_hierarchy` (``pinv``) or
    :func:`~contopt.verification.reference.literal_hierarchy` (``continuous``), on the
    levels as the laws compile them (inequalities as activated rows)."""
    from contopt.compile import compile_stack
    from contopt.solvers.pinv import binary_activation
    from contopt.verification import reference as vr

    levels = compile_stack(stack, "velocity")
    Js = [lv.J for lv in levels]
    refs = [lv.ref for lv in levels]
    stats: dict[str, float] = {}
    if law == "pinv":
        x = vr.nullspace_hierarchy(Js, refs, [binary_activation(lv) for lv in levels], stats=stats)
    else:
        x, _ = vr.literal_hierarchy(Js, refs, [lv.h for lv in levels], stats=stats)
    return x, stats.get("kappa", 1.0), stats.get("margin", np.inf)


def duplicated_agrees(x: Any, ref: Any, kappa: float, law: str) -> tuple[bool, float, float]:
    r"""Whether ``x`` agrees with the reference: ``|x - ref|_inf <= tol * (1 +
    |ref|_inf)`` with ``tol = DUPLICATE_FACTOR * eps * kappa`` (``kappa`` of
    :func:`duplicated_reference`: each subset inverse carries round-off of
    :math:`\epsilon\|J\|/(s_{min}\sigma_{min})`). Returns ``(ok, error, tol)``."""
    eps = float(np.finfo(float).eps)
    tol = DUPLICATE_FACTOR[law] * eps * kappa
    err = float(np.abs(np.asarray(x) - ref).max() / (1.0 + np.abs(ref).max()))
    return bool(err <= tol), err, tol


def duplicated_rows(seed: int = 0, stacks: int = 320) -> dict[str, Any]:
    """Both projection laws, on each path (NumPy on plain stacks, compiled on prepared
    stacks), against the references on ``stacks`` duplicated-row stacks each (issue 26,
    item 7, classes 1 and 2).

    A stack is *fragile* when a singular value of some subset lies within the round-off
    of its eigen-directions of the cut-off (``margin < 1``): the rank decision, and the
    answer with it, are then taken by round-off (the undamped law's poles, PITFALLS.md);
    such stacks are counted, and their disagreements reported apart. ``ok``: no error
    and no disagreement on the other stacks."""
    out: dict[str, Any] = {"stacks": stacks, "noise": list(DUPLICATE_NOISE)}
    paths = ["numpy"] + (["compiled"] if compiled.available() else [])
    for law in ("pinv", "continuous"):
        solvers = {p: contopt.make_solver(law, path=p) for p in paths}
        rows: dict[str, Any] = {
            p: {"disagree": 0, "disagree_fragile": 0, "errors": 0, "worst": []} for p in paths
        }
        fragile = 0
        for i in range(stacks):
            stack = duplicated_stack(seed, i, law)
            ref, kappa, margin = duplicated_reference(stack, law)
            weak = margin < 1.0
            fragile += weak
            for p, solver in solvers.items():
                r = rows[p]
                try:
                    given = contopt.PreparedStack(stack) if p == "compiled" else stack
                    x = solver.solve_velocity(given).dq
                except contopt.ContoptError as exc:
                    r["errors"] += 1
                    r["worst"].append({"stack": i, "error": str(exc)[:200]})
                    continue
                ok, err, tol = duplicated_agrees(x, ref, kappa, law)
                if not ok:
                    r["disagree_fragile" if weak else "disagree"] += 1
                    if not weak:
                        r["worst"].append(
                            {"stack": i, "relative_error": err, "tolerance": tol, "kappa": kappa}
                        )
        for r in rows.values():
            r["worst"] = sorted(r["worst"], key=lambda w: -w.get("relative_error", np.inf))[:5]
        out[law] = {"fragile_stacks": fragile, **rows}
    out["ok"] = all(
        out[law][p]["disagree"] == 0 and out[law][p]["errors"] == 0
        for law in ("pinv", "continuous")
        for p in paths
    )
    return out


if __name__ == "__main__":  # python -m contopt.verification.robustness.agree [stacks]
    import json
    import sys

    print(
        json.dumps(duplicated_rows(stacks=int(sys.argv[1]) if len(sys.argv) > 1 else 320), indent=1)
    )
