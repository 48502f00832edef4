"""contopt.sim.runner: the paper's claims measured on short (time-scaled) scenarios.

Every simulation of this file runs once, in a pool of two processes, the first time a
test asks for it (:func:`runs`). The claims are those of section VI of Mansard & Khatib
(ICRA 2008) as numbers; the thresholds are in :data:`CLAIMS`, each with the value it
was set against (quick variants, measured on this machine).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import contopt
from contopt import ScenarioError
from contopt.cli import main as cli_main
from contopt.robot import VisualServo
from contopt.sim.metrics import activation_switches
from contopt.sim.runner import (
    METRIC_KEYS,
    RunResult,
    list_scenarios,
    load_scenario,
    parse_scenario,
    quick,
    simulate,
    simulate_many,
)
from contopt.solvers import register
from contopt.solvers.pinv import PinvSolver

HQP = [s for s in contopt.available_solvers() if s.startswith("hqp-")][:1]
BASE = ["continuous", "pinv"]

#: Thresholds of the claims (measured values of the quick variants in comments).
CLAIMS = {
    "ratio": 5.0,  # exp1: pinv / continuous for switches (186-218 / 2) and jumps (3.0 / 0.12)
    "no_violation": 1e-4,  # [rad] continuous, limits on top (measured 0)
    "reached": 1e-3,  # exp1 feature error at the end (3e-5)
    "deeper": 0.01,  # exp1 min limit distance: continuous 0.023 vs pinv 0.046 (band 0.05)
    "stopped_error": 0.1,  # exp2 top: feature error just before the return (0.29)
    "stopped_speed": 0.05,  # [rad/s] exp2 top: speed of the joints held in their bands
    "plateau": 0.05,  # exp2 top: relative change of the error over the last 20 % before it
    "returned": 0.02,  # exp2 top: final error / error before the return (0.0027 / 0.29)
    "violated": 0.1,  # [rad] exp2 bottom: violation (0.28)
    "yield_deg": 10.0,  # force: E1 motion in the first half of the push (19 deg)
    "locked": 0.3,  # force: |dE1| at the end of the push / its peak in the first half (0.02)
    "recovered": 1e-3,  # force: final feature error (1.5e-4)
}


def _specs() -> dict[str, dict[str, Any]]:
    """The runs, longest first (the pool hands them out in this order)."""
    force, exp2 = quick("force"), quick("exp2")
    push_end = force.forces[0].stop + 0.05
    out: dict[str, dict[str, Any]] = {
        "force/continuous": {"scenario": force, "solver": "continuous"}
    }
    for s in HQP + ["pinv"]:  # the claims need the whole run for the continuous law only
        out[f"force/{s}"] = {"scenario": force, "solver": s, "duration": push_end}
    out["exp2/continuous"] = {"scenario": exp2, "solver": "continuous"}
    out["exp2-bottom/continuous"] = {  # violated before the target comes back
        "scenario": exp2.with_options(limits_priority="bottom"),
        "solver": "continuous",
        "duration": exp2.moves[1].at,
    }
    for name in ("obstacle", "exp1"):
        for s in BASE + HQP:
            out[f"{name}/{s}"] = {"scenario": quick(name), "solver": s}
    for s in ["pinv"] + HQP:
        out[f"exp2/{s}"] = {"scenario": exp2, "solver": s}
    return out


_CACHE: dict[str, RunResult] = {}


@pytest.fixture(scope="module")
def runs() -> dict[str, RunResult]:
    """All the quick runs of this file, computed once with two worker processes."""
    if not _CACHE:
        specs = _specs()
        results = simulate_many(list(specs.values()), jobs=2)
        _CACHE.update(zip(specs, results, strict=True))
    return _CACHE


def _m(runs: dict[str, RunResult], key: str) -> dict[str, Any]:
    return runs[key].metrics


# ------------------------------------------------------------------ every run ends cleanly
def test_every_run_has_every_metric(runs: dict[str, RunResult]) -> None:
    for key, res in runs.items():
        missing = [k for k in METRIC_KEYS if k not in res.metrics]
        assert not missing, (key, missing)
        # a run either completes or records why it stopped; it never raises
        done = res.metrics["steps"] * res.meta["control_period"]
        if not (res.metrics["diverged"] or res.metrics["failed"]):
            assert done == pytest.approx(res.metrics["duration"], abs=2e-3), key
        else:
            assert done < res.metrics["duration"], key


@pytest.mark.parametrize("name", ["exp1", "exp2", "exp2-bottom", "force", "obstacle"])
def test_continuous_completes_without_touching_the_floor(
    runs: dict[str, RunResult], name: str
) -> None:
    m = _m(runs, f"{name}/continuous")
    assert not m["diverged"] and m["failed"] is None, (m["diverged_cause"], m["failed"])
    assert m["contact_steps"] == 0  # the claims are the controller's, not the floor's


# ------------------------------------------------------------------ experiment 1
def test_exp1_pinv_chatters_continuous_is_smooth(runs: dict[str, RunResult]) -> None:
    c, p = _m(runs, "exp1/continuous"), _m(runs, "exp1/pinv")
    assert p["activation_switches"] >= CLAIMS["ratio"] * max(c["activation_switches"], 1)
    assert p["max_command_jump"] >= CLAIMS["ratio"] * c["max_command_jump"]


def test_exp1_continuous_respects_limits_and_reaches_target(runs: dict[str, RunResult]) -> None:
    c = _m(runs, "exp1/continuous")
    assert c["max_limit_violation"] <= CLAIMS["no_violation"]
    assert c["final_task_error"] <= CLAIMS["reached"]
    assert c["max_activation"] > 0.1  # it did enter the band


def test_exp1_continuous_uses_the_buffer_pinv_stays_at_its_entrance(
    runs: dict[str, RunResult],
) -> None:
    c, p = _m(runs, "exp1/continuous"), _m(runs, "exp1/pinv")
    beta = runs["exp1/pinv"].meta["buffer"]["beta"]
    assert c["min_limit_distance"] <= p["min_limit_distance"] - CLAIMS["deeper"]
    # band = beta / 2 of the range: pinv turns the row on as soon as it enters the band
    assert p["min_limit_distance"] >= 0.9 * beta / 2


@pytest.mark.skipif(not HQP, reason="no hqp-* solver installed")
def test_exp1_hqp_respects_limits(runs: dict[str, RunResult]) -> None:
    h = _m(runs, f"exp1/{HQP[0]}")
    assert h["max_limit_violation"] <= CLAIMS["no_violation"]
    assert h["final_task_error"] <= CLAIMS["reached"]


# ------------------------------------------------------------------ experiment 2
def _before_return(res: RunResult) -> int:
    at = res.meta["events"]["move_target"][1]["at"]
    return int(round(at / res.meta["control_period"])) - 1


def test_exp2_limits_on_top_stop_at_the_boundary_then_reach(runs: dict[str, RunResult]) -> None:
    res = runs["exp2/continuous"]
    m, tr = res.metrics, res.trace
    assert not m["diverged"] and m["failed"] is None
    assert m["max_limit_violation"] <= CLAIMS["no_violation"]
    k = _before_return(res)
    e_stop = tr.task_error[k, m["main_level"]]
    assert e_stop >= CLAIMS["stopped_error"]  # the target is out of reach: it stopped short
    k0 = int(0.8 * k)
    e0 = tr.task_error[k0, m["main_level"]]
    assert abs(e0 - e_stop) <= CLAIMS["plateau"] * e_stop  # ... and it no longer gets closer
    # ... held by its joint limits: rows deep in their bands, those joints at rest
    names = res.meta["row_names"]
    held = np.flatnonzero(tr.activations[k] > 0.5)
    assert held.size >= 1
    joints = {res.meta["joint_names"].index(names[i].rsplit("_", 1)[0]) for i in held}
    assert np.abs(tr.dq[k0:k, sorted(joints)]).max() <= CLAIMS["stopped_speed"]
    assert m["final_task_error"] <= CLAIMS["returned"] * e_stop  # then it reaches the target


def test_exp2_limits_at_the_bottom_are_violated(runs: dict[str, RunResult]) -> None:
    m = _m(runs, "exp2-bottom/continuous")
    assert not m["diverged"] and m["failed"] is None
    assert m["limits_priority"] == "bottom"
    assert m["max_limit_violation"] >= CLAIMS["violated"]
    assert m["min_limit_distance"] < 0


def test_exp2_other_solvers_end_with_a_recorded_outcome(runs: dict[str, RunResult]) -> None:
    for s in ["pinv"] + HQP:
        m = _m(runs, f"exp2/{s}")
        if m["diverged"]:
            assert m["diverged_time"] is not None and m["diverged_cause"]
        assert m["max_limit_violation"] <= CLAIMS["no_violation"] or m["diverged"]


# ------------------------------------------------------------------ external force
def test_force_yields_then_resists_then_recovers(runs: dict[str, RunResult]) -> None:
    res = runs["force/continuous"]
    m, tr, meta = res.metrics, res.trace, res.meta
    f = meta["events"]["force"][0]
    dt = meta["control_period"]
    k0, k1 = int(round(f["start"] / dt)), int(round(f["stop"] / dt))
    e1 = meta["joint_names"].index("E1")
    half = (k0 + k1) // 2
    # yields: E1 moves freely at first
    assert np.degrees(abs(tr.q[half, e1] - tr.q[k0, e1])) >= CLAIMS["yield_deg"]
    # resists: a joint enters its band, then E1 stops while the push goes on
    assert np.nanmax(tr.activations[k0:k1]) > 0.0
    peak = np.abs(tr.dq[k0:half, e1]).max()
    end = np.abs(tr.dq[k1 - (k1 - k0) // 5 : k1, e1]).mean()
    assert end <= CLAIMS["locked"] * peak
    # ... and not the floor: no MuJoCo contact during the run
    assert m["contact_steps"] == 0
    # recovers: back on target, every joint out of its band
    assert m["final_task_error"] <= CLAIMS["recovered"]
    assert np.nan_to_num(tr.activations[-1]).max() == 0.0
    assert m["max_limit_violation"] <= CLAIMS["no_violation"]


def test_force_other_solvers_keep_the_limits(runs: dict[str, RunResult]) -> None:
    for s in ["pinv"] + HQP:
        m = _m(runs, f"force/{s}")
        assert m["level"] == "torque"
        assert m["diverged"] or m["max_limit_violation"] <= CLAIMS["no_violation"]


# ------------------------------------------------------------------ obstacle
@pytest.mark.parametrize("solver", BASE + HQP)
def test_obstacle_distance_stays_above_margin(runs: dict[str, RunResult], solver: str) -> None:
    m = _m(runs, f"obstacle/{solver}")
    assert not m["diverged"], m["diverged_cause"]
    assert m["min_obstacle_distance"] >= m["obstacle_margin"] - 1e-3
    assert m["final_task_error"] <= 5e-3  # [m]


def test_obstacle_is_really_in_the_way() -> None:
    """Without the avoidance rows the arm passes through the sphere."""
    sc = quick("obstacle")
    import dataclasses

    no_obs = dataclasses.replace(
        sc, levels=tuple(tuple(t for t in lv if t.kind != "obstacle") for lv in sc.levels)
    )
    res = simulate(no_obs, "continuous", duration=0.6 * sc.duration)
    from contopt.robot import ObstacleAvoidance, RobotModel

    spec = next(t for lv in sc.levels for t in lv if t.kind == "obstacle").params
    oa = ObstacleAvoidance(RobotModel.pa10(), [(np.array(c), r) for c, r in spec["spheres"]])
    d = min(float(oa.distances(q).min()) for q in res.trace.q[::25])
    assert d < spec["margin"]


# ------------------------------------------------------------------ scenario files
def test_builtin_scenarios_load() -> None:
    assert {"exp1", "exp2", "force", "obstacle"} <= set(list_scenarios())
    for name in list_scenarios():
        sc = load_scenario(name)
        assert sc.control_period == 0.001 and sc.duration > 0
        q = quick(name)
        assert q.duration < sc.duration


_GOOD = """
level = "velocity"
duration = 1.0
angle_unit = "deg"
q0 = [0, 30, 0, 90, 0, 60, 0]
[[stack]]
kind = "joint_limits"
buffer = 0.1
gain = 10.0
[[stack]]
kind = "posture"
gain = 1.0
"""


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (_GOOD.replace("gain = 1.0", 'gain = "fast"'), "stack[1].gain"),
        (_GOOD.replace("buffer = 0.1", "buffer = 2.0"), "stack[0].buffer"),
        (_GOOD.replace("buffer = 0.1", "bufer = 0.1"), "stack[0].bufer"),
        (_GOOD.replace('kind = "posture"', 'kind = "dance"'), "stack[1].kind"),
        (_GOOD.replace('level = "velocity"', 'level = "jerk"'), "level"),
        (_GOOD.replace("duration = 1.0", "duration = -1.0"), "duration"),
        (_GOOD.replace("q0 = [0, 30, 0, 90, 0, 60, 0]", "q0 = [0, 30, 'a']"), "q0"),
        (
            _GOOD + '[[events]]\nkind = "force"\nbody = "link4"\nstart = 2.0\nstop = 1.0\n'
            "force = [1, 0, 0]\n",
            "events[0].stop",
        ),
        (_GOOD + "[solver]\ndamping = -1\n", "solver.damping"),
        ("duration = 2.0\n" + _GOOD, "not valid TOML"),
        (_GOOD + "colour = 1\n", "stack[1].colour"),
    ],
)
def test_malformed_scenario_names_file_and_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and field in msg, msg
    assert "\n" not in msg


def test_good_scenario_parses_and_overrides(tmp_path: Path) -> None:
    sc = parse_scenario(_GOOD, source="good.toml")
    assert sc.name == "good" and sc.q0[1] == pytest.approx(np.radians(30))
    path = tmp_path / "good.toml"
    path.write_text(_GOOD)
    assert load_scenario(f"{path}:limits_priority='bottom'").limits_priority == "bottom"
    with pytest.raises(ScenarioError, match="override"):
        load_scenario(path, colour="red")
    with pytest.raises(ScenarioError, match="no such built-in scenario"):
        load_scenario("exp9")


def test_time_scaling_scales_events_gains_and_forces() -> None:
    sc = load_scenario("force")
    q = sc.time_scaled(0.5)
    assert q.duration == pytest.approx(0.5 * sc.duration)
    assert q.forces[0].start == pytest.approx(0.5 * sc.forces[0].start)
    assert np.allclose(q.forces[0].force, np.array(sc.forces[0].force) / 0.25)
    g = [t.params["gain"] for lv in sc.levels for t in lv]
    gq = [t.params["gain"] for lv in q.levels for t in lv]
    assert np.allclose(gq, np.array(g) / 0.5)


def test_limits_priority_orders_the_levels() -> None:
    sc = load_scenario("exp2")
    kinds = lambda s: [lv[0].kind for lv in s.ordered_levels()]  # noqa: E731
    assert kinds(sc) == ["joint_limits", "visual", "posture"]
    assert kinds(sc.with_options(limits_priority="bottom")) == ["visual", "joint_limits", "posture"]


# ------------------------------------------------------------------ outputs, CLI, failures
def test_run_writes_metrics_and_trace(tmp_path: Path) -> None:
    res = simulate("exp1", "continuous", out=tmp_path, duration=0.05)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    meta = json.loads((tmp_path / "trace_meta.json").read_text())
    for key in (
        "joint_names",
        "level_names",
        "row_names",
        "q_min",
        "q_max",
        "buffer",
        "scenario_text",
        "solver",
        "level",
        "seed",
    ):
        assert key in meta, key
    with np.load(tmp_path / "trace.npz") as tr:
        T, n = tr["q"].shape
        assert T == 50 and n == 7
        for key, shape in (
            ("t", (T,)),
            ("dq", (T, n)),
            ("command", (T, n)),
            ("task_error", (T, len(meta["level_names"]))),
            ("activations", (T, len(meta["row_names"]))),
            ("step_time", (T,)),
        ):
            assert tr[key].shape == shape, key
        assert np.all(tr["step_time"] > 0)
    assert res.metrics["realtime_factor"] > 0 and 0 < res.metrics["controller_share"] < 1


def test_cli_missing_scenario_file_is_one_line_nonzero(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = cli_main(["run", str(tmp_path / "missing.toml"), "--solver", "continuous"])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and "missing.toml" in err


def test_cli_run_writes_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli_main(["run", "exp1", "--solver", "pinv", "--out", str(tmp_path), "--duration", "0.03"])
    assert rc == 0
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "trace.npz").is_file()
    assert "pinv" in capsys.readouterr().out


class _VelocityOnly(PinvSolver):
    name = "test-velocity-only"
    supports_torque = False


def test_solver_without_torque_variant_is_a_clear_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    register(_VelocityOnly.name, _VelocityOnly)
    rc = cli_main(["run", "force", "--solver", _VelocityOnly.name, "--out", str(tmp_path)])
    out = capsys.readouterr().out.strip()
    assert rc == 0 and len(out.splitlines()) == 1 and "torque" in out
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "torque" in m["failed"] and m["steps"] == 0 and not m["diverged"]


def test_divergence_is_detected_and_recorded() -> None:
    sc = load_scenario("exp1", max_joint_speed=0.05)  # the first motion is faster than that
    m = simulate(sc, "continuous", duration=0.5).metrics
    assert m["diverged"] and "speed" in m["diverged_cause"]
    assert 0 < m["diverged_time"] < 0.5 and m["failed"] is None


def test_target_behind_the_camera_is_a_recorded_failure(tmp_path: Path) -> None:
    text = load_scenario("exp1").text.replace(
        '[[stack]]\nkind = "posture"',
        '[[events]]\nkind = "move_target"\nat = 0.02\noffset = [0.0, 0.0, 2.0]\n\n'
        '[[stack]]\nkind = "posture"',
    )
    path = tmp_path / "behind.toml"
    path.write_text(text)
    m = simulate(path, "continuous", duration=0.05).metrics
    assert m["failed"] and "in front of the camera" in m["failed"] and not m["diverged"]
    assert m["failed_time"] == pytest.approx(0.02)


# ------------------------------------------------------------------ the visual task
def test_visual_task_matches_contopt_vision() -> None:
    from contopt.robot import RobotModel, vision

    robot = RobotModel.pa10()
    sc = load_scenario("exp1")
    p = sc.main_task.params  # type: ignore[union-attr]
    vs = VisualServo(robot, p["points"], p["desired"], p["gain"])
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = np.array(sc.q0) + rng.normal(0, 0.1, 7)
        R, pos = robot.frame_placement(q, "camera")
        proj = vision.project(vs.points, R, pos)
        kw = {"a_star": vs.a_star, "z_star": vs.z_star}
        L = vision.interaction_matrix(proj.xy, proj.Z, "paper", **kw)
        J_ref = vision.task_jacobian(L, robot.frame_jacobian(q, "camera"), R).J_s
        task = vs.velocity(q)
        assert np.allclose(vs.features(q), vision.features(proj.xy, "paper", **kw), atol=1e-12)
        assert np.allclose(task.J, J_ref, atol=1e-12)
        dq = rng.normal(0, 0.5, 7)
        h = 1e-6
        Jd = (vs.velocity(q + h * dq).J - vs.velocity(q - h * dq).J) / (2 * h)
        assert np.allclose(vs.drift(q, dq), Jd @ dq, rtol=1e-5, atol=1e-6)


def test_activation_switch_count() -> None:
    a = np.array([[0.0, 0.0], [0.2, 0.0], [0.0, 0.0], [0.5, 1.0], [0.7, 1.0]])
    assert activation_switches(a) == 4


def test_command_discontinuity_tells_a_jump_from_a_ramp() -> None:
    """A steep smooth ramp changes per step in proportion to the period and its residual
    vanishes (third order); a jump keeps its size at every period, chattering too."""
    from contopt.sim.metrics import command_discontinuity

    def ramp(t: np.ndarray) -> np.ndarray:  # 3 rad/s in about 20 ms, as exp2's S2
        return (3.0 * 0.5 * (1.0 + np.tanh((t - 0.05) / 0.005)))[:, None]

    residual = []
    for dt, per_step in ((1e-3, 0.3), (5e-4, 0.15)):
        t = np.arange(0.0, 0.1, dt)
        assert np.abs(np.diff(ramp(t), axis=0)).max() == pytest.approx(per_step, rel=0.02)
        residual.append(command_discontinuity(ramp(t)).max())
        jump = ramp(t) + 0.5 * (t >= 0.0305)[:, None]
        assert command_discontinuity(jump).max() == pytest.approx(0.5, abs=0.01)
    assert residual[0] < 0.1 * 0.3 and residual[0] / residual[1] > 6  # third order
    chatter = np.where(np.arange(40) % 2, 0.4, 0.0)[:, None] + np.linspace(0, 1, 40)[:, None]
    assert command_discontinuity(chatter)[2:-2] == pytest.approx(0.4, abs=1e-12)
    assert command_discontinuity(np.zeros((1, 3))).shape == (0,)
    assert command_discontinuity(np.array([[0.0], [1.0]])).tolist() == [1.0]


def test_a_bad_budget_is_an_input_error() -> None:
    from contopt.sim import Budget

    for bad in (-1.0, float("nan"), "10"):
        with pytest.raises(contopt.InputError, match="budget seconds"):
            Budget(bad)  # type: ignore[arg-type]
    with pytest.raises(contopt.InputError, match="budget project_margin"):
        Budget(10.0, project_margin=0.0)
    with pytest.raises(contopt.InputError, match="budget"):
        simulate("exp1", "continuous", duration=0.01, budget=10.0)  # type: ignore[arg-type]


def test_an_override_gets_the_checks_of_the_file() -> None:
    # a servo gain that the file would refuse is refused as an override too
    from contopt.exceptions import ScenarioError
    from contopt.sim.scenario import load_scenario

    with pytest.raises(ScenarioError, match="servo.gain"):
        load_scenario("exp1:servo_gain=1e9")
    assert load_scenario("exp1:servo_gain=100").servo_gain == 100.0


def test_control_period_and_timestep_overrides() -> None:
    """A control period below the model's 1 ms step needs MuJoCo's step set with it;
    the loop then runs twice the steps in the same time."""
    from contopt.sim.scenario import load_scenario

    sc = load_scenario("exp1:control_period=0.0005,timestep=0.0005")
    assert (sc.control_period, sc.timestep) == (0.0005, 0.0005)
    assert load_scenario("exp1").timestep is None
    with pytest.raises(ScenarioError, match="control_period: expected a multiple"):
        simulate("exp1:control_period=0.0005", "pinv", duration=0.01)
    res = simulate("exp1:control_period=0.0005,timestep=0.0005", "pinv", duration=0.01)
    assert res.metrics["steps"] == 20 and res.meta["control_period"] == 0.0005


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_the_loops_fast_paths_answer_as_the_general_path(level: str) -> None:
    """Along exp1's first steps, the answer of each law on the controller's prepared
    stack (each step's entries adopted: the fast paths) equals the law's general path on
    the step's entries compiled afresh (nothing kept)."""
    from contopt.compile import compile_stack
    from contopt.interface import inertia_factor
    from contopt.sim.control import Controller
    from contopt.sim.runner import _load_robot

    sc = quick("exp1")
    robot = _load_robot(sc)
    laws = [
        s
        for s in ("continuous", "pinv", "hqp-daqp", "wqp-daqp")
        if s in contopt.available_solvers()
    ]
    for law in laws:
        ctl = Controller(sc, robot, law, level)
        ref = contopt.make_solver(law)
        q = sc.initial_configuration(robot)
        dq = np.zeros(q.size)
        for _ in range(60):
            stack = ctl.stack(q, dq)
            prepared = ctl.prepared(stack)
            if level == "velocity":
                got = ctl.solver.solve_velocity(prepared).dq
                want = ref.velocity(compile_stack(stack, "velocity")).dq
                cmd = got
            else:
                M, b = robot.mass_matrix(q), robot.bias(q, dq)
                sol = ctl.solver.solve_torque(prepared, M, bias=b)
                got = sol.tau
                want = ref.torque(compile_stack(stack, "torque"), inertia_factor(M), b).tau
                assert sol.qdd is not None
                cmd = sol.qdd
            scale = 1.0 + float(np.abs(want).max())
            assert float(np.abs(got - want).max()) <= 1e-9 * scale, law
            dq = dq + 1e-3 * cmd if level == "torque" else cmd
            q = q + 1e-3 * dq
