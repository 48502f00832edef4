"""The controller interface: stack entries, errors, and every solver on the same stack."""

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.compile import compile_stack

N = 7
Q_MIN, Q_MAX = -np.ones(N), np.ones(N)
GAIN = 5.0


@pytest.fixture
def rng():
    """This test's own seeded generator: its data do not depend on the tests run before."""
    return np.random.default_rng(7)


def standard_stack(q, J=None, posture_target=None):
    """Joint limits on top, a 3-row task, then a posture pulling towards
    ``posture_target`` (default: 0). ``J`` defaults to a fixed random draw."""
    J = np.random.default_rng(0).standard_normal((3, N)) if J is None else J
    target = np.zeros(N) if posture_target is None else posture_target
    return [
        Inequality(np.eye(N), q, Q_MIN, Q_MAX, buffer=0.2, gain=GAIN, name="limits"),
        Task(J, np.array([0.3, -0.2, 0.1]), name="task"),
        Task(np.eye(N), target - q, name="posture"),
    ]


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: Task(np.ones((2, 3)), np.ones(3)), "ref"),
        (lambda: Task(np.ones((0, 3)), np.ones(0)), "J"),
        (lambda: Task(np.ones((2, 3)), np.ones(2), activation=[0.5, 2.0]), "activation"),
        (lambda: Task(np.full((2, 3), np.nan), np.ones(2)), "J"),
        (lambda: Inequality(np.eye(2), [0, 0], [1, 1], [0, 0]), "lower/upper"),
        (lambda: Inequality(np.eye(2), [0, 0], -1, 1, buffer=1.5), "buffer"),
        (lambda: Inequality(np.eye(2), [0, np.nan], -1, 1), "value"),
        (lambda: Inequality(np.eye(2), [0, 0], -1, 1, gain=-1.0), "gain"),
    ],
)
def test_bad_entries_raise_named_errors(make, match):
    with pytest.raises(contopt.InputError, match=match):
        make()


def test_bad_stacks():
    with pytest.raises(contopt.InputError, match="tasks"):
        contopt.solve_velocity([])
    with pytest.raises(contopt.InputError, match=r"tasks\[1\]"):
        contopt.solve_velocity([Task(np.eye(3), np.zeros(3)), Task(np.eye(2), np.zeros(2))])
    with pytest.raises(contopt.InputError, match=r"tasks\[0\]"):
        contopt.solve_velocity(["not a task"])
    with pytest.raises(contopt.InputError, match="inertia"):
        contopt.solve_torque([Task(np.eye(3), np.zeros(3))], np.ones((3, 3)) - 5 * np.eye(3))


def test_unknown_solver():
    with pytest.raises(contopt.SolverNotAvailable, match="not registered"):
        contopt.solve_velocity(standard_stack(np.zeros(N)), solver="nope")


def test_inequality_rows():
    q = np.array([0.9, 0.0, -0.95, 0.0, 0.0, 0.0, 1.2])
    lv = compile_stack([Inequality(np.eye(N), q, Q_MIN, Q_MAX, buffer=0.2, gain=5.0)])[0]
    assert lv.J.shape == (2 * N, N) and lv.C.shape == (N, N)
    h_lo, h_up = lv.h[:N], lv.h[N:]
    assert h_up[6] == 1.0 and 0 < h_up[0] < 1 and 0 < h_lo[2] < 1 and h_lo[0] == 0
    # reference: back to the inner edge of the band (eq. (2) on e' = bound -/+ buffer - e)
    np.testing.assert_allclose(lv.ref[N:][0], 5.0 * (0.8 - 0.9))
    np.testing.assert_allclose(lv.ref[:N][2], 5.0 * (-0.8 + 0.95))
    np.testing.assert_allclose(lv.lo, 5.0 * (Q_MIN - q))
    np.testing.assert_allclose(lv.up, 5.0 * (Q_MAX - q))


def test_gravity_compensated_outside_hierarchy(rng):
    q = rng.uniform(-0.5, 0.5, N)
    stack = standard_stack(q, rng.standard_normal((3, N)))
    A = rng.standard_normal((N, N))
    A = A @ A.T + N * np.eye(N)
    g = rng.standard_normal(N)
    for name in ("continuous", "pinv"):
        t0 = contopt.solve_torque(stack, A, solver=name).tau
        tg = contopt.solve_torque(stack, A, solver=name, bias=g).tau
        np.testing.assert_allclose(tg - t0, g, atol=1e-10)


@pytest.mark.parametrize("name", contopt.available_solvers())
def test_every_solver_on_the_same_stack(name, rng):
    # joint 0 at its upper limit, joint 4 past its lower one, joints 1 and 6 inside their band
    q = np.array([1.0, -0.9, 0.0, 0.5, -1.05, -0.2, 0.85])
    J = rng.standard_normal((3, N))
    at_limit = (q >= Q_MAX) | (q <= Q_MIN)  # activation 1: the limit row is fully active
    # the posture pulls those joints further out: only the limit level holds them
    target = np.where(at_limit, 3.0 * np.sign(q), 0.0)
    solver = contopt.make_solver(name)
    sol = solver.solve_velocity(standard_stack(q, J, target))
    assert sol.dq.shape == (N,) and np.isfinite(sol.dq).all() and sol.time_s > 0
    # a joint at or past its limit is sent back: q + dq / gain is within the limits (the
    # velocity damper of the QPs; the activated laws realise the row at activation 1,
    # dq = gain * (inner edge of the band - q), eq. (9), which is inside with a margin)
    q_next = q + sol.dq / GAIN
    assert np.all(q_next[at_limit] <= Q_MAX[at_limit] + 1e-6)
    assert np.all(q_next[at_limit] >= Q_MIN[at_limit] - 1e-6)
    if solver.family in ("continuous", "pinv"):
        inner = np.where(q > 0, Q_MAX - 0.2, Q_MIN + 0.2)
        np.testing.assert_allclose(sol.dq[at_limit], GAIN * (inner - q)[at_limit], atol=1e-9)
    A = np.diag(rng.uniform(0.5, 2.0, N))
    if solver.supports_torque:
        st = solver.solve_torque(standard_stack(q, J, target), A)
        assert np.isfinite(st.tau).all()


def test_continuous_equals_pinv_outside_the_bands(rng):
    q = rng.uniform(-0.5, 0.5, N)
    J = rng.standard_normal((3, N))
    a = contopt.solve_velocity(standard_stack(q, J), "continuous")
    b = contopt.solve_velocity(standard_stack(q, J), "pinv")
    np.testing.assert_allclose(a.dq, b.dq, atol=1e-12)
    for P, Q in zip(a.projectors, b.projectors, strict=True):
        np.testing.assert_allclose(P, Q, atol=1e-12)


def test_nan_in_jacobian_is_caught_before_the_command():
    q = np.zeros(N)
    stack = standard_stack(q)
    bad = Task.trusted(np.full((3, N), np.nan), np.zeros(3))  # bypasses the checks
    stack[1] = bad
    with pytest.raises(contopt.InputError, match=r"tasks\[1\].*NaN"):  # refused at compile time
        contopt.solve_velocity(stack, "continuous")


def test_a_singular_factor_is_refused_not_ignored() -> None:
    # LAPACK's dtrtrs leaves the right-hand side untouched when L has a zero pivot
    from contopt.solvers.projection import from_normalised, normalise

    L = np.array([[1.0, 0.0], [2.0, 0.0]])
    with pytest.raises(np.linalg.LinAlgError):
        normalise(np.array([[3.0, 4.0]]), L)
    with pytest.raises(np.linalg.LinAlgError):
        from_normalised(np.array([3.0, 4.0]), L)


def test_arguments_after_the_inertia_are_keyword_only(rng: np.random.Generator) -> None:
    """``solve_torque(tasks, A, b)`` used to put ``b`` into ``solver`` (the interface
    and the solver method ordered their arguments differently): both refuse it now."""
    tasks = [Task(rng.standard_normal((3, N)), rng.standard_normal(3))]
    A, b = np.eye(N), rng.standard_normal(N)
    with pytest.raises(TypeError):
        contopt.solve_torque(tasks, A, b)  # type: ignore[misc]
    with pytest.raises(TypeError):
        contopt.make_solver("pinv").solve_torque(tasks, A, b)  # type: ignore[misc]
    one = contopt.solve_torque(tasks, A, solver="pinv", bias=b).tau
    two = contopt.make_solver("pinv").solve_torque(tasks, A, bias=b).tau
    np.testing.assert_array_equal(one, two)


@pytest.mark.parametrize("backend", ["daqp", "proxqp", "quadprog"])
def test_task_weights_inside_a_level_are_each_tasks_own(backend: str) -> None:
    # two tasks sharing a level with weights 1 and 0.1: wqp minimises
    # |J1 x - r1|^2 + 0.01 |J2 x - r2|^2 (+ its 1e-12 damping), whatever their order
    name = f"wqp-{backend}"
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    rng = np.random.default_rng(5)
    J1, J2 = rng.standard_normal((3, 7)), rng.standard_normal((5, 7))
    r1, r2 = rng.standard_normal(3), rng.standard_normal(5)
    H = J1.T @ J1 + 0.01 * J2.T @ J2 + 1e-12 * np.eye(7)
    want = np.linalg.solve(H, J1.T @ r1 + 0.01 * J2.T @ r2)
    s = contopt.make_solver(name)
    a = s.solve_velocity([[Task(J1, r1, weight=1.0), Task(J2, r2, weight=0.1)]]).dq
    b = s.solve_velocity([[Task(J2, r2, weight=0.1), Task(J1, r1, weight=1.0)]]).dq
    np.testing.assert_allclose(a, want, atol=1e-6)
    np.testing.assert_allclose(b, want, atol=1e-6)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: contopt.make_solver("continuous", keep_projectors="no"), "keep_projectors"),
        (lambda: contopt.make_solver("pinv", keep_projectors=1), "keep_projectors"),
        (lambda: contopt.make_solver("hqp-daqp", check_kkt="yes"), "check_kkt"),
        (lambda: contopt.transition([0.5], True), "beta"),
        (lambda: Task(np.eye(2), np.zeros(2), weight=True), "weight"),
        (lambda: Inequality(np.eye(2), np.zeros(2), -1.0, 1.0, gain=True), "gain"),
    ],
)
def test_flags_and_numbers_are_not_taken_by_truthiness(call, name) -> None:
    if "hqp-daqp" not in contopt.available_solvers() and name == "check_kkt":
        pytest.skip("daqp not installed")
    with pytest.raises(contopt.InputError, match=name):
        call()


@pytest.mark.parametrize("scale", [1e-12, 1.0, 1e12])
def test_inertia_symmetry_is_checked_relative_to_its_size(scale: float) -> None:
    A = scale * (np.eye(3) + np.triu(np.ones((3, 3)), 1))
    stack = [Task(np.eye(3), np.zeros(3))]
    with pytest.raises(contopt.InputError, match="symmetric"):
        contopt.make_solver("continuous").solve_torque(stack, A)
    tau = contopt.make_solver("continuous").solve_torque(stack, scale * np.eye(3)).tau
    assert np.isfinite(tau).all()


@pytest.mark.parametrize("backend", ["daqp", "quadprog"])
def test_wqp_weights_and_priority_factors_are_separate(backend: str) -> None:
    """c_k = level_ratio^k weight_k^2, whatever the weights' values: a weight of
    1 + 1e-9 changes the answer by round-off only (it used to switch the priority factors
    off, 0.81 rad/s), and level_ratio = 1 gives the user's weights alone."""
    name = f"wqp-{backend}"
    if name not in contopt.available_solvers():
        pytest.skip(f"{name} not installed")
    rng = np.random.default_rng(8)
    J1, J2 = rng.standard_normal((3, 7)), rng.standard_normal((5, 7))
    r1, r2 = rng.standard_normal(3), rng.standard_normal(5)
    s = contopt.make_solver(name)
    one = s.solve_velocity([Task(J1, r1), Task(J2, r2)]).dq
    nudged = s.solve_velocity([Task(J1, r1, weight=1.0 + 1e-9), Task(J2, r2)]).dq
    np.testing.assert_allclose(nudged, one, atol=1e-6)
    # the closed forms: factors 1 and ratio times the weights squared (a ratio of 1e-2,
    # not the default 1e-4: quadprog's answer to a Hessian of condition 1e7 is 3e-5 off)
    for ratio, w2 in ((1e-2, 0.5), (1.0, 0.5)):
        c2 = ratio * w2**2
        H = J1.T @ J1 + c2 * J2.T @ J2 + 1e-12 * np.eye(7)
        want = np.linalg.solve(H, J1.T @ r1 + c2 * J2.T @ r2)
        got = (
            contopt.make_solver(name, level_ratio=ratio)
            .solve_velocity([Task(J1, r1), Task(J2, r2, weight=w2)])
            .dq
        )
        np.testing.assert_allclose(got, want, atol=1e-6)
