"""Where a sweep's rows come from, and when the rows of a folder may be added to.

Every row records the code that made it (:data:`COLUMNS`): ``code_revision`` (the git
revision of the worker's checkout, ``+dirty`` when tracked files outside the sweep's
folder are modified, ``unknown`` outside git), ``code_fingerprint`` (a digest of the
code a run depends on: :func:`contopt.report.runs.code_fingerprint` and the report's
claim modules, which decide the ``claim.*`` columns) and ``package_versions`` (JSON:
Python and the packages a run uses, the QP backends included). Each Parquet part holds
the same in its key-value metadata (:data:`METADATA_KEY`): the writing process's
provenance and that of the rows it holds.

**A resume across code is refused** (:func:`check_resume`): rows of the folder whose
fingerprint or package versions differ from this process's stop the sweep before its
cluster starts, with a :class:`~contopt.sweep.spec.FolderMismatch` naming both. Pooled
into one rate, rows of two codes are evidence about neither, and nothing on the page
could separate them afterwards. The git revision alone is not refused, **it is
marked**: a commit that changes no code a run depends on (documentation, the report's
page) makes the same rows, and the page lists every revision its rows come from. Rows
with no provenance (written before it was recorded) are refused too: nothing says
which code made them. The page of such a folder can still be written (``--report-only``).

A seed other than the folder's rows' is refused the same way (:func:`check_seed`): its
samples are other draws, and the rows of the two would be pooled on the same page.
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: The provenance columns of every row.
COLUMNS = ("code_revision", "code_fingerprint", "package_versions")
#: The key of each Parquet part's provenance (JSON) in its key-value metadata.
METADATA_KEY = b"contopt.provenance"
#: Modules outside the run fingerprint that decide a row's ``claim.*`` columns.
CLAIM_MODULES = ("report/claims.py", "report/push.py", "report/write.py")


@functools.cache
def fingerprint() -> str:
    """The run code's fingerprint extended with :data:`CLAIM_MODULES`."""
    import contopt
    from contopt.report.runs import code_fingerprint

    h = hashlib.sha256(code_fingerprint().encode())
    root = Path(contopt.__file__).parent
    for name in CLAIM_MODULES:
        h.update(name.encode())
        h.update((root / name).read_bytes())
    return f"{contopt.__version__}+{h.hexdigest()[:12]}"


@functools.cache
def package_versions() -> str:
    """JSON ``{package: version}`` of Python and the packages a run uses (sorted keys;
    a package not installed is left out)."""
    from contopt.runtime.provenance import BASE_PACKAGES, versions
    from contopt.solvers import backends

    packages = [*BASE_PACKAGES, *(d for s in backends.specs() for d in s.distributions)]
    found = {p: v for p, v in versions(list(dict.fromkeys(packages))).items() if v is not None}
    return json.dumps({"python": platform.python_version(), **found}, sort_keys=True)


@functools.cache
def revision(folder: str | None = None) -> str:
    """The git revision of this code's checkout (``+dirty``: tracked files modified,
    those under ``folder``, the sweep's output, left out), ``unknown`` outside git."""
    from contopt.runtime.provenance import git_state

    state = git_state(exclude=Path(folder) if folder else None)
    if state is None:
        return "unknown"
    return str(state["short"]) + ("+dirty" if state["modified_files"] else "")


def current(folder: str | Path | None = None) -> dict[str, str]:
    """This process's provenance columns (``folder``: the sweep's, see :func:`revision`)."""
    return {
        "code_revision": revision(str(folder) if folder is not None else None),
        "code_fingerprint": fingerprint(),
        "package_versions": package_versions(),
    }


def of_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, str | None]]:
    """The distinct provenances of ``rows`` (None where a row has no such column)."""
    seen: dict[tuple[Any, ...], dict[str, str | None]] = {}
    for r in rows:
        key = tuple(r.get(c) for c in COLUMNS)
        seen.setdefault(key, dict(zip(COLUMNS, key, strict=True)))
    return list(seen.values())


def metadata(rows: Sequence[dict[str, Any]], folder: Path | None) -> dict[bytes, bytes]:
    """A part's key-value metadata: the writer's provenance and its rows'."""
    doc = {"writer": current(folder), "rows": of_rows(rows), "python": sys.version.split()[0]}
    return {METADATA_KEY: json.dumps(doc, sort_keys=True).encode()}


def _differing_packages(a: str | None, b: str) -> str:
    try:
        old, new = json.loads(a or "{}"), json.loads(b)
    except ValueError:
        return "unreadable"
    keys = sorted(set(old) | set(new))
    return ", ".join(
        f"{k} {old.get(k, '-')} -> {new.get(k, '-')}" for k in keys if old.get(k) != new.get(k)
    )


def check_resume(rows: Sequence[dict[str, Any]], now: dict[str, str], folder: Path) -> None:
    """Refuse to add rows made by this code to ``rows`` made by another (see the module
    docstring): a :class:`~contopt.sweep.spec.FolderMismatch` naming both."""
    from contopt.sweep.spec import FolderMismatch

    other = [
        p
        for p in of_rows(rows)
        if p["code_fingerprint"] != now["code_fingerprint"]
        or p["package_versions"] != now["package_versions"]
    ]
    if not other:
        return
    n = sum(
        1
        for r in rows
        if (r.get("code_fingerprint"), r.get("package_versions"))
        in {(p["code_fingerprint"], p["package_versions"]) for p in other}
    )
    theirs = "; ".join(
        "no provenance recorded"
        if p["code_fingerprint"] is None
        else f"revision {p['code_revision']}, code {p['code_fingerprint']}"
        + (
            f", packages {d}"
            if (d := _differing_packages(p["package_versions"], now["package_versions"]))
            else ""
        )
        for p in other
    )
    raise FolderMismatch(
        "code revision",
        f"{folder}: resuming across code is refused: {n} rows in {folder / 'results'} were "
        f"made by other code ({theirs}); this is revision {now['code_revision']}, code "
        f"{now['code_fingerprint']}. Pooled, their rates would describe neither: sweep "
        "into a new --out, or write the page of the rows there with --report-only",
        sorted({str(p["code_fingerprint"]) for p in other}),
        now["code_fingerprint"],
    )


def folder_seeds(rows: Sequence[dict[str, Any]], folder: Path) -> list[int]:
    """The seeds the folder's rows were drawn with: their ``sweep_seed`` column, or,
    for rows written before it was recorded, the seed of the folder's ``sweep.toml``."""
    seeds = {int(r["sweep_seed"]) for r in rows if r.get("sweep_seed") is not None}
    if any(r.get("sweep_seed") is None for r in rows):
        from contopt.sweep.spec import tomllib

        try:
            data = tomllib.loads((folder / "sweep.toml").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            data = None
        if isinstance(data, dict) and isinstance(data.get("seed", 0), int):
            seeds.add(int(data.get("seed", 0)))
    return sorted(seeds)


def check_seed(rows: Sequence[dict[str, Any]], seed: int, folder: Path, source: str) -> None:
    """Refuse a sweep file whose ``seed`` is not that of the folder's rows."""
    from contopt.sweep.spec import FolderMismatch

    seeds = folder_seeds(rows, folder)
    if not rows or seeds == [seed] or not seeds:
        return
    theirs = ", ".join(str(s) for s in seeds)
    raise FolderMismatch(
        "seed",
        f"{source}: seed: expected {theirs}, the seed of the {len(rows)} rows in "
        f"{folder / 'results'}, got {seed}; other draws pooled with those would be on one "
        "page: sweep another seed into another --out",
        seeds,
        seed,
    )
