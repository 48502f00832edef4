"""The sweep's results: a Parquet dataset of parts, one row per (sample, solver).

``DIR/results/`` holds the parts, ``part-<time>-<pid>-<seq>.parquet``, each written to a
hidden temporary file and renamed into place when complete (so a part is whole or
absent, whenever the sweep is killed), with Parquet page checksums and, in its key-value
metadata, the provenance of its writer and of its rows
(:data:`contopt.sweep.provenance.METADATA_KEY`). The client writes a
part as soon as runs finish (:class:`PartWriter`: at most ``rows`` rows or ``seconds``
after the first row waiting), so a sweep killed at any moment loses at most the runs
finished in the last ``seconds`` (1 s by default), and an interrupted one (Ctrl-C,
SIGTERM) none: it writes what it holds before it stops.

Reading (:func:`read_rows`) checks every part: a file that Parquet cannot read (cut
short, overwritten, a page whose checksum fails) or that lacks the identity columns is
**moved to** ``DIR/results/corrupt/`` with a warning on stderr, and its runs are
missing, so the next sweep runs them again (skipped-and-rerun); read with
``readonly=True`` (``--plan``), such a part is only reported, nothing is moved. Reading
removes nothing else and may run while a sweep writes (``--plan``, the tests); a sweep
removes the
temporary files that a dead writer left (:func:`remove_temporaries`) and holds
``DIR/.lock`` while it writes (:class:`FolderLock`: a second sweep on the same folder is
refused). A run that appears in several parts (a compaction interrupted between its
rename and its deletions, a run made again with ``--retry-failed``) counts once: the row
of the latest part.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

#: Columns every part must have.
REQUIRED = ("run_id", "sample_id", "solver", "status")


@dataclass
class ReadResult:
    """The rows of a dataset (latest per run), and the parts set aside as corrupt."""

    rows: list[dict[str, Any]]
    parts: int
    corrupt: list[tuple[str, str]] = field(default_factory=list)  # (file, why)


def results_dir(folder: Path) -> Path:
    return folder / "results"


def _table(rows: list[dict[str, Any]], folder: Path | None = None) -> pa.Table:
    from contopt.sweep.provenance import metadata

    keys = list(dict.fromkeys(k for r in rows for k in r))
    t = pa.Table.from_pylist([{k: r.get(k) for k in keys} for r in rows])
    return t.replace_schema_metadata({**(t.schema.metadata or {}), **metadata(rows, folder)})


def write_part(folder: Path, rows: list[dict[str, Any]], seq: int = 0) -> Path | None:
    """Write ``rows`` as one new part of the dataset in ``folder`` (atomically)."""
    if not rows:
        return None
    d = results_dir(folder)
    d.mkdir(parents=True, exist_ok=True)
    name = f"part-{time.time_ns():020d}-{os.getpid()}-{seq:06d}.parquet"
    tmp = d / f".{name}.tmp"
    pq.write_table(_table(rows, folder), tmp, write_page_checksum=True, compression="zstd")
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    tmp.replace(d / name)
    return d / name


def _parts(folder: Path) -> list[Path]:
    d = results_dir(folder)
    return sorted(d.glob("part-*.parquet")) if d.is_dir() else []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_temporaries(folder: Path, older_than: float = 60.0) -> int:
    """Remove the temporary files of parts whose writer died while writing them (its
    process is gone and the file is older than ``older_than`` seconds); a live writer's
    are left alone. Reading never removes anything."""
    d = results_dir(folder)
    n = 0
    for tmp in d.glob(".part-*.tmp") if d.is_dir() else []:
        try:
            pid = int(tmp.name.split("-")[2])
            old = time.time() - tmp.stat().st_mtime > older_than
        except (ValueError, IndexError, OSError):
            continue
        if old and not _alive(pid):
            tmp.unlink(missing_ok=True)
            n += 1
    return n


class FolderLock:
    """An exclusive lock on a sweep's folder (``DIR/.lock``, ``flock``) while a sweep
    writes to it: a second sweep on the same folder is refused instead of interleaving
    its parts and compaction with the first's."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / ".lock"
        self.fh: Any = None

    def __enter__(self) -> FolderLock:
        import fcntl

        from contopt.sweep.spec import SweepError

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "a+")  # noqa: SIM115 - held until __exit__
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            self.fh.seek(0)
            holder = self.fh.read().strip() or "another process"
            self.fh.close()
            raise SweepError(
                f"{self.path.parent}: another sweep is writing to this folder ({holder})"
            ) from exc
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"pid {os.getpid()}\n")
        self.fh.flush()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fh is not None:
            self.fh.close()


def _read_part(path: Path) -> pa.Table:
    t = pq.read_table(path, page_checksum_verification=True)
    missing = [c for c in REQUIRED if c not in t.column_names]
    if missing:
        raise ValueError(f"no column {', '.join(missing)}")
    return t


def read_rows(folder: Path, quiet: bool = False, readonly: bool = False) -> ReadResult:
    """Every row of the dataset in ``folder``, the latest per ``run_id`` (see the
    module docstring for what happens to a corrupt part; ``readonly``: it stays)."""
    tables, corrupt = [], []
    parts = _parts(folder)
    for p in parts:
        try:
            tables.append(_read_part(p))
        except FileNotFoundError:
            continue  # removed since listed: a compaction, whose new part holds its rows
        except (OSError, ValueError, pa.ArrowException) as exc:
            if not p.exists():
                continue
            why = " ".join(str(exc).split())[:200] or type(exc).__name__
            corrupt.append((p.name, why))
            quarantine = results_dir(folder) / "corrupt"
            if readonly:
                if not quiet:
                    print(
                        f"contopt sweep: warning: {p}: unreadable part ({why}); its runs "
                        "count as missing (a sweep sets it aside)",
                        file=sys.stderr,
                    )
                continue
            quarantine.mkdir(exist_ok=True)
            p.replace(quarantine / p.name)
            if not quiet:
                print(
                    f"contopt sweep: warning: {p}: unreadable part set aside in {quarantine} "
                    f"({why}); its runs will be made again",
                    file=sys.stderr,
                )
    latest: dict[str, dict[str, Any]] = {}
    for t in tables:
        for r in t.to_pylist():
            latest[r["run_id"]] = r
    return ReadResult(list(latest.values()), len(parts) - len(corrupt), corrupt)


def compact(folder: Path) -> Path | None:
    """Rewrite the dataset as one part (the latest row of each run), then remove the old
    parts. Interrupted after the rename, the old parts are still there and their rows
    are the same runs: reading keeps one of each."""
    parts = _parts(folder)
    if len(parts) <= 1:
        return parts[0] if parts else None
    res = read_rows(folder, quiet=True)
    new = write_part(folder, res.rows, seq=999_999)
    for p in parts:
        if p != new:
            p.unlink(missing_ok=True)
    return new


class PartWriter:
    """Buffers finished rows and writes them as parts, by count or by age."""

    def __init__(self, folder: Path, rows: int = 64, seconds: float = 1.0) -> None:
        self.folder, self.max_rows, self.max_age = folder, rows, seconds
        self.buffer: list[dict[str, Any]] = []
        self.first = 0.0
        self.seq = 0
        self.written = 0

    def add(self, rows: Iterable[dict[str, Any]]) -> None:
        for r in rows:
            if not self.buffer:
                self.first = time.monotonic()
            self.buffer.append(r)
        if len(self.buffer) >= self.max_rows or (
            self.buffer and time.monotonic() - self.first >= self.max_age
        ):
            self.flush()

    def due(self) -> bool:
        return bool(self.buffer) and time.monotonic() - self.first >= self.max_age

    def flush(self) -> None:
        if self.buffer:
            write_part(self.folder, self.buffer, self.seq)
            self.seq += 1
            self.written += len(self.buffer)
            self.buffer = []
