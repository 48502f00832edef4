"""Which hypothesis profile the property suite runs: ``CONTOPT_PROFILE``, else
``HYPOTHESIS_PROFILE``, else ``ci``; the same for the tests and ``contopt verify``."""

import json

import pytest
from hypothesis import strategies as st

from contopt.verification import runner
from contopt.verification.suite import Case, hypothesis_settings, run_case


def _trivial_case() -> Case:
    return Case("trivial", "none", "pass", st.integers(), lambda x: {}, "-", "always holds")


@pytest.fixture
def no_profile_env(monkeypatch):
    monkeypatch.delenv("CONTOPT_PROFILE", raising=False)
    monkeypatch.delenv("HYPOTHESIS_PROFILE", raising=False)
    return monkeypatch


def test_hypothesis_profile_selects_the_suite_profile(no_profile_env):
    no_profile_env.setenv("HYPOTHESIS_PROFILE", "thorough")
    assert hypothesis_settings().max_examples == 400
    assert run_case(_trivial_case()).examples == 400


def test_contopt_profile_wins_over_hypothesis_profile(no_profile_env):
    no_profile_env.setenv("HYPOTHESIS_PROFILE", "thorough")
    no_profile_env.setenv("CONTOPT_PROFILE", "quick")
    assert hypothesis_settings().max_examples == 10


def test_default_profile_is_ci(no_profile_env):
    assert hypothesis_settings().max_examples == 30
    assert hypothesis_settings("thorough").max_examples == 400  # an explicit name wins


def test_verify_reads_the_same_profile(no_profile_env, tmp_path, capsys):
    no_profile_env.setenv("HYPOTHESIS_PROFILE", "thorough")
    no_profile_env.setattr(runner, "cases", lambda: [_trivial_case()])
    assert runner.run_verify(tmp_path) == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["meta"]["profile"] == "thorough"
    assert report["results"][0]["examples"] == 400
