"""PreparedStack: checked once, updated every step, the same answers as a plain stack."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import Inequality, PreparedStack, Task
from contopt.compile import compile_stack
from contopt.exceptions import InputError
from contopt.interface import inertia_factor


def _entries(rng: np.random.Generator, n: int = 7) -> tuple[Inequality, Task, Task, Task]:
    q = rng.uniform(-1.0, 1.0, n)
    lo, up = q - rng.uniform(0.12, 1.0, n), q + rng.uniform(0.12, 1.0, n)
    ineq = Inequality(np.eye(n), q, lo, up, buffer=0.1, gain=10.0, velocity=np.zeros(n))
    task = Task(rng.standard_normal((3, n)), rng.standard_normal(3))
    part = Task(rng.standard_normal((2, n)), rng.standard_normal(2), rng.uniform(0, 1, 2))
    return ineq, task, part, Task(np.eye(n), -q)


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_levels_equal_compile_stack_bit_for_bit(level: str) -> None:
    rng = np.random.default_rng(0)
    ineq, task, part, posture = _entries(rng)
    prepared = PreparedStack([ineq, task, [part, posture]])
    for _ in range(10):
        q = ineq.value + rng.uniform(-0.05, 0.05, 7)
        prepared.update(0, value=q, velocity=rng.standard_normal(7))
        prepared.update(1, J=rng.standard_normal((3, 7)), ref=rng.standard_normal(3))
        prepared.update((2, 0), activation=rng.uniform(0, 1, 2))
        got = prepared.levels(level)
        want = compile_stack([ineq, task, [part, posture]], level)
        for a, b in zip(got, want, strict=True):
            for name in ("J", "ref", "h", "A", "b", "w", "C", "lo", "up", "unilateral"):
                x, y = getattr(a, name), getattr(b, name)
                assert (x is None) == (y is None), name
                if x is not None:
                    np.testing.assert_array_equal(x, y, err_msg=name)


def test_every_solver_takes_a_prepared_stack() -> None:
    rng = np.random.default_rng(1)
    entries = list(_entries(rng))
    prepared = PreparedStack(entries)
    A = np.eye(7) + 0.1 * np.ones((7, 7))
    for name in ("continuous", "pinv", "hqp-daqp", "wqp-daqp"):
        if name not in contopt.available_solvers():
            continue

        # one fresh instance per call (the answers must not depend on it: tests/test_reuse.py)
        def fresh(name=name):
            return contopt.make_solver(name)

        np.testing.assert_array_equal(
            fresh().solve_velocity(prepared).dq, fresh().solve_velocity(entries).dq
        )
        np.testing.assert_array_equal(
            fresh().solve_torque(prepared, A).tau, fresh().solve_torque(entries, A).tau
        )


def test_structure_is_checked_when_prepared() -> None:
    with pytest.raises(InputError):
        PreparedStack([Task(np.eye(3), np.zeros(3)), Task(np.eye(4), np.zeros(4))])


@pytest.mark.parametrize(
    ("index", "numbers", "match"),
    [
        (0, {"value": np.full(7, np.nan)}, "finite"),
        (0, {"value": np.zeros(6)}, "shape"),
        (0, {"lower": np.full(7, -np.inf)}, "prepare again"),
        (0, {"lower": np.full(7, 9.0)}, "lower <= upper"),
        (0, {"buffer": np.full(7, 5.0)}, "half of upper - lower"),
        (0, {"gain": 2.0}, "prepare again"),
        (1, {"J": np.zeros((2, 7))}, "shape"),
        (1, {"ref": [np.inf, 0.0, 0.0]}, "finite"),
        (1, {"activation": np.ones(3)}, "only where one was given"),
        ((2, 0), {"activation": [0.5, 1.5]}, r"\[0, 1\]"),
        (5, {"ref": np.zeros(3)}, "index"),
    ],
)
def test_bad_numbers_are_refused(index, numbers, match) -> None:
    ineq, task, part, posture = _entries(np.random.default_rng(2))
    prepared = PreparedStack([ineq, task, [part, posture]])
    with pytest.raises(InputError, match=match):
        prepared.update(index, **numbers)


def _mixed_stack(rng: np.random.Generator, n: int = 7) -> list:
    """Every kind of level FlatRows handles: a bounded inequality, a one-sided one (the
    general rows), a task with activations, a shared level and a posture."""
    ineq, task, part, posture = _entries(rng, n)
    q = ineq.value
    one_sided = Inequality(
        rng.standard_normal((2, n)), rng.standard_normal(2), [-2.0, -np.inf], [np.inf, 2.0],
        buffer=0.5, gain=5.0, velocity=np.zeros(2),
    )  # fmt: skip
    return [ineq, one_sided, part, [task, Task(np.eye(n)[:2], -q[:2])], posture]


def _move(prepared: PreparedStack, rng: np.random.Generator, k: int, binary: bool = False) -> None:
    ineq = prepared.entry(0)
    lo, up = ineq.lower, ineq.upper
    # some joints deep in their bands, some outside them, some free
    q = np.where(np.arange(7) % 3 == k % 3, lo + rng.uniform(-0.02, 0.12, 7), 0.5 * (lo + up))
    prepared.update(0, value=q, velocity=rng.standard_normal(7))
    prepared.update(1, value=rng.uniform(-2.5, 2.5, 2), velocity=rng.standard_normal(2))
    act = rng.integers(0, 2, 2).astype(float) if binary else rng.uniform(0, 1, 2)
    prepared.update(2, J=rng.standard_normal((2, 7)), activation=act)
    prepared.update((3, 0), J=rng.standard_normal((3, 7)), ref=rng.standard_normal(3))


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_flat_rows_are_compile_stacks_rows(level: str) -> None:
    """The one block of the fast path holds each level's (J, ref, h) of compile_stack,
    with the compiled rows of a bounded inequality and the NumPy ones."""
    from contopt.flatrows import FlatRows

    kernels = [None]
    pytest.importorskip("numba")
    from contopt.solvers import compiled

    kernels.append(compiled.rows_kernel())
    rng = np.random.default_rng(3)
    stack = _mixed_stack(rng)
    prepared = PreparedStack(stack)
    for k in range(12):
        _move(prepared, rng, k)
        want = compile_stack(stack, level)
        for kern in kernels:
            flat = FlatRows(prepared.groups, 7, kern)
            flat.fill(level)
            off = 0
            for lv, m, has in zip(want, flat.sizes, flat.has_h, strict=True):
                assert m == lv.J.shape[0]
                assert has == (lv.h is not None)
                np.testing.assert_array_equal(flat.J[off : off + m], lv.J)
                np.testing.assert_allclose(flat.ref[off : off + m], lv.ref, rtol=1e-15, atol=0)
                h = np.ones(m) if lv.h is None else lv.h
                # 0.5 (1 + tanh(.)) near 0 cancels: a round-off in the argument (the
                # kernel's own division and tanh) is 1e-16 absolute, more relative
                np.testing.assert_allclose(flat.h[off : off + m], h, rtol=1e-12, atol=1e-15)
                off += m


def _assert_close(a: np.ndarray, b: np.ndarray, what: str, cond: float = 1.0) -> None:
    """``|a - b| <= 1e-12 max(1, |b|)``, times ``cond``: the conditioning of the step."""
    scale = max(1.0, float(np.abs(b).max(initial=0.0)))
    err = float(np.abs(a - b).max(initial=0.0)) / scale
    assert err <= 1e-12 * cond, f"{what}: {err:.3g} (conditioning {cond:.3g})"


@pytest.mark.parametrize("damping", [0.0, 0.05])
@pytest.mark.parametrize("law", ["continuous", "pinv"])
def test_fast_path_equals_the_general_path(law: str, damping: float) -> None:
    """The continuous law on a prepared stack (one block, one kernel call) gives what it
    gives on the compiled levels, at both levels, dq, tau, qdd, projectors, activations;
    and a kept solution does not change at the next step. So does pinv, computed on the
    same kernel at the binary activations of eq. (3), against its NumPy reference.

    Some steps of these random stacks are ill-conditioned (|dq| up to 1e8 undamped, from
    subsets whose projected rows are nearly singular): there the round-off of the
    inputs (the activations' tanh, 1e-16) is amplified, and the bound is relative to
    the conditioning, measured by max(1, |dq|)."""
    pytest.importorskip("numba")
    opts = contopt.InverseOptions(damping=damping)
    fast = contopt.make_solver(law, options=opts)
    ref = contopt.make_solver(law, options=opts, path="numpy" if law == "pinv" else "auto")
    rng = np.random.default_rng(4)
    stack = _mixed_stack(rng)
    prepared = PreparedStack(stack)
    M = rng.standard_normal((7, 7))
    A = M @ M.T / 7 + 0.5 * np.eye(7)
    b = rng.standard_normal(7)
    kept = None
    for k in range(12):
        _move(prepared, rng, k, binary=law == "pinv")
        if kept is not None:
            np.testing.assert_array_equal(kept[0].activations[0], kept[1])
        got = fast.prepared_velocity(prepared)
        assert got is not None, "the fast path declined a plain step"
        want = ref.velocity(compile_stack(stack, "velocity"))
        cond = max(1.0, float(np.abs(want.dq).max()))
        _assert_close(got.dq, want.dq, "dq", cond)
        for P, Q in zip(got.projectors, want.projectors, strict=True):
            _assert_close(P, Q, "projector", cond)
        for x, y in zip(got.activations, want.activations, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                _assert_close(x, y, "activation")
        kept = (got, got.activations[0].copy())
        tq = fast.solve_torque(prepared, A, bias=b)
        # the general path itself: a plain list would take the fast path too (adopted)
        tw = ref.torque(compile_stack(stack, "torque"), inertia_factor(A), b)
        assert tq.qdd is not None and tw.qdd is not None
        cond = max(1.0, float(np.abs(tw.qdd).max()))
        _assert_close(tq.tau, tw.tau, "tau", cond)
        _assert_close(tq.qdd, tw.qdd, "qdd", cond)


def test_continuous_fast_path_hands_an_out_of_range_level_to_the_general_path() -> None:
    """Undamped, a level of norm 1e-200 must be scaled (ProjectionSolver._in_range):
    the kernel declines it and the general path answers."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(5)
    J = rng.standard_normal((3, 7))
    r = rng.standard_normal(3)
    tiny = [Task(1e-200 * J, 1e-200 * r), Task(np.eye(7), np.zeros(7))]
    prepared = PreparedStack(tiny)
    s = contopt.make_solver("continuous")
    assert s.prepared_velocity(prepared) is None
    want = contopt.make_solver("continuous").solve_velocity([Task(J, r), tiny[1]]).dq
    _assert_close(s.solve_velocity(prepared).dq, want, "dq")


def test_pinv_fast_path_declines_fractional_task_activations() -> None:
    """pinv(diag(h) J) diag(h) at a fractional task activation is not a continuous
    inverse: that step runs on pinv's reference."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(6)
    prepared = PreparedStack(_mixed_stack(rng))
    prepared.update(2, activation=[0.5, 1.0])
    assert contopt.make_solver("pinv").prepared_velocity(prepared) is None
    prepared.update(2, activation=[0.0, 1.0])
    assert contopt.make_solver("pinv").prepared_velocity(prepared) is not None


def _fresh_stack(stack: list, rng: np.random.Generator, new_jacobians: bool = False) -> list:
    """New entries of the same structure as ``stack``'s (what a loop that builds its
    tasks anew at each step passes): new numbers, the same bounds, gains and shapes
    (``new_jacobians``: the inequalities' Jacobians new too)."""
    out: list = []
    for e in stack:
        group = e if isinstance(e, list) else [e]
        new = []
        for t in group:
            if isinstance(t, Task):
                act = None if t.activation is None else rng.uniform(0, 1, t.ref.size)
                new.append(Task(rng.standard_normal(t.J.shape), rng.standard_normal(t.ref.size),
                                act, weight=t.weight, name=t.name))  # fmt: skip
            else:
                value = np.clip(t.value + rng.uniform(-0.1, 0.1, t.value.size), -3.0, 3.0)
                J = rng.standard_normal(t.J.shape) if new_jacobians else t.J
                velocity = None if t.velocity is None else rng.standard_normal(t.value.size)
                new.append(Inequality(J, value, t.lower, t.upper, buffer=t.buffer,
                                      gain=t.gain, velocity=velocity, name=t.name))  # fmt: skip
        out.append(new if isinstance(e, list) else new[0])
    return out


@pytest.mark.parametrize("law", ["continuous", "pinv"])
def test_a_plain_list_is_adopted_into_one_kept_prepared_stack(law: str) -> None:
    """A loop that passes a new list of new entries at every step gets the general
    path's answers, with the stack prepared once (its structure checked once) and each
    step's entries adopted; a changed structure is prepared again."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(7)
    solver = contopt.make_solver(law)
    ref = contopt.make_solver(law, path="numpy")
    stack = _mixed_stack(rng)
    if law == "pinv":  # pinv's fast path takes binary task activations only
        stack[2] = Task(stack[2].J, stack[2].ref)
    M = rng.standard_normal((7, 7))
    A = M @ M.T / 7 + 0.5 * np.eye(7)
    shadow = None
    for k in range(8):
        stack = _fresh_stack(stack, rng)
        got = solver.solve_velocity(stack)
        want = ref.velocity(compile_stack(stack, "velocity"))
        cond = max(1.0, float(np.abs(want.dq).max()))
        _assert_close(got.dq, want.dq, "dq", cond)
        tq = solver.solve_torque(stack, A)
        tw = ref.torque(compile_stack(stack, "torque"), inertia_factor(A), np.zeros(7))
        _assert_close(tq.tau, tw.tau, "tau", max(1.0, float(np.abs(tw.qdd).max())))
        if k == 0:
            shadow = solver._shadow
            assert shadow is not None
        assert solver._shadow is shadow, "the structure was checked again"
        assert shadow.groups[0][0] is stack[0], "the step's entries were not adopted"
    # new bounds are a new structure: prepared again, the new bounds used
    ineq = stack[0]
    moved = Inequality(ineq.J, ineq.value, ineq.lower - 0.3, ineq.upper, buffer=ineq.buffer,
                       gain=ineq.gain, velocity=ineq.velocity)  # fmt: skip
    stack = [moved, *stack[1:]]
    got = solver.solve_velocity(stack)
    assert solver._shadow is not shadow
    want = ref.velocity(compile_stack(stack, "velocity"))
    _assert_close(got.dq, want.dq, "dq", max(1.0, float(np.abs(want.dq).max())))
    # and one level fewer
    got = solver.solve_velocity(stack[:3])
    want = ref.velocity(compile_stack(stack[:3], "velocity"))
    _assert_close(got.dq, want.dq, "dq", max(1.0, float(np.abs(want.dq).max())))


def test_adopt_refuses_another_structure_and_non_finite_numbers() -> None:
    """adopt() changes nothing unless the whole stack fits; a NaN in an adopted entry
    (built unchecked) is still named by the solver's full check."""
    rng = np.random.default_rng(8)
    stack = _mixed_stack(rng)
    prepared = PreparedStack(stack)
    kept = [list(g) for g in prepared.groups]
    task = stack[2]
    others = [
        [stack[0]],  # fewer levels
        [*stack[:2], Task(task.J, task.ref), *stack[3:]],  # no activation now
        [*stack[:2], Task(task.J, task.ref, task.activation, weight=2.0), *stack[3:]],
        [*stack[:2], Task(task.J, task.ref, task.activation, name="x"), *stack[3:]],
        [*stack[:3], stack[3][:1], stack[4]],  # a shared level with one entry fewer
        [*stack[:4], Task(np.eye(7)[:6], np.zeros(6))],  # another shape
        [stack[1], stack[0], *stack[2:]],  # kinds swapped
        [*stack[:2], Task.trusted(task.J, np.full(2, np.nan), task.activation), *stack[3:]],
    ]
    for other in others:
        assert not prepared.adopt(other)
        assert [list(g) for g in prepared.groups] == kept
    same = _fresh_stack(stack, rng)
    assert prepared.adopt(same)
    assert prepared.groups[2][0] is same[2]
    bad = [*same[:2], Task.trusted(task.J, np.full(2, np.nan), task.activation), *same[3:]]
    solver = contopt.make_solver("continuous")
    solver.solve_velocity(same)
    with pytest.raises(InputError, match=r"tasks\[2\].*NaN or inf in the reference"):
        solver.solve_velocity(bad)


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_adopted_entries_reach_every_path(level: str) -> None:
    """After adopt(), the compiled levels (the general path's input), the projection
    laws' block and the QP laws' block all hold the adopted numbers, whether each level
    is given as an entry or as a list of one entry (as the simulation gives them)."""
    from contopt.solvers.qprows import QPRows
    from contopt.solvers.qpstack import StackRows

    rng = np.random.default_rng(9)
    stack = _mixed_stack(rng)
    for wrap in (False, True):
        given = [e if isinstance(e, list) or not wrap else [e] for e in stack]
        prepared = PreparedStack(given)
        flat = prepared.flat_rows()  # the kept block, which adopt() rebinds
        qp = QPRows(prepared.groups, 7)
        for _ in range(3):
            new = _fresh_stack(stack, rng, new_jacobians=True)
            given = [e if isinstance(e, list) or not wrap else [e] for e in new]
            assert prepared.adopt(given)
            want = compile_stack(new, level)
            for a, b in zip(prepared.levels(level), want, strict=True):
                for name in ("J", "ref", "h", "C", "lo", "up"):
                    x, y = getattr(a, name), getattr(b, name)
                    assert (x is None) == (y is None), name
                    if x is not None:
                        np.testing.assert_array_equal(x, y, err_msg=name)
            flat.fill(level)
            np.testing.assert_array_equal(flat.J, np.vstack([lv.J for lv in want]))
            np.testing.assert_allclose(
                flat.ref, np.concatenate([lv.ref for lv in want]), rtol=1e-15, atol=0
            )
            hs = [np.ones(lv.J.shape[0]) if lv.h is None else lv.h for lv in want]
            np.testing.assert_allclose(flat.h, np.concatenate(hs), rtol=1e-12, atol=1e-15)
            assert qp.fill(level)
            rows = StackRows(want, normalise=True)
            for name in ("W", "lo", "up"):
                np.testing.assert_array_equal(getattr(qp, name), getattr(rows, name))


def test_adopt_sees_entries_changed_in_place() -> None:
    """A loop that passes the same entry objects, changed in place, gets what a fresh
    stack gives: new bounds, a new shape or a dropped activation are a new structure
    (prepared again), and a Jacobian array refilled in place is read again."""
    rng = np.random.default_rng(10)
    n = 7
    q = rng.uniform(-0.5, 0.5, n)
    J = np.eye(n)
    ineq = Inequality(J, q, q - 0.3, q + 0.3, buffer=0.1, gain=10.0)
    part = Task(rng.standard_normal((2, n)), rng.standard_normal(2), [0.3, 0.8])
    task = Task(rng.standard_normal((3, n)), rng.standard_normal(3))
    posture = Task(np.eye(n), np.zeros(n))
    stack = [ineq, part, task, posture]
    for law in ("continuous", "pinv", "hqp-daqp", "wqp-daqp"):
        if law not in contopt.available_solvers():
            continue
        solver = contopt.make_solver(law)
        ref = contopt.make_solver(law)
        ineq.lower, ineq.upper = q - 0.3, q + 0.3
        part.activation = np.array([0.3, 0.8])
        J[:] = np.eye(n)
        task.J, task.ref = rng.standard_normal((3, n)), rng.standard_normal(3)
        solver.solve_velocity(stack)
        changes = [
            lambda: setattr(ineq, "lower", q - 0.05),  # a joint now inside its band
            lambda: J.__setitem__((0, 1), 0.5),  # the same array, refilled
            lambda: setattr(part, "activation", None),
            lambda: (
                setattr(task, "J", rng.standard_normal((4, n))),
                setattr(task, "ref", rng.standard_normal(4)),
            ),  # fmt: skip
        ]
        solver.solve_velocity(stack)  # the kept stack now holds this structure
        for change in changes:
            change()
            want = ref.velocity(compile_stack(stack, "velocity")).dq
            scale = 1.0 + float(np.abs(want).max())
            for _ in range(3):  # the step of the change, and the kept stack's next ones
                got = solver.solve_velocity(stack).dq
                assert float(np.abs(got - want).max()) <= 1e-9 * scale, law


def test_a_torque_stack_is_checked_at_torque_level_when_first_prepared() -> None:
    """An inequality's velocity and drift (read at torque level only) are checked when
    the stack is prepared: a NaN there is a named InputError, at the first step too."""
    n = 7
    bad = Inequality.trusted(
        np.eye(n), np.zeros(n), -np.ones(n), np.ones(n), np.full(n, 0.1), 10.0,
        velocity=np.zeros(n), drift=np.full(n, np.nan),
    )  # fmt: skip
    stack = [bad, Task(np.eye(n), np.zeros(n))]
    with pytest.raises(InputError, match=r"tasks\[0\]"):
        PreparedStack(stack)
    for law in ("continuous", "pinv", "hqp-daqp", "wqp-daqp"):
        if law in contopt.available_solvers():
            with pytest.raises(InputError, match=r"tasks\[0\]"):
                contopt.make_solver(law).solve_torque(stack, np.eye(n))


@pytest.mark.parametrize("level", ["velocity", "torque"])
def test_bounds_updated_in_place_answer_as_a_new_stack(level: str) -> None:
    """Bounds that move with the state (pink's and mink's limits) are numbers: a
    prepared stack given new ``lower``, ``upper`` and ``buffer`` compiles as a stack
    built anew with them, bit for bit, and every solver answers as on that stack
    (``continuous`` reads the bands, the QP laws the bounds, on their fast paths)."""
    rng = np.random.default_rng(5)
    ineq, task, part, posture = _entries(rng)
    two = Inequality(rng.standard_normal((2, 7)), np.zeros(2), [-1.0, -2.0], [1.0, 2.0])
    alone = Inequality(np.eye(7), ineq.value, ineq.lower, ineq.upper, buffer=0.1, gain=10.0)
    prepared = PreparedStack([[ineq, two], alone, task, [part, posture]])
    names = [
        n
        for n in ("continuous", "pinv", "hqp-daqp", "wqp-daqp")
        if n in contopt.available_solvers()
    ]
    kept = {n: contopt.make_solver(n) for n in names}
    A = np.eye(7) + 0.1 * np.ones((7, 7))
    for _ in range(8):
        q = rng.uniform(-1.0, 1.0, 7)
        lo, up = q - rng.uniform(0.12, 1.0, 7), q + rng.uniform(0.12, 1.0, 7)
        buf = rng.uniform(0.01, 0.06, 7)
        lo2, up2 = -rng.uniform(0.5, 2.0, 2), rng.uniform(0.5, 2.0, 2)
        prepared.update((0, 0), value=q, lower=lo, upper=up, buffer=buf)
        prepared.update((0, 1), lower=lo2, upper=up2)
        prepared.update(1, value=q, lower=lo + 0.01, upper=up - 0.01, buffer=buf)
        fresh = [
            [
                Inequality(np.eye(7), q, lo, up, buffer=buf, gain=10.0, velocity=np.zeros(7)),
                Inequality(two.J, two.value, lo2, up2),
            ],
            Inequality(np.eye(7), q, lo + 0.01, up - 0.01, buffer=buf, gain=10.0),
            task,
            [part, posture],
        ]
        for a, b in zip(prepared.levels(level), compile_stack(fresh, level), strict=True):
            for name in ("J", "ref", "h", "C", "lo", "up"):
                np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        for n in names:
            if level == "velocity":
                got = kept[n].solve_velocity(prepared).dq
                want = contopt.make_solver(n).solve_velocity(fresh).dq
            else:
                got = kept[n].solve_torque(prepared, A).tau
                want = contopt.make_solver(n).solve_torque(fresh, A).tau
            np.testing.assert_array_equal(got, want, err_msg=n)
