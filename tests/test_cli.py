"""The command line's own contract (its parser and help); the subprocess campaign is in
``contopt verify --robustness`` (``tests/test_robustness.py`` runs a reduced one)."""

from __future__ import annotations

from pathlib import Path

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
        (["sweep", "{dir}/ti\x00ny.toml", "--plan"], "spec: expected no NUL"),
        (["sweep", "{dir}/bad.toml", "--plan", "--out", "{dir}/o\x00"], "--out: expected no NUL"),
        (["figure", "list", "--from", "{dir}/r\x00"], "--from: expected no NUL"),
        (["report", "--quick", "--no-verify", "--robot", "{dir}/bad.xml"], "--robot: model file"),
        (["report", "--quick", "--no-verify", "--robot", "{dir}/none.urdf"], "--robot: path"),
    ],
)
def test_bad_paths_and_values_end_in_one_line(
    argv: list[str], expect: str, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    # no traceback at the command line: one line on stderr naming the cause, status 2
    from contopt.cli import main

    (tmp_path / "bad.toml").write_bytes(b'description = "\xff\xfe"\n')
    (tmp_path / "bad.xml").write_text("<mujoco><bad\n")
    (tmp_path / "afile").write_text("")
    status = main([a.replace("{dir}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and expect in err[0], err


def _figure_report(tmp_path: Path, file: str | None = None, data: str | bytes = b"") -> Path:
    from contopt.verification.robustness.cli import _write, figure_report

    files = figure_report()
    if file is not None:
        files[file] = data
    _write(tmp_path, files)
    return tmp_path / "rep"


def _figure_corruptions() -> dict[str, tuple[str, str | bytes]]:
    from contopt.verification.robustness.cli import figure_corruptions

    return figure_corruptions()


def test_figure_from_the_intact_report(tmp_path: Path) -> None:
    from contopt.cli import main

    rep = _figure_report(tmp_path)
    own = rep / "figures" / "exp1-velocity-joints.png"
    own.parent.mkdir(exist_ok=True)
    own.write_bytes(b"the report's own figure")
    assert main(["figure", "exp1-velocity-joints", "--from", str(rep)]) == 0
    assert (rep / "redrawn" / "exp1-velocity-joints.png").stat().st_size > 0
    # the report's own figure is never overwritten without --out
    assert own.read_bytes() == b"the report's own figure"


@pytest.mark.parametrize("corruption", sorted(_figure_corruptions()))
def test_figure_from_a_corrupt_report_names_the_file(
    corruption: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Truncated, empty, garbage, wrong JSON, missing keys, wrong dtypes and shapes:
    each was a traceback of numpy, json, csv or matplotlib."""
    from contopt.cli import main

    file, data = _figure_corruptions()[corruption]
    rep = _figure_report(tmp_path, file, data)
    for name in ("exp1-velocity-joints", "exp1-velocity-activations"):
        status = main(["figure", name, "--from", str(rep), "--out", str(tmp_path / "fig")])
        err = capsys.readouterr().err.strip().splitlines()
        assert status == 2, err
        assert len(err) == 1 and str(tmp_path / file) in err[0], err
    assert not list((tmp_path / "fig").glob("*.png"))


@pytest.mark.parametrize(
    ("signal_exc", "status"), [("Terminated", 143), ("KeyboardInterrupt", 130)]
)
def test_a_signal_inside_a_compiled_kernel_ends_as_the_signal(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    signal_exc: str,
    status: int,
) -> None:
    """A signal handler's exception raised while a Numba kernel runs reaches Python as a
    SystemError caused by it (possibly through another one): the command still ends as
    that signal, with its status and one line, whichever kernel it landed in."""
    import contopt.cli as cli

    def interrupted(args: object) -> int:
        exc = cli.Terminated() if signal_exc == "Terminated" else KeyboardInterrupt()
        try:
            try:
                raise exc
            except BaseException as e:
                raise SystemError("<function _numba_unpickle> returned a result") from e
        except SystemError as e:
            raise SystemError("CPUDispatcher(features_jacobian) returned a result") from e

    monkeypatch.setattr(cli, "_verify", interrupted)  # bound when the parser is built
    assert cli.main(["verify"]) == status
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("contopt verify: "), err


def test_a_genuine_system_error_is_not_taken_for_a_signal(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import contopt.cli as cli

    def broken(args: object) -> int:
        raise SystemError("a defect")

    monkeypatch.setattr(cli, "_verify", broken)
    with pytest.raises(SystemError, match="a defect"):
        cli.main(["verify"])
