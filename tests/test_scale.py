"""Every law at any scale of the double range (issue: no silent wrong answer at any
scale): a level's rows and target multiplied by one factor leave the answer of the
projection laws and of the hierarchical QPs unchanged, and a weighted QP of large
numbers is solved, not reported infeasible."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import Inequality, Task
from contopt.verification.robustness.conditioning import constrained_near_singular

# a task level that scales, over a posture that does not; duplicate rows test the rank
# decisions (whose norm underflowed below about 1e-154)
_RNG = np.random.default_rng(0)
_J = _RNG.normal(size=(3, 7))
_R = _RNG.normal(size=3)
_CASES = {
    "full rank": (_J, _R),
    "duplicate rows": (np.vstack([_J[:2], _J[:1]]), np.r_[_R[:2], _R[:1]]),
}
_POSTURE = Task(np.eye(7), 0.1 * _RNG.normal(size=7))
_Q = np.r_[0.95, -0.93, _RNG.uniform(-0.5, 0.5, 5)]  # two joints in their bands (h 0.25, 0.5)
_SCALES = (1e-300, 1e-200, 1e-100, 1e-20, 1e20, 1e45, 1e100, 1e200, 1e299)


def _laws() -> list[str]:
    return [s for s in contopt.available_solvers() if not s.startswith("wqp-")]


def _task_stack(c: float, J: np.ndarray, r: np.ndarray) -> list:
    return [Task(c * J, c * r), _POSTURE]


def _limit_stack(c: float) -> list:
    lo, hi = -1.1 * np.ones(7), 1.1 * np.ones(7)
    return [
        Inequality(c * np.eye(7), c * _Q, c * lo, c * hi, buffer=c * 0.3, gain=10.0),
        Task(c * _J, c * _R),
        Task(c * np.eye(7), c * 0.1 * _Q),
    ]


@pytest.mark.parametrize("name", _laws())
def test_a_scaled_level_leaves_the_answer_unchanged(name: str) -> None:
    solver = contopt.make_solver(name)
    # the QP backends' own declared accuracy (first-order ones: about 1e-6 here)
    tol = max(1e-12, 10.0 * getattr(solver, "tol", 0.0))
    for case, (J, r) in _CASES.items():
        ref = solver.solve_velocity(_task_stack(1.0, J, r)).dq
        for c in _SCALES:
            dq = solver.solve_velocity(_task_stack(c, J, r)).dq
            err = float(np.abs(dq - ref).max())
            assert err < tol * max(1.0, float(np.abs(ref).max())), f"{case}, c = {c:g}: {err:.3g}"


@pytest.mark.parametrize("name", ["continuous", "pinv"])
def test_fractional_activations_at_any_scale(name: str) -> None:
    solver = contopt.make_solver(name)
    ref = solver.solve_velocity(_limit_stack(1.0))
    assert any(0.0 < h < 1.0 for h in ref.activations[0]) or name == "pinv"
    for c in _SCALES:
        sol = solver.solve_velocity(_limit_stack(c))
        np.testing.assert_allclose(sol.activations[0], ref.activations[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(sol.dq, ref.dq, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", [s for s in contopt.available_solvers() if s.startswith("wqp-")])
def test_weighted_qp_of_large_numbers_is_solved(name: str) -> None:
    """The weighted QP's damping is absolute (its definition, as pink's), so it is not
    homogeneous towards small numbers; towards large ones the damping vanishes and the
    answer is the undamped one, which the backend must find (DAQP called rows of 1e20
    infeasible before the QP was brought into range)."""
    solver = contopt.make_solver(name)

    def stack(c: float) -> list:
        return [Task(c * _J, c * _R), Task(c * np.eye(7), c * 0.1 * _Q)]

    ref = solver.solve_velocity(stack(1.0)).dq  # damping 1e-12 of costs of order 1
    for c in (1e20, 1e45, 1e100, 1e200, 1e299):
        dq = solver.solve_velocity(stack(c)).dq
        err = float(np.abs(dq - ref).max())
        assert err < 1e-6 * max(1.0, float(np.abs(ref).max())), f"c = {c:g}: {err:.3g}"


@pytest.mark.parametrize(
    "name", ["continuous", "pinv"] + [s for s in _laws() if s.startswith("hqp-")]
)
@pytest.mark.parametrize("smin", [1e-4, 1e-6, 1e-7, 1e-8, 1e-9])
def test_near_singular_top_task(name: str, smin: float) -> None:
    """A consistent 4 x 7 top task of smallest singular value ``smin`` (above the rank
    tolerance) over a posture: the answer is the lexicographic optimum to about
    eps * cond. pinv's projector taken as M^+ M left a top residual of 3e9 at 1e-7; the
    hierarchical QPs, whose backends meet residuals to their tolerance, were 40-65 %
    off at 1e-7 and DAQP stopped at its iteration limit at 1e-6 (their task levels are
    now solved by least squares while no kept row is violated)."""
    rng = np.random.default_rng(1)
    U, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    S = np.diag([1.0, 0.5, 0.1, smin])
    J = U @ S @ V[:, :4].T
    r = J @ rng.normal(size=7)
    post = Task(np.eye(7), rng.normal(size=7))
    x1 = V[:, :4] @ np.linalg.solve(S, U.T @ r)  # the top task's least-norm solution
    N = V[:, 4:]
    ref = x1 + N @ (N.T @ (post.ref - x1))  # then the posture in its null space
    dq = contopt.make_solver(name).solve_velocity([Task(J, r), post]).dq
    bound = 1e3 * np.finfo(float).eps / smin
    assert np.linalg.norm(dq - ref) <= bound * np.linalg.norm(ref)
    assert np.linalg.norm(J @ dq - r) <= bound * np.linalg.norm(r)


_HQP = [s for s in _laws() if s.startswith("hqp-")]


@pytest.mark.parametrize("name", _HQP)
@pytest.mark.parametrize("variant", ["task", "posture"])
def test_near_singular_level_under_an_active_constraint(name: str, variant: str) -> None:
    """Smallest singular values 1e-4 to 1e-10 under an active constraint: every
    ``hqp-*`` answer is the lexicographic optimum to 1e3 eps / sigma (relative), or a
    named error, or lists the level in ``info["inaccurate_levels"]``. Before the
    refinement, DAQP, quadprog, PIQP and HiGHS were 16-58 % off at 1e-6 to 1e-8 with
    every check passed (DAQP's iteration limit at 1e-6 is its named error)."""
    solver = contopt.make_solver(name)
    for smin in (1e-4, 1e-6, 1e-8, 1e-9, 1e-10):
        stack, ref = constrained_near_singular(smin, variant)
        try:
            sol = solver.solve_velocity(stack)
        except contopt.SolverError:
            continue  # named
        err = float(np.linalg.norm(sol.dq - ref) / np.linalg.norm(ref))
        # the stated guarantee: each level to its info["accuracy"] (eps kappa where solved
        # exactly, the backend's tolerance times kappa where its answer stands)
        stated = max(a for a in sol.info["accuracy"] if a is not None)
        bound = 1e3 * np.finfo(float).eps / smin + 10.0 * stated
        assert err <= bound or sol.info["inaccurate_levels"], f"sigma {smin:g}: {err:.3g}"
        kappa = sol.info["conditioning"][1]  # 1 / smin, or 10 where smin is rank-decided
        assert kappa == pytest.approx(1.0 / smin if smin > 1e-10 else 10.0, rel=1e-6)


@pytest.mark.parametrize("name", _HQP)
def test_the_refinement_makes_the_near_singular_level_exact(name: str) -> None:
    """Where the near-singular level needs the backend (its least-norm solution violates
    the constraint above), the answer is refined, no level is listed as inaccurate, and
    it is the optimum to 1e3 eps / sigma (plus ten times the posture level's stated
    accuracy: that level is the backend's, well conditioned). Fails if the refinement
    does not take place or does not work."""
    solver = contopt.make_solver(name)
    for smin in (1e-4, 1e-6, 1e-8, 1e-9):
        stack, ref = constrained_near_singular(smin, "task")
        sol = solver.solve_velocity(stack)
        assert sol.info["status"][1] == "refined", (smin, sol.info["status"])
        assert sol.info["inaccurate_levels"] == []
        err = float(np.linalg.norm(sol.dq - ref) / np.linalg.norm(ref))
        bound = 1e3 * np.finfo(float).eps / smin + 10.0 * (sol.info["accuracy"][2] or 0.0)
        assert err <= bound, (smin, err, bound)


def test_the_unrefined_answers_are_wrong_and_the_refined_ones_right() -> None:
    """The negative control: without the refinement, some backends' answers are more
    than 1 % off the optimum (and then list the level in ``inaccurate_levels``); with it,
    every answer is within 1e-6 or lists the level."""
    stack, ref = constrained_near_singular(1e-8, "task")
    off = {}
    for name in _HQP:
        for refine in (False, "auto"):
            try:
                sol = contopt.make_solver(name, refine=refine).solve_velocity(stack)
            except contopt.SolverError:
                continue
            err = float(np.linalg.norm(sol.dq - ref) / np.linalg.norm(ref))
            off[name, refine] = (err, sol.info["inaccurate_levels"])
    bad = [k for k, (e, _) in off.items() if k[1] is False and e > 1e-2]
    assert bad, off  # the check can fail
    assert all(lv == [1] for k, (_, lv) in off.items() if k[1] is False and k in bad)
    for (name, refine), (err, lv) in off.items():
        if refine == "auto":
            assert err < 1e-6 or lv, (name, err)


@pytest.mark.parametrize("name", ["pinv", "continuous"])
def test_near_a_singularity_the_undamped_command_grows_as_one_over_sigma(name: str) -> None:
    """What ``pinv`` (and the undamped continuous law) means near a singularity, as
    ``Solution``'s docstring states it: the exact pseudo-inverse, whose command along the
    weak direction is error / sigma (kept: the baseline's own defect), dropped below the
    rank tolerance, and bounded by 1 / (2 damping) with ``damping``."""
    rng = np.random.default_rng(2)
    U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    for smin in (1e-4, 1e-6, 1e-8):
        J = U @ np.diag([1.0, 0.5, smin]) @ V[:, :3].T
        stack = [Task(J, U[:, 2])]  # an error along the weak direction only
        dq = contopt.make_solver(name).solve_velocity(stack).dq
        np.testing.assert_allclose(dq, V[:, 2] / smin, rtol=1e3 * np.finfo(float).eps / smin)
        damped = contopt.make_solver(name, options=contopt.InverseOptions(damping=1e-2))
        assert np.linalg.norm(damped.solve_velocity(stack).dq) <= 1.0 / (2 * 1e-2)
    J = U @ np.diag([1.0, 0.5, 1e-11]) @ V[:, :3].T  # below the rank tolerance: dropped
    assert np.abs(contopt.make_solver(name).solve_velocity([Task(J, U[:, 2])]).dq).max() < 1e-9


@pytest.mark.parametrize("name", ["continuous", "pinv"])
@pytest.mark.parametrize("damping", [1e-3, 0.1])
def test_a_damped_law_at_any_scale(name: str, damping: float) -> None:
    """The damped inverse is not homogeneous, but X_lam(cJ) = X_{lam/c}(J) / c: the stack
    scaled by c under the damping lam answers as the unit stack under lam / c, on the
    plain, prepared (compiled) and torque paths, from 1e-300 to 1e299. A damped prepared
    stack of rows of 1e200 was 0.9 off (the kernel took damped levels as they were) and
    the damped operators overflowed past about 1e150."""
    A = np.diag(np.linspace(0.5, 2.0, 7))
    solver = contopt.make_solver(name, options=contopt.InverseOptions(damping=damping))
    for c in (1e-300, 1e-100, 1e-20, 1e20, 1e100, 1e200, 1e299):
        unit = contopt.make_solver(name, options=contopt.InverseOptions(damping=damping / c))
        pairs = [
            (solver.solve_velocity(_limit_stack(c)).dq, unit.solve_velocity(_limit_stack(1.0)).dq),
            (
                solver.solve_velocity(contopt.PreparedStack(_limit_stack(c))).dq,
                unit.solve_velocity(_limit_stack(1.0)).dq,
            ),
            (
                solver.solve_torque(_limit_stack(c), A).qdd,
                unit.solve_torque(_limit_stack(1.0), A).qdd,
            ),
        ]
        for got, ref in pairs:
            err = float(np.abs(got - ref).max()) / max(1.0, float(np.abs(ref).max()))
            assert err < 1e-12, f"c = {c:g}: {err:.3g}"
