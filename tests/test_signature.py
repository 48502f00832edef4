"""A call that does not match a public signature raises contopt's ArgumentError (an
InputError and a TypeError) naming the entry point and its signature, not Python's
bare TypeError (issue: no silent wrong answer, item 6)."""

from __future__ import annotations

import numpy as np
import pytest

import contopt
from contopt import ArgumentError, InputError, Task
from contopt._signature import checked
from contopt.verification.robustness import inputs as ri

J = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3]])


@pytest.mark.parametrize(
    ("call", "entry", "why"),
    [
        (
            lambda: contopt.continuous_inverse(J, [0.5, 0.3], tol=1e-3),
            "continuous_inverse",
            "'tol'",
        ),
        (lambda: contopt.InverseOptions(tol=1), "InverseOptions", "'tol'"),
        (lambda: Task(J), "Task", "'ref'"),
        (lambda: Task(J, [1.0, 1.0], None, 2.0), "Task", "too many positional"),
        (
            lambda: contopt.make_solver("pinv").solve_velocity([Task(J, [1.0, 1.0])], 3),
            "solve_velocity",
            "too many positional",
        ),
    ],
)
def test_the_issue_calls(call, entry: str, why: str) -> None:
    with pytest.raises(ArgumentError) as info:
        call()
    err = info.value
    assert isinstance(err, InputError) and isinstance(err, TypeError)
    msg = str(err)
    assert entry in msg and why in msg and "signature" in msg
    assert "self" not in msg


def test_the_signature_is_shown_with_its_keyword_only_marker() -> None:
    with pytest.raises(ArgumentError, match=r"Task\(J, ref, activation=None, \*, weight=1.0"):
        Task(J)


def test_a_type_error_from_inside_goes_on_unchanged() -> None:
    @checked
    def f(x: int) -> int:
        return x + "a"  # type: ignore[operator]

    with pytest.raises(TypeError) as info:
        f(1)
    assert not isinstance(info.value, ArgumentError)


def test_a_matching_call_is_unchanged() -> None:
    np.testing.assert_allclose(
        contopt.continuous_inverse(J, [1.0, 1.0]), np.linalg.pinv(J), atol=1e-12
    )


def test_every_signature_probe_of_the_campaign_is_a_contopt_error() -> None:
    probes = [p for p in ri.catalogue(("continuous",)) if p.argument == "(signature)"]
    assert len(probes) >= 40
    for i, p in enumerate(probes):
        out = ri.classify(p.build(np.random.default_rng(i)))
        assert out["outcome"] == "contopt", (p.entry, p.defect, out)


def test_every_error_crosses_a_process_pipe() -> None:
    """contopt's errors pickle and unpickle (a process pool sends them back to its
    parent); those with constructor arguments of their own rebuild from them."""
    import pickle

    from contopt.exceptions import InfeasibleProblem, MissingDependency, SolverError

    with pytest.raises(ArgumentError) as info:
        Task(J)
    errors = [
        info.value,
        InputError("J", "a matrix", "3"),
        SolverError("failed", problem={"a": 1}),
        InfeasibleProblem("no point", level=2),
        MissingDependency("the report", "matplotlib", "report"),
    ]
    for err in errors:
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
