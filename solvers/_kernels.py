"""Numba kernels of the compiled continuous hierarchy (see :mod:`.compiled`).

Imported on first use of the compiled path only (importing this module imports Numba).
Every function is ``nopython`` and cached on disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _chol_inv(G):  # type: ignore[no-untyped-def]
    """Inverse of a symmetric positive definite G by Cholesky; (inverse, ok)."""
    k = G.shape[0]
    L = np.zeros((k, k))
    for j in range(k):
        s = G[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return L, False
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, k):
            t = G[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / L[j, j]
    Li = np.zeros((k, k))
    for i in range(k):
        Li[i, i] = 1.0 / L[i, i]
        for j in range(i):
            t = 0.0
            for p in range(j, i):
                t -= L[i, p] * Li[p, j]
            Li[i, j] = t / L[i, i]
    Gi = np.zeros((k, k))
    for i in range(k):
        for j in range(i + 1):
            t = 0.0
            for p in range(i, k):
                t += Li[p, i] * Li[p, j]
            Gi[i, j] = t
            Gi[j, i] = t
    return Gi, True


@njit(cache=True)
def _pinv(M, tol, lam, gram_cond):  # type: ignore[no-untyped-def]
    """``(damped inverse, row-space projector)`` of a small matrix M (r, c): (c, r) and
    (c, c). Through the Gram matrix when it is well conditioned (the projector is then
    ``M^+ M``, exact to about 1e-12); through the SVD otherwise, the projector from the
    orthonormal rows kept, ``V_k V_k^T`` (``M^+ M`` carries errors of eps * cond(M))."""
    r, c = M.shape
    wide = r <= c
    G = M @ M.T if wide else M.T @ M
    Gi, ok = _chol_inv(G)
    if ok:
        tr = 0.0
        for i in range(G.shape[0]):
            tr += G[i, i]
        g = np.sqrt(np.sum(Gi * Gi))
        if g * max(gram_cond * tr, tol * tol) < 1.0:
            X0 = M.T @ Gi if wide else Gi @ M.T
            if lam == 0.0:
                return X0, X0 @ M
            Gd = G.copy()
            for i in range(G.shape[0]):
                Gd[i, i] += lam * lam
            Gdi, ok2 = _chol_inv(Gd)
            if ok2:
                Xd = M.T @ Gdi if wide else Gdi @ M.T
                return Xd, X0 @ M
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    invd = np.zeros(s.size)
    k = 0
    for i in range(s.size):
        if s[i] > tol:
            invd[i] = 1.0 / s[i] if lam == 0.0 else s[i] / (s[i] * s[i] + lam * lam)
            k += 1
    V = Vt.T.copy()
    Xd = (V * invd) @ U.T
    Vk = np.ascontiguousarray(V[:, :k])  # singular values sorted: the first k are kept
    return Xd, Vk @ Vk.T


@njit(cache=True)
def _subsets(part, full, h):  # type: ignore[no-untyped-def]
    """Every subset of the partial indices ``part`` (bit i of s: ``part[i]`` is in),
    with the indices ``full`` always in: the weights ``prod h (in) * prod (1 - h) (out)``
    (2^k,), the index rows (2^k, |full| + k), their lengths (2^k,)."""
    k = part.size
    n = 1 << k
    w = np.ones(n)
    idx = np.empty((n, full.size + k), dtype=np.int64)
    cnt = np.empty(n, dtype=np.int64)
    for s in range(n):
        idx[s, : full.size] = full
        q = full.size
        for i in range(k):
            if (s >> i) & 1:
                w[s] *= h[part[i]]
                idx[s, q] = part[i]
                q += 1
            else:
                w[s] *= 1.0 - h[part[i]]
        cnt[s] = q
    return w, idx, cnt


@njit(cache=True)
def _mix(B, hr, hc, tol, lam, coupling_tol, max_subsets, gram_cond):  # type: ignore[no-untyped-def]
    """``X = sum w_R w_S (D_R B D_S)^#`` (c, r) and ``Z = sum w_R w_S (D_R B D_S)^+ (D_R B
    D_S)`` (c, c), with the status (0, or 1: too many subsets)."""
    r, c = B.shape
    X = np.zeros((c, r))
    Z = np.zeros((c, c))
    pr = np.array([i for i in range(r) if 0.0 < hr[i] < 1.0], dtype=np.int64)
    fr = np.array([i for i in range(r) if hr[i] >= 1.0], dtype=np.int64)
    pc = np.array([j for j in range(c) if 0.0 < hc[j] < 1.0], dtype=np.int64)
    fc = np.array([j for j in range(c) if hc[j] >= 1.0], dtype=np.int64)
    kr, kc = pr.size, pc.size
    if kc == 0 and kr > 0 and fr.size + kr <= c:
        # mutually orthogonal active rows, full columns: the closed form
        act = np.concatenate((fr, pr))
        Bm = np.zeros((act.size, c))
        for a in range(act.size):
            for j in fc:
                Bm[a, j] = B[act[a], j]
        K = Bm @ Bm.T
        dmin = np.inf
        for a in range(act.size):
            dmin = min(dmin, K[a, a])
        off = 0.0
        for a in range(act.size):
            for b in range(act.size):
                if a != b:
                    off = max(off, K[a, b] * K[a, b])
        if off <= (coupling_tol * dmin) ** 2:
            for a in range(act.size):
                i = act[a]
                d2 = K[a, a]
                if d2 > tol * tol:
                    gd = hr[i] / (d2 + lam * lam)
                    g0 = hr[i] / d2
                    for j in range(c):
                        X[j, i] = gd * Bm[a, j]
                    for j in range(c):
                        for p in range(c):
                            Z[j, p] += g0 * Bm[a, j] * Bm[a, p]
            return X, Z, 0
    if kr + kc > 62 or (1 << (kr + kc)) > max_subsets:
        return X, Z, 1
    rw, ridx, rn = _subsets(pr, fr, hr)
    _, cidx, cn = _subsets(pc, fc, hc)  # the index rows once, not once per row subset
    for sa in range(rw.size):
        if rw[sa] == 0.0 or rn[sa] == 0:
            continue
        rows = ridx[sa, : rn[sa]]
        nrows = rows.size
        for sb in range(cn.size):
            # the row weight times each column factor in turn (the same products, to the
            # last bit, as when the weights were formed inside this loop)
            w = rw[sa]
            for j in range(pc.size):
                w *= hc[pc[j]] if (sb >> j) & 1 else 1.0 - hc[pc[j]]
            if w == 0.0 or cn[sb] == 0:
                continue
            cols = cidx[sb, : cn[sb]]
            ncols = cols.size
            M = np.empty((nrows, ncols))
            for a in range(nrows):
                for b in range(ncols):
                    M[a, b] = B[rows[a], cols[b]]
            Xd, Q = _pinv(M, tol, lam, gram_cond)
            for b in range(ncols):
                for a in range(nrows):
                    X[cols[b], rows[a]] += w * Xd[b, a]
            for a in range(ncols):
                for b in range(ncols):
                    Z[cols[a], cols[b]] += w * Q[a, b]
    return X, Z, 0


@njit(cache=True)
def _orthonormal_columns(J):  # type: ignore[no-untyped-def]
    m, n = J.shape
    if m < n:
        return False
    G = J.T @ J
    for i in range(n):
        G[i, i] -= 1.0
    return np.abs(G).max() < 1e-12


@njit(cache=True)
def _is_diagonal(P):  # type: ignore[no-untyped-def]
    n = P.shape[0]
    for i in range(n):
        for j in range(n):
            if i != j and P[i, j] != 0.0:
                return False
    return True


#: The smallest n for which the hierarchy takes :func:`_eigh_beside` (measured on the
#: scaling bench's chains with two joints in their bands: at n = 7 it cost 3 us more
#: than a full ``eigh``, at 14 the same, at 28 it saved 90 us of 174, at 56 265 of
#: 435). Below it every step is the full ``eigh`` of the NumPy reference, which keeps
#: the property suite's stacks (at most 6 joints) on the reference decomposition.
BESIDE_MIN_N = 16


@njit(cache=True)
def _eigh_beside(P, Wc):  # type: ignore[no-untyped-def]
    """``eigh(P)`` for a symmetric P equal to the identity on the orthogonal complement
    of ``range(Wc)`` (n, w), w < n: the eigen-pairs of the w x w matrix ``Q^T P Q``,
    ``Q`` an orthonormal basis of a w-dimensional space containing ``range(Wc)``, and
    eigenvalue 1 on the rest, ``Q_perp``. ``(sigma, U)``, the zeros first as in
    ``eigh``; eigenvalues ascending within ``Q``'s block, then the ones.

    A full ``eigh`` of n x n costs O(n^3) (174 us at n = 56 here); the SVD that gives
    ``[Q, Q_perp]`` costs O(n^2 w) (27 us at n = 56, w = 6). The pieces ignored, P's
    coupling between ``Q`` and ``Q_perp`` and its departure from I on ``Q_perp``, are
    rounding errors of the products that formed P (they are exactly zero in exact
    arithmetic, see :func:`hierarchy`)."""
    n, w = Wc.shape
    Uw, _, _ = np.linalg.svd(Wc, full_matrices=True)
    Q = np.ascontiguousarray(Uw[:, :w])
    Ps = Q.T @ P @ Q
    Ps = 0.5 * (Ps + Ps.T)
    s, V = np.linalg.eigh(Ps)
    U = np.empty((n, n))
    U[:, :w] = Q @ V
    U[:, w:] = Uw[:, w:]
    sigma = np.ones(n)
    sigma[:w] = s
    return sigma, U


@njit(cache=True)
def _span_add(Wb, wcount, J, h, lim):  # type: ignore[no-untyped-def]
    """Append the rows of J with ``h > 0`` (normalised; zero rows skipped) to the
    columns of ``Wb`` after the first ``wcount``; the new count, or -1 when it would
    pass ``lim`` (the span is then no longer tracked)."""
    for i in range(J.shape[0]):
        if not h[i] > 0.0:
            continue
        nrm = np.sqrt(np.sum(J[i] * J[i]))
        if nrm == 0.0:
            continue
        if wcount >= lim:
            return -1
        for j in range(J.shape[1]):
            Wb[j, wcount] = J[i, j] / nrm
        wcount += 1
    return wcount


@njit(cache=True)
def hierarchy(J_all, r_all, h_all, layout, fparams):  # type: ignore[no-untyped-def]
    """The continuous hierarchy (see :mod:`.compiled`): ``(dq, projectors, status)``.

    ``layout``: the L levels' row counts, L flags (the level has activations), then
    ``max_subsets``, ``keep_projectors``, ``n``, ``check_range`` (status OUT_OF_RANGE
    when a level's squared Frobenius norm is nonzero and outside [2^-128, 2^128]: the
    caller then scales it, see ``ProjectionSolver._in_range``); ``fparams``: ``rcond``,
    ``damping``, the coupling, snap and Gram tolerances.
    """
    L = (layout.size - 4) // 2
    sizes = layout[:L]
    has_h = layout[L : 2 * L]
    max_subsets = layout[2 * L]
    keep = layout[2 * L + 1] != 0
    n = layout[2 * L + 2]
    check_range = layout[2 * L + 3] != 0
    rcond, lam, coupling_tol, snap_tol, gram_cond = (
        fparams[0],
        fparams[1],
        fparams[2],
        fparams[3],
        fparams[4],
    )
    dq = np.zeros(n)
    projs = np.zeros((L if keep else 1, n, n))
    d = np.ones(n)
    diag_mode = True
    P = np.zeros((n, n))
    # Outside diag mode, P is the identity on the orthogonal complement of the span W of
    # the directions the levels so far acted on: e_j where d_j != 1 when diag mode ended,
    # and the rows of every later level with h > 0 (the range of Z lies in that span,
    # and a direction orthogonal to it and to a level's active rows keeps eigenvalue 1).
    # Its first ``wcount`` columns of Wb span W while W is tracked (wcount >= 0); with
    # n >= BESIDE_MIN_N and dim W <= n / 2, eigh(P) is _eigh_beside's.
    track = n >= BESIDE_MIN_N  # below it nothing reads W: no tracking cost
    Wb = np.zeros((n, n if track else 0))
    wcount = -1
    shrink = 1.0 / (1.0 + lam * lam)
    off = 0
    for lv in range(L):
        m = sizes[lv]
        J = np.ascontiguousarray(J_all[off : off + m])
        ref = r_all[off : off + m]
        h = h_all[off : off + m]
        off += m
        sq = np.sum(J * J)
        if check_range and not (2.0**-128 <= sq <= 2.0**128):
            if sq != 0.0 or np.any(J != 0.0):  # out of range, or underflowed to 0
                return dq, projs, 3
        resid = ref - J @ dq
        tol = rcond * np.sqrt(sq)
        # the shortcut's singular values are all 1: kept only below the cut-off (rcond of
        # 0.5 dropped a posture on the general path and not here)
        ortho = has_h[lv] == 0 and tol < 1.0 and _orthonormal_columns(J)
        if diag_mode:
            if ortho:
                dq += d * (J.T @ resid) * shrink
                d = np.zeros(n)
            else:
                X, Z, st = _mix(J, h, d, tol, lam, coupling_tol, max_subsets, gram_cond)
                if st != 0:
                    return dq, projs, st
                dq += X @ resid
                Pn = -Z
                for i in range(n):
                    Pn[i, i] += d[i]
                Pn = 0.5 * (Pn + Pn.T)
                if _is_diagonal(Pn):
                    d = np.diag(Pn).copy()
                else:
                    diag_mode = False
                    P = Pn
                    if track:
                        wcount = 0
                        for j in range(n):
                            if d[j] != 1.0:
                                Wb[j, wcount] = 1.0
                                wcount += 1
                        wcount = _span_add(Wb, wcount, J, h, n - 1)
        else:
            if ortho:
                dq += (P @ (J.T @ resid)) * shrink
                P = np.zeros((n, n))
                wcount = -1
            else:
                if 0 < wcount and 2 * wcount <= n:  # tracked: n >= BESIDE_MIN_N
                    sigma, U = _eigh_beside(P, Wb[:, :wcount])
                else:
                    sigma, U = np.linalg.eigh(P)
                if wcount > 0:
                    wcount = _span_add(Wb, wcount, J, h, n - 1)
                z = 0
                for i in range(n):
                    s = sigma[i]
                    if s < snap_tol:
                        s = 0.0
                    if s > 1.0 - snap_tol:
                        s = 1.0
                    sigma[i] = s
                    if s <= 0.0:
                        z += 1
                if z == n:
                    P = np.zeros((n, n))
                    wcount = -1
                else:
                    sig = sigma[z:].copy()
                    Uz = np.ascontiguousarray(U[:, z:])
                    B = J @ Uz
                    X, Z, st = _mix(B, h, sig, tol, lam, coupling_tol, max_subsets, gram_cond)
                    if st != 0:
                        return dq, projs, st
                    dq += Uz @ (X @ resid)
                    S = -Z
                    for i in range(sig.size):
                        S[i, i] += sig[i]
                    Pn = Uz @ S @ Uz.T
                    P = 0.5 * (Pn + Pn.T)
        if keep:
            if diag_mode:
                projs[lv] = np.diag(d)
            else:
                projs[lv] = P
    return dq, projs, 0


@njit(cache=True)
def inequality_rows(e, lower, upper, buf, lo_t, up_t, k, v, use_v, ref, h):  # type: ignore[no-untyped-def]
    """The activated rows of an inequality with finite bounds on both sides, written into
    ``ref`` and ``h`` (2m each: the lower rows, then the upper ones), as
    :meth:`contopt.compile.InequalityRows.rows` computes them: ``h = f_1(x)`` of eq. (33)
    with ``x = (lower - e) / buffer + 1`` (the upper side mirrored), ``ref = k (target -
    e) - v`` (``v``: the torque level's damping and drift terms, when ``use_v``)."""
    m = e.size
    for i in range(m):
        for side in range(2):
            j = i if side == 0 else m + i
            if side == 0:
                x = (lower[i] - e[i]) / buf[i] + 1.0
                r = k * (lo_t[i] - e[i])
            else:
                x = (e[i] - upper[i]) / buf[i] + 1.0
                r = k * (up_t[i] - e[i])
            if use_v:
                r -= v[i]
            ref[j] = r
            if x >= 1.0:
                h[j] = 1.0
            elif x > 0.0:
                h[j] = 0.5 * (1.0 + np.tanh(1.0 / (1.0 - x) - 1.0 / x))
            else:
                h[j] = 0.0
