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


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["run", "{dir}/bad.toml", "--duration", "0.01"], "UTF-8"),
        (["run", "exp1", "--duration", "0.01", "--out", "{dir}/afile"], "Not a directory"),
        (["run", "exp1", "--duration", "0.01", "--out", "{dir}/afile/sub"], "Not a directory"),
        (["run", "x" * 10_000, "--duration", "0.01"], "at most 4096"),
        (["run", "exp\x001", "--duration", "0.01"], "NUL"),
        (
            ["report", "--quick", "--duration-scale", "0", "--no-verify", "--out", "{dir}/r"],
            "duration_scale",
        ),
        (
            ["report", "--quick", "--duration-scale", "nan", "--no-verify", "--out", "{dir}/r"],
            "duration_scale",
        ),
        (["figure", "list", "--from", "{dir}/afile"], "report folder"),
    ],
)
def test_bad_paths_and_values_end_in_one_line(
    argv: list[str], expect: str, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    # no traceback at the command line: one line on stderr naming the cause, status 2
    from contopt.cli import main

    (tmp_path / "bad.toml").write_bytes(b'description = "\xff\xfe"\n')
    (tmp_path / "afile").write_text("")
    status = main([a.replace("{dir}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and expect in err[0], err
