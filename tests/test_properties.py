"""The property suite, run on every operator it lists.

Pairs expected to pass must pass; known-bad operators (the plain pseudo-inverse,
the printed equations) must be caught with a counterexample, which shows the
properties can fail.
"""

import pytest

from contopt.verification.suite import cases, run_case

CASES = cases()


@pytest.mark.parametrize("case", CASES, ids=[f"{c.prop}[{c.operator}]" for c in CASES])
def test_case(case):
    result = run_case(case)
    assert result.examples > 0
    if case.expect == "pass":
        assert result.held, (
            f"{case.prop} fails on {case.operator}: {result.message}\n{result.counterexample}"
        )
    else:
        assert not result.held, f"{case.prop} did not catch the known-bad {case.operator}"
        assert result.counterexample is not None


def test_right_form_compared_with_its_literal_form():
    # eq. (14) beyond projectors: the library's right form against the literal sum, and
    # the form built on the printed (13) caught by the same property
    right = {(c.operator, c.expect) for c in CASES if c.prop == "right_matches_literal"}
    assert ("continuous_inverse_right", "pass") in right
    assert any(op != "continuous_inverse_right" and exp == "fail" for op, exp in right)
