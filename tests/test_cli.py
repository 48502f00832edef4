"""The command line's own contract (its parser and help); the subprocess campaign is in
``contopt verify --robustness`` (``tests/test_robustness.py`` runs a reduced one)."""

from __future__ import annotations

import pytest

from contopt.cli import build_parser
from contopt.verification.suite import PROFILES


def _help(*argv: str, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_verify_help_names_every_profile(capsys: pytest.CaptureFixture[str]) -> None:
    text = " ".join(_help("verify", capsys=capsys).split())
    for name in PROFILES:
        assert name in text, f"`contopt verify --help` does not mention the {name!r} profile"
