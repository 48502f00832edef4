"""The verification summary of a report: run the property suite or reuse a fresh one.

:func:`run_verification` runs ``contopt.verification.runner.run_verify`` with the
``ci`` profile (``quick`` for ``contopt report --quick``: 10 examples per case and no
shrinking, which the section says) in a worker process of the report, and stamps the
folder with :func:`verification_fingerprint`, a digest of the code it imported; a later
report reuses a folder with the current fingerprint and a profile at least as strong as
the one it asks for (:func:`fresh_verification`).
:func:`verification_blocks` writes the section: the properties, which operators pass,
the counterexamples of those that fail.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import contopt
from contopt.report.write import Block, Cell, Heading, Para, Pre, Table


def _source_files(include_verification: bool = True) -> list[Path]:
    import contopt.solvers as solvers

    roots = [Path(contopt.__file__).parent, Path(solvers.__file__).parent]
    if include_verification:
        import contopt.verification as verification

        roots.append(Path(verification.__file__).parent)
    files = []
    for root in roots:
        files += [p for p in root.rglob("*.py") if not p.name.startswith(("report", "bench"))]
    return files


def verification_fingerprint() -> str:
    """Digest of the sources the verification suite depends on."""
    h = hashlib.sha256(contopt.__version__.encode())
    for p in sorted(_source_files()):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


#: The profiles a report asking for a profile accepts (a stronger one will do).
ACCEPTS = {"quick": ("quick", "ci", "thorough"), "ci": ("ci", "thorough")}


def _profile(folder: Path) -> str | None:
    try:
        return str(json.loads((folder / "report.json").read_text())["meta"]["profile"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def fresh_verification(dest: Path, profile: str = "ci") -> str | None:
    """Where a verification report made by the current code was found, or None.

    In order: ``dest`` itself, the ``verify/`` folder of another report beside ``dest``'s
    report (``reports/*/verify``), both recognised by their ``fingerprint.txt`` (the
    :func:`verification_fingerprint` of the code they ran), then ``reports/verify``
    (``contopt verify``'s default folder, under the working directory) when newer than
    every source file. A report found elsewhere is copied into ``dest``.
    """
    fp = verification_fingerprint()
    cands = [dest] + sorted(p for p in dest.parent.parent.glob("*/verify") if p != dest)
    for cand in cands:
        stamp = cand / "fingerprint.txt"
        if not ((cand / "report.json").is_file() and stamp.is_file()):
            continue
        if stamp.read_text().strip() == fp and _profile(cand) in ACCEPTS[profile]:
            if cand != dest:
                _copy_verification(cand, dest, fp)
            return str(cand)
    other = Path("reports/verify")
    rj = other / "report.json"
    if other.resolve() != dest.resolve() and rj.is_file():
        newest = max(p.stat().st_mtime for p in _source_files())
        if rj.stat().st_mtime > newest and _profile(other) in ACCEPTS[profile]:
            _copy_verification(other, dest, fp)
            return str(other)
    return None


def _copy_verification(src: Path, dest: Path, fp: str) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("report.json", "report.md"):
        if (src / name).is_file():
            shutil.copy2(src / name, dest / name)
    (dest / "fingerprint.txt").write_text(fp + "\n")


def run_verification(dest: str, profile: str = "ci") -> dict[str, Any]:
    """Run the suite with ``profile`` into ``dest`` (in a worker process).

    Its own progress output goes to ``dest/verify.log``.
    """
    from contopt.verification.runner import run_verify

    d = Path(dest)
    d.mkdir(parents=True, exist_ok=True)
    (d / "fingerprint.txt").unlink(missing_ok=True)
    fp = verification_fingerprint()  # of the code imported now, the code that is tested
    t0 = time.perf_counter()
    with (
        (d / "verify.log").open("w") as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        rc = run_verify(d, profile=profile)
    (d / "fingerprint.txt").write_text(fp + "\n")
    return {"status": f"ran (exit status {rc}, {time.perf_counter() - t0:.0f} s)"}


def verification_blocks(dest: Path, outdir: Path, info: dict[str, Any]) -> list[Block]:
    """The verification section: properties, operators that pass, counterexamples."""
    blocks: list[Block] = [Heading(2, "Verification", "verification")]
    status = info.get("status") or info.get("error") or ""
    rj = dest / "report.json"
    if not rj.is_file():
        blocks.append(Para(f"No verification report ({status or 'not run'})."))
        return blocks
    data = json.loads(rj.read_text())
    res = data.get("results", [])
    meta = data.get("meta", {})
    rel = os.path.relpath(dest, outdir)
    n_ok = sum(bool(r.get("as_expected")) for r in res)
    blocks.append(
        Para(
            f"The property suite (`contopt verify`, profile `{meta.get('profile', '?')}`, "
            f"{meta.get('date', '?')}; {status}): **{n_ok} / {len(res)} cases as expected**. "
            "Each property is checked by hypothesis on each operator; the known-bad operators "
            "(the plain pseudo-inverse, the printed equations) are expected to fail, which "
            f"shows the properties can fail. Full report: [{rel}/report.md]({rel}/report.md)."
            + (
                " Profile `quick` is a preview (10 examples per case, counterexamples not "
                "shrunk); `contopt verify` runs the `ci` profile."
                if meta.get("profile") == "quick"
                else ""
            )
        )
    )
    props: dict[str, list[dict[str, Any]]] = {}
    for r in res:
        props.setdefault(r["prop"], []).append(r)
    rows = []
    for prop, rs in props.items():
        passing = ", ".join(f"`{r['operator']}`" for r in rs if r.get("held"))
        failing = ", ".join(f"`{r['operator']}`" for r in rs if not r.get("held"))
        unexpected = [r["operator"] for r in rs if not r.get("as_expected")]
        rows.append(
            [
                Cell(prop),
                Cell(_plain(passing) or "-"),
                Cell(_plain(failing) or "-"),
                Cell("yes" if not unexpected else "NO: " + ", ".join(unexpected)),
            ]
        )
    blocks.append(
        Table(
            ["property", "operators that pass", "operators that fail", "as expected"],
            rows,
            attrs={"class": "verify"},
        )
    )
    fails = [r for r in res if not r.get("held")]
    if fails:
        blocks.append(
            Heading(
                3,
                "Counterexamples (the first found; shrunk in the thorough profile)",
                "counterexamples",
            )
        )
        for r in fails:
            text = f"{r.get('message') or ''}\n\n{r.get('counterexample') or ''}"
            if len(text) > 1500:
                text = text[:1500] + "\n..."
            blocks.append(
                Pre(text, summary=f"{r['prop']} on `{r['operator']}` (expected {r.get('expect')})")
            )
    return blocks


def _plain(s: str) -> str:
    return s.replace("`", "")
