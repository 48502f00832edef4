"""Image moments and interaction matrices against finite differences of the projection."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contopt.exceptions import InputError
from contopt.robot.vision import (
    MUJOCO_CAMERA_TO_OPTICAL,
    FeatureKind,
    area,
    camera_jacobian,
    centred_moment,
    centred_moment_interaction,
    features,
    interaction_matrix,
    moment,
    moment_interaction,
    point_interaction,
    project,
    task_jacobian,
)

SEEDS = range(12)
STEP = 1e-5
"""Step of the central differences, in [m] and [rad]."""
EPS = np.finfo(float).eps


def fd_tolerance(scale: float, h: float = STEP) -> float:
    """Truncation O(h^2) plus rounding O(eps/h), both relative to the size of the matrix."""
    return 20.0 * (h**2 + EPS / h) * max(1.0, scale)


def random_scene(rng: np.random.Generator, n: int | None = None):
    """A random camera pose and a random non-planar target of 4-8 points in view."""
    n = int(rng.integers(4, 9)) if n is None else n
    R = Rotation.random(random_state=rng).as_matrix()
    p = rng.uniform(-1.0, 1.0, 3)
    Z = rng.uniform(0.5, 2.5, n)
    xy = rng.uniform(-0.4, 0.4, (n, 2))
    Pc = np.column_stack([xy * Z[:, None], Z])
    return Pc @ R.T + p, R, p


def displaced(R: np.ndarray, p: np.ndarray, twist: np.ndarray, dt: float):
    """Integrate the camera-frame twist: R <- R expm([w]x dt), p <- p + R v dt."""
    return R @ Rotation.from_rotvec(twist[3:] * dt).as_matrix(), p + R @ twist[:3] * dt


def fd_interaction(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    points: np.ndarray,
    R: np.ndarray,
    p: np.ndarray,
    h: float = STEP,
) -> np.ndarray:
    """Central differences of ``f(xy, Z)`` along the six camera-frame twists, shape (m, 6)."""
    cols = []
    for e in np.eye(6):
        fp = f(*project(points, *displaced(R, p, e, h)))
        fm = f(*project(points, *displaced(R, p, e, -h)))
        cols.append((np.atleast_1d(fp) - np.atleast_1d(fm)) / (2 * h))
    return np.column_stack(cols)


# ---------------------------------------------------------------- finite differences


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", ["raw", "normalised", "paper"])
def test_feature_interaction_matches_finite_differences(seed: int, kind: FeatureKind) -> None:
    rng = np.random.default_rng(seed)
    points, R, p = random_scene(rng)
    a_star, z_star = float(rng.uniform(0.05, 0.3)), float(rng.uniform(0.5, 2.0))

    def f(xy: np.ndarray, Z: np.ndarray) -> np.ndarray:
        return features(xy, kind, a_star=a_star, z_star=z_star)

    xy, Z = project(points, R, p)
    L = interaction_matrix(xy, Z, kind, a_star=a_star, z_star=z_star)
    L_fd = fd_interaction(f, points, R, p)
    assert L.shape == (3, 6)
    err = np.abs(L - L_fd).max()
    assert err <= fd_tolerance(np.abs(L).max()), (kind, err)


@pytest.mark.parametrize("seed", SEEDS)
def test_point_interaction_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    points, R, p = random_scene(rng)
    xy, Z = project(points, R, p)
    L = point_interaction(xy, Z).reshape(-1, 6)
    L_fd = fd_interaction(lambda xy, Z: xy.ravel(), points, R, p)
    assert np.abs(L - L_fd).max() <= fd_tolerance(np.abs(L).max())


@pytest.mark.parametrize("seed", SEEDS[:4])
@pytest.mark.parametrize("ij", [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (2, 1), (1, 3)])
def test_moment_interactions_match_finite_differences(seed: int, ij: tuple[int, int]) -> None:
    rng = np.random.default_rng(100 + seed)
    points, R, p = random_scene(rng)
    xy, Z = project(points, R, p)
    pairs = [(moment, moment_interaction), (centred_moment, centred_moment_interaction)]
    for value, jac in pairs:

        def f(xy: np.ndarray, Z: np.ndarray, value: Callable[..., float] = value) -> np.ndarray:
            return np.array([value(xy, *ij)])

        L = jac(xy, Z, *ij)
        L_fd = fd_interaction(f, points, R, p)[0]
        assert np.abs(L - L_fd).max() <= fd_tolerance(np.abs(L).max()), (value.__name__, ij)


def test_step_convergence_is_second_order() -> None:
    """The FD error falls ~4x per halved step: the analytic matrix is the derivative."""
    rng = np.random.default_rng(7)
    points, R, p = random_scene(rng, n=6)
    a_star, z_star = 0.1, 1.0
    xy, Z = project(points, R, p)
    L = interaction_matrix(xy, Z, a_star=a_star, z_star=z_star)
    errs = [
        np.abs(
            L
            - fd_interaction(
                lambda xy, Z: features(xy, a_star=a_star, z_star=z_star), points, R, p, h
            )
        ).max()
        for h in (4e-3, 2e-3, 1e-3)
    ]
    assert errs[0] / errs[1] > 3.0 and errs[1] / errs[2] > 3.0, errs


# ---------------------------------------------------------------- decoupling


def planar_target(rng: np.random.Generator, n: int, depth: float) -> np.ndarray:
    """Points in the plane Z = depth of the identity camera (parallel to the image)."""
    return np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), np.full(n, depth)])


@pytest.mark.parametrize("n", [4, 5, 8])
def test_planar_parallel_target_decouples_at_desired_pose(n: int) -> None:
    rng = np.random.default_rng(n)
    z_star = 0.8
    R, p = Rotation.random(random_state=rng).as_matrix(), rng.uniform(-1, 1, 3)
    points = planar_target(rng, n, z_star) @ R.T + p
    xy, Z = project(points, R, p)
    a_star = area(xy)
    s = features(xy, a_star=a_star, z_star=z_star)
    L = interaction_matrix(xy, Z, a_star=a_star, z_star=z_star)
    np.testing.assert_allclose(s[2], z_star, rtol=1e-12)
    np.testing.assert_allclose(L[:, :3], -np.eye(3), atol=1e-12)
    assert L[0, 0] == pytest.approx(-1.0) and L[2, 2] == pytest.approx(-1.0)
    # the raw area has no lateral translation term and a_z = 2a/Z along the axis
    La = interaction_matrix(xy, Z, "raw")[2]
    np.testing.assert_allclose(La[:3], [0.0, 0.0, 2 * a_star / z_star], atol=1e-12)


def test_planar_parallel_target_away_from_desired_depth() -> None:
    """a_n equals the depth of a parallel plane, so the translational block stays -I."""
    rng = np.random.default_rng(3)
    z_star = 1.0
    target = planar_target(rng, 6, 0.0)
    target -= target.mean(axis=0)  # centroid at the origin: x_n, y_n are then (X_g, Y_g)
    R, p0 = np.eye(3), np.zeros(3)
    a_star = area(project(target + [0.0, 0.0, z_star], R, p0).xy)
    xy, Z = project(target + [0.1, -0.05, 1.7], R, p0)
    s = features(xy, a_star=a_star, z_star=z_star)
    L = interaction_matrix(xy, Z, a_star=a_star, z_star=z_star)
    np.testing.assert_allclose(s, [0.1, -0.05, 1.7], atol=1e-12)
    np.testing.assert_allclose(L[:, :3], -np.eye(3), atol=1e-12)


# ---------------------------------------------------------------- robot Jacobian


def toy_arm(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A smooth 4-joint camera pose (R_wc, p_wc) facing the target near z = 0 from above."""
    R0 = np.diag([1.0, -1.0, -1.0])  # optical axis pointing down -z_world
    R = Rotation.from_euler("zyx", q[:3]).as_matrix() @ R0
    p = np.array([0.3 * np.sin(q[0]), 0.2 * q[1], 1.2 + 0.1 * q[3]])
    return R, p


def toy_world_jacobian(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """[linear; angular] Jacobian in world axes, by differentiating the pose."""
    R, _ = toy_arm(q)
    J = np.zeros((6, q.size))
    for i in range(q.size):
        dq = np.zeros(q.size)
        dq[i] = h
        Rp, pp = toy_arm(q + dq)
        Rm, pm = toy_arm(q - dq)
        J[:3, i] = (pp - pm) / (2 * h)
        J[3:, i] = Rotation.from_matrix(Rp @ Rm.T).as_rotvec() / (2 * h)
    return J


def test_task_jacobian_predicts_feature_velocity() -> None:
    rng = np.random.default_rng(11)
    points = np.column_stack([rng.uniform(-0.2, 0.2, (5, 2)), rng.uniform(-0.1, 0.1, 5)])
    q = np.array([0.1, -0.2, 0.15, 0.3])
    R, p = toy_arm(q)
    xy, Z = project(points, R, p)
    a_star, z_star = 0.05, 1.0
    L = interaction_matrix(xy, Z, a_star=a_star, z_star=z_star)
    Jw = toy_world_jacobian(q)
    J_cam, J_s = task_jacobian(L, Jw, R)
    np.testing.assert_allclose(J_cam, camera_jacobian(Jw, R))
    np.testing.assert_allclose(J_cam[:3], R.T @ Jw[:3])
    np.testing.assert_allclose(J_cam[3:], R.T @ Jw[3:])
    h = 1e-5
    J_fd = np.column_stack(
        [
            (
                features(project(points, *toy_arm(q + h * e)).xy, a_star=a_star, z_star=z_star)
                - features(project(points, *toy_arm(q - h * e)).xy, a_star=a_star, z_star=z_star)
            )
            / (2 * h)
            for e in np.eye(q.size)
        ]
    )
    assert J_s.shape == (3, q.size)
    np.testing.assert_allclose(J_s, J_fd, atol=1e-6 * max(1.0, np.abs(J_s).max()))


def test_mujoco_camera_conversion_is_a_rotation() -> None:
    M = MUJOCO_CAMERA_TO_OPTICAL
    np.testing.assert_allclose(M @ M.T, np.eye(3))
    assert np.linalg.det(M) == pytest.approx(1.0)
    # a MuJoCo camera at the origin with identity orientation looks along -z_world
    xy, Z = project([[0.1, 0.2, -2.0]], np.eye(3) @ M, np.zeros(3))
    np.testing.assert_allclose(xy, [[0.05, -0.1]])
    np.testing.assert_allclose(Z, [2.0])


# ---------------------------------------------------------------- bad input


def test_projection_of_known_point() -> None:
    xy, Z = project([[0.2, -0.1, 2.0], [0.0, 0.0, 1.0]], np.eye(3), np.zeros(3))
    np.testing.assert_allclose(xy, [[0.1, -0.05], [0.0, 0.0]])
    np.testing.assert_allclose(Z, [2.0, 1.0])


def test_three_points_rejected() -> None:
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]])
    with pytest.raises(InputError, match="at least 4 points"):
        features(xy, "raw")
    with pytest.raises(InputError):
        interaction_matrix(xy, np.ones(3), "raw")
    with pytest.raises(InputError):
        area(xy)


def test_nan_rejected() -> None:
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [np.nan, 0.1]])
    with pytest.raises(InputError, match="finite"):
        features(xy, "raw")
    with pytest.raises(InputError):
        interaction_matrix(np.abs(np.nan_to_num(xy)), [1.0, 1.0, np.nan, 1.0], "raw")
    with pytest.raises(InputError):
        project([[0.0, 0.0, np.nan]], np.eye(3), np.zeros(3))
    with pytest.raises(InputError):
        project([[0.0, 0.0, 1.0]], np.eye(3), [0.0, np.nan, 0.0])


def test_point_behind_camera_rejected() -> None:
    pts = [[0.0, 0.0, 1.0], [0.1, 0.0, -1.0]]
    with pytest.raises(InputError, match="in front of the camera") as info:
        project(pts, np.eye(3), np.zeros(3))
    assert info.value.argument == "points_world"
    with pytest.raises(InputError):
        project([[0.0, 0.0, 0.0]], np.eye(3), np.zeros(3))
    with pytest.raises(InputError):
        interaction_matrix(np.zeros((4, 2)) + [[0, 0], [1, 0], [0, 1], [1, 1]], [1, 1, 0, 1], "raw")


def test_wrong_shapes_and_arguments_rejected() -> None:
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [0.1, 0.1]])
    with pytest.raises(InputError):
        project(np.zeros((4, 2)), np.eye(3), np.zeros(3))
    with pytest.raises(InputError, match="rotation"):
        project([[0.0, 0.0, 1.0]], 2 * np.eye(3), np.zeros(3))
    with pytest.raises(InputError):
        project([[0.0, 0.0, 1.0]], np.eye(3), np.zeros(2))
    with pytest.raises(InputError):
        features(xy)  # normalised without a_star, z_star
    with pytest.raises(InputError):
        features(xy, "bogus")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        features(np.zeros((4, 2)), a_star=0.1, z_star=1.0)  # a = 0
    with pytest.raises(InputError):
        interaction_matrix(xy, np.ones(5), "raw")
    with pytest.raises(InputError):
        camera_jacobian(np.zeros((3, 7)), np.eye(3))
    with pytest.raises(InputError):
        task_jacobian(np.zeros((3, 5)), np.zeros((6, 7)), np.eye(3))
    with pytest.raises(InputError):
        moment(xy, -1, 0)
