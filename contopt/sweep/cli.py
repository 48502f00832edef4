"""``contopt sweep SPEC.toml --out DIR``: the arguments and what the command does.

:func:`add_arguments` declares the options on a parser (the ``contopt sweep``
sub-command's, or ``python -m contopt.sweep``'s); :func:`main` runs the command:

1. read the sweep file and plan its runs (every sample with every solver);
2. read ``DIR``'s dataset: the runs whose rows are there are done (``--retry-failed``:
   except those recorded ``error`` or ``lost``); ``--plan`` prints the plan, what is
   missing and the projection of a 10,000-run sweep, and stops, having written nothing
   (not even ``DIR``). A sweep file whose ``seed`` is not that of ``DIR``'s rows is
   refused (:func:`contopt.sweep.provenance.check_seed`), and so, when runs are to be
   made, are rows made by other code (:func:`~contopt.sweep.provenance.check_resume`)
   and a ``DIR/results/`` that cannot be written (:func:`check_writable`): before any
   cluster starts;
3. run the missing ones on Dask (a LocalCluster of ``--workers`` processes, or the
   cluster at ``--scheduler``), writing rows as they finish; the session's figures
   (throughput, memory per worker, per-task overhead) go to ``DIR/sessions.jsonl``, an
   interrupted session's too (``interrupted``, ``interrupted_by``, ``stage``);
4. write each non-``ok`` sample's scenario to ``DIR/samples/<sample_id>.toml``, the
   page ``DIR/index.html`` (and ``report.md``), the rates as ``DIR/rates.csv`` and
   ``DIR/rates.json``, and print the re-run commands of the
   runs that could not be made.

Exit status: 0, or 1 when some runs could not be made (``error`` / ``lost``: the page
lists them at its top), as ``contopt report`` does; errors in the sweep file are
``SweepError`` (a ``ScenarioError``: status 2 from the command line).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from contopt.sweep.options import CONNECT_TIMEOUT
from contopt.sweep.plan import RunTask, make_plan
from contopt.sweep.spec import SweepError, SweepSpec, read_sweep
from contopt.sweep.store import (
    FolderLock,
    compact,
    read_rows,
    remove_temporaries,
    results_dir,
)

#: Statuses that are results (not made again by ``--retry-failed``).
RESULTS = ("ok", "diverged", "failed")


def default_out(spec: SweepSpec) -> Path:
    return Path("reports") / "sweeps" / spec.name


def missing_runs(
    tasks: list[RunTask], rows: list[dict[str, Any]], retry_failed: bool
) -> list[RunTask]:
    """The planned runs with no row (or, with ``retry_failed``, a row that is no result)."""
    done = {r["run_id"] for r in rows if not retry_failed or r.get("status") in RESULTS}
    return [t for t in tasks if t.run_id not in done]


def read_sessions(folder: Path) -> list[dict[str, Any]]:
    """The sessions recorded in ``folder/sessions.jsonl``.

    A line cut short (an interrupted write) is skipped; a file that is not text (the
    sweep writes ASCII JSON) or a line that is JSON but not a session's object is a
    :class:`SweepError` naming the file and the line.
    """
    path = folder / "sessions.jsonl"
    out = []
    if path.is_file():
        for i, raw in enumerate(path.read_bytes().splitlines(), start=1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise SweepError(
                    f"{path}: line {i}: expected UTF-8 JSON, one session per line "
                    f"({exc.reason}); remove the file to start the record afresh"
                ) from exc
            try:
                item = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(item, dict):
                raise SweepError(
                    f"{path}: line {i}: expected a JSON object (a session), got "
                    f"{type(item).__name__}; remove the file to start the record afresh"
                )
            out.append(item)
    return out


def connect(address: str, timeout: float) -> Any:
    """A Dask client of the scheduler at ``address`` that has at least one worker, or a
    :class:`SweepError` naming the scheduler within about ``timeout`` seconds.

    Nothing listening there is said at once (Dask's own connect would retry until its
    time-out, 30 s by default); a scheduler that does not answer, or answers as no Dask
    scheduler, costs ``timeout``; a scheduler without workers is waited for ``timeout``
    too (the runs would otherwise wait for a worker for ever).
    """
    import asyncio
    import socket

    from distributed import Client
    from distributed.comm.addressing import parse_address, parse_host_port

    where = f"--scheduler {address}"
    scheme, loc = parse_address(address)
    if scheme != "ucx":
        host, port = parse_host_port(loc)
        try:
            socket.create_connection((host.strip("[]"), port), timeout=timeout).close()
        except OSError as exc:
            why = exc.strerror or str(exc) or type(exc).__name__
            raise SweepError(
                f"{where}: cannot reach the scheduler ({why}); is `dask scheduler` running "
                "there? (or leave --scheduler out for a LocalCluster on this machine)"
            ) from exc
    try:
        # Dask's handshake waits for the peer's first message without a time-out (a
        # server that is not Dask's, e.g. an HTTP one, would hold the client for ever)
        asyncio.run(_handshake(address, timeout))
        client = Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError, TypeError, ImportError) as exc:
        # not a Dask scheduler on the other end, a TLS set-up missing, a comm whose
        # package is not installed: Dask's message, on one line
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise SweepError(
            f"{where}: no Dask scheduler answered within {timeout:g} s (--connect-timeout)"
            + (f": {why}" if why != "TimeoutError" else "")
        ) from exc
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        client.close()
        raise SweepError(
            f"{where}: the scheduler has no worker after {timeout:g} s (--connect-timeout); "
            f"start some with `dask worker {address}`"
        ) from exc
    return client


async def _handshake(address: str, timeout: float) -> None:
    """Open and close one Dask comm to ``address``, bounded by ``timeout`` in all."""
    import asyncio

    from distributed.comm import connect as open_comm

    comm = await asyncio.wait_for(open_comm(address, timeout=timeout), timeout)
    await comm.close()


def check_writable(folder: Path) -> None:
    """Make sure the sweep can write its rows (``DIR/results/``) and its session record
    before a cluster is started for it: a :class:`SweepError` naming the path if not."""
    d = results_dir(folder)
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".probe-{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
        with (folder / "sessions.jsonl").open("a"):
            pass
    except OSError as exc:
        where = exc.filename if exc.filename is not None else d
        why = exc.strerror or type(exc).__name__
        raise SweepError(
            f"{where}: cannot write the sweep's results ({why}); nothing was run: make "
            f"{d} a writable folder or choose another --out"
        ) from exc


def main(args: argparse.Namespace) -> int:
    """Run ``contopt sweep`` with parsed ``args`` (see the module docstring)."""
    from contopt.sweep import provenance

    spec = read_sweep(args.spec)
    folder = Path(args.out) if args.out else default_out(spec)
    if args.resume and not (folder / "sweep.toml").is_file():
        raise SweepError(f"{folder}: --resume: no sweep here (no sweep.toml)")
    tasks = make_plan(spec)
    rows = read_rows(folder, readonly=args.plan).rows
    provenance.check_seed(rows, spec.seed, folder, spec.source)
    todo = missing_runs(tasks, rows, args.retry_failed)
    planned = {t.run_id for t in tasks}
    earlier = len(tasks) - len(todo)
    if args.plan:  # writes nothing, not even the folder
        from contopt.sweep.scale import plan_text

        print(plan_text(spec, tasks, todo, rows, read_sessions(folder), folder))
        return 0
    run = bool(todo) and not args.report_only
    if run:  # refused before the folder is touched and before a cluster starts
        provenance.check_resume(rows, provenance.current(folder), folder)
        check_writable(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sweep.toml").write_text(spec.text, encoding="utf-8")
    if run:
        with FolderLock(folder):
            remove_temporaries(folder)
            _run(spec, todo, folder, args, earlier, len(tasks))  # records its session
            compact(folder)
        rows = read_rows(folder).rows
    mine = [r for r in rows if r["run_id"] in planned]
    by_id = {t.run_id: t for t in tasks}
    bad = [r for r in mine if r.get("status") != "ok"]
    samples = folder / "samples"
    for r in bad:
        samples.mkdir(exist_ok=True)
        t = by_id[r["run_id"]]
        (samples / f"{t.sample.sample_id}.toml").write_text(t.sample.text, encoding="utf-8")
    if not args.no_report:
        from contopt.sweep.page import write_page

        index = write_page(spec, tasks, mine, read_sessions(folder), folder)
        print(f"contopt sweep {spec.name}: page {index}")
    unmade = [r for r in mine if r.get("status") in ("error", "lost")]
    counts = {s: sum(r.get("status") == s for r in mine) for s in RESULTS + ("error", "lost")}
    shown = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
    print(
        f"contopt sweep {spec.name}: {len(mine)}/{len(tasks)} runs in {folder / 'results'}"
        + (f" ({shown})" if shown else "")
    )
    for r in unmade:
        t = by_id[r["run_id"]]
        print(f"  {r['status']}: {t.command(str(folder))}  # {r.get('cause')}")
    return 1 if unmade or len(mine) < len(tasks) else 0


def _run(
    spec: SweepSpec,
    todo: list[RunTask],
    folder: Path,
    args: argparse.Namespace,
    earlier: int,
    total: int,
) -> Any:
    import dask
    from distributed import Client, LocalCluster

    from contopt.sweep.run import Session, execute, record_session

    cluster = None
    started = time.time()
    try:
        if args.scheduler:
            client = connect(args.scheduler, getattr(args, "connect_timeout", CONNECT_TIMEOUT))
        else:
            n = args.workers or os.cpu_count() or 1
            with dask.config.set({"distributed.scheduler.allowed-failures": spec.retries}):
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            client = Client(cluster)
    except BaseException as exc:
        if not isinstance(exc, Exception):  # Ctrl-C, SIGTERM: an interrupted session
            if cluster is not None:
                cluster.close()
            s = Session(started, args.scheduler or "LocalCluster", 0, 0, interrupted=True)
            s.interrupted_by, s.stage = type(exc).__name__, "starting the cluster"
            record_session(folder, s)
        raise
    try:
        return execute(
            spec,
            todo,
            folder,
            client,
            earlier=earlier,
            total=total,
            flush_seconds=args.flush_seconds,
        )
    finally:
        t0 = time.monotonic()
        client.close()
        if cluster is not None:
            cluster.close()
        if time.monotonic() - t0 > 5:
            print("contopt sweep: the cluster took long to stop", file=sys.stderr)
