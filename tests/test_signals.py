"""Signals at every phase of a ``contopt`` command end with one line and 130 / 143.

While the command runs, :func:`contopt.cli.main` turns them into that line; before it
(``import contopt`` and the command's imports) the launcher :mod:`contopt_launch` does.
The start-up phase is hit deterministically: an import hook sends the signal to the
process itself when ``contopt.cli`` is imported.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

_AT_IMPORT = r"""
import importlib.abc, os, signal, sys

class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "contopt.cli":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.{sig})
        return None

sys.meta_path.insert(0, Hook())
sys.argv = ["contopt", "run", "exp1"]
import contopt_launch
contopt_launch.main()
"""


@pytest.mark.parametrize(
    ("sig", "status", "word"), [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")]
)
def test_a_signal_while_starting(sig: str, status: int, word: str) -> None:
    p = subprocess.run(
        [sys.executable, "-c", _AT_IMPORT.format(sig=sig)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == status, p.stderr
    lines = p.stderr.strip().splitlines()
    assert lines == [
        f"contopt run: {word}"
        + (" (SIGTERM)" if sig == "SIGTERM" else "")
        + " while starting; nothing was written"
    ], p.stderr
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize(("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_run(sig: int, status: int, tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "contopt"
    out = tmp_path / "run"
    p = subprocess.Popen(
        [str(exe), "run", "exp1", "--duration", "5", "--out", str(out)],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stderr is not None
    seen = []
    for line in p.stderr:  # the loop is running once it reports progress
        seen.append(line)
        if " t = " in line:
            break
    p.send_signal(sig)
    rest = p.stderr.read()
    p.wait(timeout=120)
    assert p.returncode == status, "".join(seen) + rest
    last = [ln for ln in rest.strip().splitlines() if " t = " not in ln]
    assert len(last) == 1 and "outputs left incomplete" in last[0], rest
    assert "Traceback" not in rest
    assert not (out / "metrics.json").exists()
