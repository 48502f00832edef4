"""mkdocs hook: lay the packages out as installed, for mkdocstrings' static loader.

pyproject maps ``solvers/`` to ``contopt.solvers`` and ``verification/`` to
``contopt.verification``; griffe finds modules by their paths and cannot follow the
mapping. This builds ``build/docs-tree``, a tree of links laid out as installed (as
``.ci/run`` does for mypy), which ``mkdocs.yml`` gives griffe as its search path.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import tomllib

ROOT = Path(__file__).resolve().parent.parent
TREE = ROOT / "build" / "docs-tree"


def build_tree() -> Path:
    """Build the tree of links and return it."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs: dict[str, str] = setup["package-dir"]
    shutil.rmtree(TREE, ignore_errors=True)
    for package in sorted(dirs, key=len):
        dest = TREE.joinpath(*package.split("."))
        if dest.parent != TREE:  # a folder mapped into another package: one link
            dest.symlink_to(ROOT / dirs[package], target_is_directory=True)
        else:  # a top-level package: links to its entries, so mapped folders fit in
            dest.mkdir(parents=True)
            for entry in (ROOT / dirs[package]).iterdir():
                if entry.name != "__pycache__":
                    (dest / entry.name).symlink_to(entry)
    return TREE


def on_startup(**kwargs: Any) -> None:
    build_tree()
