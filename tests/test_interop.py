"""``contopt.interop.pink`` and ``contopt.interop.mink`` against the peers themselves.

* One level on ``wqp-daqp``: the velocity equals ``pink.solve_ik`` / ``mink.solve_ik``
  with DAQP (through qpsolvers) to 1e-9, over 100 random configurations per robot
  (PA-10, PUMA 560, and the UR5 for pink), a frame task on the end effector towards the
  pose of another random configuration (far: the joint limits bind in most cases) and
  a posture task, random costs, gains, LM damping, time steps and limits (the peer's
  defaults, explicit configuration and velocity limits, none).
* Two levels on ``hqp-daqp``: the adapter's answer is contopt's own on the stack built by
  hand from the peer's errors and Jacobians with contopt's joint-limit ``Inequality``;
  the top task's residual is the least the limits allow (``scipy``'s bounded least
  squares); ``continuous`` reads the limits as contopt's joint-limit inequality.
* The limits hold for four QP solvers (DAQP, quadprog, ProxQP; hqp and wqp), and
  one-sided rows are kept one-sided.
* Mismatched input raises contopt's errors; the peers are imported lazily.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import contopt
from contopt import Inequality, Task
from contopt.exceptions import InertLevelWarning, InputError, MissingDependency, SolverNotAvailable

pin = pytest.importorskip("pinocchio")
pytest.importorskip("mujoco")
pink = pytest.importorskip("pink")
mink = pytest.importorskip("mink")
pytest.importorskip("daqp")
pytest.importorskip("qpsolvers")

from contopt.interop import LIMIT_BAND  # noqa: E402
from contopt.interop import mink as cmink  # noqa: E402
from contopt.interop import pink as cpink  # noqa: E402
from contopt.robot import RobotModel, load_robot  # noqa: E402
from contopt.robot.tasks import FramePose, Posture  # noqa: E402

CASES = 100
TOL = 1e-9


@pytest.fixture(scope="module")
def robots() -> dict[str, RobotModel]:
    out = {"pa10": RobotModel.pa10(), "puma560": load_robot("puma560")}
    try:
        out["ur5"] = load_robot("ur5")
    except MissingDependency:
        pass
    return out


@pytest.fixture(scope="module")
def solvers() -> dict:
    """Built once and reused, as in a loop (their answers are a fresh solver's)."""
    return {name: contopt.make_solver(name) for name in ("wqp-daqp", "hqp-daqp", "continuous")}


# ----------------------------------------------------------------------------- problems
def _draw(rng: np.random.Generator) -> dict[str, float]:
    """Costs, gains, damping and time step of one case (of a well-conditioned QP:
    ``test_ill_conditioned_problems_agree_to_their_conditioning`` takes the others)."""
    return {
        "pos": float(rng.uniform(0.5, 2.0)),
        "ori": float(rng.uniform(0.1, 1.0)),
        "gain": float(rng.uniform(0.3, 1.0)),
        "lm": float(rng.choice([0.0, 1e-2])),
        "posture": float(rng.choice([1e-2, 1e-1, 1.0])),
        "dt": float(rng.choice([1e-2, 2e-2, 5e-2])),
        "damping": float(rng.choice([1e-12, 1e-6])),
        "limit_gain": float(rng.uniform(0.3, 0.95)),
    }


class PinkCase:
    """A pink configuration with a frame task (towards another configuration's pose of
    the end effector) and a posture task (towards the middle of the ranges)."""

    def __init__(self, robot: RobotModel, rng: np.random.Generator, margin: float = 0.01):
        self.robot, self.model = robot, robot.pin_model
        self.p = _draw(rng)
        self.q = robot.random_configuration(rng, margin=margin)
        self.conf = pink.Configuration(self.model, self.model.createData(), self.q)
        R, t = robot.frame_placement(robot.random_configuration(rng), robot.end_effector)
        self.frame = pink.tasks.FrameTask(
            robot.end_effector,
            position_cost=self.p["pos"],
            orientation_cost=self.p["ori"],
            gain=self.p["gain"],
            lm_damping=self.p["lm"],
        )
        self.frame.set_target(pin.SE3(R, t))
        self.posture = pink.tasks.PostureTask(cost=self.p["posture"])
        self.posture.set_target(robot.neutral())

    def limits(self, kind: str, rng: np.random.Generator) -> list | None:
        if kind == "default":
            return None
        if kind == "none":
            return []
        vmax = rng.uniform(0.5, 3.0, self.robot.n)
        return [
            pink.limits.ConfigurationLimit(self.model, config_limit_gain=self.p["limit_gain"]),
            pink.limits.VelocityLimit(self.model, velocity_limit=vmax),
        ]


class MinkCase:
    """The same problem for mink, on the MuJoCo model of the arm."""

    def __init__(self, robot: RobotModel, rng: np.random.Generator, margin: float = 0.01):
        self.robot, self.model = robot, robot.mj_model
        self.p = _draw(rng)
        self.q = robot.random_configuration(rng, margin=margin)
        self.conf = mink.Configuration(self.model, self.q)
        R, t = robot.mj_frame_placement(robot.random_configuration(rng), robot.end_effector)
        self.frame = mink.FrameTask(
            robot.end_effector,
            "site",
            position_cost=self.p["pos"],
            orientation_cost=self.p["ori"],
            gain=self.p["gain"],
            lm_damping=self.p["lm"],
        )
        self.frame.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), t))
        self.posture = mink.PostureTask(self.model, cost=self.p["posture"])
        self.posture.set_target(robot.neutral())

    def limits(self, kind: str, rng: np.random.Generator) -> list | None:
        if kind == "default":
            return None
        if kind == "none":
            return []
        vmax = rng.uniform(0.5, 3.0, self.robot.n)
        names = self.robot.joint_names
        return [
            mink.ConfigurationLimit(self.model, gain=self.p["limit_gain"]),
            mink.VelocityLimit(self.model, dict(zip(names, vmax, strict=True))),
        ]


def _inequalities(limits: list, conf, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The peer's own rows ``G dq <= h`` of ``limits``."""
    Gs, hs = [], []
    for lim in limits:
        res = lim.compute_qp_inequalities(conf, dt)
        if res is None or getattr(res, "inactive", False):
            continue
        Gs.append(res[0])
        hs.append(res[1])
    n = conf.model.nv
    return (np.vstack(Gs), np.hstack(hs)) if Gs else (np.zeros((0, n)), np.zeros(0))


# ------------------------------------------------------------------------- one level
def _differential(case_cls, adapter, peer_solve, robot, peer_defaults):
    """Max abs and relative difference of the velocities over the cases, and the number
    of cases whose answer has a limit at its bound."""
    wqp = {d: contopt.make_solver("wqp-daqp", damping=d) for d in (1e-12, 1e-6)}
    rng = np.random.default_rng([7, robot.n, len(robot.joint_names[0])])
    worst, worst_rel, active = 0.0, 0.0, 0
    for k in range(CASES):
        case = case_cls(robot, rng)
        p = case.p
        kind = ("default", "explicit", "none")[k % 3]
        limits = case.limits(kind, rng)
        tasks = [case.frame, case.posture]
        ref = peer_solve(
            case.conf, tasks, p["dt"], solver="daqp", damping=p["damping"], limits=limits
        )
        v = adapter.solve_ik(case.conf, tasks, p["dt"], wqp[p["damping"]], limits=limits)
        d = float(np.abs(v - ref).max())
        worst = max(worst, d)
        worst_rel = max(worst_rel, d / (1.0 + float(np.abs(ref).max())))
        G, h = _inequalities(peer_defaults(case) if limits is None else limits, case.conf, p["dt"])
        active += bool((G @ (ref * p["dt"]) >= h - 1e-9 * (1 + np.abs(h))).any())
    return worst, worst_rel, active


@pytest.mark.parametrize("name", ["pa10", "puma560", "ur5"])
def test_pink_one_level_matches_pink_solve_ik(name, robots):
    if name not in robots:
        pytest.skip(f"{name} is not installed")

    def defaults(case):
        return [case.model.configuration_limit, case.model.velocity_limit]

    worst, rel, active = _differential(PinkCase, cpink, pink.solve_ik, robots[name], defaults)
    print(f"pink {name}: max |v - v_pink| = {worst:.2e} (relative {rel:.2e}), {active} active")
    assert worst < TOL, f"{name}: {worst:.3e}"
    assert active > CASES // 4  # the limits bind: the active sets are exercised


@pytest.mark.parametrize("name", ["pa10", "puma560"])
def test_mink_one_level_matches_mink_solve_ik(name, robots):
    def defaults(case):
        return [mink.ConfigurationLimit(case.model)]

    worst, rel, active = _differential(MinkCase, cmink, mink.solve_ik, robots[name], defaults)
    print(f"mink {name}: max |v - v_mink| = {worst:.2e} (relative {rel:.2e}), {active} active")
    assert worst < TOL, f"{name}: {worst:.3e}"
    assert active > CASES // 4


@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_ill_conditioned_problems_agree_to_their_conditioning(peer, robots):
    """A posture cost of 1e-3 (a weight of 1e-6 on the direction the frame task leaves
    free) and dt = 1 ms: both answers are only as accurate as the QP's conditioning (a
    50-digit reference put pink's 2e-9 and contopt's 2e-16 from the optimum in a case
    with every joint at a bound), so the velocities agree to eps * cond(H) * (1 + |v|)."""
    robot = robots["pa10"]
    rng = np.random.default_rng(8)
    adapter, peer_solve = (cpink, pink.solve_ik) if peer == "pink" else (cmink, mink.solve_ik)
    wqp = {d: contopt.make_solver("wqp-daqp", damping=d) for d in (1e-12, 1e-6)}
    worst = 0.0
    for k in range(50):
        case = PinkCase(robot, rng) if peer == "pink" else MinkCase(robot, rng)
        case.posture.cost = 1e-3 if peer == "pink" else np.full(robot.n, 1e-3)
        limits = case.limits(("default", "explicit", "none")[k % 3], rng)
        tasks, dt, damping = [case.frame, case.posture], 1e-3, case.p["damping"]
        ref = peer_solve(case.conf, tasks, dt, solver="daqp", damping=damping, limits=limits)
        stack = adapter.build_stack(case.conf, tasks, dt, limits=limits)
        v = wqp[damping].solve_velocity(stack).dq
        F = np.vstack([t.J for t in stack[-1]])
        cond = np.linalg.cond(F.T @ F + damping * np.eye(robot.n))
        bound = np.finfo(float).eps * cond * (1.0 + float(np.abs(ref).max()))
        worst = max(worst, float(np.abs(v - ref).max()) / bound)
    print(f"{peer} ill-conditioned: max |v - v_peer| / (eps cond(H) (1 + |v|)) = {worst:.1f}")
    assert worst < 1e3


def test_each_adapter_keeps_its_peers_frame_jacobian(robots):
    """On a target that differs by a translation only, mink 1.3's frame Jacobian drops
    the coupling term of Jlog6 (its ``SE3.ljacinv`` is the identity at zero rotation),
    pink's keeps it: the peers answer differently, and each adapter answers as its peer."""
    robot = robots["pa10"]
    q = robot.neutral() + 0.3
    R, t = robot.frame_placement(q, "ee")
    t = t + np.array([0.05, 0.0, -0.02])
    conf = pink.Configuration(robot.pin_model, robot.pin_model.createData(), q)
    frame = pink.tasks.FrameTask("ee", position_cost=1.0, orientation_cost=0.5)
    frame.set_target(pin.SE3(R, t))
    mconf = mink.Configuration(robot.mj_model, q)
    mframe = mink.FrameTask("ee", "site", position_cost=1.0, orientation_cost=0.5)
    mframe.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), t))
    gap = np.abs(frame.compute_jacobian(conf) - mframe.compute_jacobian(mconf)).max()
    assert gap > 1e-3
    posture = pink.tasks.PostureTask(cost=0.1)
    posture.set_target(q)
    mposture = mink.PostureTask(robot.mj_model, cost=0.1)
    mposture.set_target(q)
    limits = [pink.limits.ConfigurationLimit(robot.pin_model, 0.5)]
    tasks = [frame, posture]
    ref = pink.solve_ik(conf, tasks, 0.01, solver="daqp", limits=limits)
    np.testing.assert_allclose(cpink.solve_ik(conf, tasks, 0.01, limits=limits), ref, 0, TOL)
    mlimits = [mink.ConfigurationLimit(robot.mj_model, 0.5)]
    mtasks = [mframe, mposture]
    mref = mink.solve_ik(mconf, mtasks, 0.01, solver="daqp", limits=mlimits)
    v = cmink.solve_ik(mconf, mtasks, 0.01, limits=mlimits)
    np.testing.assert_allclose(v, mref, 0, TOL)
    assert np.abs(ref - mref).max() > 1e-3


@pytest.mark.parametrize("name", ["pa10", "puma560"])
def test_contopts_own_tasks_in_pinks_convention_match_pink_solve_ik(name, robots):
    """Without the adapter: contopt's FramePose(convention="local") with pink's costs and
    LM term, a Posture, a joint-limit Inequality and a VelocityLimit, solved by
    wqp-daqp, give pink.solve_ik's velocity (the error and Jacobian equal pink's up to
    the sign convention of the Jacobian), over 100 configurations."""
    robot = robots[name]
    model = robot.pin_model
    law = contopt.make_solver("wqp-daqp", damping=1e-12)
    rng = np.random.default_rng([9, robot.n])
    worst, at_vmax = 0.0, 0
    for _ in range(CASES):
        case = PinkCase(robot, rng)
        p, q, dt = case.p, case.q, case.p["dt"]
        case.posture.set_target(robot.neutral())
        vmax = rng.uniform(0.5, 3.0, robot.n)
        limits = [
            pink.limits.ConfigurationLimit(model, config_limit_gain=p["limit_gain"]),
            pink.limits.VelocityLimit(model, velocity_limit=vmax),
        ]
        ref = pink.solve_ik(
            case.conf, [case.frame, case.posture], dt, solver="daqp", damping=1e-12, limits=limits
        )
        pose = FramePose(
            robot,
            robot.end_effector,
            case.frame.transform_target_to_world,
            gain=p["gain"] / dt,
            convention="local",
            position_cost=p["pos"],
            orientation_cost=p["ori"],
            lm_damping=p["lm"] * dt * dt,
        )
        posture = Posture(robot, robot.neutral(), gain=1.0 / dt, weight=p["posture"])
        joint_limits = contopt.Inequality(
            np.eye(robot.n),
            q,
            model.lowerPositionLimit,
            model.upperPositionLimit,
            buffer=1e-3,
            gain=p["limit_gain"] / dt,
        )
        stack = [
            [joint_limits, contopt.VelocityLimit.joints(vmax)],
            [pose.velocity(q), posture.velocity(q)],
        ]
        v = law.solve_velocity(stack).dq
        worst = max(worst, float(np.abs(v - ref).max()))
        at_vmax += bool((np.abs(ref) >= vmax * (1 - 1e-9)).any())
        bare = FramePose(
            robot, robot.end_effector, case.frame.transform_target_to_world, convention="local"
        )
        np.testing.assert_allclose(bare.error(q), case.frame.compute_error(case.conf), 0, 1e-12)
        np.testing.assert_allclose(
            bare.jacobian(q), -case.frame.compute_jacobian(case.conf), 0, 1e-12
        )
    print(f"contopt tasks vs pink {name}: max |v - v_pink| = {worst:.2e}, {at_vmax} at vmax")
    assert worst < TOL
    assert at_vmax > CASES // 4


def test_tasks_sharing_a_level_and_one_sided_limit_rows_match_pink(robots):
    """Three tasks in one level (two frames, a posture), and a limit of one-sided rows
    (no row is the opposite of another): the adapter keeps them one-sided."""
    robot = robots["pa10"]
    rng = np.random.default_rng(3)

    class HalfSpaces:  # G dq <= h, rows not paired
        def __init__(self, G, h):
            self.G, self.h = G, h

        def compute_qp_inequalities(self, configuration, dt):
            return self.G, self.h * dt

    wqp = contopt.make_solver("wqp-daqp")
    worst = 0.0
    for _ in range(20):
        case = PinkCase(robot, rng)
        other = pink.tasks.FrameTask("camera", position_cost=0.3, orientation_cost=0.0)
        other.set_target(pin.SE3(*robot.frame_placement(robot.random_configuration(rng), "camera")))
        G = rng.standard_normal((4, robot.n))
        lim = [HalfSpaces(G, rng.uniform(0.1, 1.0, 4)), pink.limits.ConfigurationLimit(case.model)]
        ineq = cpink.convert_limit(lim[0], case.conf, 0.01)
        assert np.isneginf(ineq.lower).all() and ineq.J.shape == (4, robot.n)
        tasks = [case.frame, other, case.posture]
        ref = pink.solve_ik(case.conf, tasks, 0.01, solver="daqp", limits=lim)
        v = cpink.solve_ik(case.conf, tasks, 0.01, wqp, limits=lim)
        worst = max(worst, float(np.abs(v - ref).max()))
        assert (G @ v <= lim[0].h + 1e-9).all()
    assert worst < TOL, worst


# ------------------------------------------------------------------------- hierarchy
def _own_stack(WJ, r, P, p, q, robot, gain, dt):
    """contopt's stack by hand: its joint-limit inequality, the frame, the posture."""
    ineq = Inequality(
        np.eye(robot.n), q, robot.q_min, robot.q_max, buffer=LIMIT_BAND / gain, gain=gain / dt
    )
    return [ineq, Task(WJ, r), Task(P, p)]


@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_two_levels_hqp_meets_the_top_task_as_well_as_the_limits_allow(peer, robots, solvers):
    robot = robots["pa10"]
    hqp, wqp, cont = solvers["hqp-daqp"], solvers["wqp-daqp"], solvers["continuous"]
    rng = np.random.default_rng(11)
    adapter = cpink if peer == "pink" else cmink
    d_own = d_best = d_cont = 0.0
    unreachable = 0
    for _ in range(50):
        case = PinkCase(robot, rng, margin=0.0) if peer == "pink" else MinkCase(robot, rng, 0.0)
        p, q, n = case.p, case.q, robot.n
        gain, dt = p["limit_gain"], p["dt"]
        if peer == "pink":
            limits = [pink.limits.ConfigurationLimit(case.model, config_limit_gain=gain)]
        else:
            limits = [mink.ConfigurationLimit(case.model, gain=gain)]
        levels = [[case.frame], [case.posture]]
        stack = adapter.build_stack(case.conf, levels, dt, limits=limits)
        assert [len(level) for level in stack] == [1, 1 + (p["lm"] > 0), 1]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            v = adapter.solve_ik(case.conf, levels, dt, hqp, limits=limits)
        # an LM term on the top level leaves the posture no freedom: said
        assert [w.category for w in caught] == [InertLevelWarning] * (p["lm"] > 0)
        scale = 1.0 + float(np.abs(v).max())
        np.testing.assert_allclose(hqp.solve_velocity(stack).dq, v, rtol=0, atol=1e-12 * scale)
        # the same from the peer's numbers by hand
        f, ps = case.frame, case.posture
        w = np.broadcast_to(np.asarray(f.cost, float), (6,))
        WJ = w[:, None] * f.compute_jacobian(case.conf)
        r = -f.gain * w * f.compute_error(case.conf) / dt
        P = ps.compute_jacobian(case.conf) * p["posture"]
        pr = -ps.gain * p["posture"] * ps.compute_error(case.conf) / dt
        own = _own_stack(WJ, r, P, pr, q, robot, gain, dt)
        if p["lm"] > 0:
            mu = p["lm"] * float((r * dt) @ (r * dt))
            own[1] = [own[1], Task(np.sqrt(mu) * np.eye(n), np.zeros(n))]
        d_own = max(d_own, float(np.abs(hqp.solve_velocity(own).dq - v).max()) / scale)
        # the top task: the least residual within the limits (bounded least squares)
        lo, up = gain * (robot.q_min - q) / dt, gain * (robot.q_max - q) / dt
        A, b = WJ, r
        if p["lm"] > 0:
            A = np.vstack([WJ, np.sqrt(mu) * np.eye(n)])
            b = np.concatenate([r, np.zeros(n)])
        best = lsq_linear(A, b, bounds=(lo, up), method="bvls", tol=1e-14)
        res = float(np.linalg.norm(A @ v - b))
        res_best = float(np.linalg.norm(A @ best.x - b))
        d_best = max(d_best, abs(res - res_best) / (1.0 + res_best))
        unreachable += res_best > 1e-6
        one = adapter.solve_ik(case.conf, [[case.frame, case.posture]], dt, wqp, limits=limits)
        assert res <= float(np.linalg.norm(A @ one - b)) * (1 + 1e-9) + 1e-9
        # continuous: the limits as contopt's joint-limit inequality
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InertLevelWarning)
            vc = adapter.solve_ik(case.conf, levels, dt, cont, limits=limits)
        oc = cont.solve_velocity(own).dq
        d_cont = max(d_cont, float(np.abs(vc - oc).max()) / (1.0 + float(np.abs(oc).max())))
    print(f"{peer} hqp: own {d_own:.1e}, best {d_best:.1e}, continuous {d_cont:.1e}")
    assert d_own < TOL and d_best < 1e-7 and d_cont < TOL
    assert unreachable > 10  # the limits bind the top task


# ---------------------------------------------------------------------------- limits
@pytest.mark.parametrize("peer", ["pink", "mink"])
@pytest.mark.parametrize("solver", ["wqp-daqp", "hqp-daqp", "hqp-quadprog", "wqp-proxqp"])
def test_the_limits_hold(peer, solver, robots):
    if solver not in contopt.available_solvers():
        pytest.skip(f"{solver} is not installed")
    law = contopt.make_solver(solver)
    robot = robots["pa10"]
    rng = np.random.default_rng(5)
    adapter = cpink if peer == "pink" else cmink
    for k in range(30):
        case = PinkCase(robot, rng, 0.0) if peer == "pink" else MinkCase(robot, rng, 0.0)
        limits = case.limits("explicit", rng)
        dt = case.p["dt"]
        # the peer's one level, and the two levels in strict priority
        tasks = [case.frame, case.posture] if k % 2 else [[case.frame], [case.posture]]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InertLevelWarning)
            v = adapter.solve_ik(case.conf, tasks, dt, law, limits=limits)
        G, h = _inequalities(limits, case.conf, dt)
        viol = float((G @ (v * dt) - h).max())
        assert viol <= 1e-6 * (1.0 + float(np.abs(h).max())), (solver, viol)


@pytest.mark.parametrize("peer", ["pink", "mink"])
@pytest.mark.parametrize("solver", ["continuous", "pinv"])
def test_a_peers_velocity_limit_holds_for_the_projection_laws(peer, solver, robots):
    """A peer's VelocityLimit becomes contopt's VelocityLimit: the projection laws scale
    their command into it (an activated row on its constant slack would never act)."""
    law = contopt.make_solver(solver)
    robot = robots["pa10"]
    rng = np.random.default_rng(6)
    adapter = cpink if peer == "pink" else cmink
    scaled = 0
    for _ in range(30):
        case = PinkCase(robot, rng, 0.0) if peer == "pink" else MinkCase(robot, rng, 0.0)
        limits = case.limits("explicit", rng)[1:]  # the velocity limit alone
        dt = case.p["dt"]
        sol = adapter.solve(case.conf, [case.frame, case.posture], dt, law, limits=limits)
        G, h = _inequalities(limits, case.conf, dt)
        assert float((G @ (sol.dq * dt) - h).max()) <= 1e-9 * float(np.abs(h).max())
        scaled += sol.info["velocity_scale"] < 1.0
    assert scaled > 5


def test_limit_rows_pair_a_row_with_its_opposite():
    from contopt.interop import limit_rows

    G = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 1.0], [0.0, -1.0]])
    h = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    A, lo, up = limit_rows(G, h)
    np.testing.assert_array_equal(A, G[[0, 1, 3]])
    np.testing.assert_array_equal(lo, [-3.0, -5.0, -np.inf])
    np.testing.assert_array_equal(up, [1.0, 2.0, 4.0])
    # the peers' layout [P; -P]
    P = np.eye(3)[[0, 2]]
    A, lo, up = limit_rows(np.vstack([P, -P]), np.array([1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_array_equal(A, P)
    np.testing.assert_array_equal(lo, [-3.0, -4.0])
    np.testing.assert_array_equal(up, [1.0, 2.0])


def test_rows_bounded_by_inf_bound_nothing(pink_case):
    class Rows:
        def __init__(self, h):
            self.h = np.asarray(h, dtype=float)

        def compute_qp_inequalities(self, configuration, dt):
            return np.eye(7)[:3], self.h

    c = pink_case
    ineq = cpink.convert_limit(Rows([1.0, np.inf, 2.0]), c.conf, 0.01)
    np.testing.assert_array_equal(ineq.upper, [1.0, 2.0])
    assert cpink.convert_limit(Rows([np.inf] * 3), c.conf, 0.01) is None
    _raises(
        "limit: h of Rows.compute_qp_inequalities (but +inf)",
        cpink.convert_limit,
        Rows([1, np.nan, 1]),
        c.conf,
        0.01,
    )
    # a limit without rows adds no level
    stack = cpink.build_stack(c.conf, [c.frame], 0.01, limits=[Rows([np.inf] * 3)])
    assert len(stack) == 1 and all(isinstance(t, Task) for t in stack[0])
    sol = cpink.solve(c.conf, [c.frame, c.posture], 0.01, "hqp-daqp")
    assert sol.solver == "hqp-daqp" and sol.activations[0] is not None


# ---------------------------------------------------------------------------- errors
@pytest.fixture(scope="module")
def pink_case(robots):
    return PinkCase(robots["pa10"], np.random.default_rng(0))


@pytest.fixture(scope="module")
def mink_case(robots):
    return MinkCase(robots["pa10"], np.random.default_rng(0))


def _raises(argument: str, f, *args, **kwargs) -> InputError:
    with pytest.raises(InputError) as info:
        f(*args, **kwargs)
    assert info.value.argument == argument, str(info.value)
    return info.value


def test_a_configuration_of_the_wrong_type_is_refused(pink_case, mink_case):
    e = _raises("configuration", cpink.solve_ik, mink_case.conf, [pink_case.frame], 0.01)
    assert "pink.Configuration" in e.expected
    _raises("configuration", cmink.build_stack, pink_case.conf, [mink_case.frame], 0.01)
    _raises("configuration", cpink.build_stack, pink_case.q, [pink_case.frame], 0.01)


def test_levels_must_be_a_list_of_non_empty_levels(pink_case, mink_case):
    c, f = pink_case, pink_case.frame
    _raises("tasks", cpink.build_stack, c.conf, f, 0.01)
    _raises("tasks", cpink.build_stack, c.conf, [], 0.01)
    _raises("tasks[1]", cpink.build_stack, c.conf, [[f], []], 0.01)
    _raises("tasks[1]", cmink.build_stack, mink_case.conf, [[mink_case.frame], ()], 0.01)
    # a list mixing tasks and levels: ambiguous, refused
    e = _raises("tasks", cmink.build_stack, mink_case.conf, [mink_case.frame, ()], 0.01)
    assert "mixing" in e.expected and "tasks[1] a tuple" in e.got


def test_tasks_without_an_error_and_a_jacobian_are_refused(pink_case, mink_case, robots):
    c = pink_case
    e = _raises("tasks[0][1]", cpink.build_stack, c.conf, [[c.frame, object()]], 0.01)
    assert "compute_error" in e.got
    limit = pink.limits.ConfigurationLimit(c.model)
    _raises("tasks[1]", cpink.build_stack, c.conf, [c.frame, limit], 0.01)
    # a pink barrier has a Jacobian, no error
    barrier = pink.barriers.PositionBarrier(robots["pa10"].end_effector, indices=[2], p_min=[0.0])
    _raises("tasks[0]", cpink.build_stack, c.conf, [barrier], 0.01)
    # mink's kinetic-energy task has no least-squares objective
    kinetic = mink.KineticEnergyRegularizationTask(cost=1.0)
    _raises("tasks[1]", cmink.build_stack, mink_case.conf, [mink_case.frame, kinetic], 0.01)
    # a task or a limit of the other peer
    e = _raises("tasks[0]", cpink.build_stack, c.conf, [mink_case.frame], 0.01)
    assert "a mink task" in e.got
    lim = [pink.limits.ConfigurationLimit(c.model)]
    _raises("limits[0]", cmink.build_stack, mink_case.conf, [mink_case.frame], 0.01, limits=lim)

    # a task whose error fails on this configuration
    class Broken:
        cost, gain, lm_damping = 1.0, 1.0, 0.0

        def compute_error(self, configuration):
            raise KeyError("no such frame")

        def compute_jacobian(self, configuration):
            return np.eye(7)

    e = _raises("tasks[0]", cpink.build_stack, c.conf, [Broken()], 0.01)
    assert "KeyError" in e.got


def test_a_task_redefining_the_objective_is_refused(pink_case, mink_case):
    class Mine(pink.tasks.PostureTask):
        def compute_qp_objective(self, configuration):
            return super().compute_qp_objective(configuration)

    t = Mine(cost=1.0)
    t.set_target(pink_case.q)
    e = _raises("tasks[0]", cpink.build_stack, pink_case.conf, [t], 0.01)
    assert "compute_qp_objective" in e.got

    class MineToo(mink.PostureTask):
        def compute_qp_residual(self, configuration):
            return None

    t2 = MineToo(mink_case.model, cost=1.0)
    t2.set_target(mink_case.q)
    _raises("tasks[0]", cmink.build_stack, mink_case.conf, [t2], 0.01)
    # mink's own FrameTask redefines them (sharing one transform): accepted
    assert cmink.build_stack(mink_case.conf, [mink_case.frame], 0.01)


def test_bad_limits_dt_and_options_are_refused(pink_case, robots):
    c = pink_case
    _raises("limits", cpink.build_stack, c.conf, [c.frame], 0.01, limits=c.frame)
    _raises("limits[0]", cpink.build_stack, c.conf, [c.frame], 0.01, limits=[c.frame])
    barrier = pink.barriers.PositionBarrier(robots["pa10"].end_effector, indices=[2], p_min=[0.0])
    limits = [pink.limits.ConfigurationLimit(c.model), barrier]
    e = _raises("limits[1]", cpink.build_stack, c.conf, [c.frame], 0.01, limits=limits)
    assert "barrier" in e.expected
    _raises("dt", cpink.build_stack, c.conf, [c.frame], 0.0)
    _raises("dt", cpink.solve_ik, c.conf, [c.frame], -1.0)
    _raises("limit_band", cpink.build_stack, c.conf, [c.frame], 0.01, limit_band=0.0)
    wqp = contopt.make_solver("wqp-daqp")
    _raises("options", cpink.solve_ik, c.conf, [c.frame], 0.01, wqp, damping=1e-6)
    _raises("solver", cpink.solve_ik, c.conf, [c.frame], 0.01, 3)
    # by name, the options go to make_solver
    v = cpink.solve_ik(c.conf, [c.frame, c.posture], 0.01, "wqp-daqp", damping=1e-12)
    np.testing.assert_allclose(v, cpink.solve_ik(c.conf, [c.frame, c.posture], 0.01), 0, 0)
    # one level given as a list of levels is the same problem
    np.testing.assert_allclose(v, cpink.solve_ik(c.conf, [[c.frame, c.posture]], 0.01), 0, 0)


def test_a_configuration_outside_its_limits_with_the_safety_break(robots):
    robot = robots["pa10"]
    q = robot.neutral()
    q[0] = robot.q_max[0] + 0.1
    conf = pink.Configuration(robot.pin_model, robot.pin_model.createData(), q)
    posture = pink.tasks.PostureTask(cost=1.0)
    posture.set_target(robot.neutral())
    e = _raises("configuration", cpink.solve_ik, conf, [posture], 0.01)
    assert "limits" in e.expected
    v = cpink.solve_ik(conf, [posture], 0.01, safety_break=False)  # as pink's
    ref = pink.solve_ik(conf, [posture], 0.01, solver="daqp", safety_break=False)
    np.testing.assert_allclose(v, ref, rtol=0, atol=TOL)
    mconf = mink.Configuration(robot.mj_model, q)
    mposture = mink.PostureTask(robot.mj_model, cost=1.0)
    mposture.set_target(robot.neutral())
    _raises("configuration", cmink.solve_ik, mconf, [mposture], 0.01, safety_break=True)
    v = cmink.solve_ik(mconf, [mposture], 0.01)  # mink's default: no safety break
    ref = mink.solve_ik(mconf, [mposture], 0.01, solver="daqp")
    np.testing.assert_allclose(v, ref, rtol=0, atol=TOL)


def test_missing_peer_raises_missing_dependency(monkeypatch, pink_case, mink_case):
    monkeypatch.setitem(sys.modules, "pink", None)  # import pink now raises ImportError
    with pytest.raises(MissingDependency) as info:
        cpink.build_stack(pink_case.conf, [pink_case.frame], 0.01)
    assert info.value.module == "pink" and "pip install contopt[" in str(info.value)
    monkeypatch.setitem(sys.modules, "mink", None)
    with pytest.raises(MissingDependency):
        cmink.solve_ik(mink_case.conf, [mink_case.frame], 0.01)


def test_importing_contopt_and_the_adapters_imports_no_peer():
    code = (
        "import sys, contopt, contopt.interop, contopt.interop.pink, contopt.interop.mink\n"
        "bad = [m for m in ('pink', 'mink') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_convert_task_takes_over_cost_gain_and_lm_damping(pink_case):
    c = pink_case
    frame = pink.tasks.FrameTask(
        c.robot.end_effector, position_cost=2.0, orientation_cost=0.5, gain=0.5, lm_damping=0.1
    )
    frame.set_target(c.frame.transform_target_to_world)
    dt = 0.02
    main, lm = cpink.convert_task(frame, c.conf, dt)
    w = np.array([2.0] * 3 + [0.5] * 3)
    e, J = frame.compute_error(c.conf), frame.compute_jacobian(c.conf)
    np.testing.assert_array_equal(main.J, w[:, None] * J)
    np.testing.assert_allclose(main.ref, -0.5 * w * e / dt, rtol=1e-15)
    mu = 0.1 * float(np.sum((0.5 * w * e) ** 2))
    np.testing.assert_allclose(lm.J, np.sqrt(mu) * np.eye(c.robot.n), rtol=1e-14)
    np.testing.assert_array_equal(lm.ref, 0.0)
    # pink's Hessian and linear term, divided by dt^2 (velocity units)
    H, g = frame.compute_qp_objective(c.conf)
    np.testing.assert_allclose(main.J.T @ main.J + lm.J.T @ lm.J, H, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(-main.J.T @ main.ref * dt, g, rtol=1e-12, atol=1e-12)


# ------------------------------------------------- the peers' call shape (issue 26)
def _erd_model(relative: str):
    """A pinocchio model of example-robot-data, loaded as a pink user loads it."""
    from contopt.robot.catalog import _example_robot_data

    try:
        path = _example_robot_data(relative)
    except MissingDependency:
        pytest.skip("example-robot-data is not installed")
    return pin.buildModelFromUrdf(str(path))


PANDA = "panda_description/urdf/panda.urdf"
UR10 = "ur_description/urdf/ur10_robot.urdf"


def _conditioning_bound(stack, nv: int, damping: float, v: np.ndarray) -> float:
    """eps cond(H) (1 + |v|), H = F^T F + damping I of the stack's (one) task level: the
    accuracy to which two exact solvers of the QP can agree."""
    F = np.vstack([t.J for t in stack[-1]])
    cond = np.linalg.cond(F.T @ F + damping * np.eye(nv))
    return float(np.finfo(float).eps * cond * (1.0 + np.abs(v).max()))


def _pink_problem(model, frame_name: str, rng: np.random.Generator):
    """A random configuration within the limits, a frame task towards a random pose
    near the current one and a posture task, with random costs, gain and LM damping."""
    lo, up = model.lowerPositionLimit, model.upperPositionLimit
    q = rng.uniform(lo + 0.02 * (up - lo), up - 0.02 * (up - lo))
    conf = pink.Configuration(model, model.createData(), q)
    frame = pink.tasks.FrameTask(
        frame_name,
        position_cost=float(rng.uniform(0.5, 2.0)),
        orientation_cost=float(rng.uniform(0.1, 1.0)),
        gain=float(rng.uniform(0.3, 1.0)),
        lm_damping=float(rng.choice([0.0, 1e-2, 1.0])),
    )
    offset = pin.SE3(pin.exp3(rng.normal(0.0, 0.4, 3)), rng.normal(0.0, 0.15, 3))
    frame.set_target(conf.get_transform_frame_to_world(frame_name) * offset)
    posture = pink.tasks.PostureTask(cost=float(rng.choice([1e-2, 1e-1, 1.0])))
    posture.set_target(pin.neutral(model))
    return conf, [frame, posture]


@pytest.mark.parametrize(("relative", "frame_name"), [(PANDA, "panda_hand_tcp"), (UR10, "tool0")])
def test_pinks_flat_list_is_pinks_problem(relative, frame_name):
    """pink's own call, ``solve_ik(configuration, [frame, posture], dt, solver="daqp",
    damping=d)``, on a Panda (9 joints, the fingers' too) and a UR10 of
    example-robot-data at 60 random configurations and targets: contopt's velocity is
    pink's to the QP's conditioning, eps cond(H) (1 + |v|). Read as one strict level per
    task (the adapter's former reading), the same call is 1e-4 and more away."""
    model = _erd_model(relative)
    rng = np.random.default_rng([26, model.nv])
    worst, worst_abs, apart = 0.0, 0.0, 0
    for k in range(60):
        conf, tasks = _pink_problem(model, frame_name, rng)
        dt = float(rng.choice([1e-2, 5e-2]))
        damping = float(rng.choice([1e-12, 1e-6]))
        limits = None if k % 2 else []
        ref = pink.solve_ik(conf, tasks, dt, solver="daqp", damping=damping, limits=limits)
        v = cpink.solve_ik(conf, tasks, dt, solver="daqp", damping=damping, limits=limits)
        stack = cpink.build_stack(conf, tasks, dt, limits=limits)
        assert len(stack[-1]) >= 2  # the frame and the posture share the one level
        bound = _conditioning_bound(stack, model.nv, damping, ref)
        worst = max(worst, float(np.abs(v - ref).max()) / bound)
        worst_abs = max(worst_abs, float(np.abs(v - ref).max()))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InertLevelWarning)
            strict = cpink.solve_ik(conf, [[t] for t in tasks], dt, "hqp-daqp", limits=limits)
        apart += float(np.abs(strict - ref).max()) > 1e-4
    print(
        f"pink {relative}: max |v - v_pink| = {worst_abs:.2g}, "
        f"/ (eps cond(H) (1 + |v|)) = {worst:.2g}; strict reading 1e-4 away: {apart}/60"
    )
    assert worst < 1e3  # as test_ill_conditioned_problems_agree_to_their_conditioning
    assert apart > 30  # the strict reading is another problem


def test_minks_flat_list_is_minks_problem():
    """mink's own call on the UR10 of example-robot-data (its MuJoCo model), 60 random
    configurations and targets, with mink's backend names: contopt's velocity is mink's
    to the QP's conditioning with ``"daqp"``; with ``"quadprog"`` to 1e-7 relative, the
    agreement contopt's quadprog backend declares (it adds 1e-12 max(1, max H_ii) I to
    the Hessian, more than mink's damping when the costs are large)."""
    from contopt.robot.catalog import _example_robot_data

    try:
        robot = RobotModel.from_urdf(_example_robot_data(UR10))
    except MissingDependency:
        pytest.skip("example-robot-data is not installed")
    rng = np.random.default_rng(261)
    worst = 0.0
    for k in range(60):
        q = robot.random_configuration(rng, 0.02)
        conf = mink.Configuration(robot.mj_model, q)
        frame = mink.FrameTask(
            "wrist_3_link",
            "body",
            position_cost=float(rng.uniform(0.5, 2.0)),
            orientation_cost=float(rng.uniform(0.1, 1.0)),
            gain=float(rng.uniform(0.3, 1.0)),
            lm_damping=float(rng.choice([0.0, 1e-2, 1.0])),
        )
        here = conf.get_transform_frame_to_world("wrist_3_link", "body")
        frame.set_target(here @ mink.SE3.exp(rng.normal(0.0, 0.3, 6)))
        posture = mink.PostureTask(robot.mj_model, cost=float(rng.choice([1e-2, 1e-1, 1.0])))
        posture.set_target(robot.neutral())
        tasks, dt = [frame, posture], float(rng.choice([1e-2, 5e-2]))
        solver = ("daqp", "quadprog")[k % 2]
        limits = None if k % 3 else [mink.ConfigurationLimit(robot.mj_model, gain=0.5)]
        ref = mink.solve_ik(conf, tasks, dt, solver, damping=1e-12, limits=limits)
        v = cmink.solve_ik(conf, tasks, dt, solver, damping=1e-12, limits=limits)
        d = float(np.abs(v - ref).max())
        if solver == "daqp":
            stack = cmink.build_stack(conf, tasks, dt, limits=limits)
            worst = max(worst, d / _conditioning_bound(stack, robot.n, 1e-12, ref))
        else:
            assert d <= 1e-7 * (1.0 + float(np.abs(ref).max())), (k, d)
    print(f"mink ur10: max |v - v_mink| / (eps cond(H) (1 + |v|)) = {worst:.2g}")
    assert worst < 1e3


def test_the_peers_backend_names(pink_case):
    """pink's and mink's solver names (qpsolvers' backends) read as wqp-<name> for the
    peer's flat list; with a list of levels the law must be named; an unknown name is
    refused with contopt's names."""
    c = pink_case
    tasks = [c.frame, c.posture]
    for name in ("daqp", "quadprog"):
        v = cpink.solve_ik(c.conf, tasks, 0.01, name, damping=1e-12)
        w = cpink.solve_ik(c.conf, tasks, 0.01, f"wqp-{name}", damping=1e-12)
        np.testing.assert_array_equal(v, w)
        ref = pink.solve_ik(c.conf, tasks, 0.01, solver=name, damping=1e-12)
        # quadprog: to the agreement its contopt backend declares (its regularisation)
        atol = TOL if name == "daqp" else 1e-7 * (1.0 + float(np.abs(ref).max()))
        np.testing.assert_allclose(v, ref, rtol=0, atol=atol)
    with pytest.raises(SolverNotAvailable, match="'hqp-daqp' \\(strict priorities\\)"):
        cpink.solve_ik(c.conf, [[c.frame], [c.posture]], 0.01, "daqp")
    with pytest.raises(SolverNotAvailable, match="wqp-<backend>") as info:
        cpink.solve_ik(c.conf, tasks, 0.01, "cvxopt")
    assert "daqp" in str(info.value) and "quadprog" in str(info.value)


def _inert_case(model, frame_name: str, lm: float, target_shift: float):
    q = pin.neutral(model)
    q[: min(7, model.nv)] = [0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.7][: min(7, model.nv)]
    q = np.clip(q, model.lowerPositionLimit, model.upperPositionLimit)
    conf = pink.Configuration(model, model.createData(), q)
    frame = pink.tasks.FrameTask(frame_name, position_cost=1.0, orientation_cost=1.0, lm_damping=lm)
    goal = pin.SE3(np.eye(3), np.array([0.05, 0.0, 0.02]))
    frame.set_target(conf.get_transform_frame_to_world(frame_name) * goal)
    posture = pink.tasks.PostureTask(cost=1.0)
    posture.set_target(pin.neutral(model) + target_shift)
    return conf, frame, posture


@pytest.mark.parametrize("solver", ["hqp-daqp", "hqp-quadprog", "continuous", "pinv"])
def test_an_lm_term_above_other_levels_is_said(solver):
    """Panda (9 joints): the frame task (6 rows) with lm_damping > 0 above a posture. Its
    LM term makes the top level full rank: moving the posture target by 0.5 rad moves the
    answer by nothing (1e-12 at most), and the adapter warns; with lm_damping = 0 the same
    move changes the answer, without a warning."""
    model = _erd_model(PANDA)
    law = contopt.make_solver(solver)
    vs = []
    for shift in (0.0, 0.5):
        conf, frame, posture = _inert_case(model, "panda_hand_tcp", 1.0, shift)
        with pytest.warns(InertLevelWarning, match="tasks\\[0\\]\\[0\\].*level 0") as rec:
            vs.append(cpink.solve_ik(conf, [[frame], [posture]], 0.01, law, limits=[]))
        assert rec[0].message.argument == "tasks[0][0].lm_damping"
        assert rec[0].filename == __file__  # points at the caller's line
    assert np.abs(vs[1] - vs[0]).max() < 1e-12 * (1.0 + np.abs(vs[0]).max())
    free = []
    for shift in (0.0, 0.5):
        conf, frame, posture = _inert_case(model, "panda_hand_tcp", 0.0, shift)
        with warnings.catch_warnings():
            warnings.simplefilter("error", InertLevelWarning)
            free.append(cpink.solve_ik(conf, [[frame], [posture]], 0.01, law, limits=[]))
    assert np.abs(free[1] - free[0]).max() > 1e-2


def test_no_inert_level_warning_where_the_lm_term_takes_nothing(pink_case):
    """No warning: under wqp-* (lower levels still weigh in), for pink's flat list (one
    level), for an LM term in the last level, and where the task's own rows already take
    every freedom (the UR10's 6-row frame task on its 6 joints: not the LM's doing)."""
    model = _erd_model(PANDA)
    conf, frame, posture = _inert_case(model, "panda_hand_tcp", 1.0, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InertLevelWarning)
        cpink.solve_ik(conf, [[frame], [posture]], 0.01, "wqp-daqp", limits=[])
        cpink.solve_ik(conf, [frame, posture], 0.01, "hqp-daqp", limits=[])
        cpink.solve_ik(conf, [[posture], [frame]], 0.01, "hqp-daqp", limits=[])
        ur10 = _erd_model(UR10)
        conf, frame, posture = _inert_case(ur10, "tool0", 1.0, 0.0)
        cpink.solve_ik(conf, [[frame], [posture]], 0.01, "hqp-daqp", limits=[])


@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_the_peers_unsupported_arguments_are_refused_by_name(peer, pink_case, mink_case, robots):
    adapter, c = (cpink, pink_case) if peer == "pink" else (cmink, mink_case)
    tasks = [c.frame, c.posture]
    names = ["constraints"]
    if peer == "pink":
        names.append("barriers")
        barrier = pink.barriers.PositionBarrier(
            robots["pa10"].end_effector, indices=[2], p_min=np.array([0.0])
        )
    ref = adapter.solve_ik(c.conf, tasks, 0.01)
    for name in names:
        value = [barrier] if name == "barriers" else [c.frame]
        for f in (adapter.solve_ik, adapter.solve, adapter.build_stack):
            e = _raises(name, f, c.conf, tasks, 0.01, **{name: value})
            assert "not supported" in e.expected, e.expected
        assert "hqp-" in e.expected or "limits=" in e.expected  # what to use instead
        # None and [] add nothing
        v = adapter.solve_ik(c.conf, tasks, 0.01, **{name: []})
        np.testing.assert_array_equal(v, ref)


class _Rows:
    """A limit returning whatever it is given."""

    def __init__(self, res):
        self.res = res

    def compute_qp_inequalities(self, configuration, dt):
        return self.res


@pytest.mark.parametrize(
    "res",
    [
        (np.eye(7), np.ones(7), 1.0),  # three entries
        (np.eye(7),),  # one
        3.0,
        "Gh",
        (None, np.ones(7)),  # None mixed with rows
        (np.eye(7), None),
        (np.eye(7)[:, :3], np.ones(7)),  # wrong shapes
        (np.eye(7), np.ones(3)),
        (np.ones((2, 7, 1)), np.ones(2)),
        (np.full((7, 7), np.nan), np.ones(7)),  # NaN
        (np.eye(7), np.full(7, np.nan)),
        (np.eye(7), ["a"] * 7),
    ],
)
@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_a_malformed_limit_is_named(res, peer, pink_case, mink_case):
    """Before issue 26, a wrong number of entries raised numpy's / Python's own
    ValueError / TypeError and a None beside rows was dropped silently."""
    adapter, c = (cpink, pink_case) if peer == "pink" else (cmink, mink_case)
    limits = [_Rows((np.eye(7), np.ones(7))), _Rows(res)]
    with pytest.raises(InputError) as info:
        adapter.solve_ik(c.conf, [c.frame, c.posture], 0.01, limits=limits)
    assert info.value.argument.startswith("limits[1]"), str(info.value)
    assert "_Rows" in str(info.value)
    # (None, None) and None: no inequality, as in the peers
    for nothing in (None, (None, None)):
        assert adapter.convert_limit(_Rows(nothing), c.conf, 0.01) is None


@pytest.mark.parametrize(
    ("attribute", "value"),
    [
        ("cost", "2"),
        ("cost", b"2"),
        ("cost", True),
        ("cost", -1.0),
        ("cost", np.nan),
        ("cost", np.inf),
        ("cost", [1.0, 2.0]),
        ("cost", np.ones((7, 7))),
        ("cost", [1.0] * 6 + [-1.0]),
        ("cost", object()),
        ("gain", -0.5),
        ("gain", 1.5),
        ("gain", "1"),
        ("gain", np.nan),
        ("lm_damping", -1.0),
        ("lm_damping", np.inf),
        ("lm_damping", np.nan),
        ("lm_damping", "0.1"),
        ("lm_damping", None),
    ],
)
@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_a_task_attribute_out_of_range_is_named(attribute, value, peer, robots):
    """``cost="2"`` was read as 2, a negative cost or ``lm_damping=-1`` solved another
    problem (the LM term dropped) without a word: each is refused, naming the task's
    attribute and what was expected."""
    robot = robots["pa10"]
    if peer == "pink":
        conf = pink.Configuration(robot.pin_model, robot.pin_model.createData(), robot.neutral())
        posture = pink.tasks.PostureTask(cost=1.0)
        adapter = cpink
    else:
        conf = mink.Configuration(robot.mj_model, robot.neutral())
        posture = mink.PostureTask(robot.mj_model, cost=1.0)
        adapter = cmink
    posture.set_target(robot.neutral() + 0.1)
    setattr(posture, attribute, value)
    e = _raises(f"tasks[0].{attribute}", adapter.solve_ik, conf, [posture], 0.01)
    assert {"cost": ">= 0", "gain": "[0, 1]", "lm_damping": ">= 0"}[attribute] in e.expected
    # the same task in a list of levels is named there
    _raises(f"tasks[0][0].{attribute}", adapter.build_stack, conf, [[posture]], 0.01)


# ------------------------------------------ the kept stack between calls (issue 28, item 5)
def _fresh(module, conf, tasks, dt, limits=None):
    """The adapter's answer on a stack and a solver built for this call alone."""
    return module.solve_ik(
        conf, tasks, dt, contopt.make_solver("wqp-daqp"), limits=limits, keep_stack=False
    )


def _kept_count() -> int:
    from contopt.interop import KEPT

    return len(KEPT)


def _pink_loop_case(relative: str, frame_name: str, lm: float):
    model = _erd_model(relative)
    lo, up = model.lowerPositionLimit, model.upperPositionLimit
    q = 0.5 * (lo + up)
    conf = pink.Configuration(model, model.createData(), q)
    frame = pink.tasks.FrameTask(frame_name, position_cost=1.0, orientation_cost=1.0, lm_damping=lm)
    posture = pink.tasks.PostureTask(cost=1e-2)
    posture.set_target(q.copy())
    return model, conf, frame, posture, conf.get_transform_frame_to_world(frame_name).copy()


@pytest.mark.parametrize("lm", [0.0, 1.0])
def test_pink_kept_stack_answers_as_a_fresh_solve_over_a_loop(lm):
    """pink's loop, 200 steps on the Panda of example-robot-data: the target moves
    (set_target each step), the configuration follows the answer (configuration.update),
    pink's default limits (their bounds move with q). The adapter's call, on its kept
    stack (one stack for the whole loop), answers as a stack and a solver built anew
    for each step, to 1e-12, and as pink.solve_ik to the QP's conditioning."""
    from contopt.interop import KEPT

    model, conf, frame, posture, T0 = _pink_loop_case(PANDA, "panda_hand_tcp", lm)
    dt, worst, worst_pink = 1e-3, 0.0, 0.0
    KEPT.clear()
    first = None
    for t in range(200):
        T = T0.copy()
        T.translation = T0.translation + 0.2 * np.array([np.sin(t / 20), np.cos(t / 20) - 1, 0])
        frame.set_target(T)
        v = cpink.solve_ik(conf, [frame, posture], dt, solver="daqp")
        ref = _fresh(cpink, conf, [frame, posture], dt)
        worst = max(worst, float(np.abs(v - ref).max()) / (1.0 + float(np.abs(ref).max())))
        vp = pink.solve_ik(conf, [frame, posture], dt, solver="daqp")
        worst_pink = max(worst_pink, float(np.abs(v - vp).max()) / (1 + np.abs(vp).max()))
        stacks = list(KEPT._store().values())
        first = first or stacks[0]
        assert stacks == [first]  # the one stack, kept for the whole loop
        conf.update(pin.integrate(model, conf.q, v * dt))
    print(f"pink loop, lm {lm}: kept vs fresh {worst:.1e}, vs pink.solve_ik {worst_pink:.1e}")
    assert worst <= 1e-12
    assert worst_pink <= 1e-8


def test_mink_kept_stack_answers_as_a_fresh_solve_over_a_loop(robots):
    """mink's loop on the PA-10 (its MuJoCo model), 200 steps, a moving target, mink's
    default limit (a ConfigurationLimit, bounds moving with q) and a velocity limit:
    the kept stack answers as a fresh solve to 1e-12."""
    from contopt.interop import KEPT

    robot = robots["pa10"]
    q = robot.neutral()
    conf = mink.Configuration(robot.mj_model, q)
    frame = mink.FrameTask(robot.end_effector, "site", position_cost=1.0, orientation_cost=1.0)
    posture = mink.PostureTask(robot.mj_model, cost=1e-2)
    posture.set_target(q.copy())
    names = robot.joint_names
    limits = [
        mink.ConfigurationLimit(robot.mj_model),
        mink.VelocityLimit(robot.mj_model, dict(zip(names, np.full(robot.n, 2.0), strict=True))),
    ]
    T0 = conf.get_transform_frame_to_world(robot.end_effector, "site")
    dt, worst = 1e-3, 0.0
    KEPT.clear()
    for t in range(200):
        offset = np.array([0.1 * np.sin(t / 20), 0.1 * (np.cos(t / 20) - 1), 0.0])
        frame.set_target(mink.SE3.from_translation(offset) @ T0)
        for lim in (None, limits):
            v = cmink.solve_ik(conf, [frame, posture], dt, solver="daqp", limits=lim)
            ref = _fresh(cmink, conf, [frame, posture], dt, limits=lim)
            worst = max(worst, float(np.abs(v - ref).max()) / (1.0 + float(np.abs(ref).max())))
        conf.integrate_inplace(v, dt)
    assert len(KEPT) == 2  # one stack per structure (the two limit lists), both kept
    assert worst <= 1e-12


def test_the_kept_stack_is_left_when_the_structure_changes(pink_case, robots):
    """A task added, a limit removed, another robot (another nv), an LM term appearing,
    another dt: each is a new structure, solved on a new stack (every check) and
    answering as a fresh solve; going back finds the earlier stack again."""
    from contopt.interop import KEPT

    c = pink_case
    other = PinkCase(robots["puma560"], np.random.default_rng(3))
    extra = pink.tasks.PostureTask(cost=1e-1)
    extra.set_target(c.robot.neutral())
    lm = pink.tasks.FrameTask(c.robot.end_effector, position_cost=1.0, orientation_cost=1.0,
                              lm_damping=1.0)  # fmt: skip
    lm.set_target(c.frame.transform_target_to_world)
    limits = c.limits("explicit", np.random.default_rng(4))
    calls = [
        (c.conf, [c.frame, c.posture], 0.01, limits),
        (c.conf, [c.frame, c.posture, extra], 0.01, limits),  # a task added
        (c.conf, [c.frame, c.posture], 0.01, limits[:1]),  # a limit removed
        (other.conf, [other.frame, other.posture], 0.01, None),  # another nv
        (c.conf, [lm, c.posture], 0.01, limits),  # an LM term
        (c.conf, [c.frame, c.posture], 0.02, limits),  # another dt
        (c.conf, [[c.frame], [c.posture]], 0.01, limits),  # another level layout
    ]
    KEPT.clear()
    seen = []
    for conf, tasks, dt, lim in calls + calls:
        v = cpink.solve_ik(conf, tasks, dt, solver="wqp-daqp", limits=lim, safety_break=False)
        ref = cpink.solve_ik(
            conf, tasks, dt, contopt.make_solver("wqp-daqp"), limits=lim, safety_break=False,
            keep_stack=False,
        )  # fmt: skip
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12 * (1 + np.abs(ref).max()))
        seen.append(set(map(id, KEPT._store().values())))
    assert len(seen[len(calls) - 1]) == len(calls)  # one stack per structure
    assert seen[-1] == seen[len(calls) - 1]  # the second round found them again


def test_two_task_lists_used_in_turn_do_not_talk(robots):
    """Two problems solved in turn, step after step (two arms' task lists of the same
    structure sharing a kept stack, and a third of another structure): each answer is
    that of a fresh solve, whatever the other call left in the kept stack."""
    rng = np.random.default_rng(28)
    a, b = PinkCase(robots["pa10"], rng), PinkCase(robots["pa10"], rng)
    d = PinkCase(robots["puma560"], rng)
    for step in range(30):
        for case in (a, b, d):
            q = case.q + 0.01 * np.sin(step / 5.0 + np.arange(case.robot.n))
            case.conf.update(q)
            tasks = [case.frame, case.posture] if case is not b else [b.posture, b.frame]
            v = cpink.solve_ik(case.conf, tasks, 0.01, solver="daqp", safety_break=False)
            ref = cpink.solve_ik(
                case.conf, tasks, 0.01, contopt.make_solver("wqp-daqp"), safety_break=False,
                keep_stack=False,
            )  # fmt: skip
            np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12 * (1 + np.abs(ref).max()))


def test_bad_numbers_on_a_kept_stack_are_named_as_on_a_new_one(pink_case):
    """A task whose error turns NaN after steps on a kept stack: the same named error
    as on a first call (the adapter's checks run at every call)."""
    c = pink_case

    class Broken(pink.tasks.PostureTask):
        bad = False

        def compute_error(self, configuration):
            e = super().compute_error(configuration)
            return e * np.nan if self.bad else e

    broken = Broken(cost=1e-2)
    broken.set_target(c.robot.neutral())
    for _ in range(3):
        cpink.solve_ik(c.conf, [c.frame, broken], 0.01, solver="daqp", safety_break=False)
    broken.bad = True
    with pytest.raises(InputError, match=r"tasks\[1\]\.compute_error"):
        cpink.solve_ik(c.conf, [c.frame, broken], 0.01, solver="daqp", safety_break=False)
