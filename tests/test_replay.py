"""Every failed run explained: the failed QP saved, replayed on its backend alone, and
the failure's cause (``backend``, ``contopt settings``, ``contopt``) recorded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import contopt
from contopt.exceptions import SolverError
from contopt.solvers import replay
from contopt.solvers.qp import make_qp

DATA = Path(__file__).parent / "data"


def _need(name: str) -> None:
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")


def _box_qp(rng: np.random.Generator) -> dict:
    """min |F z - f|^2 on a box, well-conditioned: every backend solves it."""
    F, f = rng.standard_normal((6, 4)), 3.0 * rng.standard_normal(6)
    G = np.eye(4)
    return make_qp(F, f, np.zeros((0, 4)), np.zeros(0), G, -np.ones(4), np.ones(4)).as_dict()


def test_a_qp_the_backend_solves_alone_is_contopts_failure() -> None:
    _need("hqp-daqp")
    solver = contopt.make_solver("hqp-daqp")
    exc = SolverError(
        "hqp-daqp: level 1: a check of the cascade", problem=_box_qp(np.random.default_rng(1))
    )
    why = replay.explain(exc, solver)
    assert why["failure_cause"] == "contopt"
    assert why["backend"] == "daqp" and why["problem"] is not None


def test_settings_that_make_the_backend_fail_are_contopts_settings() -> None:
    _need("hqp-daqp")
    solver = contopt.make_solver("hqp-daqp", iter_limit=1)
    why = replay.explain(SolverError("x", problem=_box_qp(np.random.default_rng(2))), solver)
    assert why["failure_cause"] == "contopt settings", why
    assert "exitflag" in why["failure_replay"] and why["failure_defaults"] == "found"


def test_a_failure_without_a_qp_is_contopts() -> None:
    why = replay.explain(SolverError("linear algebra failed"), contopt.make_solver("pinv"))
    assert why == {"failure_cause": "contopt", "problem": None}


def test_a_backends_own_failure_is_saved_and_replays(tmp_path: Path) -> None:
    """exp2 at time scale 0.3 (the quick report's): ProxQP runs to its iteration limit
    on level 2 at t = 1.63 s, with contopt's settings and with its own defaults."""
    pytest.importorskip("mujoco")
    _need("hqp-proxqp")
    from contopt.sim.runner import simulate

    res = simulate("exp2", "hqp-proxqp", "velocity", duration_scale=0.3, duration=1.7, out=tmp_path)
    m = res.metrics
    assert m["failed"] and "PROXQP_MAX_ITER_REACHED" in m["failed"]
    assert m["failure_cause"] == "backend", m
    saved = tmp_path / "failed_qp.npz"
    problem, meta = replay.load(saved)
    assert meta["backend"] == "proxqp" and meta["failure_cause"] == "backend"
    cmd = [sys.executable, "-m", "contopt.solvers.replay", str(saved)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "PROXQP_MAX_ITER_REACHED" in p.stdout, p.stdout + p.stderr
    p = subprocess.run([*cmd, "--defaults"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "its own defaults: failed" in p.stdout, p.stdout + p.stderr


def test_the_replay_command_names_a_bad_file(tmp_path: Path) -> None:
    bad = tmp_path / "failed_qp.npz"
    bad.write_bytes(b"not an npz")
    cmd = [sys.executable, "-m", "contopt.solvers.replay", str(bad)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and str(bad) in p.stderr and "Traceback" not in p.stderr


def test_a_qp_the_backends_defaults_solve_is_solved_by_the_law() -> None:
    """The least-norm level of an undamped exp2 step (saved from a full-length report):
    DAQP at contopt's primal_tol 1e-9 calls it infeasible (exit flag -1), its own
    defaults solve it to 4e-17; the cascade's last attempt takes the defaults' answer,
    checked, so the run does not fail by contopt's settings. Without the fallback the
    failure is there, and its cause is 'contopt settings'."""
    import contopt
    from contopt.exceptions import SolverError
    from contopt.solvers.qp import kkt_error, primal_error

    problem, meta = replay.load(DATA / "daqp_least_norm_exp2_undamped.npz")
    assert meta["failure_cause"] == "contopt settings"
    qp = replay._qp(problem)
    law = contopt.make_solver("hqp-daqp")
    res = law._solve_qp(("test",), qp, 2, "level 2")
    assert "defaults" in res.status
    assert primal_error(qp, res.z) <= 1e-9 and kkt_error(qp, res.z, 1e-7) <= 1e-7
    strict = contopt.make_solver("hqp-daqp", defaults_fallback=False)
    with pytest.raises(SolverError) as info:
        strict._solve_qp(("test",), qp, 2, "level 2")
    assert replay.explain(info.value, strict)["failure_cause"] == "contopt settings"


def test_the_defaults_fallback_keeps_only_an_optimum() -> None:
    """The last try with the backend's own defaults keeps its answer only at a KKT point
    of the QP (a feasible point a looser default stops at is not the level's answer),
    whatever the law's check_kkt."""
    import contopt
    from contopt.solvers.qp import kkt_error

    rng = np.random.default_rng(3)
    law = contopt.make_solver("hqp-osqp")
    assert not law.check_kkt
    taken = 0
    for _ in range(40):
        F = rng.standard_normal((6, 5))
        G = rng.standard_normal((4, 5))
        qp = make_qp(F, rng.standard_normal(6), np.zeros((0, 5)), np.zeros(0), G,
                     -0.1 * np.ones(4), 0.1 * np.ones(4))  # fmt: skip
        res = law._with_defaults(qp)
        if res is not None:
            taken += 1
            assert kkt_error(qp, res.z, law.tol) <= law.tol
    assert taken < 40  # OSQP's defaults stop short of the optimum on some of them
