"""contopt.robot: one file, two engines that agree; task Jacobians against finite differences."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import contopt
from contopt import Inequality, InputError, Task
from contopt.robot import (
    Capsule,
    FramePose,
    FramePosition,
    JointLimits,
    ObstacleAvoidance,
    Posture,
    RobotModel,
)
from contopt.robot.vision import MUJOCO_CAMERA_TO_OPTICAL

# Tolerances: engine agreement is exact up to round-off; central differences with step
# H have truncation errors of order H^2 (first derivatives) and H^2 plus round-off / H^2
# (second derivatives).
TOL = {
    "engines": 1e-8,
    "fd_first": 1e-6,
    "fd_second": 1e-5,
}
H = 1e-6  # step of first-derivative central differences
H2 = 1e-4  # step of second-derivative central differences
N_CONFIGS = 20
PA10_JOINTS = ["S1", "S2", "S3", "E1", "E2", "W1", "W2"]
PA10_RANGE_DEG = np.array([177, 94, 174, 137, 255, 165, 255])


@pytest.fixture(scope="module")
def pa10() -> RobotModel:
    return RobotModel.pa10()


@pytest.fixture(scope="module")
def states(pa10: RobotModel) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(20080519)
    return [(pa10.random_configuration(rng), rng.normal(size=pa10.n)) for _ in range(N_CONFIGS)]


# ---------------------------------------------------------------------- the model
def test_pa10_joints_limits_and_armature(pa10: RobotModel) -> None:
    assert pa10.n == 7
    assert pa10.joint_names == PA10_JOINTS
    m = pa10.mj_model
    import mujoco

    assert [
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)
    ] == PA10_JOINTS
    np.testing.assert_allclose(pa10.q_max, np.deg2rad(PA10_RANGE_DEG), rtol=0, atol=1e-12)
    np.testing.assert_allclose(pa10.q_min, -pa10.q_max, rtol=0, atol=0)
    np.testing.assert_allclose(
        pa10.pin_model.armature, [0.75, 0.75, 0.2125, 0.2125] + [0.00575] * 3
    )
    np.testing.assert_allclose(np.asarray(pa10.pin_model.gravity.linear), m.opt.gravity)
    # q = 0 is the arm straight up; the flange at 0.317 + 0.450 + 0.480 + 0.070 m.
    _, p = pa10.frame_placement(np.zeros(7), "ee")
    np.testing.assert_allclose(p, [0, 0, 1.317], atol=1e-12)


def test_site_jacobians_and_placements_agree(pa10: RobotModel, states: list) -> None:
    err_J = err_R = err_p = 0.0
    for q, _ in states:
        for site in ("ee", "camera"):
            err_J = max(
                err_J, np.abs(pa10.frame_jacobian(q, site) - pa10.mj_frame_jacobian(q, site)).max()
            )
            R, p = pa10.frame_placement(q, site)
            R_mj, p_mj = pa10.mj_frame_placement(q, site)
            err_R = max(err_R, np.abs(R - R_mj).max())
            err_p = max(err_p, np.abs(p - p_mj).max())
    assert err_J < TOL["engines"]
    assert err_R < TOL["engines"]
    assert err_p < TOL["engines"]


def test_body_jacobians_agree(pa10: RobotModel, states: list) -> None:
    q = states[0][0]
    for b in ("link2", "link4", "link7"):
        np.testing.assert_allclose(
            pa10.frame_jacobian(q, b), pa10.mj_frame_jacobian(q, b), rtol=0, atol=TOL["engines"]
        )


def test_mass_matrix_and_bias_agree(pa10: RobotModel, states: list) -> None:
    for q, dq in states:
        M = pa10.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=0)
        np.testing.assert_allclose(M, pa10.mj_mass_matrix(q), rtol=0, atol=TOL["engines"])
        np.testing.assert_allclose(
            pa10.bias(q, dq), pa10.mj_bias(q, dq), rtol=0, atol=TOL["engines"]
        )
    np.testing.assert_allclose(pa10.gravity(q), pa10.bias(q, np.zeros(7)), rtol=0, atol=1e-12)


def test_camera_site_is_a_pinhole_frame(pa10: RobotModel, states: list) -> None:
    import mujoco

    m = pa10.mj_model
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "camera")
    for q, _ in states[:5]:
        d = pa10._mj_forward(q)
        R_site, p_site = pa10.frame_placement(q, "camera")
        np.testing.assert_allclose(d.cam_xpos[cam], p_site, atol=1e-12)
        np.testing.assert_allclose(
            d.cam_xmat[cam].reshape(3, 3) @ MUJOCO_CAMERA_TO_OPTICAL, R_site, atol=1e-12
        )
        R_ee, p_ee = pa10.frame_placement(q, "ee")
        np.testing.assert_allclose(R_site, R_ee, atol=1e-12)  # optical axis = flange normal
        np.testing.assert_allclose(p_site - p_ee, 0.05 * R_ee[:, 2], atol=1e-12)


def test_cache_survives_dynamics_calls(pa10: RobotModel, states: list) -> None:
    (q1, _), (q2, dq2) = states[0], states[1]
    J1 = pa10.frame_jacobian(q1, "ee")
    pa10.mass_matrix(q2)
    pa10.bias(q2, dq2)
    pa10.jacobian_time_variation_times_dq(q2, dq2, "ee")
    np.testing.assert_array_equal(pa10.frame_jacobian(q1, "ee"), J1)
    np.testing.assert_allclose(J1, pa10.mj_frame_jacobian(q1, "ee"), atol=TOL["engines"])


def test_jacobian_drift_matches_finite_differences(pa10: RobotModel, states: list) -> None:
    for q, dq in states[:5]:
        for f in ("ee", "camera", "link4"):
            fd = (
                (pa10.frame_jacobian(q + H * dq, f) - pa10.frame_jacobian(q - H * dq, f))
                @ dq
                / (2 * H)
            )
            np.testing.assert_allclose(
                pa10.jacobian_time_variation_times_dq(q, dq, f), fd, rtol=0, atol=TOL["fd_first"]
            )


# ---------------------------------------------------------------------- tasks
def test_frame_pose_jacobian_matches_finite_differences(pa10: RobotModel, states: list) -> None:
    task = FramePose(pa10, "camera", np.eye(3), [0.4, 0.1, 0.8], gain=2.0)
    for q, _ in states[:5]:
        J = task.velocity(q).J
        fd = np.empty((6, 7))
        for i in range(7):
            e = np.zeros(7)
            e[i] = H
            Rp, pp = pa10.frame_placement(q + e, "camera")
            Rm, pm = pa10.frame_placement(q - e, "camera")
            fd[:3, i] = (pp - pm) / (2 * H)
            fd[3:, i] = pin.log3(Rp @ Rm.T) / (2 * H)  # world-axes rotation vector
        np.testing.assert_allclose(J, fd, rtol=0, atol=TOL["fd_first"])


def test_frame_pose_error_and_references(pa10: RobotModel, states: list) -> None:
    q, dq = states[2]
    R, p = pa10.frame_placement(q, "ee")
    rot = pin.exp3(np.array([0.1, -0.2, 0.05]))
    task = FramePose(pa10, "ee", rot @ R, p + [0.01, 0.0, -0.02], gain=3.0)
    e = task.error(q)
    np.testing.assert_allclose(e, [0.01, 0.0, -0.02, 0.1, -0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose(task.velocity(q).ref, 3.0 * e, atol=1e-12)
    J = pa10.frame_jacobian(q, "ee")
    drift = pa10.jacobian_time_variation_times_dq(q, dq, "ee")
    np.testing.assert_allclose(task.torque(q, dq).ref, 9.0 * e - 6.0 * J @ dq - drift, atol=1e-12)


def _far_target(pa10: RobotModel) -> pin.SE3:
    """A target far from the states' poses (rotation errors of about a radian)."""
    R, p = pa10.frame_placement(np.full(7, 0.4), "ee")
    return pin.SE3(pin.exp3(np.array([0.6, -0.5, 0.4])) @ R, p + [0.1, -0.2, 0.05])


def test_frame_pose_local_convention_is_pinks_log_error_and_its_exact_jacobian(
    pa10: RobotModel, states: list
) -> None:
    """e = log6(T^-1 T*) and de/dt = -J dq at any distance from the target (the Jlog6
    factor: without it the difference is of the order of the rotation error); the
    torque-level drift is d/dt(J) dq."""
    target = _far_target(pa10)
    task = FramePose(pa10, "ee", target, gain=2.0, convention="local")
    for q, dq in states[:5]:
        R, p = pa10.frame_placement(q, "ee")
        np.testing.assert_allclose(
            task.error(q), pin.log6(pin.SE3(R, p).actInv(target)).vector, atol=1e-12
        )
        J = task.velocity(q).J
        fd = (task.error(q + H * dq) - task.error(q - H * dq)) / (2 * H)
        np.testing.assert_allclose(-J @ dq, fd, rtol=0, atol=TOL["fd_first"])
        bare = pa10.frame_jacobian(q, "ee", "local")
        assert np.abs(bare @ dq + fd).max() > 1e-2  # the correction matters this far out
        fd_drift = (task.jacobian(q + H * dq) @ dq - task.jacobian(q - H * dq) @ dq) / (2 * H)
        np.testing.assert_allclose(task.drift(q, dq), fd_drift, rtol=0, atol=TOL["fd_first"])
        e = task.error(q)
        ref = task.torque(q, dq).ref
        np.testing.assert_allclose(ref, 4.0 * e - 4.0 * J @ dq - task.drift(q, dq), atol=1e-12)


def test_frame_pose_targets_costs_and_lm_rows(pa10: RobotModel, states: list) -> None:
    q = states[1][0]
    target = _far_target(pa10)
    by_se3 = FramePose(pa10, "ee", target, gain=2.0)
    by_matrix = FramePose(pa10, "ee", target.homogeneous, gain=2.0)
    by_parts = FramePose(pa10, "ee", target.rotation, target.translation, gain=2.0)
    for other in (by_matrix, by_parts):
        np.testing.assert_array_equal(other.velocity(q).ref, by_se3.velocity(q).ref)
    by_parts.target = pin.SE3.Identity()
    np.testing.assert_array_equal(by_parts.target_R, np.eye(3))
    cost = np.array([1.0, 2.0, 3.0, 0.5, 0.5, 0.0])
    costly = FramePose(
        pa10, "ee", target, gain=2.0, position_cost=cost[:3], orientation_cost=[0.5, 0.5, 0.0]
    )
    t, t0 = costly.velocity(q), by_se3.velocity(q)
    np.testing.assert_allclose(t.J, cost[:, None] * t0.J, rtol=1e-15)
    np.testing.assert_allclose(t.ref, cost * t0.ref, rtol=1e-15)
    np.testing.assert_array_equal(costly.error(q), by_se3.error(q))  # the error is unweighted
    lm = FramePose(pa10, "ee", target, gain=2.0, lm_damping=0.3)
    t = lm.velocity(q)
    mu = 0.3 * float(t0.ref @ t0.ref)
    np.testing.assert_allclose(t.J, np.vstack((t0.J, np.sqrt(mu) * np.eye(7))), rtol=1e-15)
    np.testing.assert_allclose(t.ref, np.concatenate((t0.ref, np.zeros(7))), rtol=1e-15)
    # the LM level is the damped least squares (J^T J + mu I)^-1 J^T r, for every law
    expected = np.linalg.solve(t0.J.T @ t0.J + mu * np.eye(7), t0.J.T @ t0.ref)
    for name in ("continuous", "pinv", "hqp-daqp", "wqp-daqp"):
        dq = contopt.make_solver(name).solve_velocity([t]).dq
        np.testing.assert_allclose(dq, expected, rtol=1e-7, atol=1e-9, err_msg=name)
    for bad, match in [
        (dict(convention="body"), "convention"),
        (dict(position_cost=-1.0), "cost"),
        (dict(position_cost=0.0, orientation_cost=0.0), "cost"),
        (dict(lm_damping=-1.0), "lm_damping"),
    ]:
        with pytest.raises(InputError, match=match):
            FramePose(pa10, "ee", target, **bad)
    with pytest.raises(InputError, match="target_p"):
        FramePose(pa10, "ee", target, [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="target_p"):
        FramePose(pa10, "ee", np.eye(3))
    with pytest.raises(InputError, match="target_R"):
        FramePose(pa10, "ee", "identity")


def test_frame_position_task(pa10: RobotModel, states: list) -> None:
    q, dq = states[3]
    task = FramePosition(pa10, "camera", [0.5, 0.0, 0.6], gain=2.0, kp=5.0, kd=1.0)
    t = task.velocity(q)
    assert isinstance(t, Task) and t.J.shape == (3, 7)
    _, p = pa10.frame_placement(q, "camera")
    np.testing.assert_allclose(t.ref, 2.0 * (task.target - p))
    np.testing.assert_allclose(t.J, pa10.mj_frame_jacobian(q, "camera")[:3], atol=TOL["engines"])
    drift = pa10.jacobian_time_variation_times_dq(q, dq, "camera")[:3]
    np.testing.assert_allclose(
        task.torque(q, dq).ref, 5.0 * (task.target - p) - 1.0 * t.J @ dq - drift, atol=1e-12
    )


def test_joint_limits_follow_eq_33(pa10: RobotModel, states: list) -> None:
    beta = 0.2
    limits = JointLimits(pa10, buffer_fraction=beta, gain=4.0)
    np.testing.assert_allclose(limits.buffer, beta * (pa10.q_max - pa10.q_min) / 2)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = pa10.random_configuration(rng, -0.05)  # some beyond the limits
        ineq = limits.velocity(q)
        h_lo, h_up = ineq.activations()
        expected = contopt.joint_limit_activation(q, pa10.q_min, pa10.q_max, beta)
        np.testing.assert_allclose(np.maximum(h_lo, h_up), expected, atol=1e-12)
    q, dq = states[0]
    tq = limits.torque(q, dq)
    assert isinstance(tq, Inequality)
    np.testing.assert_array_equal(tq.velocity, dq)
    np.testing.assert_array_equal(tq.drift, np.zeros(7))
    np.testing.assert_array_equal(tq.J, np.eye(7))


def test_posture_task(pa10: RobotModel, states: list) -> None:
    q, dq = states[4]
    post = Posture(pa10, np.zeros(7), gain=0.5)
    np.testing.assert_allclose(post.velocity(q).ref, -0.5 * q)
    np.testing.assert_allclose(post.torque(q, dq).ref, -0.25 * q - 1.0 * dq)


def _obstacles_near(pa10: RobotModel, q: np.ndarray) -> list[tuple[np.ndarray, float]]:
    # One sphere beside the forearm (an interior witness point), one near the wrist.
    _, p3 = pa10.frame_placement(q, "link3")
    R4, p4 = pa10.frame_placement(q, "link4")
    _, p7 = pa10.frame_placement(q, "ee")
    side = p4 - 0.15 * R4[:, 1] + 0.15 * R4[:, 0]
    return [(side, 0.05), (p7 + [0.1, 0.05, 0.0], 0.03), (p3 + [0.0, 0.25, 0.1], 0.1)]


def test_obstacle_distance_jacobian_matches_finite_differences(
    pa10: RobotModel, states: list
) -> None:
    for q, _ in states[:5]:
        obs = ObstacleAvoidance(pa10, _obstacles_near(pa10, q), margin=0.01, buffer=0.1)
        d, J = obs.distances_and_jacobian(q)
        assert J.shape == (len(obs.capsules) * 3, 7)
        fd = np.array(
            [(obs.distances(q + H * e) - obs.distances(q - H * e)) / (2 * H) for e in np.eye(7)]
        ).T
        np.testing.assert_allclose(J, fd, rtol=0, atol=TOL["fd_first"])
        np.testing.assert_allclose(obs.velocity(q).value, d)


def test_obstacle_drift_matches_finite_differences(pa10: RobotModel, states: list) -> None:
    sliding = 0
    for q, dq in states[:5]:
        obs = ObstacleAvoidance(pa10, _obstacles_near(pa10, q))
        extra = obs._evaluate(q)[2]
        sliding += int(extra[5].sum())  # pairs whose witness point slides along the axis
        vel, drift = obs.drift(q, dq)
        d0 = obs.distances(q)
        fd1 = (obs.distances(q + H * dq) - obs.distances(q - H * dq)) / (2 * H)
        fd2 = (obs.distances(q + H2 * dq) - 2 * d0 + obs.distances(q - H2 * dq)) / H2**2
        np.testing.assert_allclose(vel, fd1, rtol=0, atol=TOL["fd_first"])
        np.testing.assert_allclose(drift, fd2, rtol=TOL["fd_second"], atol=TOL["fd_second"])
        ineq = obs.torque(q, dq)
        assert ineq.drift is not None
        np.testing.assert_allclose(ineq.drift, drift)
    assert sliding > 0


def test_obstacle_distance_geometry(pa10: RobotModel) -> None:
    q = np.zeros(7)  # arm straight up; link2's capsule spans z in [0.317, 0.617], r = 0.07
    cap = [c for c in pa10.collision_capsules(["link2"])]
    obs = ObstacleAvoidance(pa10, [([0.5, 0.0, 0.4], 0.1)], capsules=cap)
    np.testing.assert_allclose(obs.distances(q), [0.5 - 0.07 - 0.1], atol=1e-12)
    custom = [Capsule("ee", np.zeros(3), np.zeros(3), 0.0, "point")]
    obs = ObstacleAvoidance(pa10, [([0.0, 0.0, 1.0], 0.0)], capsules=custom)
    np.testing.assert_allclose(obs.distances(q), [0.317], atol=1e-12)


def test_stack_solves_with_limits_and_obstacles_on_top(pa10: RobotModel, states: list) -> None:
    q, _ = states[5]
    limits = JointLimits(pa10, 0.1, 2.0)
    obs = ObstacleAvoidance(pa10, _obstacles_near(pa10, q), margin=0.01, buffer=0.1, gain=2.0)
    pos = FramePosition(pa10, "camera", [0.4, 0.2, 0.7], gain=1.0)
    post = Posture(pa10, pa10.neutral(), gain=0.1)
    stack: list = [[limits.velocity(q), obs.velocity(q)], pos.velocity(q), post.velocity(q)]
    sol = contopt.solve_velocity(stack, "continuous")
    assert sol.dq is not None and sol.dq.shape == (7,) and sol.is_finite()


# ---------------------------------------------------------------------- other files
FREE_MJCF = """<mujoco model="floating">
  <worldbody>
    <body name="box"><freejoint name="float"/><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
</mujoco>
"""

TWO_LINK_URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base_link">
    <inertial><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="link1">
    <inertial><origin xyz="0.2 0 0.01"/><mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.021"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.15 0.01 0"/><mass value="0.8"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.0085"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="10" velocity="2"/>
  </joint>
  <joint name="j2" type="JTYPE">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="10" velocity="2"/>
  </joint>
</robot>
"""


def test_free_joint_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "floating.xml"
    path.write_text(FREE_MJCF)
    with pytest.raises(InputError, match=re.escape(str(path))) as info:
        RobotModel.from_mjcf(path)
    assert "float" in str(info.value)


def test_continuous_urdf_joint_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "cont.urdf"
    path.write_text(TWO_LINK_URDF.replace("JTYPE", "continuous"))
    with pytest.raises(InputError, match=re.escape(str(path))) as info:
        RobotModel.from_urdf(path)
    assert "'j2'" in str(info.value) and "nq=2" in str(info.value)


def test_urdf_loads_in_both_engines_and_agrees(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(TWO_LINK_URDF.replace("JTYPE", "revolute"))
    robot = RobotModel.from_urdf(path)
    assert robot.joint_names == ["j1", "j2"]
    np.testing.assert_allclose(robot.q_min, [-2.0, -2.5])
    np.testing.assert_allclose(robot.q_max, [2.0, 2.5])
    rng = np.random.default_rng(3)
    for _ in range(N_CONFIGS):
        q, dq = robot.random_configuration(rng), rng.normal(size=2)
        np.testing.assert_allclose(
            robot.frame_jacobian(q, "link2"),
            robot.mj_frame_jacobian(q, "link2"),
            atol=TOL["engines"],
        )
        np.testing.assert_allclose(
            robot.mass_matrix(q), robot.mj_mass_matrix(q), atol=TOL["engines"]
        )
        np.testing.assert_allclose(robot.bias(q, dq), robot.mj_bias(q, dq), atol=TOL["engines"])


def test_offset_top_level_fixed_body_is_detected(tmp_path: Path) -> None:
    """pin 4.1.0 drops pos/quat of a joint-less top-level body; the load check catches it."""
    xml = """<mujoco model="offset">
      <worldbody>
        <body name="base" pos="0.3 0 0.5">
          <geom type="cylinder" size="0.05 0.05"/>
          <body name="b1" pos="0 0 0.1">
            <joint name="j1" axis="0 0 1" range="-1 1"/>
            <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
          </body>
        </body>
      </worldbody>
    </mujoco>"""
    path = tmp_path / "offset.xml"
    path.write_text(xml)
    with pytest.raises(InputError, match="identity body"):
        RobotModel.from_mjcf(path)
    wrapped = xml.replace('<body name="base"', '<body name="mount"><body name="base"').replace(
        "</worldbody>", "</body></worldbody>"
    )
    path.write_text(wrapped)
    robot = RobotModel.from_mjcf(path)
    q = np.array([0.4])
    np.testing.assert_allclose(
        robot.frame_jacobian(q, "b1"), robot.mj_frame_jacobian(q, "b1"), atol=TOL["engines"]
    )


def test_moved_pa10_base_still_agrees(tmp_path: Path, pa10: RobotModel) -> None:
    xml = pa10.path.read_text().replace(
        '<body name="base" pos="0 0 0">',
        '<body name="base" pos="0.5 -0.2 0.1" quat="0.9238795325112867 0 0 0.3826834323650898">',
    )
    path = tmp_path / "pa10_moved.xml"
    path.write_text(xml)
    robot = RobotModel.from_mjcf(path)
    q = robot.random_configuration(np.random.default_rng(5))
    np.testing.assert_allclose(
        robot.frame_jacobian(q, "ee"), robot.mj_frame_jacobian(q, "ee"), atol=1e-8
    )


def test_bad_arguments(pa10: RobotModel) -> None:
    with pytest.raises(InputError, match="frame"):
        pa10.frame_jacobian(np.zeros(7), "no_such_frame")
    with pytest.raises(InputError, match="reference"):
        pa10.frame_jacobian(np.zeros(7), "ee", reference="body")
    with pytest.raises(InputError, match="buffer_fraction"):
        JointLimits(pa10, buffer_fraction=1.5)
    with pytest.raises(InputError, match="target_R"):
        FramePose(pa10, "ee", 2 * np.eye(3), np.zeros(3))
    with pytest.raises(InputError, match="q"):
        Posture(pa10, np.zeros(7)).velocity(np.zeros(6))
    with pytest.raises(InputError, match="obstacles"):
        ObstacleAvoidance(pa10, [])
    with pytest.raises(InputError, match="path"):
        RobotModel.from_mjcf("/nonexistent/robot.xml")


def test_two_joints_in_one_body_are_refused(tmp_path: Path) -> None:
    xml = """<mujoco model="composite">
      <worldbody><body name="mount"><body name="b">
        <joint name="ja" axis="0 0 1" range="-1 1"/>
        <joint name="jb" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      </body></body></worldbody>
    </mujoco>"""
    path = tmp_path / "composite.xml"
    path.write_text(xml)
    with pytest.raises(InputError, match="one joint per body"):
        RobotModel.from_mjcf(path)


def test_own_model_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    import runpy

    root = Path(__file__).resolve().parents[1] / "examples"
    mod = runpy.run_path(str(root / "own_model.py"))
    dq = mod["main"](root / "three_link.xml")
    assert dq.shape == (3,) and np.isfinite(dq).all()
    assert "dq [rad/s]" in capsys.readouterr().out
