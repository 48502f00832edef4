"""The core install (numpy and scipy only), simulated in this environment.

``tests/core_smoke.py --block`` hides every optional package before importing contopt
and checks the operators, the continuous and pseudo-inverse solvers, the missing QP
backends, the modules imported and the command line's one-line errors; ``.ci/run``
runs the same script without ``--block`` in a real core install (``.venv-core``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import contopt.cli

SMOKE = Path(__file__).resolve().parent / "core_smoke.py"


def test_core_smoke_with_optional_packages_hidden():
    p = subprocess.run(
        [sys.executable, str(SMOKE), "--block"], capture_output=True, text=True, timeout=300
    )
    assert p.returncode == 0, f"core_smoke.py --block failed:\n{p.stdout}\n{p.stderr}"
    assert "all 5 checks passed" in p.stdout, p.stdout


def test_a_missing_optional_package_is_one_line(monkeypatch, capsys):
    """The error names the command's extra (not the package's) and the missing module."""
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco: ModuleNotFoundError
    monkeypatch.setitem(contopt.cli.NEEDS, "report", ("report", ("mujoco",)))
    assert contopt.cli.main(["report", "--quick"]) == 2
    err = capsys.readouterr().err
    assert err == "contopt report: error: this command needs mujoco: pip install contopt[report]\n"


def test_a_missing_contopt_module_is_not_hidden(monkeypatch):
    """Only optional packages become the one-line message: a broken import of contopt's
    own code stays a traceback."""
    monkeypatch.setitem(contopt.cli.NEEDS, "run", ("sim", ("contopt.no_such_module",)))
    with pytest.raises(ModuleNotFoundError, match="contopt.no_such_module"):
        contopt.cli.main(["run", "joint-limits"])
