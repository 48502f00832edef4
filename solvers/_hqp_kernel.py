"""Numba kernel of the HQP cascade's steps that call no backend (see :mod:`.hqp`).

Imported on first use only (it imports Numba); ``nopython``, cached on disk. It runs
the cascade of :meth:`~contopt.solvers.hqp.HqpSolver._solve` on the normalised rows of
a :class:`~contopt.solvers.qpstack.StackRows` as long as no level needs the backend --
levels without rows, levels already determined, inequality levels met by the current
point, task levels whose least squares over the remaining freedom meets the rows kept
from above -- with the same checks, and gives up (:data:`NEEDS_BACKEND`) at the first
level that does, or when a check fails: the Python cascade then computes the step from
the start (and raises its named errors). Status codes of the levels: :data:`EMPTY`,
:data:`DETERMINED`, :data:`SATISFIED`, :data:`LEAST_SQUARES`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

EMPTY, DETERMINED, SATISFIED, LEAST_SQUARES = 0, 1, 2, 3
OK, NEEDS_BACKEND = 0, 1


@njit(cache=True)
def _widen(Cx, la, ua, margin):  # type: ignore[no-untyped-def]
    for j in range(Cx.size):
        t = margin * (1.0 + abs(Cx[j]))
        if Cx[j] - t < la[j]:
            la[j] = Cx[j] - t
        if Cx[j] + t > ua[j]:
            ua[j] = Cx[j] + t


@njit(cache=True)
def _within(Cx, la, ua):  # type: ignore[no-untyped-def]
    for j in range(Cx.size):
        if not (la[j] <= Cx[j] and Cx[j] <= ua[j]):
            return False
    return True


@njit(cache=True)
def evaluate(W, lo, up, e_off, c_off, me, x, tol):  # type: ignore[no-untyped-def]
    """:meth:`~contopt.solvers.qpstack.StackRows.evaluate`: per level at ``x``,
    ``(||E x - e||, ||violation||, scale, act)`` with ``act`` the indicators of the
    inequality rows at (or beyond) a bound within ``tol``."""
    nlev = e_off.size - 1
    mc = W.shape[0] - me
    R = W @ x
    gap = np.minimum(R - lo, up - R)
    top = 0.0
    for j in range(R.size):
        top = max(top, abs(R[j]))
    eq = np.zeros(nlev)
    vi = np.zeros(nlev)
    scale = np.zeros(nlev)
    for i in range(nlev):
        se = 0.0
        for j in range(e_off[i], e_off[i + 1]):
            g = min(gap[j], 0.0)
            se += g * g
        sv = 0.0
        for j in range(me + c_off[i], me + c_off[i + 1]):
            g = min(gap[j], 0.0)
            sv += g * g
        eq[i] = np.sqrt(se)
        vi[i] = np.sqrt(sv)
        rows = (e_off[i + 1] - e_off[i]) + (c_off[i + 1] - c_off[i])
        scale[i] = np.sqrt(float(rows)) * (1.0 + top)
    act = np.zeros(mc)
    for j in range(mc):
        act[j] = 1.0 if gap[me + j] <= tol * (1.0 + abs(R[me + j])) else 0.0
    return eq, vi, scale, act


@njit(cache=True)
def cascade(W, lo, up, e_off, c_off, me, factors, rcond, tol, margin, damping, M):  # type: ignore[no-untyped-def]
    """``(status, x, level_status, per_level, act)``; ``per_level`` (5, levels) holds
    the rows ``optimum, eq, vi, scale, cond`` (one array: each returned array costs a
    boxing, about 0.4 us, at every step).

    ``W, lo, up, e_off, c_off, me, factors``: the StackRows (normalised); ``rcond``,
    ``tol``, ``margin``, ``damping``: the solver's; ``M``: the damping metric (I, or
    ``L^T`` at torque level). ``act``: the active-row indicators of ``W``'s inequality
    rows (``StackRows.evaluate``); ``cond``: each task level's condition number at the
    lock's rank (0: none)."""
    n = W.shape[1]
    nlev = factors.size
    x = np.zeros(n)
    V = np.zeros((0, n))
    N = np.eye(n)
    mc = W.shape[0] - me
    la = lo[me:].copy()
    ua = up[me:].copy()
    per = np.zeros((5, nlev))
    optimum = per[0]
    cond = per[4]
    status = np.zeros(nlev, dtype=np.int64)
    act = np.zeros(mc)
    solved = 0
    for i in range(nlev):
        e0, e1 = e_off[i], e_off[i + 1]
        c0, c1 = c_off[i], c_off[i + 1]
        nme, nmo = e1 - e0, c1 - c0
        if nme == 0 and nmo == 0:
            status[i] = EMPTY
            continue
        if N.shape[1] == 0:
            status[i] = DETERMINED
            continue
        if nme == 0:
            C = W[me + c0 : me + c1]
            Cx = C @ x
            if _within(Cx, lo[me + c0 : me + c1], up[me + c0 : me + c1]):
                status[i] = SATISFIED
                _widen(Cx, la[c0:c1], ua[c0:c1], margin)
                continue
            return NEEDS_BACKEND, x, status, per, act
        if nmo != 0:
            return NEEDS_BACKEND, x, status, per, act
        E = np.ascontiguousarray(W[e0:e1])
        e = lo[e0:e1]
        EN = E @ N
        u, s, vt = np.linalg.svd(EN, full_matrices=True)
        lock_tol = rcond * np.sqrt(np.sum(E * E))
        k = 0
        for j in range(s.size):
            if s[j] > lock_tol:
                k += 1
        if k > 0:
            cond[i] = s[0] / s[k - 1]
        b = e - E @ x
        if damping == 0.0:
            coef = (np.ascontiguousarray(u[:, :k].T) @ b) / s[:k]
            z = np.ascontiguousarray(vt[:k].T) @ coef
            D = np.zeros((0, n))
        else:
            D = (damping * factors[i]) * M
            DN = D @ N
            A = np.zeros((nme + n, N.shape[1]))
            A[:nme] = EN
            A[nme:] = DN
            rhs = np.zeros(nme + n)
            rhs[:nme] = b
            z = np.linalg.lstsq(A, rhs)[0]
        x_new = x + N @ z
        if c0 > 0:
            Cx = W[me : me + c0] @ x_new
            if not _within(Cx, la[:c0], ua[:c0]):
                return NEEDS_BACKEND, x, status, per, act
        # the level's costs at x and x_new, and their tolerance scale (_level_cost)
        r0 = E @ x - e
        r1 = E @ x_new - e
        rho0 = np.sqrt(np.sum(r0 * r0))
        rho1 = np.sqrt(np.sum(r1 * r1))
        big = max(np.abs(r0).max(), np.abs(r1).max())
        lscale = np.sqrt(float(nme)) * (1.0 + big)
        cost_new = rho1
        if damping > 0.0:
            dd = D @ (x_new - x)
            cost_new = np.hypot(rho1, np.sqrt(np.sum(dd * dd)))
        if not cost_new <= rho0 + tol * lscale:
            return NEEDS_BACKEND, x, status, per, act
        x = x_new
        optimum[i] = rho1
        status[i] = LEAST_SQUARES
        solved += 1
        if c1 > 0:
            _widen(W[me : me + c1] @ x, la[:c1], ua[:c1], margin)
        if k > 0:
            Vn = np.zeros((V.shape[0] + k, n))
            Vn[: V.shape[0]] = V
            Vn[V.shape[0] :] = np.ascontiguousarray(vt[:k]) @ np.ascontiguousarray(N.T)
            V = Vn
            N = N @ np.ascontiguousarray(vt[k:].T)
    if solved > 0 and N.shape[1] > 0:  # the final least-norm level needs the backend
        return NEEDS_BACKEND, x, status, per, act
    eq, vi, scale, act = evaluate(W, lo, up, e_off, c_off, me, x, tol)
    per[1] = eq
    per[2] = vi
    per[3] = scale
    for i in range(nlev):
        if status[i] == DETERMINED:
            optimum[i] = np.hypot(eq[i], vi[i])
        if not np.hypot(eq[i], vi[i]) <= optimum[i] + tol * scale[i]:
            return NEEDS_BACKEND, x, status, per, act
    return OK, x, status, per, act
