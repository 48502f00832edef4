"""Robustness: reduced runs of the campaigns of ``contopt verify --robustness`` and one
regression test per defect they found (see ``verification/robustness.py``)."""

from __future__ import annotations

import ctypes
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.runtime.processes import run_isolated
from contopt.verification import robustness as rb

pytestmark = pytest.mark.robustness

N = 7
#: A backend subset: the fast exact ones, a first-order one, and the two backends whose
#: unknown settings used to be ignored (daqp, HiGHS).
SUBSET = ("continuous", "pinv", "hqp-proxqp", "wqp-quadprog", "hqp-daqp", "wqp-highs")
QUICK = rb.RobustnessConfig(
    cases=200,
    stacks=30,
    solvers=tuple(s for s in SUBSET if s in contopt.available_solvers()),
    backends=tuple(
        b
        for b in ("proxqp", "quadprog", "daqp", "osqp")
        if f"hqp-{b}" in contopt.available_solvers()
    ),
    timeout_s=20.0,
    soak_steps=3000,
    soak_seconds=30.0,
)


def _stack(rng: np.random.Generator) -> list[Any]:
    q = rng.uniform(-0.5, 0.5, N)
    return [
        Inequality(np.eye(N), q, -np.ones(N), np.ones(N)),
        Task(rng.standard_normal((3, N)), rng.standard_normal(3)),
        Task(np.eye(N), rng.standard_normal(N)),
    ]


# ------------------------------------------------------------------ the isolation


def _crashy(spec: int) -> int:
    if spec == 2:
        ctypes.string_at(0)  # segmentation fault
    if spec == 4:
        time.sleep(30)
    return spec * 10


def test_pool_counts_a_crash_and_a_timeout_and_goes_on() -> None:
    out, stats = run_isolated(_crashy, list(range(7)), workers=2, timeout_s=1.0)
    assert [o.status for o in out] == ["done", "done", "crash", "done", "timeout", "done", "done"]
    assert out[2].exitcode is not None and out[2].exitcode < 0  # killed by a signal
    assert [o.value for o in out if o.status == "done"] == [0, 10, 30, 50, 60]
    assert stats.crashes == 1 and stats.timeouts == 1 and stats.workers_started == 4


_LEFT_BEHIND: list[int] = []


def _leaky(spec: int) -> int:
    """Returns how many earlier cases this process has seen."""
    _LEFT_BEHIND.append(spec)
    if spec == 2:
        ctypes.string_at(0)
    return len(_LEFT_BEHIND) - 1


def test_pool_per_case_gives_every_case_a_fresh_process() -> None:
    out, stats = run_isolated(_leaky, list(range(6)), workers=2, timeout_s=5.0, per_case=True)
    assert [o.status for o in out] == ["done", "done", "crash", "done", "done", "done"]
    assert [o.value for o in out if o.status == "done"] == [0, 0, 0, 0, 0]  # nothing left behind
    assert stats.workers_started == 6 and stats.crashes == 1
    shared, _ = run_isolated(_leaky, [0, 1, 3, 4], workers=1, timeout_s=5.0)
    assert [o.value for o in shared] == [0, 1, 2, 3]  # a reused worker does see its history


def test_a_case_function_that_raises_is_a_failed_row() -> None:
    """A campaign's case function that raises (a defect of the campaign) is not a result."""
    out, stats = run_isolated(int, ["1", "x"], workers=1, timeout_s=5.0)
    assert [o.status for o in out] == ["done", "error"] and stats.errors == 1
    row = rb._failed(out[1])
    assert row["outcome"] == "error" and row["error"].startswith("error: ValueError: invalid")


# ------------------------------------------------------------------ reduced campaigns


def test_malformed_campaign() -> None:
    d = rb.malformed_campaign(QUICK)
    assert d["cases"] == 200
    assert d["outcomes"]["contopt"] == d["malformed"], d["non_ok"]
    assert d["controls_answered"] == d["controls"], d["non_ok"]
    assert d["ok"]


def test_agreement_campaign() -> None:
    d = rb.agreement_campaign(QUICK)
    for backend, runs in d["backends"].items():
        for acc, r in runs.items():
            if "stacks" in r:
                assert r["mismatch"] == 0 and r["errors"] == 0, (backend, acc, r["not_ok"])
    assert d["ok"]


def test_nan_injection_campaign() -> None:
    d = rb.nan_campaign(QUICK)
    assert d["caught"] == d["cases"], d["non_ok"]


def test_infeasible_level_campaign() -> None:
    d = rb.infeasible_campaign(QUICK)
    assert d["as_documented"] == d["cases"], d["non_ok"]
    assert d["max_seconds"] < 5.0


def test_outside_limits_campaign() -> None:
    d = rb.outside_campaign(QUICK)
    assert d["ok"], d["non_ok"]
    for name, t in d["solvers"].items():
        assert t["pulled_back"] + t["named_errors"] == t["cases"], name
        assert t["min_rate_ratio"] >= 1.0 - 1e-6, name  # at least the damper's rate


def test_soak_campaign_short() -> None:
    """The soak's short version (the full one, 10^6 steps and 600 s per law, is
    ``contopt verify --robustness``): memory, re-checks, bands entered and left, and a
    30 s simulation with the target moved back and forth, without drift."""
    d = rb.soak_campaign(QUICK)
    assert d["ok"], d
    assert {r["law"] for r in d["steps"]} >= {"continuous", "pinv"}
    for r in d["steps"]:
        assert r["band_entries"] > 0 and r["band_exits"] > 0
        assert r["max_recheck_error"] <= r["recheck_tol"]
    for r in d["simulation"]:
        assert r["complete"] and r["cycles"] == 3


def test_soak_catches_a_leak_and_a_wrong_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """The soak's checks can fail: a law that keeps every solution (a leak) exceeds the
    memory bound, one whose answers drift from its reference fails the re-check."""
    from contopt.verification.robustness import soak

    kept: list[Any] = []
    real = contopt.make_solver

    class Leaky:
        def __init__(self, inner: Any, offset: float = 0.0) -> None:
            self.inner, self.offset = inner, offset

        def solve_velocity(self, stack: Any) -> Any:
            sol = self.inner.solve_velocity(stack)
            kept.append(np.zeros(20_000))  # 160 kB a step
            sol.dq = sol.dq + self.offset
            return sol

    monkeypatch.setattr(soak.contopt, "make_solver", lambda name, **kw: (
        Leaky(real(name, **kw)) if not kw else real(name, **kw)
    ))  # fmt: skip
    leak = soak.soak_steps("pinv", 1500, check_every=500)
    assert leak["growth_mb"] > soak.MAX_GROWTH_MB and not leak["ok"]
    kept.clear()
    monkeypatch.setattr(soak.contopt, "make_solver", lambda name, **kw: (
        Leaky(real(name, **kw), 1e-6) if not kw else real(name, **kw)
    ))  # fmt: skip
    monkeypatch.setattr(Leaky, "solve_velocity", lambda self, stack: _offset(self, stack))
    wrong = soak.soak_steps("pinv", 1000, check_every=500)
    assert wrong["max_recheck_error"] > soak.RECHECK_TOL and not wrong["ok"]


def _offset(self: Any, stack: Any) -> Any:
    sol = self.inner.solve_velocity(stack)
    sol.dq = sol.dq + self.offset
    return sol


def test_verify_report_has_a_robustness_section(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from contopt.verification import runner

    tiny = rb.RobustnessConfig(
        cases=40,
        stacks=4,
        solvers=("pinv", "hqp-proxqp"),
        backends=("proxqp",),
        soak_steps=1000,
        soak_seconds=0.0,
        cli_full=False,
    )
    full = rb.run_robustness
    monkeypatch.setattr(runner, "cases", lambda: [])
    monkeypatch.setattr(rb, "run_robustness", lambda out: full(out, tiny))
    assert runner.run_verify(tmp_path, robustness=True) == 0
    md = (tmp_path / "report.md").read_text()
    assert "## Robustness (**pass**)" in md and "### 1. Malformed inputs" in md
    payload = json.loads((tmp_path / "report.json").read_text())
    assert payload["robustness"]["malformed_inputs"]["cases"] == 40
    assert (tmp_path / "robustness" / "agreement.png").stat().st_size > 0
    assert (tmp_path / "robustness" / "robustness.json").exists()


# ------------------------------------------------------------------ what the campaign found


@pytest.mark.parametrize(
    "call",
    [
        lambda: contopt.continuous_inverse(np.ones((2, 3)) * (1 + 1j), np.ones(2)),
        lambda: Task(np.ones((2, N)), np.array([1j, 0.0])),
        lambda: contopt.solve_torque([Task(np.eye(N), np.zeros(N))], np.eye(N) * (1 + 1j)),
        lambda: contopt.transition(np.array([0.2 + 1j]), 0.5),
    ],
)
def test_complex_data_is_refused(call: Any) -> None:
    with pytest.raises(contopt.InputError, match="complex"):
        call()


def test_numeric_strings_are_refused() -> None:
    with pytest.raises(contopt.InputError, match="J"):
        contopt.continuous_inverse(np.ones((2, 3)).astype(str), np.ones(2))
    with pytest.raises(contopt.InputError, match="weight"):
        Task(np.ones((1, N)), [0.0], weight="2.0")  # type: ignore[arg-type]


def test_entries_beyond_the_magnitude_limit_are_refused() -> None:
    rng = np.random.default_rng(0)
    J = rng.standard_normal((3, N))
    # entries beyond 1e300 (the sums and differences formed unscaled need the margin);
    # 1e100 once overflowed the coupling test of the continuous inverse (a silent 15 %
    # error), before every level was brought into range by a power of two
    with pytest.raises(contopt.InputError, match="magnitude"):
        contopt.continuous_inverse(1e301 * J, np.full(3, 0.5))
    for c in (1e40, 1e100, 1e250):
        X = contopt.continuous_inverse(c * J, np.full(3, 0.5)) * c
        np.testing.assert_allclose(X, contopt.continuous_inverse(J, np.full(3, 0.5)), rtol=1e-9)


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: contopt.joint_limit_activation(np.zeros(3), -np.ones(2), 1.0, 0.5), "q_min"),
        (lambda: contopt.bound_activations(np.zeros(3), np.zeros(2), 1.0, 0.1), "lower"),
        (lambda: contopt.bound_activations(np.zeros(3), -1.0, 1.0, [0.1, 0.1]), "buffer"),
        (lambda: contopt.bound_activations(np.zeros(3), -1.0, 1.0, "a"), "buffer"),
        (lambda: contopt.transition([[1.0, 2.0], [3.0]], 0.5), "x"),
        (lambda: Inequality(np.eye(3), np.zeros(3), [[1.0], [2.0, 3.0]], 1.0), "lower"),
        (lambda: Inequality(np.eye(3), np.zeros(3), -1.0, 1.0, buffer=[0.1, 0.1]), "buffer"),
    ],
)
def test_shape_errors_of_broadcast_arguments_are_named(call: Any, match: str) -> None:
    with pytest.raises(contopt.InputError, match=match):
        call()


@pytest.mark.parametrize("make", [contopt.bound_activations, None])
def test_impossible_bounds_and_overlapping_bands_are_refused(make: Any) -> None:
    def build(lower: Any, upper: Any, buffer: float = 0.1) -> Any:
        if make is None:
            return Inequality(np.eye(3), np.zeros(3), lower, upper, buffer=buffer)
        return make(np.zeros(3), lower, upper, buffer)

    with pytest.raises(contopt.InputError, match="lower"):  # +inf lower: used to mean "none"
        build(np.inf, np.inf)
    with pytest.raises(contopt.InputError, match="upper"):
        build(-np.inf, -np.inf)
    with pytest.raises(contopt.InputError, match="buffer"):
        build(-1.0, 1.0, 1.5)
    build(-np.inf, 1.0)  # one-sided: fine


def test_zero_columns_are_refused() -> None:
    with pytest.raises(contopt.InputError, match="column"):
        Task(np.zeros((2, 0)), np.zeros(2))
    with pytest.raises(contopt.InputError, match="column"):
        Inequality(np.zeros((2, 0)), np.zeros(2), -1.0, 1.0)
    with pytest.raises(contopt.InputError, match="column"):
        contopt.solve_velocity([Task.trusted(np.zeros((2, 0)), np.zeros(2))], "pinv")


def test_nan_tolerances_of_w_are_refused() -> None:
    J = np.ones((3, 4))
    W = np.diag([1.5, 0.5, 0.0])
    with pytest.raises(contopt.InputError, match="eig_tol"):
        contopt.continuous_inverse_left(J, W, eig_tol=float("nan"))
    with pytest.raises(contopt.InputError, match="sym_tol"):
        contopt.continuous_inverse_left(J, np.eye(3), sym_tol="1e-9")  # type: ignore[arg-type]


def test_solver_options_are_checked_when_built() -> None:
    with pytest.raises(contopt.InputError, match="options of solver 'pinv'"):
        contopt.make_solver("pinv", foo=1)
    with pytest.raises(contopt.InputError, match="options"):
        contopt.make_solver("continuous", options="fast")
    qp = [s for s in contopt.available_solvers() if s.startswith(("hqp-", "wqp-"))]
    for name in qp:
        for bad in (float("nan"), -1.0, "1e-6"):
            with pytest.raises(contopt.InputError, match="tolerance"):
                contopt.make_solver(name, tolerance=bad)
        with pytest.raises(contopt.InputError, match="setting"):
            contopt.make_solver(name, some_tolerance=float("nan"))
    if "hqp-proxqp" in qp:
        with pytest.raises(contopt.InputError, match="rcond"):
            contopt.make_solver("hqp-proxqp", rcond=float("nan"))
        with pytest.raises(contopt.InputError, match="level_ratio"):
            contopt.make_solver("wqp-proxqp", level_ratio=float("nan"))


@pytest.mark.parametrize("name", ["hqp-daqp", "wqp-highs"])
def test_unknown_backend_settings_are_refused(name: str) -> None:
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    with pytest.raises(contopt.InputError, match="unknown"):  # used to be ignored silently
        contopt.make_solver(name, eps_absolute=1e-12)


def test_numerically_singular_inertia_is_refused() -> None:
    rng = np.random.default_rng(2)
    tasks = _stack(rng)
    for seed in range(20):  # rank n - 1: Cholesky often goes through on round-off
        B = np.random.default_rng(seed).standard_normal((N, N - 1))
        with pytest.raises(contopt.InputError, match="inertia"):
            contopt.solve_torque(tasks, B @ B.T, solver="pinv")
    B = rng.standard_normal((N, N))
    A = B @ B.T + 1e-6 * np.eye(N)  # ill-conditioned but regular: accepted
    assert contopt.solve_torque(tasks, A, solver="pinv").is_finite()


@pytest.mark.parametrize("where", ["value", "lower", "buffer", "gain"])
def test_nan_in_a_trusted_inequality_is_refused(where: str) -> None:
    """A NaN sensor value used to switch the row's activation off without a word."""
    args: dict[str, Any] = {
        "J": np.eye(N),
        "value": np.zeros(N),
        "lower": -np.ones(N),
        "upper": np.ones(N),
        "buffer": np.full(N, 0.1),
        "gain": 10.0,
    }
    if where == "gain":
        args["gain"] = float("nan")
    else:
        args[where] = args[where].copy()
        args[where][3] = np.nan
    stack: list[Any] = [Inequality.trusted(**args), Task(np.eye(N), np.ones(N))]
    for solver in ("continuous", "pinv"):
        with pytest.raises(contopt.InputError, match=r"tasks\[0\]"):
            contopt.solve_velocity(stack, solver)


def test_qp_recheck_treats_nan_as_a_violation() -> None:
    from contopt.solvers.qp import make_qp, primal_error

    qp = make_qp(
        np.eye(2), np.zeros(2), np.zeros((0, 2)), np.zeros(0), np.eye(2), -np.ones(2), np.ones(2)
    )
    assert primal_error(qp, np.array([np.nan, 0.0])) == np.inf
    assert primal_error(qp, np.array([0.5, 0.0])) <= 0.0  # inside: a negative violation


def test_command_line_campaign_reduced() -> None:
    from contopt.verification.robustness.cli import cli_campaign

    d = cli_campaign(full=False)
    assert d["cases"] == 9 and d["ok"], d["rows"]
    assert {r["kind"] for r in d["rows"]} == {
        "usage",
        "scenario file",
        "signals",
        "output paths",
        "report cache",
        "figure traces",
        "sweep",
    }
    killed = next(r for r in d["rows"] if r["case"] == "run killed half-way")
    assert killed["status"] == 143 and "terminated" in killed["message"]
    typed = next(r for r in d["rows"] if r["case"] == "field of the wrong type")
    assert "typed.toml: duration: expected a finite number" in typed["message"]
    trace = next(r for r in d["rows"] if r["case"] == "figure: trace.npz truncated")
    assert "trace.npz: expected a NumPy .npz archive" in trace["message"]


def test_command_line_campaign_covers_issue_26() -> None:
    """The cases the fuzz campaign of issue 26 found (tracebacks, a hang, values accepted
    silently) stay in the full campaign."""
    from contopt.verification.robustness.cli import cases

    names = {c.name for c in cases()}
    assert sum(n.startswith("figure: ") for n in names) == 23  # 22 corruptions, 1 control
    for name in (
        "sweep: scheduler without a port",
        "sweep: scheduler ftp://",
        "sweep: scheduler unreachable",
        "sweep: seed = -1",
        "sweep: 10^10 samples",
        "sweep: sessions.jsonl not UTF-8",
        "sweep: --workers 0",
        "sweep: --flush-seconds nan",
        "sweep: sweep file path with a NUL",
        "report --robot: a file MuJoCo cannot read",
    ):
        assert name in names, name


def test_cli_checks_can_fail() -> None:
    """A traceback counts as several message lines; a wrong status or a missing word fails."""
    from contopt.verification.robustness.cli import CliCase, _messages, run_cli_case

    tb = 'Traceback (most recent call last):\n  File "x.py", line 1\nValueError: bad\n'
    assert len(_messages(tb)) == 3
    bar = "\r[###...] 1/3 exp1 velocity pinv   3 s\r[######] 2/3 x   4 s\ncontopt: error: x\n"
    assert _messages(bar) == ["contopt: error: x"]
    r = run_cli_case(CliCase("wrong", ("run", "exp1", "--bogus"), 0, ("no such word",)))
    assert not r["ok"]
    assert any("exit status 2" in p for p in r["problems"])


# ------------------------------------------------------------------ 8. scales, near-singular


def test_conditioning_campaign() -> None:
    d = rb.conditioning_campaign(QUICK)
    assert d["ok"], d["scale"]["non_ok"] + d["singular"]["non_ok"]
    laws = set(QUICK.solver_names())
    assert {r["law"] for r in d["scale"]["rows"]} == laws
    refused = [r for r in d["scale"]["rows"] if r["scale"] > 1e300]
    assert refused and all(r["outcome"] == "refused" for r in refused)
    assert d["singular"]["outcomes"].get("accurate", 0) >= 20


def test_conditioning_checks_can_fail(monkeypatch: pytest.MonkeyPatch) -> None:
    """Negative controls: pinv without its scaling into range differs at small scales
    (a ZeroDivisionError and lost rank decisions before it existed), and an hqp whose
    near-singular answers are neither refined nor listed is counted wrong."""
    from contopt.solvers import hqp
    from contopt.solvers.projection import ProjectionSolver
    from contopt.verification.robustness import conditioning as rc

    monkeypatch.setattr(ProjectionSolver, "_in_range", lambda self, Js, refs: (Js, refs, None))
    rows = rc.law_rows(("pinv", 0))["scale"]
    assert any(r["outcome"] in ("differs", "error") for r in rows if r["scale"] < 1e-150)
    if "hqp-quadprog" in contopt.available_solvers():
        monkeypatch.setattr(hqp.HqpSolver, "_refines", lambda self, kappa: False)
        monkeypatch.setattr(
            hqp.HqpSolver,
            "_accuracy",
            lambda self, kappa, exact: {"accuracy": [], "inaccurate_levels": []},
        )
        out = rc.summarise([rc.law_rows(("hqp-quadprog", 0))], 0.0)
        assert not out["ok"] and out["singular"]["non_ok"]
