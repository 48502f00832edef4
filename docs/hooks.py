"""mkdocs hook: lay the packages out as installed, for mkdocstrings' static loader.

pyproject maps ``solvers/`` to ``contopt.solvers`` and ``verification/`` to
``contopt.verification``; griffe finds modules by their paths and cannot follow the
mapping. This builds ``build/docs-tree``, a tree of links laid out as installed (as
mypy needs it too: ``.ci/run`` builds its own with :func:`build_tree`), which
``mkdocs.yml`` gives griffe as its search path.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import tomllib

ROOT = Path(__file__).resolve().parent.parent
TREE = ROOT / "build" / "docs-tree"


def build_tree(tree: Path = TREE) -> Path:
    """Build the tree of links at ``tree`` and return it (``.ci/run`` builds mypy's)."""
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs: dict[str, str] = setup["package-dir"]
    shutil.rmtree(tree, ignore_errors=True)
    for package in sorted(dirs, key=len):
        dest = tree.joinpath(*package.split("."))
        if dest.parent != tree:  # a folder mapped into another package: one link
            dest.symlink_to(ROOT / dirs[package], target_is_directory=True)
        else:  # a top-level package: links to its entries, so mapped folders fit in
            dest.mkdir(parents=True)
            for entry in (ROOT / dirs[package]).iterdir():
                if entry.name != "__pycache__":
                    (dest / entry.name).symlink_to(entry)
    return tree


def on_startup(**kwargs: Any) -> None:
    build_tree()
