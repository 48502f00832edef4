"""Injected faults, for every solver: NaN in the data or in a backend's answer, an
infeasible level, a start outside the joint limits.

Each ``*_case`` function takes a small picklable spec and returns a dict of
primitives, so that the process pool (:mod:`contopt.runtime.processes`) can run it; the
``*_specs`` functions list the specs of a campaign.

* NaN injection (:func:`nan_case`): a NaN in a Jacobian, a reference, an
  inequality's value (a joint sensor) or an inertia, at each level of a 3-level
  stack, entered through the unchecked ``trusted()`` constructors (the public ones
  refuse it at once); and a NaN in a solver's own result (a QP backend patched to
  return NaN with a "solved" status; the continuous and pinv kernels patched to return
  NaN). Each must end in a contopt error, never in a returned command.
* Infeasible level (:func:`infeasible_case`): level ``k`` of a 3-level stack holds two
  inequalities that exclude each other ("self"), or one that excludes an inequality of
  the level above ("above"). ``wqp-*`` (every row hard) must raise
  :class:`~contopt.exceptions.InfeasibleProblem` with ``level == k``; ``hqp-*`` (every
  inequality row has a slack, documented in :mod:`contopt.solvers.hqp`) must answer
  with the level's least violation in ``Solution.info["violations"][k]`` and every
  other level at its optimum.
* Start outside the limits (:func:`outside_case`): joints beyond ``q_max`` and below
  ``q_min`` under a joint-limit inequality on top, with lower tasks pushing further
  out; the command must pull each violated joint back, at least at the damper's rate
  ``gain * violation`` (velocity) or with an acceleration of the right sign (torque),
  or end in a named error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

import contopt
from contopt import Inequality, Task

N = 7
GAIN = 10.0
E0 = np.eye(N)[:1]


def _spd(rng: np.random.Generator) -> np.ndarray:
    B = rng.standard_normal((N, N))
    return B @ B.T + N * np.eye(N)


def _error(exc: BaseException) -> dict[str, Any]:
    family = "contopt" if isinstance(exc, contopt.ContoptError) else "foreign"
    return {"outcome": family, "error": type(exc).__name__, "message": str(exc)[:300]}


# ------------------------------------------------------------------ NaN injection

NAN_PLACES = ("jacobian", "reference", "sensor value", "inertia", "result")


def nan_specs(solvers: list[str]) -> list[tuple[str, str, str, int]]:
    """``(solver, level, place, position)`` for every solver, level and place."""
    out = []
    for s in solvers:
        for lvl in ("velocity", "torque"):
            for place in NAN_PLACES:
                if place == "inertia" and lvl == "velocity":
                    continue  # no inertia at velocity level
                positions = {"sensor value": [0], "result": [0]}
                for pos in positions.get(place, [0, 1, 2]):
                    out.append((s, lvl, place, pos))
    return out


def _nan_stack(rng: np.random.Generator, place: str, pos: int) -> list[Any]:
    q = rng.uniform(-0.5, 0.5, N)
    one = np.ones(N)
    lim: tuple[Any, ...] = (
        np.eye(N),
        q,
        -one,
        one,
        np.full(N, 0.1),
        GAIN,
        np.zeros(N),
        np.zeros(N),
    )
    J1, r1 = rng.standard_normal((3, N)), rng.standard_normal(3)
    J2, r2 = np.eye(N), rng.standard_normal(N)
    if place == "sensor value":
        qn = q.copy()
        qn[int(rng.integers(N))] = np.nan
        lim = (lim[0], qn, *lim[2:])
    elif place in ("jacobian", "reference"):
        k = 0 if place == "jacobian" else 2  # an inequality's "reference" is its bound
        if pos == 0:
            a = np.array(lim[k], dtype=float, copy=True)
            a.flat[int(rng.integers(a.size))] = np.nan
            lim = (*lim[:k], a, *lim[k + 1 :])
        else:
            target = [J1, r1] if pos == 1 else [J2, r2]
            a = target[min(k, 1)].astype(float, copy=True)
            a.flat[int(rng.integers(a.size))] = np.nan
            if pos == 1:
                J1, r1 = (a, r1) if k == 0 else (J1, a)
            else:
                J2, r2 = (a, r2) if k == 0 else (J2, a)
    return [Inequality.trusted(*lim), Task.trusted(J1, r1), Task.trusted(J2, r2)]


def _patch_result(solver: Any) -> Callable[[], None]:
    """Make ``solver`` produce NaN in its own result; return the undo function."""
    if hasattr(solver, "backend"):
        backend = solver.backend
        inner = backend.solve

        def lying(slot: Any, qp: Any, retry: bool = False) -> Any:
            res = inner(slot, qp, retry)
            z = None if res.z is None else np.full_like(res.z, np.nan)
            return res._replace(z=z, ok=True, status="patched: NaN with a solved status")

        backend.solve = lying
        # the hierarchical QP solves a task level whose kept rows hold by least squares,
        # without the backend: that path lies too
        from contopt.solvers import hqp as hqp_

        saved_ls = hqp_._free_least_squares

        def lying_ls(*a: Any, **k: Any) -> Any:
            return np.full_like(saved_ls(*a, **k), np.nan)

        hqp_._free_least_squares = lying_ls
        # and so does the compiled cascade of the steps that call no backend
        from contopt.solvers import _hqp_kernel

        saved_cascade = _hqp_kernel.cascade

        def lying_cascade(*a: Any) -> Any:
            st, x, *rest = saved_cascade(*a)
            return (st, np.full_like(x, np.nan), *rest)

        _hqp_kernel.cascade = lying_cascade  # type: ignore[assignment]
        # the last try with the backend's own defaults (through qpsolvers) is the same
        # backend: it lies too
        from contopt.solvers import replay as replay_

        saved_defaults = replay_.solve_with_defaults

        def lying_defaults(qp: Any, name: str) -> Any:
            x, found, status = saved_defaults(qp, name)
            return (None if x is None else np.full_like(x, np.nan)), found, status

        replay_.solve_with_defaults = lying_defaults  # type: ignore[assignment]

        def undo_qp() -> None:
            delattr(backend, "solve")
            hqp_._free_least_squares = saved_ls
            _hqp_kernel.cascade = saved_cascade
            replay_.solve_with_defaults = saved_defaults

        return undo_qp
    from contopt.solvers import compiled as compiled_
    from contopt.solvers import continuous as continuous_
    from contopt.solvers import pinv as pinv_

    saved = (continuous_.activated_inverse, pinv_.pinv_and_null_space)
    saved_compiled = compiled_.continuous_hierarchy_compiled

    def nan_compiled(*a: Any, **k: Any) -> Any:
        out = saved_compiled(*a, **k)
        return None if out is None else (np.full_like(out[0], np.nan), out[1])

    def nan_inverse(*a: Any, **k: Any) -> Any:
        X, Z = saved[0](*a, **k)
        return np.full_like(X, np.nan), Z

    def nan_pinv(*a: Any, **k: Any) -> Any:
        X, V = saved[1](*a, **k)
        return np.full_like(X, np.nan), V

    saved_flat = compiled_.flat_hierarchy

    def nan_flat(*a: Any, **k: Any) -> Any:  # the fast path on a prepared stack
        out = saved_flat(*a, **k)
        return None if out is None else (np.full_like(out[0], np.nan), out[1])

    continuous_.activated_inverse, pinv_.pinv_and_null_space = nan_inverse, nan_pinv
    compiled_.continuous_hierarchy_compiled = nan_compiled
    compiled_.flat_hierarchy = nan_flat

    def undo() -> None:
        continuous_.activated_inverse, pinv_.pinv_and_null_space = saved
        compiled_.continuous_hierarchy_compiled = saved_compiled
        compiled_.flat_hierarchy = saved_flat

    return undo


def nan_case(spec: tuple[str, str, str, int]) -> dict[str, Any]:
    """One NaN injection: did it end in a contopt error, without a command?"""
    name, level, place, pos = spec
    rng = np.random.default_rng([11, NAN_PLACES.index(place), pos])
    stack = _nan_stack(rng, place, pos)
    A = _spd(rng)
    if place == "inertia":
        A = A.copy()
        A[pos, (pos + 3) % N] = A[(pos + 3) % N, pos] = np.nan
    t0 = time.perf_counter()
    undo: Callable[[], None] | None = None
    try:
        solver = contopt.make_solver(name)
        if place == "result":
            undo = _patch_result(solver)
        if level == "velocity":
            sol = solver.solve_velocity(stack)
        else:
            sol = solver.solve_torque(stack, A)
        out = {"outcome": "answer", "error": None, "message": "", "finite": sol.is_finite()}
    except Exception as exc:  # noqa: BLE001  (classified)
        out = _error(exc)
    finally:
        if undo is not None:
            undo()
    return {**out, "seconds": time.perf_counter() - t0}


# ------------------------------------------------------------------ infeasible level

#: Least violation of the infeasible level in each mode (gain 10): "self", dq_0 in
#: [10, 20] and in [-20, -10], is best at dq_0 = 0 (10 and 10); "above", dq_0 in
#: [-20, -10] below a level holding dq_0 in [10, 20], is best at dq_0 = 10 (20).
EXPECTED_VIOLATION = {"self": float(np.hypot(10.0, 10.0)), "above": 20.0}


def infeasible_specs(solvers: list[str]) -> list[tuple[str, str, int, str]]:
    """``(solver, level, k, mode)`` for every QP solver, level index and mode."""
    out = []
    for s in solvers:
        if not s.startswith(("hqp-", "wqp-")):
            continue
        for lvl in ("velocity", "torque"):
            for k in range(3):
                for mode in ("self", "above") if k else ("self",):
                    out.append((s, lvl, k, mode))
    return out


def infeasible_stack(k: int, mode: str, level: str) -> list[Any]:
    """3 levels; level ``k`` infeasible (see :data:`EXPECTED_VIOLATION`). The other
    levels act on joints 1..6 only, so that the expected violation is exact."""
    rng = np.random.default_rng([13, k])
    zero = np.zeros(1)
    vel: dict[str, Any] = {"velocity": zero} if level == "torque" else {}

    def band(lo: float, up: float) -> Inequality:
        # torque level: k_p (bound - e) = 100 (bound - 0): the bounds are scaled so that
        # the acceleration band matches the velocity band [10 lo, 10 up]
        s = 0.1 if level == "torque" else 1.0
        return Inequality(E0, zero, [s * lo], [s * up], buffer=0.01, gain=GAIN, **vel)

    free = np.eye(N)[1:]
    levels: list[Any] = [
        Task(free[:3], rng.standard_normal(3)),
        Task(free[3:], rng.standard_normal(3)),
        Task(free, rng.standard_normal(N - 1)),
    ]
    if mode == "self":
        levels[k] = [levels[k], band(1.0, 2.0), band(-2.0, -1.0)]
    else:
        levels[k - 1] = [levels[k - 1], band(1.0, 2.0)]
        levels[k] = [levels[k], band(-2.0, -1.0)]
    return levels


def infeasible_case(spec: tuple[str, str, int, str]) -> dict[str, Any]:
    """One infeasible level: the error's ``level``, or the soft residual in ``info``."""
    name, level, k, mode = spec
    stack = infeasible_stack(k, mode, level)
    t0 = time.perf_counter()
    try:
        solver = contopt.make_solver(name)
        x: np.ndarray | None  # the velocity command, or the acceleration (None if absent)
        if level == "velocity":
            sol = solver.solve_velocity(stack)
            x = sol.command
        else:
            sol = solver.solve_torque(stack, np.eye(N))
            x = sol.qdd
        out: dict[str, Any] = {
            "outcome": "answer",
            "violations": [float(v) for v in sol.info.get("violations", [])],
            "residuals": [float(v) for v in sol.info.get("task_residuals", [])],
            "x0": float(x[0]) if x is not None else None,
        }
    except contopt.InfeasibleProblem as exc:
        out = {**_error(exc), "level": exc.level}
    except Exception as exc:  # noqa: BLE001  (classified)
        out = _error(exc)
    return {**out, "seconds": time.perf_counter() - t0}


def judge_infeasible(spec: tuple[str, str, int, str], r: dict[str, Any]) -> tuple[bool, str]:
    """Whether a result is the documented behaviour, and why not."""
    name, _, k, mode = spec
    if name.startswith("wqp-"):
        if r.get("error") == "InfeasibleProblem" and r.get("level") == k:
            return True, ""
        return (
            False,
            f"expected InfeasibleProblem(level={k}), got {r.get('error')} {r.get('level')}",
        )
    if r.get("outcome") != "answer":
        return False, f"expected an answer with a soft violation, got {r.get('error')}"
    v = r["violations"]
    want = EXPECTED_VIOLATION[mode]
    tol = 1e-3 * want
    others = [i for i in range(len(v)) if i != k]
    if abs(v[k] - want) > tol or any(v[i] > tol for i in others):
        return False, f"violations {np.round(v, 6).tolist()}, expected {want:.6g} at level {k} only"
    want_res = task_residuals(k, mode, spec[1])
    if np.abs(np.array(r["residuals"]) - want_res).max(initial=0.0) > 1e-3:
        return False, f"task residuals {np.round(r['residuals'], 6).tolist()}, not {want_res}"
    return True, ""


def task_residuals(k: int, mode: str, level: str) -> list[float]:
    """Task residuals of the stack without its inequalities (they act on joint 0 only,
    the tasks on joints 1..6: the lexicographic optimum of the tasks is unchanged)."""
    tasks = [e[0] if isinstance(e, list) else e for e in infeasible_stack(k, mode, level)]
    dq = contopt.solve_velocity(tasks, "pinv").command
    return [float(np.linalg.norm(t.J @ dq - t.ref)) for t in tasks]


# ------------------------------------------------------------------ outside the limits


def outside_specs(solvers: list[str]) -> list[tuple[str, str, float]]:
    """``(solver, level, overshoot)``: overshoot in units of the joint range."""
    return [(s, lvl, d) for s in solvers for lvl in ("velocity", "torque") for d in (0.05, 10.0)]


def outside_stack(overshoot: float, level: str) -> tuple[list[Any], np.ndarray, np.ndarray]:
    """Joint limits on top with joints 0, 3 above ``q_max`` and 5 below ``q_min``; a
    task and a posture below push every joint further out. Returns the stack, ``q``
    and the signed violation (+: above q_max)."""
    rng = np.random.default_rng(17)
    q_min, q_max = -np.ones(N), np.ones(N)
    q = rng.uniform(-0.5, 0.5, N)
    viol = np.zeros(N)
    for j, side in ((0, 1.0), (3, 1.0), (5, -1.0)):
        viol[j] = side * 2.0 * overshoot
        q[j] = (q_max[j] if side > 0 else q_min[j]) + viol[j]
    out_dir = np.where(viol != 0, np.sign(viol), np.sign(q))
    vel: dict[str, Any] = {"velocity": np.zeros(N)} if level == "torque" else {}
    push = 5.0 * (GAIN if level == "torque" else 1.0)
    stack = [
        Inequality(np.eye(N), q, q_min, q_max, buffer=0.1, gain=GAIN, name="limits", **vel),
        Task(rng.standard_normal((3, N)), rng.standard_normal(3)),
        Task(np.eye(N), push * out_dir, name="posture outwards"),
    ]
    return stack, q, viol


def outside_case(spec: tuple[str, str, float]) -> dict[str, Any]:
    """Does the command pull every violated joint back (and at what rate)?"""
    name, level, overshoot = spec
    stack, _, viol = outside_stack(overshoot, level)
    t0 = time.perf_counter()
    try:
        solver = contopt.make_solver(name)
        if level == "velocity":
            x = solver.solve_velocity(stack).command
        else:
            qdd = solver.solve_torque(stack, _spd(np.random.default_rng(19))).qdd
            assert qdd is not None
            x = qdd
        bad = viol != 0
        rate = -np.sign(viol[bad]) * x[bad]  # > 0: towards the inside
        need = GAIN * np.abs(viol[bad]) if level == "velocity" else np.zeros(int(bad.sum()))
        out: dict[str, Any] = {
            "outcome": "answer",
            "pulls_back": bool((rate > 0).all()),
            "min_rate_ratio": float(np.min(rate / np.maximum(need, 1e-300)))
            if level == "velocity"
            else None,
            "min_rate": float(rate.min()),
            "finite": bool(np.isfinite(x).all()),
        }
    except Exception as exc:  # noqa: BLE001  (classified)
        out = _error(exc)
    return {**out, "seconds": time.perf_counter() - t0}
