"""Robots beyond the PA-10: the PUMA 560 (the paper's real robot), a third arm from a
wheel (UR5, example-robot-data), loading by name, and scenarios on any arm."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest

from contopt import InputError, ScenarioError
from contopt.robot import RobotModel, load_robot, robot_names
from contopt.robot.vision import MUJOCO_CAMERA_TO_OPTICAL
from contopt.sim import load_scenario, simulate

TOL = 1e-8  # engine agreement: round-off only

# Standard DH of the PUMA 560 (Corke & Armstrong-Helouvry 1994), written here a second
# time and independently of the MJCF: (d, a, alpha) per joint.
PUMA_DH = [
    (0.0, 0.0, np.pi / 2),
    (0.0, 0.4318, 0.0),
    (0.15005, 0.0203, -np.pi / 2),
    (0.4318, 0.0, np.pi / 2),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.0, 0.0),
]
PUMA_RANGE_DEG = [(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)]
PUMA_BASE_HEIGHT = 0.6718


def _has_example_robot_data() -> bool:
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


needs_erd = pytest.mark.skipif(
    not _has_example_robot_data(), reason="example-robot-data (extra 'robots') not installed"
)


@pytest.fixture(scope="module")
def puma() -> RobotModel:
    return load_robot("puma560")


def _dh_fk(q: np.ndarray) -> np.ndarray:
    """Standard DH: T = prod Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i), base at the shoulder."""
    T = np.eye(4)
    T[2, 3] = PUMA_BASE_HEIGHT
    for qi, (d, a, alpha) in zip(q, PUMA_DH, strict=True):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
        A = np.array(
            [[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s], [0, sa, ca, d], [0, 0, 0, 1]]
        )
        T = T @ A
    return T


def test_names_and_errors() -> None:
    assert {"pa10", "puma560", "ur5"} <= set(robot_names())
    with pytest.raises(InputError, match="robot: expected one of"):
        load_robot("kuka")
    with pytest.raises(InputError, match="an existing model file"):
        load_robot("/nonexistent/arm.urdf")


def test_bad_model_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.urdf"
    bad.write_text('<robot name="x"><link name="a"/>')
    with pytest.raises(InputError, match=r"broken\.urdf"):
        load_robot(bad)
    bad_xml = tmp_path / "broken.xml"
    bad_xml.write_text("<mujoco><worldbody><body><joint type='ball'/></body></worldbody>")
    with pytest.raises(InputError, match=r"broken\.xml"):
        load_robot(bad_xml)


def test_puma_joints_limits_armature(puma: RobotModel) -> None:
    assert puma.n == 6 and puma.joint_names == [f"J{i}" for i in range(1, 7)]
    np.testing.assert_allclose(
        np.degrees(np.c_[puma.q_min, puma.q_max]), PUMA_RANGE_DEG, rtol=0, atol=1e-9
    )
    jm = np.array([200e-6] * 3 + [33e-6] * 3)
    gear = np.array([-62.61, 107.82, -53.71, 76.04, 71.92, 76.69])
    np.testing.assert_allclose(puma.pin_model.armature, jm * gear**2, rtol=1e-9)
    np.testing.assert_allclose(puma.mj_model.dof_armature, jm * gear**2, rtol=1e-9)


def test_puma_kinematics_are_the_standard_dh(puma: RobotModel) -> None:
    """Body link6 is DH frame 6 (d6 = a6 = 0): its placement is the DH product."""
    rng = np.random.default_rng(560)
    for _ in range(20):
        q = puma.random_configuration(rng)
        T = _dh_fk(q)
        R, p = puma.frame_placement(q, "link6")
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-12)
        # the flange 0.05625 m along z6; the camera 0.08 m off the axis, 0.06 m beyond
        Re, pe = puma.frame_placement(q, "ee")
        np.testing.assert_allclose(pe, T[:3, 3] + 0.05625 * T[:3, 2], atol=1e-12)
        Rc, pc = puma.frame_placement(q, "camera")
        np.testing.assert_allclose(Rc, Re, atol=1e-12)
        np.testing.assert_allclose(pc, pe + 0.08 * Re[:, 0] + 0.06 * Re[:, 2], atol=1e-12)


def test_puma_gravity_at_zero_is_the_toolbox_value(puma: RobotModel) -> None:
    """Robotics Toolbox, mdl_puma560: gravload(qz) = (0, 37.4837, 0.2489, 0, 0, 0) N m.

    J2 carries link 2 (17.4 kg, CoM 0.068 m beyond the axis) and links 3-6 at the elbow
    and wrist; J3 the forearm's small offsets: a check of the masses and of where each
    centre of mass sits in the MJCF (frame i's r_i mapped into body i)."""
    np.testing.assert_allclose(
        puma.gravity(np.zeros(6)), [0, 37.4837, 0.2489, 0, 0, 0], rtol=0, atol=5e-4
    )


@pytest.mark.parametrize("name", ["puma560", pytest.param("ur5", marks=needs_erd)])
def test_engines_agree(name: str) -> None:
    """The parity test of the PA-10 (tests/test_robot.py) on the other arms: Jacobians,
    placements, mass matrix and bias forces, Pinocchio against MuJoCo."""
    robot = load_robot(name)
    rng = np.random.default_rng(7)
    frames = [robot.end_effector] + (["camera"] if name == "puma560" else [])
    bodies = ["link2", "link4", "link6"] if name == "puma560" else ["forearm_link"]
    for _ in range(10):
        q, dq = robot.random_configuration(rng), rng.normal(size=robot.n)
        for f in frames + bodies:
            if f in frames and name == "ur5":
                continue  # tool0 is fused into wrist_3_link by MuJoCo's URDF compiler
            np.testing.assert_allclose(
                robot.frame_jacobian(q, f), robot.mj_frame_jacobian(q, f), rtol=0, atol=TOL
            )
            R, p = robot.frame_placement(q, f)
            R_mj, p_mj = robot.mj_frame_placement(q, f)
            np.testing.assert_allclose(R, R_mj, rtol=0, atol=TOL)
            np.testing.assert_allclose(p, p_mj, rtol=0, atol=TOL)
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(M, robot.mj_mass_matrix(q), rtol=0, atol=TOL)
        np.testing.assert_allclose(robot.bias(q, dq), robot.mj_bias(q, dq), rtol=0, atol=1e-7)


def test_puma_camera_site_is_a_pinhole_frame(puma: RobotModel) -> None:
    import mujoco

    cam = mujoco.mj_name2id(puma.mj_model, mujoco.mjtObj.mjOBJ_CAMERA, "camera")
    q = puma.random_configuration(np.random.default_rng(3))
    d = puma._mj_forward(q)
    R_site, p_site = puma.frame_placement(q, "camera")
    np.testing.assert_allclose(d.cam_xpos[cam], p_site, atol=1e-12)
    np.testing.assert_allclose(
        d.cam_xmat[cam].reshape(3, 3) @ MUJOCO_CAMERA_TO_OPTICAL, R_site, atol=1e-12
    )


@needs_erd
def test_ur5_from_the_wheel() -> None:
    ur5 = load_robot("ur5")
    assert ur5.n == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
    assert ur5.end_effector == "tool0"
    np.testing.assert_allclose(ur5.q_max, np.pi, atol=1e-9)
    assert ur5.mj_model.opt.timestep == 0.001  # the bundled models' step, not MuJoCo's 2 ms


# ---------------------------------------------------------------------- scenarios
def test_robot_specific_scenarios_refuse_the_override() -> None:
    with pytest.raises(ScenarioError, match=r"robot='puma560' refused.*chosen for the PA-10"):
        load_scenario("exp1:robot='puma560'")
    text = (
        'duration = 1.0\nq0 = [0, 0, 0, 0, 0, 0, 0]\n[[stack]]\nkind = "frame_position"\n'
        "offset = [0.1, 0, 0]\n"
    )
    from contopt.sim.scenario import parse_scenario

    with pytest.raises(ScenarioError, match=r"q0 is written for robot 'pa10'"):
        parse_scenario(text).with_options(robot="puma560")
    with pytest.raises(ScenarioError, match=r"override robot: expected one of"):
        load_scenario("reach").with_options(robot="no_such_arm")


def test_a_rule_q0_has_no_per_joint_parameters() -> None:
    from contopt.sim.scenario import parse_scenario

    text = 'q0 = "neutral"\n[[stack]]\nkind = "posture"\nq_ref = [0, 0]\n'
    with pytest.raises(ScenarioError, match=r"stack\[0\]\.q_ref: expected no per-joint value"):
        parse_scenario(text)


def test_frame_position_target_or_offset() -> None:
    from contopt.sim.scenario import parse_scenario

    for body in ("", "target = [0.3, 0, 0.5]\noffset = [0.1, 0, 0]\n"):
        with pytest.raises(ScenarioError, match="exactly one of target and offset"):
            parse_scenario(f'q0 = "neutral"\n[[stack]]\nkind = "frame_position"\n{body}')


@pytest.mark.parametrize("robot", ["puma560", pytest.param("ur5", marks=needs_erd)])
def test_reach_runs_on_other_arms(robot: str) -> None:
    """The portable scenario on the PUMA and on the third arm: the end effector reaches
    its target, the limits hold, the run records the robot."""
    sc = load_scenario(f"reach:robot='{robot}'")
    res = simulate(sc, "continuous", duration=1.5)
    m = res.metrics
    assert m["robot"] == robot and not m["diverged"] and not m["failed"]
    assert m["max_limit_violation"] == 0.0
    e = res.trace.task_error[:, int(m["main_level"])]
    assert e[-1] < 0.05 * e[0]
    # q0 = "random": drawn with the seed inside the middle 60 % of every range
    rb = load_robot(robot)
    q0 = sc.initial_configuration(rb)
    np.testing.assert_allclose(res.trace.q[0], q0, atol=1e-2)
    lo, hi = rb.q_min, rb.q_max
    assert np.all(q0 >= lo + 0.2 * (hi - lo)) and np.all(q0 <= hi - 0.2 * (hi - lo))


def test_fig8_sequence_on_the_puma() -> None:
    """puma_force (quick scale) with the continuous law: the paper's Fig. 8 story, as
    the claim rows read it (their value and mechanism, judged as the report does; the
    counterfactual of "resists" needs the report's run without limits). "J4 then takes
    over from J6" and "the resistance starts when J6 is held" are the departures the
    scenario file documents (J4 is held before J6, and J3 stops before J6 is held)."""
    from contopt.report.claims import CLAIMS, judge
    from contopt.sim import quick

    sc = quick("puma_force")
    res = simulate(sc, "continuous")
    assert not res.metrics["diverged"] and res.metrics["contact_steps"] == 0
    keys = ("t", "q", "dq", "activations", "task_error")
    tr = ({k: getattr(res.trace, k) for k in keys}, res.meta)
    scale = float(res.metrics["time_scale"])
    got = {c.key: judge(c, res.metrics, tr, scale) for c in CLAIMS if c.scenario == "puma_force"}
    holds = {k: v.holds for k, v in got.items()}
    assert holds == {
        "puma-free": True,
        "puma-wrist": True,
        "puma-wrist-limit": True,
        "puma-takeover": False,
        "puma-resists": True,
        "puma-task-kept": True,
        "puma-resists-after-j6": False,
        "puma-recovers": True,
    }, got
    assert got["puma-resists"].condition is True  # J3 and J4 in their bands


# ------------------------------------------------ wrapping models already built (issue 26)
def _erd(relative: str) -> Path:
    if not _has_example_robot_data():
        pytest.skip("example-robot-data is not installed")
    from contopt.robot.catalog import _example_robot_data

    return _example_robot_data(relative)


def test_from_pinocchio_wraps_a_panda_of_example_robot_data() -> None:
    """A pink user's ``pin.Model`` (Panda: 7 arm joints and 2 fingers), wrapped as it is:
    the kinematics and dynamics are Pinocchio's own on that model, the caller's model is
    not written to, and the MuJoCo half is refused by name."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(_erd("panda_description/urdf/panda.urdf")))
    gravity = model.gravity.copy()
    robot = RobotModel.from_pinocchio(model, end_effector="panda_hand_tcp")
    assert robot.n == 9 and robot.joint_names[-1] == "panda_finger_joint2"
    assert robot.end_effector == "panda_hand_tcp" and not robot.has_mujoco
    np.testing.assert_array_equal(robot.q_min, model.lowerPositionLimit)
    rng = np.random.default_rng(0)
    data = model.createData()
    fid = model.getFrameId("panda_hand_tcp")
    for _ in range(5):
        q = robot.random_configuration(rng)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(robot.frame_jacobian(q, "panda_hand_tcp"), J, 0, 1e-14)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(robot.mass_matrix(q), M, 0, 1e-12)
    assert robot.pin_model is not model and model.gravity == gravity
    with pytest.raises(InputError) as info:
        robot.mj_frame_jacobian(robot.neutral(), "panda_hand_tcp")
    assert info.value.argument == "mj_model" and "from_pinocchio(model, mj_model)" in str(
        info.value
    )


def test_from_pinocchio_and_from_mujoco_check_the_pair() -> None:
    """Both halves given: the same checks as for a file (a UR10 of example-robot-data and
    the bundled PA-10), and the result equals the file's robot."""
    import mujoco
    import pinocchio as pin

    pa10 = RobotModel.pa10()
    mj = mujoco.MjModel.from_xml_path(str(pa10.path))
    for robot in (
        RobotModel.from_pinocchio(pin.buildModelFromMJCF(str(pa10.path)), mj),
        RobotModel.from_mujoco(mj, pin.buildModelFromMJCF(str(pa10.path)), end_effector="ee"),
    ):
        assert robot.has_mujoco and robot.joint_names == pa10.joint_names
        q = pa10.neutral() + 0.2
        np.testing.assert_allclose(robot.frame_jacobian(q, "ee"), pa10.frame_jacobian(q, "ee"))
        np.testing.assert_allclose(robot.gravity(q), pa10.gravity(q), 0, TOL)  # MuJoCo's g
        np.testing.assert_allclose(
            robot.mj_frame_jacobian(q, "ee"), robot.frame_jacobian(q, "ee"), 0, TOL
        )
    ur10 = RobotModel.from_urdf(_erd("ur_description/urdf/ur10_robot.urdf"))
    wrapped = RobotModel.from_mujoco(ur10.mj_model, ur10.pin_model)
    q = ur10.random_configuration(np.random.default_rng(1))
    np.testing.assert_allclose(wrapped.mass_matrix(q), ur10.mass_matrix(q), 0, 1e-12)
    # a pair that is not one robot: refused, naming the argument
    puma = RobotModel.puma560()
    with pytest.raises(InputError) as info:
        RobotModel.from_mujoco(mj, puma.pin_model)
    assert info.value.argument == "mj_model" and "same joints" in info.value.expected
    with pytest.raises(InputError) as info:
        RobotModel.from_pinocchio(pa10.pin_model, ur10.mj_model)


def test_from_pinocchio_and_from_mujoco_refuse_what_they_cannot_wrap() -> None:
    import mujoco
    import pinocchio as pin

    pa10 = RobotModel.pa10()
    cases = [
        (lambda: RobotModel.from_pinocchio(pa10.mj_model), "model"),
        (lambda: RobotModel.from_pinocchio(pa10.pin_model, pa10.pin_model), "mj_model"),
        (lambda: RobotModel.from_mujoco(pa10.pin_model, pa10.pin_model), "mj_model"),
        (lambda: RobotModel.from_mujoco(pa10.mj_model, None), "pin_model"),
        (lambda: RobotModel.from_mujoco(pa10.mj_model), "pin_model"),
        (lambda: RobotModel.from_pinocchio(pa10.pin_model, end_effector="nowhere"), "frame"),
        (lambda: RobotModel.from_pinocchio(pa10.pin_model, end_effector=3), "end_effector"),
    ]
    # a floating base (nq = 7, nv = 6) and a model of no joint
    floating = pin.buildModelFromUrdf(
        str(_erd("ur_description/urdf/ur10_robot.urdf")), pin.JointModelFreeFlyer()
    )
    cases.append((lambda: RobotModel.from_pinocchio(floating), "pinocchio model 'ur10'"))
    cases.append((lambda: RobotModel.from_pinocchio(pin.Model()), "pinocchio model"))
    crossed = pin.buildModelFromMJCF(str(pa10.path))
    crossed.lowerPositionLimit[2] = crossed.upperPositionLimit[2] + 1.0
    cases.append((lambda: RobotModel.from_pinocchio(crossed), "pinocchio model 'pa10'"))
    ball = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='ball'/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    cases.append((lambda: RobotModel.from_mujoco(ball, pa10.pin_model), "mj_model"))
    for f, argument in cases:
        with pytest.raises(InputError) as info:
            f()
        assert info.value.argument == argument, str(info.value)
