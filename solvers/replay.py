r"""A failed QP, saved and replayed on its backend: whose failure it is.

When a QP law (``hqp-*``, ``wqp-*``) fails in a run, the QP it could not solve travels
in the :class:`~contopt.exceptions.SolverError` (``problem``: the least-squares form
:math:`\min \|Fz - f\|^2` s.t. :math:`A_{eq}z = b_{eq}`, :math:`l \le Gz \le u`, and its
Hessian form :math:`H = F^\top F`, :math:`g = -F^\top f`). :func:`explain` replays it
twice, each call cold and alone:

1. with contopt's backend adapter and the law's settings (the call that failed, without
   the cascade around it), judged by contopt's checks (:func:`~.qp.primal_error`,
   :func:`~.qp.kkt_error` at the backend's declared tolerance);
2. through ``qpsolvers.solve_problem`` with the backend's *own defaults* (what that
   backend's users would write), judged the same way.

``failure_cause`` is then ``"backend"`` when both fail (the backend cannot solve this
QP, with contopt's settings or its own), ``"contopt settings"`` when only the first
fails (contopt's choice of settings made it fail), ``"contopt"`` when the first solves
it (the failure came from contopt's cascade around the call: its checks, retries or
cost comparisons), and ``"contopt"`` as well for a failure that carries no QP (linear
algebra, a non-finite command). :func:`save` writes the QP and the verdicts to
``failed_qp.npz`` in the run's folder, and

.. code-block:: bash

    python -m contopt.solvers.replay runs/<run>/failed_qp.npz [--defaults]

replays it on the backend and prints its status.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from contopt.exceptions import ContoptError, SolverError
from contopt.solvers.qp import LevelQP, kkt_error, make_qp, primal_error, quadratic

#: The arrays of a saved QP (:meth:`~.qp.LevelQP.as_dict`).
ARRAYS = ("F", "f", "Aeq", "beq", "G", "l", "u")


def _qp(problem: dict[str, Any]) -> LevelQP:
    a = {k: np.asarray(problem[k], dtype=float) for k in ARRAYS}
    nz = a["F"].shape[1]
    Aeq = a["Aeq"].reshape(-1, nz)
    G = a["G"].reshape(-1, nz)
    return make_qp(a["F"], a["f"], Aeq, a["beq"], G, a["l"], a["u"])


def _judged(qp: LevelQP, z: Any, reported: bool, status: str, tol: float) -> dict[str, Any]:
    """A replay's outcome: solved only if finite, feasible and a KKT point to ``tol``."""
    if z is None or not np.isfinite(z).all():
        return {"solved": False, "status": f"{status} (no finite point)"}
    z = np.asarray(z, dtype=float)
    primal, kkt = primal_error(qp, z), kkt_error(qp, z, tol)
    certified = primal <= tol and kkt <= tol
    if certified and not reported:
        status = f"{status}, at a KKT point (the law's rescue=True would take it)"
    solved = bool(reported and certified)
    return {"solved": solved, "status": status, "primal_error": primal, "kkt_error": kkt}


def replay_adapter(
    problem: dict[str, Any], backend: str, settings: dict[str, Any]
) -> dict[str, Any]:
    """The QP on contopt's adapter of ``backend`` with ``settings``, cold."""
    from contopt.solvers.backends import TOLERANCES, make_backend

    qp = _qp(problem)
    tol = TOLERANCES.get(backend, 1e-6)
    try:
        res = make_backend(backend, **settings).solve(("replay",), qp, False)
    except Exception as exc:
        return {"solved": False, "status": f"raised {type(exc).__name__}: {exc}"}
    return _judged(qp, res.z, res.ok, str(res.status), tol)


def solve_with_defaults(qp: LevelQP, backend: str) -> tuple[Any, bool, str]:
    """``qp`` through ``qpsolvers.solve_problem`` with ``backend``'s own defaults (what
    that backend's users would write): ``(x, found, status)``; ``x`` None when
    qpsolvers cannot reach the backend or the call raises."""
    try:
        import qpsolvers
    except ImportError:
        return None, False, "not replayed: qpsolvers is not installed"
    if backend not in qpsolvers.available_solvers:
        return None, False, f"not replayed: qpsolvers cannot reach {backend!r}"
    H, g = quadratic(qp)
    fu, fl = np.isfinite(qp.u), np.isfinite(qp.l)
    G = np.vstack([qp.G[fu], -qp.G[fl]])
    h = np.concatenate([qp.u[fu], -qp.l[fl]])
    A, b = (qp.Aeq, qp.beq) if qp.meq else (None, None)
    prob = qpsolvers.Problem(H, g, G if G.shape[0] else None, h if G.shape[0] else None, A, b)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(prob, solver=backend)
    except Exception as exc:  # noqa: BLE001 - a backend's own failure, reported
        return None, False, f"raised {type(exc).__name__}: {exc}"
    return sol.x, bool(sol.found), "found" if sol.found else "not found"


def replay_defaults(problem: dict[str, Any], backend: str) -> dict[str, Any]:
    """The QP through ``qpsolvers.solve_problem`` with the backend's own defaults."""
    from contopt.solvers.backends import TOLERANCES

    qp = _qp(problem)
    x, found, status = solve_with_defaults(qp, backend)
    if x is None and not found and status.startswith(("not replayed", "raised")):
        return {"solved": False, "status": status}
    return _judged(qp, x, found, status, TOLERANCES.get(backend, 1e-6))


def explain(exc: BaseException, solver: Any) -> dict[str, Any]:
    """``failure_cause`` and the replays of the QP a law's failure carries (see the
    module docstring); ``problem`` is the QP (None when the failure carries none)."""
    backend = getattr(getattr(solver, "backend", None), "name", None)
    problem = getattr(exc, "problem", None) if isinstance(exc, SolverError) else None
    if not isinstance(problem, dict) or not all(k in problem for k in ARRAYS) or not backend:
        return {"failure_cause": "contopt", "problem": None}
    settings = dict(getattr(solver.backend, "settings", {}))
    if getattr(solver.backend, "auto_prox", False):
        settings.pop("eps_prox", None)  # chosen per QP, as the law did
    if hasattr(solver.backend, "regularisation"):
        settings["regularisation"] = solver.backend.regularisation
    own = replay_adapter(problem, backend, settings)
    defaults = replay_defaults(problem, backend)
    if own["solved"]:
        cause = "contopt"
    elif defaults["solved"]:
        cause = "contopt settings"
    else:
        cause = "backend"
    return {
        "failure_cause": cause,
        "failure_replay": own["status"],
        "failure_defaults": defaults["status"],
        "problem": problem,
        "backend": backend,
        "settings": settings,
        "message": str(exc),
    }


def save(path: str | Path, explained: dict[str, Any]) -> Path:
    """Write the QP of :func:`explain` and its verdicts to ``path`` (``.npz``)."""
    problem = explained["problem"]
    meta = {k: v for k, v in explained.items() if k != "problem"}
    p = Path(path)
    arrays: dict[str, Any] = {k: np.asarray(problem[k], dtype=float) for k in ARRAYS}
    arrays["meta"] = np.array(json.dumps(meta, default=str))
    np.savez_compressed(p, **arrays)
    return p


def load(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The QP and the verdicts saved by :func:`save`."""
    from contopt.exceptions import InputError

    try:
        with np.load(path, allow_pickle=False) as z:
            problem = {k: z[k] for k in ARRAYS}
            meta = json.loads(str(z["meta"]))
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(str(path), "a failed_qp.npz written by a contopt run", str(exc)) from exc
    return problem, meta


def main(argv: list[str] | None = None) -> int:
    """``python -m contopt.solvers.replay FILE [--defaults]``: the backend's status."""
    ap = argparse.ArgumentParser(
        prog="python -m contopt.solvers.replay",
        description="Replay a run's failed QP (failed_qp.npz) on its backend.",
    )
    ap.add_argument("file", help="failed_qp.npz of a run folder")
    ap.add_argument(
        "--defaults",
        action="store_true",
        help="through qpsolvers with the backend's own defaults, not contopt's settings",
    )
    args = ap.parse_args(argv)
    try:
        problem, meta = load(args.file)
        backend = meta["backend"]
        if args.defaults:
            out = replay_defaults(problem, backend)
            how = f"{backend} through qpsolvers, its own defaults"
        else:
            out = replay_adapter(problem, backend, meta.get("settings", {}))
            how = f"{backend} with the run's settings {meta.get('settings', {})}"
    except ContoptError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    print(f"{how}: {'solved' if out['solved'] else 'failed'}: {out['status']}")
    for key in ("primal_error", "kkt_error"):
        if key in out:
            print(f"  {key} = {out[key]:.3g}")
    print(f"recorded in the run: cause {meta.get('failure_cause')!r}: {meta.get('message')}")
    return 0 if out["solved"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
