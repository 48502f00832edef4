"""Task builders: what the base classes derive, the state checks, the kind registry.

The builders' own Jacobians and drifts against finite differences are in
``tests/test_robot.py``; here: a builder that defines only its error, Jacobian and
drift gets the paper's velocity and torque entries; a new scenario kind is one file.
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import contopt
from contopt import InputError, ScenarioError
from contopt.robot import (
    FramePosition,
    InequalityBuilder,
    JointLimits,
    ObstacleAvoidance,
    Posture,
    RobotModel,
    TaskBuilder,
    VisualServo,
)
from contopt.robot.tasks import kinds
from contopt.sim import load_scenario, simulate


@pytest.fixture(scope="module")
def pa10() -> RobotModel:
    return RobotModel.pa10()


class Linear(TaskBuilder):
    """A made-up task e = c - A q with a constant Jacobian A (no drift)."""

    def __init__(self, model: RobotModel, A: np.ndarray, c: np.ndarray, **kw: float) -> None:
        super().__init__(model, 2.0, name="linear", **kw)
        self.A, self.c = A, c

    def error(self, q: np.ndarray) -> np.ndarray:
        return self.c - self.A @ q

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.A

    def drift(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return np.full(self.A.shape[0], 0.5)


def test_a_builder_gets_velocity_and_torque_from_error_jacobian_drift(pa10: RobotModel) -> None:
    rng = np.random.default_rng(0)
    A, c = rng.standard_normal((3, 7)), rng.standard_normal(3)
    q, dq = rng.standard_normal(7), rng.standard_normal(7)
    b = Linear(pa10, A, c)
    v = b.velocity(q)
    np.testing.assert_allclose(v.J, A)
    np.testing.assert_allclose(v.ref, 2.0 * (c - A @ q))  # J dq = gain e
    t = b.torque(q, dq)
    # J qdd = kp e - kd J dq - dJ dq with kp = gain^2, kd = 2 gain
    np.testing.assert_allclose(t.ref, 4.0 * (c - A @ q) - 4.0 * A @ dq - 0.5)
    t2 = Linear(pa10, A, c, kp=1.0, kd=0.0).torque(q, dq)
    np.testing.assert_allclose(t2.ref, (c - A @ q) - 0.5)
    sol = contopt.solve_velocity([v, Posture(pa10, np.zeros(7)).velocity(q)], "pinv")
    np.testing.assert_allclose(A @ sol.dq, v.ref, atol=1e-9)


def test_inequality_builder_rows_and_rates(pa10: RobotModel) -> None:
    limits = JointLimits(pa10)
    q, dq = pa10.neutral(), np.arange(7.0)
    t = limits.torque(q, dq)
    np.testing.assert_array_equal(t.velocity, dq)  # e_dot = J dq for the identity rows
    assert limits.row_names()[:2] == [f"{pa10.joint_names[0]}_min", f"{pa10.joint_names[1]}_min"]
    assert len(limits.row_names()) == 2 * limits.rows.size
    assert isinstance(limits, InequalityBuilder)


@pytest.mark.parametrize("bad", [np.full(7, np.nan), np.zeros(6), np.zeros((7, 1))])
def test_builders_check_the_state(pa10: RobotModel, bad: np.ndarray) -> None:
    """Every builder refuses a state of the wrong shape or with NaN, naming it (before,
    two builders checked the shape only and the visual task nothing)."""
    q0 = np.deg2rad([0, 30, 0, 60, 0, 45, 0])
    _, p = pa10.frame_placement(q0, "camera")
    R, _ = pa10.frame_placement(q0, "camera")
    points = p + 0.5 * R[:, 2] + 0.05 * np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    builders = [
        JointLimits(pa10),
        Posture(pa10, q0),
        FramePosition(pa10, "camera", p),
        VisualServo(pa10, points, [0.0, 0.0, 0.5]),
        ObstacleAvoidance(pa10, [(p + [0.3, 0.0, 0.0], 0.05)]),
    ]
    for b in builders:
        with pytest.raises(InputError, match=r"^q:"):
            b.velocity(bad)
        with pytest.raises(InputError, match=r"^dq:"):
            b.torque(q0, bad)


def test_builders_validate_their_arguments_at_construction(pa10: RobotModel) -> None:
    with pytest.raises(InputError, match="gain"):
        VisualServo(pa10, np.eye(4, 3), [0.0, 0.0, 0.5], gain=-1.0)
    with pytest.raises(InputError, match="points"):
        VisualServo(pa10, np.eye(3), [0.0, 0.0, 0.5])
    with pytest.raises(InputError, match="desired"):
        VisualServo(pa10, np.eye(4, 3), [0.0, 0.0, -0.5])
    with pytest.raises(InputError, match="buffer_fraction"):
        JointLimits(pa10, buffer_fraction=1.5)
    with pytest.raises(InputError, match="offset"):
        JointLimits(pa10).translate_target([0.0, 0.0, 0.1])


def test_translate_target_moves_from_the_initial_target(pa10: RobotModel) -> None:
    fp = FramePosition(pa10, "ee", [0.5, 0.0, 0.6])
    fp.translate_target([0.0, 0.1, 0.0])
    fp.translate_target([0.0, 0.2, 0.0])  # from the initial target, not the moved one
    np.testing.assert_allclose(fp.target, [0.5, 0.2, 0.6])


_KIND_FILE = '''
"""A joint-space task on one joint: e = target - q[joint] (a kind in one file)."""

import numpy as np

from contopt.robot.tasks.base import TaskBuilder
from contopt.robot.tasks.kinds import Param, TaskKind, register_kind


class OneJoint(TaskBuilder):
    def __init__(self, model, joint, target, gain, name):
        super().__init__(model, gain, name=name)
        self.joint, self.target = int(joint), float(target)
        self.J = np.eye(model.n)[[self.joint]]

    def error(self, q):
        return np.array([self.target - q[self.joint]])

    def jacobian(self, q):
        return self.J

    def drift(self, q, dq):
        return np.zeros(1)


KIND = register_kind(
    TaskKind(
        name="one_joint_test",
        builder=OneJoint,
        params=(
            Param("joint", "number", 0.0, nonneg=True),
            Param("target", "number", 0.0),
            Param("gain", "number", 1.0, positive=True, rate=True),
        ),
        build=lambda robot, p, q0, name: OneJoint(robot, p["joint"], p["target"], p["gain"], name),
        doc="one joint to a target angle.",
    )
)
'''


@pytest.fixture
def new_kind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder holding one new kind module, seen as part of ``contopt.robot.tasks``."""
    import contopt.robot.tasks as tasks_pkg

    (tmp_path / "one_joint_test.py").write_text(textwrap.dedent(_KIND_FILE))
    monkeypatch.setattr(tasks_pkg, "__path__", [*tasks_pkg.__path__, str(tmp_path)])
    monkeypatch.setattr(kinds, "_KINDS", dict(kinds._KINDS))
    monkeypatch.delitem(sys.modules, "contopt.robot.tasks.one_joint_test", raising=False)
    tasks_pkg.discover()  # what importing the package does
    return tmp_path


def test_a_new_kind_is_one_file(new_kind: Path, tmp_path: Path) -> None:
    assert "one_joint_test" in kinds.task_kinds()
    scenario = tmp_path / "one.toml"
    scenario.write_text(
        textwrap.dedent(
            """
            duration = 0.05
            q0 = [0, 0.5, 0, 1.0, 0, 0.8, 0]
            [[stack]]
            kind = "joint_limits"
            [[stack]]
            kind = "one_joint_test"
            joint = 1
            target = 0.7
            gain = 2.0
            [[stack]]
            kind = "posture"
            """
        )
    )
    sc = load_scenario(scenario)
    assert sc.time_scaled(0.5).levels[1][0].params["gain"] == 4.0  # a rate parameter
    res = simulate(sc, "continuous")
    assert not res.metrics["failed"] and res.metrics["steps"] == 50
    q = res.trace.q
    assert q[-1, 1] > q[0, 1]  # joint 1 moves toward its target of 0.7 rad
    bad = scenario.read_text().replace("target = 0.7", 'target = "high"')
    scenario.write_text(bad)
    with pytest.raises(ScenarioError, match=r"stack\[1\]\.target: expected a finite number"):
        load_scenario(scenario)


def test_unknown_kind_lists_the_registered_ones(tmp_path: Path) -> None:
    path = tmp_path / "k.toml"
    path.write_text('duration = 1.0\nq0 = [0, 0, 0, 0, 0, 0, 0]\n[[stack]]\nkind = "dance"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    for name in kinds.task_kinds():
        assert repr(name) in str(info.value)


def test_every_kind_declares_a_rate_gain_and_a_builder() -> None:
    """The registry refuses a kind without a rate ``gain`` (time scaling divides it) or
    whose builder is not a Builder; every registered kind passed those checks."""
    for kind in kinds.task_kinds().values():
        assert any(p.name == "gain" and p.rate for p in kind.params), kind.name
        assert kind.doc, kind.name
    assert "joint_limits" in kinds.describe()
    build = kinds.task_kinds()["posture"].build
    no_gain = kinds.TaskKind("no_gain_test", Posture, (kinds.Param("gain", "number", 1.0),), build)
    with pytest.raises(TypeError, match="rate parameter 'gain'"):
        kinds.register_kind(no_gain)
    gain = (kinds.Param("gain", "number", 1.0, rate=True),)
    with pytest.raises(TypeError, match="Builder subclass"):
        kinds.register_kind(kinds.TaskKind("not_a_builder_test", dict, gain, build))  # type: ignore[arg-type]
    assert "no_gain_test" not in kinds.task_kinds()


def test_torque_gains_are_the_earlier_formulas_to_the_last_bit(pa10: RobotModel) -> None:
    """kp = lam * lam for the joint-space and frame tasks, lam**2 for the visual task, as
    before the base class (x**2 and x*x differ in the last bit for some x)."""
    rng = np.random.default_rng(11)
    q0 = np.deg2rad([0, 30, 0, 60, 0, 45, 0])
    R, p = pa10.frame_placement(q0, "camera")
    points = p + 0.5 * R[:, 2] + 0.05 * np.array([[1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    for lam in rng.uniform(0.1, 50.0, 200):
        assert Posture(pa10, q0, lam).kp == lam * lam
        assert FramePosition(pa10, "ee", [0.5, 0.0, 0.6], lam).kp == lam * lam
        assert VisualServo(pa10, points, [0.0, 0.0, 0.5], lam).kp == lam**2
        assert Posture(pa10, q0, lam).kd == 2.0 * lam


def test_the_joint_target_kind_added_in_one_file(pa10: RobotModel, tmp_path: Path) -> None:
    """``joint_target`` is declared in ``contopt/robot/tasks/joint_target.py`` alone (the
    package finds it); its entries and a scenario using it."""
    from contopt.robot.tasks.joint_target import JointTarget

    assert kinds.task_kinds()["joint_target"].builder is JointTarget
    jt = JointTarget(pa10, ["W1", "E1"], [0.3, 1.0], gain=2.0)
    q, dq = np.linspace(-0.5, 0.5, 7), np.arange(7.0)
    np.testing.assert_array_equal(jt.velocity(q).ref, 2.0 * (np.array([0.3, 1.0]) - q[[5, 3]]))
    np.testing.assert_array_equal(jt.torque(q, dq).ref, 4.0 * jt.error(q) - 4.0 * dq[[5, 3]])
    with pytest.raises(InputError, match="joints"):
        JointTarget(pa10, ["W9"], [0.0])
    scenario = tmp_path / "wrist.toml"
    scenario.write_text(
        textwrap.dedent(
            """
            duration = 0.1
            q0 = [0, 0.5, 0, 1.0, 0, 0.8, 0]
            [[stack]]
            kind = "joint_limits"
            [[stack]]
            kind = "joint_target"
            joints = ["W1"]
            target = [0.2]
            gain = 5.0
            [[stack]]
            kind = "posture"
            """
        )
    )
    res = simulate(load_scenario(scenario), "continuous")
    assert not res.metrics["failed"]
    assert res.trace.q[-1, 5] < res.trace.q[0, 5]  # W1 goes from 0.8 toward 0.2 rad


def test_visual_kernel_equals_the_numpy_reference(pa10: RobotModel) -> None:
    """The visual task's compiled features and Jacobian equal the NumPy of _evaluate
    (the reference) to 1e-12 relative, on random poses and non-planar targets; its
    refusals are the reference's."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    for trial in range(40):
        q = rng.uniform(-1.0, 1.0, 7)
        R, p = pa10.frame_placement(q, "camera")
        centre = p + rng.uniform(0.3, 1.5) * R[:, 2]
        points = centre + rng.uniform(-0.1, 0.1, (int(rng.integers(4, 9)), 3))
        fast = VisualServo(pa10, points, [0.0, 0.0, 0.5], 2.0)
        slow = VisualServo(pa10, points, [0.0, 0.0, 0.5], 2.0)
        slow.compiled = False
        e1, J1 = fast.error_and_jacobian(q)
        e2, J2 = slow.error_and_jacobian(q)
        np.testing.assert_allclose(e1, e2, rtol=1e-12, atol=1e-14)
        scale = np.abs(J2).max()
        assert np.abs(J1 - J2).max() <= 1e-12 * scale, trial
        # the drift is a second difference of the features (step 1e-4 rad): their
        # round-off, 1e-16, becomes 1e-8 of it
        dq = rng.standard_normal(7)
        d1, d2 = fast.drift(q, dq), slow.drift(q, dq)
        assert np.abs(d1 - d2).max() <= 1e-6 * max(1.0, np.abs(d2).max()), trial
    behind = VisualServo(pa10, points, [0.0, 0.0, 0.5], 2.0)
    behind.points = p - 1.0 * R[:, 2] + rng.uniform(-0.1, 0.1, (4, 3))
    with pytest.raises(InputError, match="in front of the camera"):
        behind.error_and_jacobian(q)
