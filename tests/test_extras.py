"""pyproject.toml against the code: the core's dependencies, the extras the QP backends
name, the optional-package tables of the CLI and of the core smoke test, the packages.

A new backend module (``solvers/backends/<name>_.py``) whose ``BACKEND`` declaration
names an extra that does not install its packages fails here.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
from pathlib import Path

import pytest

import contopt.cli
from contopt.solvers import backends

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
EXTRAS: dict[str, list[str]] = PYPROJECT["project"]["optional-dependencies"]
SELF = "contopt"


def _requirement(req: str) -> tuple[str, list[str]]:
    """``(normalised distribution name, [extras])`` of a requirement string."""
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?", req)
    assert m, f"unreadable requirement {req!r}"
    extras = [e.strip() for e in (m.group(2) or "").split(",") if e.strip()]
    return _normalise(m.group(1)), extras


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def distributions(extra: str, seen: frozenset[str] = frozenset()) -> set[str]:
    """The distributions extra ``extra`` installs, its ``contopt[...]`` ones included."""
    assert extra in EXTRAS, f"extra {extra!r} is not in pyproject.toml"
    assert extra not in seen, f"extra {extra!r} includes itself"
    out: set[str] = set()
    for req in EXTRAS[extra]:
        name, sub = _requirement(req)
        if name == SELF:
            for s in sub:
                out |= distributions(s, seen | {extra})
        else:
            out.add(name)
    return out


def test_the_core_needs_numpy_and_scipy_only():
    names = sorted(_requirement(r)[0] for r in PYPROJECT["project"]["dependencies"])
    assert names == ["numpy", "scipy"]


SPECS = backends.specs()


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_every_backend_extra_installs_its_packages(spec):
    assert spec.extra in EXTRAS, (
        f"backend {spec.name!r} names extra {spec.extra!r}, which pyproject.toml lacks"
    )
    have = distributions(spec.extra)
    missing = [d for d in spec.distributions if _normalise(d) not in have]
    assert not missing, (
        f"backend {spec.name!r} needs {missing}, which extra {spec.extra!r} "
        f"({sorted(have)}) does not install: add them to pyproject.toml"
    )
    assert set(spec.distributions) <= distributions("all")


def _third_party_imports(path: Path) -> set[str]:
    top: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            top |= {a.name.partition(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top.add(node.module.partition(".")[0])
    return top - set(sys.stdlib_module_names) - {"numpy", "scipy", "contopt", "__future__"}


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_every_backend_declares_what_it_imports(spec):
    """The packages a backend's modules import (its own and the contopt modules of its
    adapter's classes) are among its ``requires``."""
    declared = {m.partition(".")[0] for m, _ in spec.requires}
    for cls in spec.factory.__mro__:
        mod = sys.modules[cls.__module__]
        if not cls.__module__.startswith("contopt.solvers.backends"):
            continue
        undeclared = _third_party_imports(Path(mod.__file__)) - declared
        assert not undeclared, f"{mod.__file__} imports {sorted(undeclared)}, not declared"


def test_extras_are_known_and_all_is_everything():
    for extra, reqs in EXTRAS.items():
        for req in reqs:
            name, sub = _requirement(req)
            if name == SELF:
                assert set(sub) <= set(EXTRAS), f"{extra}: {req} names an unknown extra"
    # dev and docs are the developers' tools (docs: the documentation site), not contopt's
    tools = ("all", "dev", "docs")
    every = set().union(*(distributions(e) for e in EXTRAS if e not in tools))
    assert distributions("all") == every
    assert not distributions("dev") & every


def _load_smoke():
    spec = importlib.util.spec_from_file_location("core_smoke", ROOT / "tests" / "core_smoke.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_optional_tables_cover_the_extras():
    """The core smoke test hides, and the CLI maps to an extra, every optional package."""
    smoke = _load_smoke()
    optional = {_normalise(d) for d in smoke.OPTIONAL}
    assert optional == distributions("all"), "update OPTIONAL in tests/core_smoke.py"
    assert set(smoke.OPTIONAL.values()) == contopt.cli.OPTIONAL, "update contopt.cli.OPTIONAL"
    for command, (extra, _) in contopt.cli.NEEDS.items():
        assert extra in EXTRAS, f"contopt {command} names extra {extra!r}"
        assert smoke.COMMANDS[command][1] == extra


def test_every_package_is_listed():
    """Every folder with an ``__init__.py`` under a package folder is a listed package
    (setuptools installs only those)."""
    setup = PYPROJECT["tool"]["setuptools"]
    listed = set(setup["packages"])
    dirs: dict[str, str] = setup["package-dir"]
    found = set()
    for package, folder in dirs.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([package, *rel.parts]))
    assert found == listed, (
        f"not listed: {sorted(found - listed)}; no folder: {sorted(listed - found)}"
    )
