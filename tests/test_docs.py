"""The documentation: its tutorials run, it builds strictly, it lists every departure."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = ["index.md", *sorted(p.relative_to(DOCS).as_posix() for p in DOCS.glob("tutorials/*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(page: str) -> list[str]:
    return BLOCK.findall((DOCS / page).read_text())


def test_every_page_has_code_to_run():
    assert len(PAGES) >= 5
    for page in PAGES:
        assert _blocks(page), page


@pytest.mark.parametrize("page", PAGES)
def test_tutorial_runs(page, tmp_path, monkeypatch):
    """The page's Python blocks, in order, in one namespace (as a reader would paste
    them), in a scratch folder."""
    pytest.importorskip("mujoco")
    if page.endswith("port-pink.md"):
        pytest.importorskip("pink")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": f"docs:{page}"}
    for i, code in enumerate(_blocks(page)):
        try:
            exec(compile(code, f"{page} block {i + 1}", "exec"), namespace)
        except BaseException as exc:  # SystemExit from a tutorial's own check too
            raise AssertionError(f"{page}, block {i + 1} failed: {exc!r}") from exc


def test_every_departure_of_the_suite_is_in_the_derivations_page():
    from contopt.verification.runner import DEPARTURES

    text = (DOCS / "derivations.md").read_text()
    for eq, _, pair in DEPARTURES:
        check = pair[0] if isinstance(pair, tuple) else pair
        rows = [line for line in text.splitlines() if line.startswith(f"| {eq} |")]
        assert rows, f"departure {eq} is not in docs/derivations.md"
        if check != "typesetting":
            assert any(f"`{check}`" in r for r in rows), f"{eq}: its check {check} is not named"


@pytest.mark.skipif(
    shutil.which("mkdocs") is None and not (Path(sys.prefix) / "bin" / "mkdocs").exists(),
    reason="mkdocs is not installed (the dev extra)",
)
def test_the_documentation_builds_strictly(tmp_path):
    """``mkdocs build --strict``: a warning (a broken link, a docstring griffe cannot
    parse, a missing page) fails the build."""
    exe = Path(sys.prefix) / "bin" / "mkdocs"
    cmd = [
        str(exe) if exe.exists() else "mkdocs",
        "build",
        "--strict",
        "-d",
        str(tmp_path / "site"),
    ]
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert (tmp_path / "site" / "api" / "contopt" / "index.html").exists()
