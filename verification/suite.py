"""The property suite: which property is run on which operator, and how.

:func:`cases` lists every (property, operator) pair with the strategy that draws its
instances and the expected outcome: ``pass`` for the library's forms, ``fail`` for
the known-bad operators (the plain pseudo-inverse, the printed equations) so that
the suite shows it can fail. :func:`run_case` runs one pair under hypothesis and
returns the examples tried and the shrunk counterexample, if any. The tests and
``contopt verify`` both go through these two functions.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st

import contopt
from contopt.inverse import (
    InverseOptions,
    continuous_inverse,
    continuous_inverse_left,
    continuous_inverse_right,
)
from contopt.verification import hierarchy as hy
from contopt.verification import properties as pr
from contopt.verification import reference as ref
from contopt.verification import strategies as sg

_CI: dict[str, Any] = dict(
    derandomize=True,
    deadline=None,
    database=None,
    max_examples=30,
    print_blob=False,
    report_multiple_bugs=False,
)
PROFILES: dict[str, dict[str, Any]] = {
    # the default (tests, reports): a negative control (a case expected to fail) reports
    # the first counterexample found, unshrunk (see SHRINK_CONTROLS)
    "ci": _CI,
    # a preview (``contopt report --quick``): few examples, no shrinking of the
    # counterexamples (shrinking is most of the time of the cases expected to fail)
    "quick": {**_CI, "max_examples": 10, "phases": [Phase.explicit, Phase.generate]},
    "thorough": dict(
        derandomize=False,
        deadline=None,
        max_examples=400,
        print_blob=True,
        report_multiple_bugs=False,
    ),
}


#: The profiles that shrink the counterexamples of the negative controls. Shrinking was
#: most of the suite's time (measured in the default report: 130 of its 178 s, 59 s for
#: the printed recursion's projectors alone) and a control's verdict is the same
#: without it; ``thorough`` shrinks them to a minimal counterexample.
SHRINK_CONTROLS = ("thorough",)

#: The environment variables that name the profile, the first one set wins.
PROFILE_ENV = ("CONTOPT_PROFILE", "HYPOTHESIS_PROFILE")


def active_profile(profile: str | None = None) -> str:
    """The profile to run: ``profile`` if given, else ``$CONTOPT_PROFILE``, else
    ``$HYPOTHESIS_PROFILE``, else ``ci`` (an empty variable counts as unset).

    The tests (``tests/conftest.py``), :func:`hypothesis_settings` and ``contopt verify``
    all decide it here. An unknown name raises :class:`contopt.InputError`.
    """
    name = profile or next((os.environ[v] for v in PROFILE_ENV if os.environ.get(v)), "ci")
    if name not in PROFILES:
        raise contopt.InputError("profile", f"one of {sorted(PROFILES)}", repr(name))
    return name


def hypothesis_settings(profile: str | None = None) -> settings:
    """Settings of a named profile, by default the :func:`active_profile`."""
    name = active_profile(profile)
    return settings(
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
        **PROFILES[name],
    )


@dataclass
class Case:
    prop: str
    operator: str
    expect: str  # "pass" or "fail"
    strategy: st.SearchStrategy
    body: Callable[[Any], dict]
    equation: str
    description: str
    max_examples: int | None = None
    examples: list = field(default_factory=list)  # explicit instances, always tried first
    shrink: bool = True  # False for costly bodies: the first counterexample is reported


@dataclass
class CaseResult:
    prop: str
    operator: str
    expect: str
    held: bool
    examples: int
    seconds: float
    counterexample: str | None = None
    message: str | None = None
    figures: dict = field(default_factory=dict)

    @property
    def as_expected(self) -> bool:
        return self.held == (self.expect == "pass")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["as_expected"] = self.as_expected
        return d


def run_case(case: Case, profile: str | None = None) -> CaseResult:
    """Run one case under hypothesis; a failure is shrunk and recorded, not raised."""
    holder: dict[str, Any] = {"n": 0, "last": None, "msg": None, "figures": {}}
    base = hypothesis_settings(profile)
    if case.max_examples is not None:
        base = settings(base, max_examples=min(base.max_examples, case.max_examples))
    control = case.expect == "fail" and active_profile(profile) not in SHRINK_CONTROLS
    if not case.shrink or control:
        base = settings(base, phases=[Phase.explicit, Phase.reuse, Phase.generate])

    def run(x: Any) -> None:
        holder["n"] += 1
        try:
            figs = case.body(x)
        except pr.PropertyFailure as exc:
            holder["last"] = repr(x)
            holder["msg"] = str(exc)
            raise
        except Exception as exc:  # an operator that crashes fails its property
            holder["last"] = repr(x)
            holder["msg"] = f"{type(exc).__name__}: {exc}"
            raise pr.PropertyFailure(holder["msg"]) from exc
        if figs:
            for k, v in figs.items():
                if isinstance(v, int | float):
                    holder["figures"][k] = max(float(v), holder["figures"].get(k, -np.inf))

    test = given(case.strategy)(run)
    for ex in case.examples:
        test = example(ex)(test)
    test = base(test)
    t0 = time.perf_counter()
    try:
        test()
        held = True
    except pr.PropertyFailure:
        held = False
    return CaseResult(
        prop=case.prop,
        operator=case.operator,
        expect=case.expect,
        held=held,
        examples=holder["n"],
        seconds=time.perf_counter() - t0,
        counterexample=None if held else holder["last"],
        message=None if held else holder["msg"],
        figures=holder["figures"],
    )


# ------------------------------------------------------------------ operators
def _lib(J: np.ndarray, h: np.ndarray) -> np.ndarray:
    return continuous_inverse(J, h)


def _lit(J: np.ndarray, h: np.ndarray) -> np.ndarray:
    return ref.literal_continuous_inverse(J, h)


def _bad(J: np.ndarray, h: np.ndarray) -> np.ndarray:
    return ref.pinv_activated(J, h)


OPERATORS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "continuous_inverse": _lib,
    "literal (7)-(8)": _lit,
    "pinv(HJ)H": _bad,
}


# ------------------------------------------------------------------ stack strategies
@st.composite
def stacks(
    draw: st.DrawFn,
    act_kind: str = "binary",
    lower_activations: bool = False,
    posture: bool | None = None,
    max_n: int = 5,
    lower_kinds: tuple[str, ...] = ("well", "rank_deficient"),
) -> hy.Stack:
    """A 3-4 level stack: an activated top level, two random levels (Jacobians of one of
    ``lower_kinds``), maybe a posture."""
    n = draw(st.integers(3, max_n))
    m1 = draw(st.integers(1, n))
    Js = [draw(sg.jacobians("well", rows=m1, cols=n))]
    hs = [draw(sg.activations(m1, act_kind))]
    for _ in range(2):
        m = draw(st.integers(1, 3))
        Js.append(draw(sg.jacobians(draw(st.sampled_from(list(lower_kinds))), rows=m, cols=n)))
        hs.append(draw(sg.activations(m, act_kind)) if lower_activations else np.ones(m))
    if posture if posture is not None else draw(st.booleans()):
        Js.append(np.eye(n))
        hs.append(np.ones(n))
    refs = [
        np.array(draw(st.lists(st.floats(-1, 1), min_size=J.shape[0], max_size=J.shape[0])))
        for J in Js
    ]
    V = draw(sg.orthogonal_matrices(n))
    lam = np.array(draw(st.lists(st.floats(0.5, 5.0), min_size=n, max_size=n)))
    A = (V * lam) @ V.T
    return hy.Stack(Js, refs, hs, 0.5 * (A + A.T))


@st.composite
def stack_paths(
    draw: st.DrawFn, lower_kinds: tuple[str, ...] = ("well", "rank_deficient")
) -> hy.Stack:
    """A stack whose top activation will move from ``hs[0]`` (a row at 0) to interior
    (``lower_kinds``: the Jacobians of the levels below, see :func:`stacks`)."""
    s = draw(stacks("mixed", posture=True, lower_kinds=lower_kinds))
    h0 = s.hs[0].copy()
    h0[draw(st.integers(0, h0.size - 1))] = 0.0
    s.hs[0] = h0
    s.hs.append(draw(sg.activations(h0.size, "interior")))  # path end, popped by the check
    return s


#: Paths over well-conditioned lower levels: every subset matrix keeps its rank along
#: them (generically), the paper's assumption of section III-A.
GENERIC = ("well",)


def _split_path(s: hy.Stack) -> tuple[hy.Stack, np.ndarray, np.ndarray]:
    end = s.hs[-1]
    base = hy.Stack(s.Js, s.refs, s.hs[:-1], s.A)
    return base, base.hs[0], end


#: The path of the continuous law the stack cases are built with (see :func:`cases`).
_PATH = "auto"


def _options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    return {"path": _PATH, **options} if name == "continuous" else options


def _velocity(name: str, **options: Any) -> hy.VelocitySolve:
    solver = contopt.make_solver(name, **_options(name, options))

    def solve(stack: hy.Stack) -> tuple[np.ndarray, list[np.ndarray]]:
        sol = solver.solve_velocity(stack.tasks())
        assert sol.dq is not None
        return sol.dq, sol.projectors

    return solve


def _torque(name: str, **options: Any) -> Callable[[hy.Stack, np.ndarray], np.ndarray]:
    solver = contopt.make_solver(name, **_options(name, options))

    def solve(stack: hy.Stack, A: np.ndarray) -> np.ndarray:
        sol = solver.solve_torque(stack.tasks(), A)
        assert sol.tau is not None
        return sol.tau

    return solve


#: A path found by the suite (ci profile) on which the damped law jumps: L2's two rows
#: are parallel to each other and nearly to L0's first row (rank 1), so along the path
#: J_2 u_b, for the eigen-direction u_b of P_1 of eigenvalue 1, crosses the rank
#: tolerance: that subset's exact projector drops its rank, P_2 jumps by 0.22 and dq by
#: 0.11 (1.8e8 undamped, the pole). Damping bounds the command, not the jump of the exact
#: projectors it keeps for strict priority (departure 8 of ``solvers/continuous.py``).
DAMPED_RANK_PATH = hy.Stack(
    Js=[
        np.array(
            [
                [1.0010010809292618, 0.9996660835796535, 0.9996660835796535, 0.9996660835796535],
                [0.1942947603542925, 0.19551368978894118, -0.5848420899182037, 0.19477417014368387],
            ]
        ),
        np.array(
            [
                [1.0174246807545564, -0.3651295865993766, 0.0, 0.0],
                [-0.7803829084227243, 0.7477241947362208, 0.0, 0.0],
                [1.162658735720726, 0.8213958279633997, 0.0, 0.0],
            ]
        ),
        np.array(
            [
                [
                    -0.4039292862144369,
                    -0.4027095611389369,
                    -0.4027095611389369,
                    -0.4027095611389369,
                ],
                [
                    -0.8581652213255248,
                    -0.8555738627013891,
                    -0.8555738627013891,
                    -0.8555738627013891,
                ],
            ]
        ),
        np.eye(4),
    ],
    refs=[
        np.array([-0.611819630614152, 0.0564460569289722]),
        np.array([0.5719258915439211, 0.7722453775068199, -0.40986935991183937]),
        np.zeros(2),
        np.array([0.641295773088236, 0.0, 0.5197687482894642, 0.0]),
    ],
    hs=[
        np.array([0.4344309781790229, 0.0]),
        np.ones(3),
        np.ones(2),
        np.ones(4),
        np.array([0.2495622297711158, 0.05]),
    ],
    A=np.array(
        [
            [2.605173420667314, 0.0, 0.0, 1.3595506964289918],
            [0.0, 2.4480994082983596, 0.0, 0.0],
            [0.0, 0.0, 2.667686269488884, 0.0],
            [1.3595506964289918, 0.0, 0.0, 1.378017021312498],
        ]
    ),
)


def _path_body(kind: str, solve: Callable) -> Callable[[hy.Stack], dict]:
    def body(s: hy.Stack) -> dict:
        base, h0, h1 = _split_path(s)
        if kind == "velocity":
            return pr.check_continuity_refinement(
                lambda t: solve(base.with_h(0, h0 + t * (h1 - h0)))[0]
            )
        return pr.check_continuity_refinement(
            lambda t: solve(base.with_h(0, h0 + t * (h1 - h0)), base.A)
        )

    return body


@st.composite
def _projector_pairs(draw: st.DrawFn, side: str) -> sg.Instance:
    J = draw(sg.jacobians(None, 5, 5))
    size = J.shape[0] if side == "left" else J.shape[1]
    W = draw(sg.symmetric_activations(size, "projector"))
    return sg.Instance(J=J, h=np.zeros(J.shape[0]), W=W)


@st.composite
def _interior_pairs(draw: st.DrawFn, side: str) -> sg.Instance:
    J = draw(sg.jacobians(None, 4, 4))
    size = J.shape[0] if side == "left" else J.shape[1]
    W = draw(
        sg.symmetric_activations(size, draw(st.sampled_from(["interior", "mixed"])), distinct=True)
    )
    return sg.Instance(J=J, h=np.zeros(J.shape[0]), W=W)


def _column_scale(J: np.ndarray, W: np.ndarray) -> float:
    """max over subsets S of eigen-directions of W of ||pinv(J U D_S)||_2 (at least 1):
    the size of the subset inverses that eq. (14) sums (W = U S U^T)."""
    _, U = np.linalg.eigh(W)
    return pr.inverse_scale((J @ U).T)


@st.composite
def _general_right_pairs(draw: st.DrawFn) -> sg.Instance:
    """A Jacobian and a symmetric W on its columns, spectrum in [0, 1]: 0 and 1 of any
    multiplicity, distinct fractional eigenvalues (where eq. (14) is basis-free)."""
    J = draw(sg.jacobians(None, 5, 5))
    W = draw(sg.symmetric_activations(J.shape[1], "general"))
    assume(_column_scale(J, W) <= pr.MAX_SCALE)
    return sg.Instance(J=J, h=np.zeros(J.shape[0]), W=W)


def _right_literal_body(op: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Callable:
    def body(x: sg.Instance) -> dict:
        assert x.W is not None
        err = float(np.abs(op(x.J, x.W) - ref.literal_right(x.J, x.W)).max(initial=0.0))
        # round-off eps * kappa * ||X||, kappa = s ||J||, with a margin of about 1e5
        s = _column_scale(x.J, x.W)
        tol = 1e-10 * s * s * max(1.0, float(np.linalg.norm(x.J, 2))) + 1e-12
        if err > tol:
            raise pr.PropertyFailure(
                f"right form differs from literal (14) (err={err:.3g}, tol={tol:.3g})"
            )
        return {"err": err}

    return body


def _gravity_case() -> st.SearchStrategy:
    @st.composite
    def draw_case(draw: st.DrawFn) -> tuple:
        s = draw(stacks("binary"))
        J = draw(sg.jacobians("well", rows=draw(st.integers(1, s.n)), cols=s.n))
        g = np.array(draw(st.lists(st.floats(1, 10), min_size=s.n, max_size=s.n)))
        edd = np.array(draw(st.lists(st.floats(-1, 1), min_size=J.shape[0], max_size=J.shape[0])))
        return (J, s.A, g, edd)

    return draw_case()


#: Damping of the continuous law in the continuity cases of whole stacks.
DAMPING = 0.05

#: A path found by the suite: along it an eigen-direction u_j of P_1 with a fractional
#: eigenvalue becomes orthogonal to J_2 (J_2 u_j crosses 0), so the subset matrix
#: J_2 U D_{j} loses its rank and its pseudo-inverse has a pole. The paper assumes every
#: subset matrix keeps a constant rank (section III-A); without damping the law is then
#: unbounded near such points, exactly as the plain pseudo-inverse at a singularity.
RANK_LOSS_PATH = hy.Stack(
    Js=[
        np.array(
            [
                [-0.74476543, 1.11534357, -1.01205604, 0.05204009],
                [-0.634442, -0.30736783, 0.81988339, -0.31267625],
                [-0.62776143, -0.68627032, 0.44089905, 0.44725707],
                [1.254473, 0.38082821, 0.25142945, 0.31515286],
            ]
        ),
        np.array([[0.00243437, 0.0, 0.0, -1.80556944]]),
        np.zeros((1, 4)),
        np.eye(4),
    ],
    refs=[np.zeros(4), np.array([-0.53222774]), np.zeros(1), np.zeros(4)],
    hs=[
        np.array([0.0, 0.0, 0.0, 1.0]),
        np.ones(1),
        np.ones(1),
        np.ones(4),
        np.array([0.001, 0.999, 0.37996597, 0.43842078]),
    ],
    A=np.eye(4),
)


def _is_continuous_law(operator: str) -> bool:
    return operator == "continuous" or operator.startswith("continuous(")


def cases() -> list[Case]:
    """Every (property, operator) pair of the suite.

    The stack cases of the continuous law run on its default path (compiled when Numba
    is installed) and again on the NumPy reference (operator ``continuous [numpy]``),
    beside the cases that the two agree (``compiled_agrees``) and that the fast path on a
    prepared stack agrees with the reference (``prepared_agrees``).
    """
    global _PATH
    out = _cases()
    from contopt.solvers import compiled

    if compiled.available():
        _PATH = "numpy"
        try:
            again = [c for c in _cases() if _is_continuous_law(c.operator)]
        finally:
            _PATH = "auto"
        out += [dataclasses.replace(c, operator=f"{c.operator} [numpy]") for c in again]
        out += _agreement_cases()
    return out


def _agreement_cases() -> list[Case]:
    """The compiled path equals the NumPy reference: dq, tau and every projector."""
    out = []
    for damping in (0.0, DAMPING):
        opts = {"options": InverseOptions(damping=damping)}
        fast = contopt.make_solver("continuous", path="compiled", **opts)
        ref = contopt.make_solver("continuous", path="numpy", **opts)
        on_prepared = _OnPrepared(fast)
        out.append(
            Case(
                "compiled_agrees",
                f"continuous(damping={damping:g})",
                "pass",
                stacks("mixed", lower_activations=True),
                lambda s, f=fast, r=ref: hy.check_paths_agree(f, r, s),
                "(16), (31)",
                "the compiled path equals the NumPy reference to 1e-12 relative: dq, tau "
                "and every projector",
                max_examples=40,
            )
        )
        out.append(
            Case(
                "prepared_agrees",
                f"continuous(damping={damping:g})",
                "pass",
                stacks("mixed", lower_activations=True),
                lambda s, f=on_prepared, r=ref: hy.check_paths_agree(f, r, s),
                "(16), (31)",
                "on a PreparedStack (the rows in one block, one kernel call: the fast path "
                "of a control loop) the law equals the NumPy reference to 1e-12 relative",
                max_examples=40,
            )
        )
    for damping in (0.0, DAMPING):
        opts = {"options": InverseOptions(damping=damping)}
        pinv_fast = _OnPrepared(contopt.make_solver("pinv", path="compiled", **opts))
        pinv_ref = contopt.make_solver("pinv", path="numpy", **opts)
        out.append(
            Case(
                "prepared_agrees",
                f"pinv(damping={damping:g})",
                "pass",
                stacks("binary", lower_activations=True),
                lambda s, f=pinv_fast, r=pinv_ref: hy.check_paths_agree(f, r, s),
                "(6), (21)-(22)",
                "on a PreparedStack pinv runs on the continuous law's kernel at its binary "
                "activations; it equals pinv's NumPy reference to 1e-12 relative",
                max_examples=40,
            )
        )
    return out


class _OnPrepared:
    """A solver called on a :class:`~contopt.PreparedStack` of each stack it is given."""

    def __init__(self, solver: Any) -> None:
        self.solver = solver

    def solve_velocity(self, tasks: Any) -> Any:
        return self.solver.solve_velocity(contopt.PreparedStack(tasks))

    def solve_torque(self, tasks: Any, A: Any) -> Any:
        return self.solver.solve_torque(contopt.PreparedStack(tasks), A)


def _cases() -> list[Case]:
    out: list[Case] = []
    binary = sg.instances(act_kind="binary")
    mixed = sg.instances()
    for name, op in OPERATORS.items():
        out.append(
            Case(
                "binary_equality",
                name,
                "pass",
                binary,
                lambda x, op=op: pr.check_binary_equality(op, x.J, x.h),
                "(3), (7)",
                "at binary h the inverse is (HJ)^+ H, and J^+ at H = I",
            )
        )
    for name, op, exp in [("continuous_inverse", _lib, "pass"), ("pinv(HJ)H", _bad, "fail")]:
        out.append(
            Case(
                "matches_literal",
                name,
                exp,
                mixed,
                lambda x, op=op: pr.check_matches_literal(op, x.J, x.h),
                "(7)-(8)",
                "equals the literal sum over all 2^m subsets of the coupling matrices",
            )
        )
    # the negative control: pinv(HJ)H with a tolerance on ||J||_F computed as is (its
    # square underflows below about 1e-154, so round-off singular values of a
    # rank-deficient J are kept and inverted), as a direct implementation would; drawn
    # where that happens, so that its failure does not depend on the search's luck
    deficient = st.tuples(sg.instances(jac_kind="rank_deficient"), st.integers(-300, -170))
    for name, op, exp, strategy in (
        ("continuous_inverse", _lib, "pass", st.tuples(mixed, st.integers(-300, 297))),
        ("continuous_inverse, rank-deficient J", _lib, "pass", deficient),
        ("pinv(HJ)H, rank-deficient J", _bad, "fail", deficient),
    ):
        out.append(
            Case(
                "homogeneous",
                name,
                exp,
                strategy,
                lambda x, op=op: pr.check_homogeneity(op, x[0].J, x[0].h, x[1]),
                "(7)",
                "c J^{H(+)}(cJ) = J^{H(+)}(J) for c = 10^k, k in [-300, 297] (entries are "
                "refused above 1e300)",
            )
        )
    for name, op in OPERATORS.items():
        out.append(
            Case(
                "continuity_in_h",
                name,
                "fail" if name == "pinv(HJ)H" else "pass",
                sg.path_instances(),
                lambda x, op=op: pr.check_continuity(op, x.J, x.h, x.h2),
                "(7)",
                "||X(h) - X(h')|| <= L ||h - h'||_1 along a path through a rank change, "
                "L = max_S,i ||J+_{S+i} - J+_S||",
            )
        )
    out.append(
        Case(
            "left_at_projector",
            "continuous_inverse_left",
            "pass",
            _projector_pairs("left"),
            lambda x: pr.check_left_projector(continuous_inverse_left, x.J, x.W),
            "(12)-(13)",
            "Q^{(+)W} = pinv(W Q) W at an orthogonal projector W",
        )
    )
    out.append(
        Case(
            "left_at_projector",
            "printed (12)-(13) (U for U^T)",
            "fail",
            _projector_pairs("left"),
            lambda x: pr.check_left_projector(ref.literal_left_as_printed, x.J, x.W),
            "(12)-(13)",
            "Q^{(+)W} = pinv(W Q) W at an orthogonal projector W",
        )
    )
    out.append(
        Case(
            "right_at_projector",
            "continuous_inverse_right",
            "pass",
            _projector_pairs("right"),
            lambda x: pr.check_right_projector(continuous_inverse_right, x.J, x.W),
            "(14)",
            "J^{W(+)} = W pinv(J W) at an orthogonal projector W",
        )
    )

    def left_lit(x: sg.Instance) -> dict:
        assert x.W is not None
        err = float(np.abs(continuous_inverse_left(x.J, x.W) - ref.literal_left(x.J, x.W)).max())
        tol = 1e-9 * pr.inverse_scale(x.J) ** 3 * 10
        if err > tol:
            raise pr.PropertyFailure(f"left form differs from literal (13) (err={err:.3g})")
        return {"err": err}

    out.append(
        Case(
            "left_matches_literal",
            "continuous_inverse_left",
            "pass",
            _interior_pairs("left"),
            left_lit,
            "(13)",
            "equals eq. (13) summed over all subsets (distinct eigenvalues)",
        )
    )
    right_ops: list[tuple[str, Callable[[np.ndarray, np.ndarray], np.ndarray], str]] = [
        ("continuous_inverse_right", continuous_inverse_right, "pass"),
        ("(14) on printed (13) (U for U^T)", ref.literal_right_as_printed, "fail"),
    ]
    for name, rop, exp in right_ops:
        out.append(
            Case(
                "right_matches_literal",
                name,
                exp,
                _general_right_pairs(),
                _right_literal_body(rop),
                "(14)",
                "equals eq. (14) summed over all subsets, at symmetric W with spectrum in "
                "[0, 1] (0 and 1 of any multiplicity, distinct fractional eigenvalues)",
            )
        )
    for name, op in [("continuous_inverse", _lib), ("literal (7)-(8)", _lit)]:
        out.append(
            Case(
                "projector_spectrum",
                name,
                "pass",
                mixed,
                lambda x, op=op: pr.check_projector(op, x.J, x.h),
                "(10)",
                "P = I - J^{H(+)} J is symmetric with eigenvalues in [0, 1]",
            )
        )
    out.append(
        Case(
            "realisation",
            "continuous_inverse",
            "pass",
            sg.instances(act_kind="near_ends"),
            lambda x: pr.check_realisation(_lib, x.J, x.h, x.v),
            "(9)",
            "rows at h = 1 realised exactly, rows at h = 0 ignored",
        )
    )

    def damped(x: sg.Instance) -> dict:
        lam = 0.1
        hb = (x.h > 0.5).astype(float)
        H = np.diag(hb)
        HJ = H @ x.J
        refd = HJ.T @ np.linalg.solve(HJ @ HJ.T + lam**2 * np.eye(x.J.shape[0]), H)
        err = float(np.abs(continuous_inverse(x.J, hb, damping=lam) - refd).max())
        if err > 1e-9 / lam**2:
            raise pr.PropertyFailure(
                f"damped inverse differs from (HJ)^T(HJJ^TH + l^2 I)^-1 H (err={err:.3g})"
            )
        return {"err": err}

    out.append(
        Case(
            "damped_binary",
            "continuous_inverse(damping=0.1)",
            "pass",
            binary,
            damped,
            "(7)",
            "the singularity-robust option equals damped least squares at binary h",
        )
    )
    out.append(
        Case(
            "transition",
            "transition",
            "pass",
            st.tuples(st.floats(0.01, 10.0), st.lists(st.floats(-20, 20), min_size=1, max_size=30)),
            lambda x: pr.check_transition(x[0], np.array(x[1]) * x[0] / 10),
            "(34)",
            "bounds, exact ends, monotone, f(b/2) = 1/2, symmetric, flat at both ends",
        )
    )

    # ---------------------------------------------------------------- hierarchies
    printed = hy.printed_recursion_velocity
    for name, solve, exp in [
        ("continuous", _velocity("continuous"), "pass"),
        ("pinv", _velocity("pinv"), "pass"),
        ("printed (16) recursion", printed, "fail"),
    ]:
        out.append(
            Case(
                "hierarchy_binary",
                name,
                exp,
                stacks("binary"),
                lambda s, f=solve: hy.check_binary_agreement(f, s),
                "(6), (16)",
                "at binary activations: equals the stacked-Jacobian reference, dq and projectors",
                max_examples=20,
            )
        )
    for name, solve, exp in [
        ("continuous", _velocity("continuous"), "pass"),
        ("printed (16) recursion", printed, "fail"),
    ]:
        out.append(
            Case(
                "hierarchy_projectors",
                name,
                exp,
                stacks("mixed", lower_activations=True),
                lambda s, f=solve: hy.check_projectors(f, s),
                "(16)",
                "every level's projector symmetric, eigenvalues in [0, 1], 0 <= P_i <= P_i-1",
                max_examples=20,
            )
        )
    for name in ("continuous", "pinv"):
        out.append(
            Case(
                "strict_priority",
                name,
                "pass",
                stacks("binary"),
                lambda s, f=_velocity(name): hy.check_strict_priority(f, s),  # noqa: B008
                "(6), (16)",
                "a level's result does not depend on the levels below; feasible levels met",
                max_examples=15,
            )
        )
    damped_opts: dict[str, Any] = {"options": InverseOptions(damping=DAMPING)}
    leaky: hy.VelocitySolve = functools.partial(hy.damped_projector_velocity, damping=DAMPING)
    damped_cases: list[tuple[str, hy.VelocitySolve, str]] = [
        (f"continuous(damping={DAMPING})", _velocity("continuous", **damped_opts), "pass"),
        (f"pinv(damping={DAMPING})", _velocity("pinv", **damped_opts), "pass"),
        ("projectors from the damped inverse", leaky, "fail"),
    ]
    for name, solve, exp in damped_cases:
        out.append(
            Case(
                "hierarchy_binary_damped",
                name,
                exp,
                stacks("binary"),
                lambda s, f=solve: hy.check_binary_agreement(f, s, damping=DAMPING),
                "(6), (16)",
                "damped, at binary activations: the damped increment in the exact null "
                "space of the levels above (the HQP's damped cascade), dq and projectors",
                max_examples=20,
            )
        )
        out.append(
            Case(
                "strict_priority_damped",
                name,
                exp,
                stacks("binary"),
                lambda s, f=solve: hy.check_strict_priority(f, s, check_met=False),
                "(6), (16)",
                "damped, at binary activations: a level's result does not depend on the "
                "levels below (no leak through a damped projector)",
                max_examples=15,
            )
        )
    # (operator, options, expected, explicit examples, lower levels' Jacobians, what)
    path_cases: list[tuple[str, dict[str, Any], str, list, tuple[str, ...], str]] = [
        (
            f"continuous(damping={DAMPING})",
            damped_opts,
            "pass",
            [],
            GENERIC,
            "well-conditioned lower levels (every subset keeps its rank, section III-A)",
        ),
        (
            f"continuous(damping={DAMPING}), rank change",
            damped_opts,
            "fail",
            [DAMPED_RANK_PATH],
            ("well", "rank_deficient"),
            "rank-deficient lower levels: a subset's exact projector changes rank",
        ),
        ("continuous", {}, "fail", [RANK_LOSS_PATH], ("well", "rank_deficient"), "any path"),
        ("pinv", {}, "fail", [], ("well", "rank_deficient"), "any path"),
    ]
    for name, opts, exp, exs, kinds, what in path_cases:
        solver = name.split("(")[0]
        out.append(
            Case(
                "stack_continuity",
                name,
                exp,
                stack_paths(kinds),
                _path_body("velocity", _velocity(solver, **opts)),
                "(16)",
                "dq continuous along a path of activations of the top level "
                f"(undamped: only while every subset matrix keeps its rank); {what}",
                max_examples=8,
                examples=exs,
                shrink=False,
            )
        )
        if exs:
            continue
        out.append(
            Case(
                "torque_continuity",
                name,
                exp,
                stack_paths(kinds),
                _path_body("torque", _torque(solver, **opts)),
                "(31)",
                f"tau continuous along a path of activations of the top level; {what}",
                max_examples=8,
                shrink=False,
            )
        )
    for name, tsolve, exp in [
        ("continuous", _torque("continuous"), "pass"),
        ("pinv", _torque("pinv"), "pass"),
        ("printed (21)", hy.printed_osc, "fail"),
    ]:
        out.append(
            Case(
                "osc_agreement",
                name,
                exp,
                stacks("binary"),
                lambda s, f=tsolve: hy.check_osc_agreement(f, s, s.A),
                "(21), (31)",
                "at binary activations: equals the classical operational-space hierarchy",
                max_examples=15,
            )
        )
        out.append(
            Case(
                "dynamic_consistency",
                name,
                exp,
                stacks("binary"),
                lambda s, f=tsolve: hy.check_dynamic_consistency(f, s, s.A),
                "(21), (31)",
                "a lower level's torque does not change a higher level's task acceleration",
                max_examples=15,
            )
        )
    for name, law, exp in [
        ("corrected (24): +b", hy.corrected_osc_sign, "pass"),
        ("printed (22)-(24): -b", hy.printed_osc_sign, "fail"),
    ]:
        out.append(
            Case(
                "task_acceleration",
                name,
                exp,
                _gravity_case(),
                lambda x, law=law: hy.check_task_acceleration(law, *x),
                "(17), (22)-(24)",
                "with b = J A^-1 g folded in, the law realises the desired task acceleration",
                max_examples=15,
            )
        )
    # every installed hierarchical QP, on equality-only stacks
    for name in contopt.available_solvers():
        if name.startswith("hqp-"):
            out.append(
                Case(
                    "hqp_equality_agreement",
                    name,
                    "pass",
                    stacks("binary", posture=True),
                    lambda s, f=_velocity(name): hy.check_binary_agreement(  # noqa: B008
                        f, hy.Stack(s.Js, s.refs, [np.ones_like(h) for h in s.hs], s.A), tol=1e-4
                    ),
                    "(6)",
                    "on equality-only stacks the HQP equals the pseudo-inverse hierarchy",
                    max_examples=8,
                )
            )
    return out
