r"""References and properties for whole stacks, kinematic and torque level.

* :func:`reference_velocity`: the hierarchy computed independently of any recursion
  on projectors: at each level the null-space projector of the *stacked* Jacobian of
  the levels above, :math:`P^A_{i-1} = I - (J^A_{i-1})^+J^A_{i-1}`, and
  :math:`\dot q_i = \dot q_{i-1} + (J_iP^A_{i-1})^+(r_i - J_i\dot q_{i-1})`.
* :func:`reference_osc`: the classical operational-space hierarchy, eq. (21) in its
  corrected form, with explicit :math:`A^{-1}`, :math:`\Lambda_{i|i-1}`, :math:`N_i`.
* :func:`damped_projector_velocity`: the damped recursion that builds its projectors
  from the damped inverse, :math:`P_i = P_{i-1} - (J_iP_{i-1})^\#(J_iP_{i-1})`: not
  a projector, the levels below leak into the ones above (the negative control of the
  damped laws' strict priority).
* the printed forms, to show which property each printed typesetting error breaks:
  :func:`printed_recursion_velocity` (eq. (16): :math:`P^i = P^{i-1} -
  J_i^{P^{i-1}\oplus}J_i`), :func:`printed_osc` (eq. (21) as printed, without
  :math:`N_{i-1}^\top` in front of :math:`J_i^\top`), and :func:`printed_osc_sign`
  (eqs. (22)-(24): :math:`(\ddot e^* - b)`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from contopt.inverse import RCOND, batched_pinv, continuous_inverse_right
from contopt.verification.properties import PropertyFailure, _fail

FloatArray = np.ndarray


@dataclass
class Stack:
    """A stack as plain arrays: per level J (m_i, n), r (m_i,), h (m_i,)."""

    Js: list[FloatArray]
    refs: list[FloatArray]
    hs: list[FloatArray]
    A: FloatArray | None = None

    @property
    def n(self) -> int:
        return int(self.Js[0].shape[1])

    def tasks(self) -> list:
        """The stack as contopt Task objects (row activations on every level)."""
        from contopt.stack import Task

        return [
            Task(J, r, None if np.all(h == 1.0) else h)
            for J, r, h in zip(self.Js, self.refs, self.hs, strict=True)
        ]

    def with_h(self, level: int, h: FloatArray) -> Stack:
        hs = list(self.hs)
        hs[level] = h
        return Stack(self.Js, self.refs, hs, self.A)

    def with_ref(self, level: int, r: FloatArray) -> Stack:
        refs = list(self.refs)
        refs[level] = r
        return Stack(self.Js, refs, self.hs, self.A)

    def __repr__(self) -> str:
        with np.printoptions(precision=3, suppress=True, linewidth=140):
            lv = [
                f"L{i}: J={np.array2string(J, separator=',')} "
                f"r={np.array2string(r, separator=',')} h={np.array2string(h, separator=',')}"
                for i, (J, r, h) in enumerate(zip(self.Js, self.refs, self.hs, strict=False))
            ]
        return "Stack(" + " | ".join(lv) + ")"


def _pinv(M: FloatArray, scale: float, damping: float = 0.0) -> FloatArray:
    return batched_pinv(M, RCOND * scale, damping)


def _active(J: FloatArray, r: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray]:
    sel = h > 0.5
    return J[sel], r[sel]


def reference_velocity(stack: Stack, damping: float = 0.0) -> tuple[FloatArray, list[FloatArray]]:
    r"""Independent hierarchy at binary activations (stacked-Jacobian projectors).

    With ``damping = lam``, each level's increment is the damped least-squares one,
    :math:`(J_iP^A_{i-1})^\#_\lambda(r_i - J_i\dot q_{i-1})`, in the exact null space
    of the levels above: the answer of a cascade that minimises
    :math:`\|J_i\dot q - r_i\|^2 + \lambda^2\|\dot q - \dot q_{i-1}\|^2` with the
    levels above kept as they were.
    """
    n = stack.n
    dq = np.zeros(n)
    rows = np.zeros((0, n))
    projs = []
    for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
        Ji, ri = _active(J, r, h)
        PA = np.eye(n) - (_pinv(rows, float(np.linalg.norm(rows))) @ rows if rows.size else 0.0)
        dq = dq + _pinv(Ji @ PA, float(np.linalg.norm(J)), damping) @ (ri - Ji @ dq)
        rows = np.vstack([rows, Ji])
        projs.append(
            np.eye(n) - _pinv(rows, float(np.linalg.norm(rows))) @ rows if rows.size else np.eye(n)
        )
    return dq, projs


def _psd_pinv(S: FloatArray, scale: float) -> FloatArray:
    """Pseudo-inverse of a symmetric PSD matrix, eigenvalues below 1e-10 * scale cut.

    The cut refers to the unprojected ``J A^-1 J^T``: a relative ``rcond`` would invert
    a projected ``Omega`` that is pure round-off.
    """
    ev, V = np.linalg.eigh(0.5 * (S + S.T))
    inv = np.where(ev > 1e-10 * max(scale, 1e-300), 1.0 / np.where(ev > 0, ev, 1.0), 0.0)
    return (V * inv) @ V.T


def reference_osc(stack: Stack, A: FloatArray) -> FloatArray:
    r"""Corrected eq. (21) at binary activations (no bias: ``tau = A qdd``).

    :math:`\tau_i = \tau_{i-1} + J_{i|i-1}^\top\Lambda_{i|i-1}(r_i - J_iA^{-1}\tau_{i-1})`,
    :math:`J_{i|i-1} = J_iN_{i-1}`, :math:`\Lambda_{i|i-1} = (J_iA^{-1}N_{i-1}^\top J_i^\top)^+`,
    :math:`N_i = N_{i-1} - \bar J_{i|i-1}J_{i|i-1}`,
    :math:`\bar J_{i|i-1} = A^{-1}J_{i|i-1}^\top\Lambda_{i|i-1}`.
    """
    n = stack.n
    Ainv = np.linalg.inv(A)
    N = np.eye(n)
    tau = np.zeros(n)
    for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
        Ji, ri = _active(J, r, h)
        if Ji.shape[0] == 0:
            continue
        Jc = Ji @ N
        Omega = Jc @ Ainv @ Jc.T
        Lam = _psd_pinv(Omega, float(np.linalg.norm(Ji @ Ainv @ Ji.T)))
        tau = tau + Jc.T @ Lam @ (ri - Ji @ Ainv @ tau)
        Jbar = Ainv @ Jc.T @ Lam
        N = N - Jbar @ Jc
    return tau


def printed_osc(stack: Stack, A: FloatArray) -> FloatArray:
    """Eq. (21) as printed: ``J_i^T`` without the projector ``N_{i-1}^T`` in front."""
    n = stack.n
    Ainv = np.linalg.inv(A)
    N = np.eye(n)
    tau = np.zeros(n)
    for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
        Ji, ri = _active(J, r, h)
        if Ji.shape[0] == 0:
            continue
        Omega = Ji @ Ainv @ N.T @ Ji.T
        Lam = _psd_pinv(0.5 * (Omega + Omega.T), float(np.linalg.norm(Ji @ Ainv @ Ji.T)))
        tau = tau + Ji.T @ Lam @ (ri - Ji @ Ainv @ tau)
        Jbar = Ainv @ Ji.T @ Lam
        N = N - Jbar @ Ji @ N
    return tau


def printed_osc_sign(J: FloatArray, A: FloatArray, g: FloatArray, edd: FloatArray) -> FloatArray:
    """Eq. (22)-(24) at h = 1 as printed, ``tau = J^T Lambda (edd* - b)``, b = J A^-1 g."""
    Ainv = np.linalg.inv(A)
    b = J @ Ainv @ g
    Lam = np.linalg.pinv(J @ Ainv @ J.T)
    return J.T @ Lam @ (edd - b)


def corrected_osc_sign(J: FloatArray, A: FloatArray, g: FloatArray, edd: FloatArray) -> FloatArray:
    """Eq. (19)/(24) with the sign of eq. (17): ``tau = J^T Lambda (edd* + b)``."""
    Ainv = np.linalg.inv(A)
    b = J @ Ainv @ g
    Lam = np.linalg.pinv(J @ Ainv @ J.T)
    return J.T @ Lam @ (edd + b)


def damped_projector_velocity(stack: Stack, damping: float) -> tuple[FloatArray, list[FloatArray]]:
    r"""The damped recursion with projectors from the damped inverse (binary
    activations): :math:`M = J_iP_{i-1}`, :math:`\dot q_i = \dot q_{i-1} +
    M^\#(r_i - J_i\dot q_{i-1})`, :math:`P_i = P_{i-1} - M^\#M`."""
    n = stack.n
    dq = np.zeros(n)
    P = np.eye(n)
    projs = []
    for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
        Ji, ri = _active(J, r, h)
        M = Ji @ P
        X = _pinv(M, float(np.linalg.norm(J)), damping)
        dq = dq + X @ (ri - Ji @ dq)
        P = P - X @ M
        P = 0.5 * (P + P.T)
        projs.append(P.copy())
    return dq, projs


def printed_recursion_velocity(stack: Stack) -> tuple[FloatArray, list[FloatArray]]:
    """Eq. (16) with its printed projector recursion ``P^i = P^{i-1} - J_i^{P(+)} J_i``."""
    n = stack.n
    dq = np.zeros(n)
    P = np.eye(n)
    projs = []
    for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
        Ji, ri = _active(J, r, h)
        if Ji.shape[0] == 0:
            projs.append(P.copy())
            continue
        Pi = 0.5 * (P + P.T)
        ev = np.linalg.eigvalsh(Pi)
        if ev.min() < -1e-9 or ev.max() > 1 + 1e-9:
            raise PropertyFailure(
                f"printed recursion left [0, 1]: eigenvalues {ev.min():.3g}..{ev.max():.3g}"
            )
        X = continuous_inverse_right(Ji, np.clip(Pi, -np.inf, np.inf), sym_tol=1e-6, eig_tol=1e-6)
        dq = dq + X @ (ri - Ji @ dq)
        P = P - X @ Ji
        projs.append(P.copy())
    return dq, projs


# ------------------------------------------------------------------ properties
VelocitySolve = Callable[[Stack], tuple[FloatArray, list[FloatArray]]]


def _scale(stack: Stack) -> float:
    return max(1.0, max(float(np.linalg.norm(J)) for J in stack.Js))


def check_binary_agreement(
    solve: VelocitySolve, stack: Stack, tol: float = 1e-8, damping: float = 0.0
) -> dict[str, float]:
    """At binary activations the solver equals the independent reference hierarchy,
    command and every projector (``damping``: the damped reference, whose projectors are
    the exact ones)."""
    dq, projs = solve(stack)
    dq_ref, projs_ref = reference_velocity(stack, damping)
    err = float(np.abs(dq - dq_ref).max())
    perr = (
        max(float(np.abs(P - Q).max()) for P, Q in zip(projs, projs_ref, strict=False))
        if projs
        else 0.0
    )
    scale = 1.0 + float(np.abs(dq_ref).max())
    if err > tol * scale * _scale(stack) ** 2 or perr > tol * _scale(stack) ** 2:
        _fail(
            "differs from the stacked-Jacobian reference hierarchy", dq_err=err, projector_err=perr
        )
    return {"dq_err": err, "projector_err": perr}


def check_projectors(solve: VelocitySolve, stack: Stack, tol: float = 1e-9) -> dict[str, float]:
    """Every level's projector is symmetric, with eigenvalues in [0, 1], and
    ``0 <= P_i <= P_{i-1}`` (each level only removes freedom)."""
    _, projs = solve(stack)
    prev = np.eye(stack.n)
    worst = {"asymmetry": 0.0, "eig_min": 1.0, "eig_max": 0.0, "monotone": 0.0}
    for i, P in enumerate(projs):
        asym = float(np.abs(P - P.T).max())
        ev = np.linalg.eigvalsh(0.5 * (P + P.T))
        mono = float(np.linalg.eigvalsh(0.5 * ((prev - P) + (prev - P).T)).min())
        worst["asymmetry"] = max(worst["asymmetry"], asym)
        worst["eig_min"] = min(worst["eig_min"], float(ev.min()))
        worst["eig_max"] = max(worst["eig_max"], float(ev.max()))
        worst["monotone"] = min(worst["monotone"], mono)
        if asym > tol or ev.min() < -tol or ev.max() > 1 + tol or mono < -tol:
            _fail(
                f"projector of level {i} is not symmetric in [0, 1] under the one above",
                asymmetry=asym,
                eig_min=float(ev.min()),
                eig_max=float(ev.max()),
                monotone=mono,
            )
        prev = P
    return worst


def check_strict_priority(
    solve: VelocitySolve, stack: Stack, rng_seed: int = 0, check_met: bool = True
) -> dict[str, float]:
    """At binary activations, what a level achieves does not depend on what the levels
    below ask; when the stacked active rows are independent, every level is met exactly
    (not checked with ``check_met=False``: a damped law meets no level exactly)."""
    rng = np.random.default_rng(rng_seed)
    dq, _ = solve(stack)
    worst_change = 0.0
    for i in range(1, len(stack.Js)):
        other = stack.with_ref(i, stack.refs[i] + rng.standard_normal(stack.refs[i].shape))
        dq2, _ = solve(other)
        for j in range(i):
            Jj, _ = _active(stack.Js[j], stack.refs[j], stack.hs[j])
            change = float(np.abs(Jj @ (dq2 - dq)).max(initial=0.0))
            worst_change = max(worst_change, change)
            if change > 1e-8 * _scale(stack) ** 2 * (1 + float(np.abs(dq).max())):
                _fail(f"level {j} changes when level {i} asks something else", change=change)
    rows = np.vstack(
        [_active(J, r, h)[0] for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True)]
    )
    met = 0.0
    if not check_met:
        return {"max_change_upper": worst_change, "feasible_residual": met}
    if rows.shape[0] <= stack.n and np.linalg.matrix_rank(rows, tol=1e-6) == rows.shape[0]:
        for J, r, h in zip(stack.Js, stack.refs, stack.hs, strict=True):
            Ji, ri = _active(J, r, h)
            met = max(met, float(np.abs(Ji @ dq - ri).max(initial=0.0)))
        if met > 1e-7 * _scale(stack) ** 2:
            _fail("a feasible level is not met", residual=met)
    return {"max_change_upper": worst_change, "feasible_residual": met}


def check_dynamic_consistency(
    solve_tau: Callable[[Stack, FloatArray], FloatArray], stack: Stack, A: FloatArray
) -> dict[str, float]:
    """A lower level's torque does not change a higher level's task acceleration:
    changing ``r_i`` changes ``tau`` by ``d tau`` with ``J_j A^{-1} d tau = 0`` for j < i."""
    rng = np.random.default_rng(1)
    Ainv = np.linalg.inv(A)
    tau = solve_tau(stack, A)
    worst = 0.0
    for i in range(1, len(stack.Js)):
        tau2 = solve_tau(
            stack.with_ref(i, stack.refs[i] + rng.standard_normal(stack.refs[i].shape)), A
        )
        for j in range(i):
            Jj, _ = _active(stack.Js[j], stack.refs[j], stack.hs[j])
            d = float(np.abs(Jj @ Ainv @ (tau2 - tau)).max(initial=0.0))
            worst = max(worst, d)
            if d > 1e-7 * _scale(stack) ** 2 * np.linalg.cond(A):
                _fail(f"level {i} changes the acceleration of level {j}", change=d)
    return {"max_upper_acceleration_change": worst}


def check_osc_agreement(
    solve_tau: Callable[[Stack, FloatArray], FloatArray], stack: Stack, A: FloatArray
) -> dict[str, float]:
    """At binary activations the torque equals the classical operational-space law (21)."""
    tau = solve_tau(stack, A)
    ref = reference_osc(stack, A)
    err = float(np.abs(tau - ref).max())
    tol = 1e-7 * (1 + float(np.abs(ref).max())) * np.linalg.cond(A) * _scale(stack) ** 2
    if err > tol:
        _fail("differs from the operational-space hierarchy (21)", err=err, tol=tol)
    return {"err": err}


def check_task_acceleration(
    law: Callable[[FloatArray, FloatArray, FloatArray, FloatArray], FloatArray],
    J: FloatArray,
    A: FloatArray,
    g: FloatArray,
    edd: FloatArray,
) -> dict[str, float]:
    """One task at h = 1 with gravity g folded in b (eq. (17)): the law realises edd*,
    ``J A^{-1} (tau - g) = edd*``."""
    tau = law(J, A, g, edd)
    achieved = J @ np.linalg.solve(A, tau - g)
    err = float(np.abs(achieved - edd).max())
    if err > 1e-7 * (1 + float(np.abs(edd).max())) * np.linalg.cond(A):
        _fail("the task acceleration is not realised", err=err)
    return {"err": err}


def check_paths_agree(fast: Any, ref: Any, stack: Stack, rel: float = 1e-12) -> dict[str, float]:
    """Two solvers of the same law (the compiled path and the NumPy reference) give the
    same dq, every projector and, with the stack's inertia, the same tau, to ``rel``
    relative to the size of the answer."""
    tasks = stack.tasks()
    a, b = fast.solve_velocity(tasks), ref.solve_velocity(tasks)
    scale = 1.0 + float(np.abs(b.dq).max())
    worst = {"dq": float(np.abs(a.dq - b.dq).max()) / scale, "projectors": 0.0, "tau": 0.0}
    for P, Q in zip(a.projectors, b.projectors, strict=True):
        worst["projectors"] = max(worst["projectors"], float(np.abs(P - Q).max()))
    A = stack.A if stack.A is not None else np.eye(stack.n)
    ta, tb = fast.solve_torque(tasks, A).tau, ref.solve_torque(tasks, A).tau
    worst["tau"] = float(np.abs(ta - tb).max()) / (1.0 + float(np.abs(tb).max()))
    if max(worst.values()) > rel * _scale(stack) ** 2:
        _fail("the compiled path differs from the NumPy reference", **worst)
    return worst
