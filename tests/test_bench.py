"""The benchmark code runs on a tiny configuration and writes its files (no timing checks)."""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import contopt
from contopt import bench
from contopt.bench.common import BenchConfig, Cell, Table
from contopt.bench.inverse import case_activation, case_matrix
from contopt.bench.stack import joint_setup, make_stack, run_stack
from contopt.cli import main as cli_main
from contopt.exceptions import InputError
from contopt.solution import Solution
from contopt.solvers import StackSolver

#: The solvers every installation has, and one QP solver when registered (the test checks
#: the benchmark code, not the backends: all of them would make it slow).
SOLVERS = ("continuous", "pinv") + tuple(
    s for s in ("hqp-daqp", "wqp-daqp") if s in contopt.available_solvers()
)
TINY = BenchConfig(**{**BenchConfig.tiny().__dict__, "solvers": SOLVERS})


@pytest.fixture
def fake_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """The runs benchmark's seam to the simulation (``contopt.sim.simulate`` and
    ``list_scenarios``): two scenarios, runs that print, and pinv's that raise."""
    import contopt.bench.runs as bench_runs

    def simulate(scenario: str, solver: str, **kw: Any) -> Any:
        print("noise on stdout")
        if solver == "pinv":
            raise RuntimeError("boom")
        metrics = {"step_time_median_s": 123e-6, "realtime_factor": 2.0, "diverged": False}
        return SimpleNamespace(metrics=metrics)

    monkeypatch.setattr(bench_runs, "simulate", simulate)
    monkeypatch.setattr(bench_runs, "list_scenarios", lambda: ["reach", "limits"])


def test_all_benchmarks_write_their_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fake_simulation: None
) -> None:
    assert bench.main([], out=str(tmp_path), repeat=2, config=TINY) == 0
    for name in ("inverse", "stack", "scaling", "runs"):
        for ext in ("csv", "md", "png"):
            assert (tmp_path / f"{name}.{ext}").stat().st_size > 0, (name, ext)
        with (tmp_path / f"{name}.csv").open() as fh:
            assert len(list(csv.DictReader(fh))) > 0
    readme = (tmp_path / "README.md").read_text()
    for link in ("(inverse.md)", "(stack.csv)", "(scaling.png)", "(runs.md)"):
        assert link in readme
    for field in ("seed: 20080519", "numpy", "BLAS threads", "OPENBLAS_CORETYPE", "contopt bench"):
        assert field in readme
    out = capsys.readouterr().out
    assert "noise on stdout" not in out  # the runs' output is swallowed
    assert "PASS" in out and "FAIL" not in out


def test_inverse_rows_per_form(tmp_path: Path) -> None:
    bench.main(["inverse"], out=str(tmp_path), config=TINY)
    with (tmp_path / "inverse.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    m = TINY.inverse_ms[0]
    ks = min(TINY.inverse_kmax, m) + 1
    assert len(rows) == len(TINY.inverse_ms) * 2 * ks * 3
    assert {r["form"] for r in rows} == {"library", "literal", "pinv"}
    assert max(float(r["rel_err_library_vs_literal"]) for r in rows) < 1e-8


def test_unknown_benchmark_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nope"):
        bench.main(["inverse", "nope"], out=str(tmp_path), config=TINY)
    assert not (tmp_path / "inverse.csv").exists()
    with pytest.raises(InputError):
        bench.main(["inverse"], out=str(tmp_path), repeat=0, config=TINY)


def test_cli_reports_unknown_benchmark(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["bench", "nope"]) == 2
    err = capsys.readouterr().err
    assert "error" in err and "nope" in err and len(err.strip().splitlines()) == 1


def test_failing_solver_is_recorded_not_raised() -> None:
    cfg = BenchConfig(**{**TINY.__dict__, "solvers": ("continuous", "no-such-solver")})
    res = run_stack(cfg)
    table = res.tables[0][1]
    row = next(r for r in table.rows if r[0] == "no-such-solver")
    (cell,) = set(row[1:])
    assert cell.startswith("error [")
    mark = cell.removeprefix("error ")
    assert any(n.startswith(f"{mark} no-such-solver: error: SolverNotAvailable") for n in res.notes)
    assert any(r["solver"] == "continuous" and r["status"] == "ok" for r in res.records)


@pytest.mark.parametrize("k", [0, 2, 4])
def test_stack_setup_puts_k_joints_in_their_bands(k: int) -> None:
    joints = joint_setup(7, k, np.random.default_rng(k))
    for t in (0, 50, 150):
        ineq = make_stack(joints, [], t, "velocity")[0]
        assert isinstance(ineq, contopt.Inequality)
        h = np.concatenate(ineq.activations())
        assert int(((h > 0) & (h < 1)).sum()) == k and not (h >= 1).any()


def test_inverse_cases() -> None:
    rng = np.random.default_rng(0)
    J = case_matrix(14, 7, "orthogonal", rng)
    G = J @ J.T
    i, j = np.nonzero(np.abs(G) > 1e-12)
    assert set((i % 7 == j % 7).tolist()) == {True}  # only rows i, i + 7 are coupled
    h = case_activation(14, 3, np.full(14, 0.5))
    assert (h[:3] == 0.5).all() and h[3:].sum() == (14 - 3) // 2


def test_table_and_cell_rendering() -> None:
    t = Table(["a", "b"], [["x|y", Cell.of([1e-6, 2e-6, 3e-6]).text()]])
    md = t.markdown().splitlines()
    assert len(md) == 3 and "x/y" in md[2] and "2.00" in md[2]
    assert Cell("error", message="error: " + "z" * 100).text(20).endswith("...")


def test_blas_threads_are_restored() -> None:
    from contopt.runtime.threads import _openblas_libraries, blas_threads

    before = [int(get()) for _, _, get in _openblas_libraries()]
    with blas_threads(1) as desc:
        assert "1" in desc
        assert all(int(get()) == 1 for _, _, get in _openblas_libraries())
    assert [int(get()) for _, _, get in _openblas_libraries()] == before
    with blas_threads(None) as desc:
        assert desc == "left as found"


class _Stuck(StackSolver):
    """Never returns from a step (like a backend stuck in compiled code) or kills the process."""

    name = "stuck"

    def __init__(self, how: str) -> None:
        self.how = how

    def solve_velocity(self, tasks: list) -> Solution:
        if self.how == "die":
            os._exit(3)
        time.sleep(600)
        raise AssertionError("unreachable")


def test_stuck_and_dying_solvers_are_recorded(monkeypatch: pytest.MonkeyPatch) -> None:
    real = contopt.make_solver

    def make(name: str, **kw: object) -> StackSolver:
        return _Stuck(name) if name in ("hang", "die") else real(name, **kw)

    monkeypatch.setattr(contopt, "make_solver", make)
    names = ("continuous", "hang", "pinv", "die")
    cfg = BenchConfig(**{**TINY.__dict__, "solvers": names, "stall_timeout": 1.0})
    t0 = time.monotonic()
    res = run_stack(cfg)
    assert time.monotonic() - t0 < 20
    for _, table in res.tables[:2]:  # the tables of every solver (then the ratio pairs alone)
        rows = {r[0]: r[1:] for r in table.rows}
        assert all(c.startswith("error [") for c in rows["hang"] + rows["die"])
    assert any("] hang: error: no answer within 1 s" in n for n in res.notes)
    assert any("die: error: the process died (exit code 3)" in n for n in res.notes)
    ok = [r for r in res.records if r["solver"] in ("continuous", "pinv")]
    assert ok and all(r["status"] == "ok" for r in ok)


def test_runs_through_the_simulation_seam(tmp_path: Path, fake_simulation: None) -> None:
    cfg = BenchConfig(**{**TINY.__dict__, "solvers": ("continuous", "pinv")})
    assert bench.main(["runs"], out=str(tmp_path), config=cfg) == 0
    with (tmp_path / "runs.csv").open() as fh:
        rows = {(r["scenario"], r["solver"]): r for r in csv.DictReader(fh)}
    assert set(rows) == {(s, n) for s in ("reach", "limits") for n in ("continuous", "pinv")}
    assert float(rows["reach", "continuous"]["step_time_median_us"]) == pytest.approx(123)
    assert rows["limits", "pinv"]["status"] == "error"
    md = (tmp_path / "runs.md").read_text()
    assert "| continuous | 123" in md and "error [1]" in md and "boom" in md
    assert (tmp_path / "runs.png").exists()


def test_runs_of_the_real_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """The metrics of real runs come back from the timing process with their timings."""
    import contopt.bench.runs as bench_runs

    monkeypatch.setattr(bench_runs, "list_scenarios", lambda: ["exp1"])
    cfg = BenchConfig(**{**TINY.__dict__, "solvers": ("continuous", "no-such-solver")})
    res = bench_runs.run_runs(cfg, repeat=2)
    rec = {r["solver"]: r for r in res.records}
    assert rec["continuous"]["status"] == "ok" and rec["continuous"]["repeats"] == 2
    assert 0 < rec["continuous"]["step_time_median_us"] < rec["continuous"]["wall_s"] * 1e6
    assert rec["continuous"]["realtime_factor"] > 0 and not rec["continuous"]["flags"]
    assert rec["no-such-solver"]["status"] == "error"
    assert "SolverNotAvailable" in rec["no-such-solver"]["message"]


def test_runs_without_the_simulation_is_refused_before_timing(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """``contopt bench`` (all benchmarks) in an install without the sim extra: one contopt
    error naming the extra, before minutes of timing, not a traceback at the end."""
    import importlib.util

    from contopt import MissingDependency

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "mujoco" else real(n, *a)
    )
    with pytest.raises(MissingDependency, match=r"mujoco: pip install contopt\[sim\]"):
        bench.main([], out=str(tmp_path), config=BenchConfig.tiny())
    assert not any(tmp_path.iterdir())  # nothing was timed or written


def _bench_stacks(k: int, steps: int = 60) -> list[list[contopt.StackEntry]]:
    from contopt.bench.stack import MidTask

    mid = MidTask.random(3, 7, np.random.default_rng([0, 2]))
    joints = joint_setup(7, k, np.random.default_rng([0, 2, k]))
    return [make_stack(joints, [mid], t, "velocity") for t in range(0, steps, 7)]


@pytest.mark.parametrize("k", [0, 2])
def test_cascade_anchors_compute_the_hqp_cascade(k: int) -> None:
    # the cascade anchors solve the same lexicographic cascade as hqp-daqp: the bench's
    # ratios compare the same work, not different answers
    from contopt.bench.anchors import make_anchor

    hqp = contopt.make_solver("hqp-daqp")
    for name in ("anchor:daqp", "anchor:daqp-proximal", "anchor:qpsolvers-daqp"):
        anchor = make_anchor(name)
        for stack in _bench_stacks(k):
            np.testing.assert_allclose(
                anchor.solve_velocity(stack).dq, hqp.solve_velocity(stack).dq, atol=1e-8
            )


def test_anchor_check_passes_the_user_cascade_and_flags_a_wrong_one() -> None:
    from contopt.bench import anchors

    stacks = _bench_stacks(2)
    refs = anchors.references(stacks)
    assert all(r.determined for r in refs)  # the posture I_7 fixes dq
    good = anchors.check(anchors.DaqpCascade(), stacks, refs)
    assert good.agrees and good.dq is not None and good.dq <= anchors.AGREEMENT
    assert good.proximal_levels == 0  # the regularised Hessians are factorised directly
    assert "FLAGGED" not in good.note()
    # a regularisation of 1e-2 biases every level: a known-bad anchor
    bad = anchors.check(anchors.DaqpCascade(regularisation=1e-2), stacks, refs)
    assert not bad.agrees and bad.dq is not None and bad.dq > 1e-4
    assert bad.note().startswith("FLAGGED anchor:daqp disagrees with hqp-daqp")


def test_anchor_check_flags_an_anchor_that_raises() -> None:
    from contopt.bench import anchors

    class Broken:
        name = "anchor:broken"

        def solve_velocity(self, stack: list) -> Any:
            raise contopt.SolverError("exit flag -4")

    stacks = _bench_stacks(0, steps=8)
    res = anchors.check(Broken(), stacks, anchors.references(stacks))
    assert not res.agrees and "exit flag -4" in res.note() and "FLAGGED" in res.note()


def test_hierarchical_anchor_is_checked_per_level() -> None:
    # DAQP's hierarchical mode answers the whole stack in one call; with its default
    # rho_soft = 1e-6 it meets a level to about rho_soft times the size of its target
    # only (here below 1e-9, on the bench's own stacks 2.3e-6): it is checked, not trusted
    from contopt.bench import anchors

    stacks = _bench_stacks(1)
    refs = anchors.references(stacks)
    res = anchors.check(anchors.DaqpHierarchical(), stacks, refs)
    assert res.error is None and res.dq is not None and 0 < res.residual < 1e-4
    assert res.agrees == (max(res.dq, res.residual) <= anchors.AGREEMENT)
    loose = anchors.check(anchors.DaqpHierarchical({"rho_soft": 1e-2}), stacks, refs)
    assert not loose.agrees and loose.note().startswith("FLAGGED")


def test_fastest_anchor_ignores_flagged_anchors() -> None:
    from contopt.bench.stack import fastest_anchor

    row = {
        "anchor:a": Cell.of([3e-6]),
        "anchor:b": Cell.of([2e-6]),
        "anchor:c": Cell("n/a"),
        "continuous": Cell.of([1e-6]),
    }
    assert fastest_anchor(row, {"anchor:a", "anchor:b", "anchor:c"}) == "anchor:b"
    assert fastest_anchor(row, {"anchor:a", "anchor:c"}) == "anchor:a"  # b flagged
    assert fastest_anchor(row, set()) is None


def test_stack_bench_times_and_checks_the_anchors() -> None:
    from contopt.bench import anchors

    res = run_stack(BenchConfig.tiny())
    solvers = {r["solver"] for r in res.records}
    assert set(anchors.NAMES) <= solvers
    velocity = [r for r in res.records if r["solver"] == "anchor:daqp" and r["level"] == "velocity"]
    assert velocity and all(r["status"] == "ok" for r in velocity)
    torque = [r for r in res.records if r["solver"] == "anchor:daqp" and r["level"] == "torque"]
    assert torque and all(r["status"] == "n/a" for r in torque)
    assert any(n.startswith("velocity: continuous / fastest anchor") for n in res.notes)
    assert any(n.startswith("velocity: fastest anchor (agreeing") for n in res.notes)
    for k in BenchConfig.tiny().stack_ks:  # every anchor checked at every k
        for name in ("anchor:daqp", "anchor:daqp-proximal", "anchor:qpsolvers-daqp"):
            assert any(n.startswith(f"k={k}: {name} answers hqp-daqp") for n in res.notes)
        assert any(n.startswith(f"k={k}: ") and "anchor:daqp-hierarchical" in n for n in res.notes)
    # each anchor's settings are printed; the flagged one is marked in the tables
    assert any(s.startswith("anchor:daqp: daqp.solve(") and "+ 1e-10 I" in s for s in res.setup)
    assert any(s.startswith("anchor:daqp-proximal:") and "eps_prox=0.01" in s for s in res.setup)
    assert any(s.startswith("anchor:daqp-hierarchical:") and "break_points" in s for s in res.setup)
    rows = {r[0] for r in res.tables[0][1].rows}
    flagged = any(n.startswith("k=") and "FLAGGED anchor:daqp-hierarchical" in n for n in res.notes)
    assert ("anchor:daqp-hierarchical (flagged)" in rows) == flagged and "anchor:daqp" in rows


def test_peers_bench_matches_pink_and_mink() -> None:
    pytest.importorskip("pink")
    pytest.importorskip("mink")
    from contopt.bench.peers import run_peers

    res = run_peers(BenchConfig.tiny())
    calls = {r["call"] for r in res.records}
    assert {"pink.solve_ik", "mink.solve_ik", "wqp-daqp, solve only"} <= calls
    # the adapters are timed in the peers' own call, and their ratio is printed
    assert {
        "contopt.interop.pink.solve_ik (wqp-daqp)",
        "contopt.interop.mink.solve_ik (wqp-daqp)",
    } <= calls
    assert any("contopt.interop.pink.solve_ik / pink.solve_ik = " in n for n in res.notes)
    agreement = next(n for n in res.notes if n.startswith("agreement with pink"))
    # all answer the same problem: the numbers in the note are below 1e-9
    values = [float(x.rstrip(",;")) for x in agreement.split() if "e-" in x]
    assert len(values) == 4 and max(values) < 1e-9, agreement
    # each peer's settings are printed, its defaults read from its own signature
    for peer in ("pink.solve_ik(", "mink.solve_ik("):
        line = next(s for s in res.setup if s.startswith(peer))
        assert "damping=1e-12" in line and "daqp 0." in line and "defaults" in line


def test_transition_bench_times_every_k_and_states_the_growth(tmp_path: Path) -> None:
    """Issue 28 item 6: continuous against the rows in transition, both levels, the
    growth per added row and the k = 8 target's verdict in the notes."""
    from contopt.bench.common import BenchConfig, Cell
    from contopt.bench.transition import growth, run_transition

    cfg = BenchConfig.tiny()
    res = run_transition(cfg)
    assert {r["level"] for r in res.records} == {"velocity", "torque"}
    assert {r["k"] for r in res.records} == set(cfg.transition_ks)
    assert all(r["status"] == "ok" for r in res.records)
    assert any("per added row in transition" in n for n in res.notes)
    cells = {0: Cell("ok", 10.0), 1: Cell("ok", 20.0), 2: Cell("ok", 40.0), 3: Cell("error")}
    assert growth(cells) == 2.0 and growth({0: Cell("ok", 1.0)}) is None
