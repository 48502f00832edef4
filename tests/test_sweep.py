"""``contopt sweep`` on real Dask clusters that the tests start: a LocalCluster, a
scheduler and two workers as separate processes, a worker killed mid-sweep, a sweep
interrupted (SIGINT) and resumed, a corrupt part, malformed sweep files.

Every sweep here is the same small one (exp1's quick variant cut to 0.6 s of simulated
time, 6 samples, 2 solvers: 12 runs of about half a second); the sweep that runs
uninterrupted on the LocalCluster is the reference the others are compared with, row
for row, up to the timing columns (:data:`contopt.sweep.worker.VOLATILE`).
"""

from __future__ import annotations

import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from contopt.sweep.plan import make_plan  # noqa: E402
from contopt.sweep.spec import SweepError, read_sweep  # noqa: E402
from contopt.sweep.store import read_rows  # noqa: E402
from contopt.sweep.worker import VOLATILE  # noqa: E402

DASK = Path(sys.executable).parent / "dask"

SWEEP = """
name = "tiny"
scenario = "exp1"
duration = {duration}
samples = {samples}
seed = 3
solvers = ["continuous", "pinv"]

[draw]
target = {{kind = "uniform", low = [-0.04, -0.04, 0.0], high = [0.04, 0.04, 0.0]}}
gain.visual = {{kind = "loguniform", low = 0.7, high = 1.4}}
q0 = {{kind = "normal", std = 1.0}}
"""


def sweep_command(*args: str) -> list[str]:
    """The command line of ``contopt sweep`` (one place to change it)."""
    return [str(Path(sys.executable).parent / "contopt"), "sweep", *args]


def sweep(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        sweep_command(*args), capture_output=True, text=True, timeout=timeout, cwd="/tmp"
    )


def spec_file(folder: Path, duration: float = 0.6, samples: int = 6) -> Path:
    p = folder / "tiny.toml"
    p.write_text(SWEEP.format(duration=duration, samples=samples))
    return p


def rows_by_id(folder: Path) -> dict[str, dict[str, Any]]:
    return {r["run_id"]: r for r in read_rows(folder, quiet=True).rows}


def stable(row: dict[str, Any]) -> dict[str, Any]:
    """A row without the columns that depend on the machine, its load or the worker."""
    return {k: v for k, v in row.items() if k not in VOLATILE}


def same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def assert_same_rows(got: dict[str, dict[str, Any]], want: dict[str, dict[str, Any]]) -> None:
    assert sorted(got) == sorted(want)
    for k in want:
        g, w = stable(got[k]), stable(want[k])
        keys = set(g) | set(w)
        diff = [c for c in sorted(keys) if not same(g.get(c), w.get(c))]
        assert not diff, (k, {c: (g.get(c), w.get(c)) for c in diff})


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, dict]]:
    """The small sweep on a LocalCluster of two workers, uninterrupted."""
    d = tmp_path_factory.mktemp("reference")
    spec = spec_file(d)
    r = sweep(str(spec), "--out", str(d / "out"), "--workers", "2")
    assert r.returncode == 0, r.stderr
    return spec, rows_by_id(d / "out")


def test_local_cluster(reference: tuple[Path, dict[str, dict]]) -> None:
    spec, rows = reference
    tasks = make_plan(read_sweep(spec))
    assert len(rows) == len(tasks) == 12
    assert {r["status"] for r in rows.values()} == {"ok"}
    assert len({r["worker"] for r in rows.values()}) >= 1
    # paired: every sample with both solvers, on the same draw
    by_sample: dict[str, set[str]] = {}
    for r in rows.values():
        by_sample.setdefault(r["sample_id"], set()).add(r["solver"])
    assert all(s == {"continuous", "pinv"} for s in by_sample.values())
    out = spec.parent / "out"
    assert (out / "index.html").is_file()
    page = (out / "index.html").read_text()
    assert "exp1-chatter" in page and "bootstrap" in page


class Cluster:
    """A ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1."""

    def __init__(self, tmp: Path, workers: int = 2, allowed_failures: int = 3) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.address = f"tcp://127.0.0.1:{port}"
        log = (tmp / "dask.log").open("w")
        env = {
            **os.environ,
            "PYTHONUNBUFFERED": "1",
            "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": str(allowed_failures),
        }
        self.scheduler = subprocess.Popen(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=log,
            stderr=log,
            env=env,
            cwd=tmp,
        )
        self.workers = {
            f"w{i}": subprocess.Popen(
                [
                    str(DASK),
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--name",
                    f"w{i}",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=log,
                stderr=log,
                env=env,
                cwd=tmp,
            )
            for i in range(workers)
        }
        from distributed import Client

        self.client = Client(self.address, timeout="30s")
        if workers:
            self.client.wait_for_workers(workers, timeout=60)

    def address_of(self, name: str) -> str:
        info = self.client.scheduler_info()["workers"]
        return next(a for a, w in info.items() if w.get("name") == name)

    def stop(self) -> None:
        self.client.close()
        for p in [*self.workers.values(), self.scheduler]:
            if p.poll() is None:
                p.terminate()
        for p in [*self.workers.values(), self.scheduler]:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture
def cluster(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Cluster]:
    c = Cluster(tmp_path, allowed_failures=getattr(request, "param", 3))
    try:
        yield c
    finally:
        c.stop()


def test_scheduler(
    reference: tuple[Path, dict[str, dict]], cluster: Cluster, tmp_path: Path
) -> None:
    spec, want = reference
    out = tmp_path / "out"
    r = sweep(str(spec), "--out", str(out), "--scheduler", cluster.address)
    assert r.returncode == 0, r.stderr
    got = rows_by_id(out)
    assert_same_rows(got, want)
    workers = {cluster.address_of(n) for n in cluster.workers}
    assert {r["worker"] for r in got.values()} <= workers


def kill_mid_run(cluster: Cluster, tmp_path: Path) -> tuple[Any, set[str], dict, str]:
    """Start a sweep on ``cluster``, kill worker w0 while it runs a run (after some rows
    are written): the sweep's process, the killed runs, the rows before, w0's address."""
    spec = spec_file(tmp_path, duration=1.5, samples=5)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        sweep_command(
            str(spec), "--out", str(out), "--scheduler", cluster.address,
            "--flush-seconds", "0.1", "--no-report",
        ),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/tmp",
    )  # fmt: skip
    victim = cluster.address_of("w0")
    killed: set[str] = set()
    before: dict[str, dict] = {}
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        before = rows_by_id(out)
        running = cluster.client.processing(workers=[victim]).get(victim, [])
        if before and running:
            killed = {str(k).split("-")[1] for k in running}
            cluster.workers["w0"].kill()
            break
        time.sleep(0.05)
    if not killed:
        proc.kill()
        out_, err = proc.communicate()
        pytest.fail(f"the sweep ended before a worker could be killed mid-run:\n{out_}{err}")
    return proc, killed, before, victim


def test_worker_killed(cluster: Cluster, tmp_path: Path) -> None:
    """The run in flight on the killed worker is retried on the other one."""
    proc, killed, before, victim = kill_mid_run(cluster, tmp_path)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    after = rows_by_id(tmp_path / "out")
    assert len(after) == 10
    for k, row in before.items():  # no finished row lost (nor changed)
        assert after[k] == row
    for k in killed:
        assert after[k]["status"] == "ok"
        assert after[k]["worker"] != victim


@pytest.mark.parametrize("cluster", [0], indirect=True)
def test_worker_killed_no_retry_left(cluster: Cluster, tmp_path: Path) -> None:
    """With no retry left (the scheduler's allowed-failures = 0), the killed run is
    recorded ``lost`` with the cause, and its command runs it alone."""
    proc, killed, before, _ = kill_mid_run(cluster, tmp_path)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    after = rows_by_id(tmp_path / "out")
    assert len(after) == 10
    lost = {k for k, r in after.items() if r["status"] == "lost"}
    assert lost and lost <= killed
    assert all("KilledWorker" in after[k]["cause"] for k in lost)
    for k, row in before.items():
        assert after[k] == row
    commands = [line.split("  # ")[0].split(": ", 1)[1] for line in stdout.splitlines()
                if line.startswith("  lost: ")]  # fmt: skip
    assert len(commands) == len(lost)
    argv = commands[0].split()
    assert argv[0] == "contopt" and Path(argv[2]).is_file()
    r = subprocess.run(
        [sys.executable, "-m", "contopt.cli", *argv[1:], "--out", str(tmp_path / "alone")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0 and ": ok;" in r.stdout, r.stdout + r.stderr


def test_interrupt_and_resume(reference: tuple[Path, dict[str, dict]], tmp_path: Path) -> None:
    spec, want = reference
    out = tmp_path / "out"
    args = (str(spec), "--out", str(out), "--workers", "2", "--flush-seconds", "0.1")
    proc = subprocess.Popen(
        sweep_command(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd="/tmp",
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not list((out / "results").glob("part-*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    partial = rows_by_id(out)
    assert proc.returncode == 130, stderr
    assert 0 < len(partial) < len(want), "the interruption came too late to test a resume"
    from contopt.sweep.cli import read_sessions

    (session,) = read_sessions(out)
    assert session["interrupted"] is True and session["interrupted_by"] == "KeyboardInterrupt"
    assert 0 < session["done"] <= len(partial)
    for k, row in partial.items():
        assert stable(row) == stable(want[k])
    # a part cut short is detected, set aside, and its runs are made again
    parts = sorted((out / "results").glob("part-*.parquet"))
    data = parts[0].read_bytes()
    parts[0].write_bytes(data[: len(data) // 2])
    r = sweep(*args)
    assert r.returncode == 0, r.stderr
    assert "unreadable part set aside" in r.stderr
    assert (out / "results" / "corrupt" / parts[0].name).is_file()
    assert_same_rows(rows_by_id(out), want)
    # and once complete, the same command runs nothing
    r = sweep(*args, "--no-report")
    assert r.returncode == 0 and "sweep tiny:" not in r.stderr


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (
            'scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\n[draw]\n'
            'gain.visual = {kind = "uniform", low = 2.0, high = 1.0}\n',
            "draw.gain.visual.high",
        ),
        (
            'scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\n[draw]\n'
            'gain.visual = {kind = "gaussian", std = 1.0}\n',
            "draw.gain.visual.kind",
        ),
        ('scenario = "exp1"\nsamples = 0\nsolvers = ["pinv"]\n', "samples"),
        ('scenario = "exp1"\nsamples = 2\nsolvers = ["nope"]\n', "solvers[0]"),
        ('scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\nsampels = 3\n', "sampels"),
        (
            'scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\n[draw]\n'
            'robot = {kind = "choice", values = ["ur5"]}\n',
            "draw.robot",
        ),
        (
            'scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\n[draw]\ngain.wrist = 2.0\n',
            "draw.gain.wrist",
        ),
        (
            'scenario = "exp1"\nsamples = 2\nsolvers = ["pinv"]\n[draw]\n'
            'buffer = {kind = "uniform", low = 2.0, high = 3.0}\n',
            "draw.buffer",
        ),
        ('scenario = "exp1"\nsamples = 2\nseed = -1\nsolvers = ["pinv"]\n', "seed"),
        (  # planned in memory before the first run: refused at once, not minutes later
            'scenario = "exp1"\nsamples = 10000000000\nsolvers = ["pinv"]\n',
            "at most 100,000 runs",
        ),
        (
            'scenario = "exp1"\nsamples = 60000\nsolvers = ["pinv"]\n[draw]\n'
            'damping = {kind = "grid", values = [0.0, 0.1]}\n',
            "60,000 x 2 x 1 = 120,000",
        ),
    ],
)
def test_malformed_sweep_file(tmp_path: Path, body: str, field: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(SweepError) as err:
        make_plan(read_sweep(p))
    assert str(p) in str(err.value) and field in str(err.value), str(err.value)


def test_malformed_sweep_file_command(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text('scenario = "exp1"\nsamples = "many"\nsolvers = ["pinv"]\n')
    r = sweep(str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and f"{p}: samples: expected" in r.stderr, r.stderr


# ------------------------------------------------------------ the scheduler's address


@pytest.mark.parametrize(
    ("address", "expect"),
    [
        ("127.0.0.1", "tcp://HOST:PORT"),
        ("ftp://127.0.0.1:8786", "scheme one of tcp"),
        ("http://127.0.0.1:8787", "dashboard"),
        ("inproc://127.0.0.1/1/1", "scheme one of tcp"),
        ("tcp://127.0.0.1:70000", "port 1-65535"),
        ("tcp://:8786", "a host and a port"),
    ],
)
def test_scheduler_address_is_checked(address: str, expect: str) -> None:
    from contopt.sweep.options import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["x.toml", "--scheduler", address])
    import argparse

    from contopt.sweep.options import scheduler_address

    with pytest.raises(argparse.ArgumentTypeError, match=expect):
        scheduler_address(address)


def test_scheduler_address_forms_dask_accepts() -> None:
    from contopt.sweep.options import scheduler_address

    assert scheduler_address("127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    assert scheduler_address("tls://host.example:8786") == "tls://host.example:8786"
    assert scheduler_address("tcp://[::1]:8786") == "tcp://[::1]:8786"


@pytest.mark.parametrize(
    ("option", "value"),
    [("--workers", "0"), ("--workers", "-2"), ("--flush-seconds", "nan"),
     ("--flush-seconds", "-1"), ("--flush-seconds", "inf"), ("--connect-timeout", "0")],
)  # fmt: skip
def test_option_values_are_checked(
    option: str, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from contopt.sweep.options import build_parser

    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["x.toml", option, value])
    assert exc.value.code == 2
    assert option in capsys.readouterr().err


def test_unreachable_scheduler_is_named_at_once(tmp_path: Path) -> None:
    """Nothing listening: one line naming the scheduler in about a second (it was 32 s
    and a message blaming --out)."""
    spec = spec_file(tmp_path, samples=1)
    t0 = time.monotonic()
    r = sweep(str(spec), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "--scheduler tcp://127.0.0.1:1" in r.stderr, r.stderr
    assert "cannot reach" in r.stderr and "--out" not in r.stderr
    assert time.monotonic() - t0 < 20


def test_a_server_that_is_not_dask_costs_the_connect_timeout(tmp_path: Path) -> None:
    """An HTTP server at the address: Dask's handshake waits for ever; the sweep stops
    after --connect-timeout and says that no Dask scheduler answered."""
    import http.server
    import threading

    server = http.server.HTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        spec = spec_file(tmp_path, samples=1)
        t0 = time.monotonic()
        r = sweep(
            str(spec), "--out", str(tmp_path / "out"), "--scheduler", address,
            "--connect-timeout", "2", timeout=60,
        )  # fmt: skip
        took = time.monotonic() - t0
    finally:
        server.shutdown()
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "no Dask scheduler answered within 2 s" in r.stderr
    assert took < 30, took


def test_a_scheduler_without_workers_is_not_waited_for_ever(tmp_path: Path) -> None:
    """A real ``dask scheduler`` process with no worker: the runs would wait for one
    for ever; the sweep waits --connect-timeout and says how to start one."""
    c = Cluster(tmp_path, workers=0)
    try:
        spec = spec_file(tmp_path, samples=1)
        r = sweep(
            str(spec), "--out", str(tmp_path / "out"), "--scheduler", c.address,
            "--connect-timeout", "2", timeout=60,
        )  # fmt: skip
    finally:
        c.stop()
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1, r.stderr
    assert f"--scheduler {c.address}: the scheduler has no worker after 2 s" in r.stderr


def test_sessions_record_not_utf8(tmp_path: Path) -> None:
    from contopt.sweep.cli import read_sessions

    (tmp_path / "sessions.jsonl").write_bytes(b'{"done": 1}\n\xff\xfe{}\n{"cut')
    with pytest.raises(SweepError, match=r"sessions.jsonl: line 2: expected UTF-8"):
        read_sessions(tmp_path)
    (tmp_path / "sessions.jsonl").write_bytes(b'{"done": 1}\n[1]\n')
    with pytest.raises(SweepError, match=r"line 2: expected a JSON object"):
        read_sessions(tmp_path)
    (tmp_path / "sessions.jsonl").write_bytes(b'{"done": 1}\n{"cut')
    assert read_sessions(tmp_path) == [{"done": 1}]  # a line cut short is skipped


def test_the_box_figure_has_a_panel_per_metric(tmp_path: Path) -> None:
    """Every metric of the page gets its panel, however many there are (a fixed 2 x 3
    grid zipped strictly with seven metrics raised)."""
    from contopt.sweep.page import METRICS, box_figure

    rows = [
        {"status": "ok", "solver": s, **{k: 0.1 * (i + 1) for k, _, _ in METRICS}}
        for s in ("continuous", "pinv")
        for i in range(5)
    ]
    path = box_figure(rows, ["continuous", "pinv"], tmp_path / "box.png")
    assert path is not None and path.stat().st_size > 0


# ------------------------------------------------------------ the sweep as evidence


def test_wilson_interval_is_never_of_zero_width() -> None:
    """0/n and n/n get an interval of non-zero width (a bootstrap one has none), the
    same as scipy's Wilson score interval, and the page's text keeps its bounds apart."""
    from scipy.stats import binomtest

    from contopt.sweep import stats

    for n in (1, 6, 200, 10_000):
        for k in sorted({0, 1, n // 2, n - 1, n}):
            low, high = stats.wilson(k, n)
            ci = binomtest(k, n).proportion_ci(confidence_level=stats.LEVEL, method="wilson")
            assert low == pytest.approx(ci.low, abs=1e-12)
            assert high == pytest.approx(ci.high, abs=1e-12)
            assert high > low
    e = stats.rate(np.zeros(200))
    assert (e.k, e.n, e.low) == (0, 200, 0.0) and e.high == pytest.approx(3.8415 / 203.8415, 1e-4)
    assert stats.rate(np.ones(6)).low < 1.0 == stats.rate(np.ones(6)).high
    assert stats.rate(np.zeros(1000)).percent() == "0.0 % (0.0-0.4 %), 0/1000"
    assert math.isnan(stats.rate(np.zeros(0)).value)


_CELL = re.compile(
    r"^(?P<rate>[\d.]+) % \((?P<low>[\d.]+)-(?P<high>[\d.]+) %\), (?P<k>\d+)/(?P<n>\d+)"
)


def raw_parquet_rows(out: Path) -> list[dict[str, Any]]:
    """The dataset's rows straight from its Parquet files (the latest part per run)."""
    import pyarrow.parquet as pq

    latest: dict[str, dict[str, Any]] = {}
    for p in sorted((out / "results").glob("part-*.parquet")):
        for r in pq.read_table(p).to_pylist():
            latest[r["run_id"]] = r
    return list(latest.values())


def page_claim_cells(html_text: str) -> dict[tuple[str, str], str]:
    """``{(claim key, solver): cell text}`` of the page's first claims table."""
    import html as html_mod

    table = html_text.split('<table class="claims">', 1)[1].split("</table>", 1)[0]
    heads = re.findall(r"<th>(.*?)</th>", table)
    out = {}
    for tr in re.findall(r"<tr>(.*?)</tr>", table.split("<tbody>", 1)[1]):
        tds = re.findall(r"<td([^>]*)>(.*?)</td>", tr)
        for (attrs, text), head in zip(tds, heads, strict=True):
            m = re.search(r'data-key="claim\.(.+?)\.holds"', attrs)
            if m:
                out[(m.group(1), html_mod.unescape(head))] = html_mod.unescape(text)
    return out


def test_rates_recomputed_from_raw_parquet(reference: tuple[Path, dict[str, dict]]) -> None:
    """The claims' rates and intervals, recomputed from the raw Parquet rows with scipy's
    Wilson interval, are those of rates.csv, rates.json and the page's table; the page
    shows (and links) the figure of the rates."""
    import csv
    import json

    from scipy.stats import binomtest

    spec, _ = reference
    out = spec.parent / "out"
    raw = raw_parquet_rows(out)
    ran = [r for r in raw if r["status"] in ("ok", "diverged", "failed")]
    claims = sorted({c.split(".")[1] for r in raw for c in r if c.startswith("claim.")})
    assert claims
    want = {}
    for key in claims:
        for solver in ("continuous", "pinv"):
            flags = [r[f"claim.{key}.holds"] for r in ran if r["solver"] == solver]
            tested = [f for f in flags if f is not None]
            k, n = sum(tested), len(tested)
            ci = binomtest(k, n).proportion_ci(method="wilson")
            want[(key, solver)] = (k, n, len(flags) - n, k / n, ci.low, ci.high)
    with (out / "rates.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["kind"] == "claim" and r["cell"] == "all"]
    doc = json.loads((out / "rates.json").read_text())
    recs = [r for r in doc["rates"] if r["kind"] == "claim" and r["cell"] == "all"]
    assert doc["seed"] == 3 and doc["provenance"] and len(rows) == len(recs) == len(want)
    for got in (
        {(r["key"], r["solver"]): tuple(float(r[c]) for c in ("k", "n", "untested", "rate",
         "low", "high")) for r in rows},
        {(r["key"], r["solver"]): tuple(float(r[c]) for c in ("k", "n", "untested", "rate",
         "low", "high")) for r in recs},
    ):  # fmt: skip
        assert got.keys() == want.keys()
        for key, w in want.items():
            assert got[key][:3] == w[:3], key
            assert got[key][3:] == pytest.approx(w[3:], abs=1e-12), key
            assert got[key][5] > got[key][4], key  # 0/n and n/n included
    page = (out / "index.html").read_text()
    cells = page_claim_cells(page)
    assert cells.keys() == want.keys()
    for key, (k, n, untested, rate, low, high) in want.items():
        m = _CELL.match(cells[key])
        assert m, cells[key]
        assert (int(m["k"]), int(m["n"])) == (k, n)
        digits = len(m["rate"].partition(".")[2])
        for name, v in (("rate", rate), ("low", low), ("high", high)):
            assert float(m[name]) == pytest.approx(100 * v, abs=0.5 * 10**-digits + 1e-9), key
        assert ("untested" in cells[key]) == bool(untested)
    assert 'href="figures/claims.png"' in page and (out / "figures" / "claims.png").is_file()
    assert 'href="rates.csv"' in page and 'href="rates.json"' in page
    # the statuses' shares too
    with (out / "rates.csv").open() as fh:
        status = {(r["key"], r["solver"]): r for r in csv.DictReader(fh) if r["kind"] == "status"}
    for (st, solver), r in status.items():
        n = sum(1 for x in raw if x["solver"] == solver)
        k = sum(1 for x in raw if x["solver"] == solver and x["status"] == st)
        ci = binomtest(k, n).proportion_ci(method="wilson")
        assert (int(r["k"]), int(r["n"])) == (k, n)
        assert (float(r["low"]), float(r["high"])) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_rows_record_provenance(reference: tuple[Path, dict[str, dict]]) -> None:
    """Every row records the code revision, the code's fingerprint and the package
    versions, its seed; every Parquet part the same in its metadata."""
    import json

    import pyarrow.parquet as pq

    from contopt.sweep import provenance

    spec, rows = reference
    out = spec.parent / "out"
    now = provenance.current(out)
    for r in rows.values():
        assert {c: r[c] for c in provenance.COLUMNS} == now
        assert r["sweep_seed"] == 3
    versions = json.loads(now["package_versions"])
    assert {"python", "numpy", "mujoco"} <= set(versions)
    parts = sorted((out / "results").glob("part-*.parquet"))
    assert parts
    for p in parts:
        meta = json.loads(pq.read_schema(p).metadata[provenance.METADATA_KEY])
        assert meta["writer"] == now and meta["rows"] == [now]


def copy_out(reference: tuple[Path, dict[str, dict]], tmp_path: Path) -> tuple[Path, Path]:
    """A copy of the reference sweep's folder, and a sweep file one sample larger (so
    that a sweep on the copy has a run to make)."""
    import shutil

    spec, _ = reference
    out = tmp_path / "out"
    shutil.copytree(spec.parent / "out", out)
    return out, spec_file(tmp_path, samples=7)


def rewrite_rows(out: Path, change: Any) -> None:
    """Rewrite the dataset's rows through ``change(rows)`` (one part)."""
    from contopt.sweep.store import write_part

    rows = raw_parquet_rows(out)
    for p in (out / "results").glob("part-*.parquet"):
        p.unlink()
    change(rows)
    write_part(out, rows)


def test_resume_across_code_is_refused(
    reference: tuple[Path, dict[str, dict]], tmp_path: Path
) -> None:
    """Rows made by other code: a sweep with runs to make is refused before any cluster
    (the unreachable --scheduler is never tried), naming both codes; with no run to make
    the page is written and marks the two provenances."""
    out, bigger = copy_out(reference, tmp_path)

    def other_code(rows: list[dict[str, Any]]) -> None:
        for r in rows[: len(rows) // 2]:
            r["code_revision"], r["code_fingerprint"] = "0ld0ld0", "0.1.0+000000000000"

    rewrite_rows(out, other_code)
    before = sorted(p.name for p in (out / "results").iterdir())
    r = sweep(str(bigger), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1, r.stderr
    assert "resuming across code is refused: 6 rows" in r.stderr, r.stderr
    assert "0ld0ld0" in r.stderr and "0.1.0+000000000000" in r.stderr
    assert "cannot reach" not in r.stderr
    assert sorted(p.name for p in (out / "results").iterdir()) == before
    spec, _ = reference
    r = sweep(str(spec), "--out", str(out))  # nothing to run: the page, marked
    assert r.returncode == 0, r.stderr
    page = (out / "index.html").read_text()
    assert "Rows from more than one revision" in page and "<strong>different code</strong>" in page
    assert "0ld0ld0" in page


def test_resume_across_revisions_of_the_same_code_is_marked(tmp_path: Path) -> None:
    """Another git revision with the same code and packages is no refusal; other code,
    other packages and rows without provenance are."""
    from contopt.exceptions import ContoptError
    from contopt.sweep import provenance
    from contopt.sweep.spec import FolderMismatch

    now = provenance.current(tmp_path)
    same_code = [{"run_id": "a", **now, "code_revision": "1234567"}]
    provenance.check_resume(same_code, now, tmp_path)
    for bad in (
        {**now, "code_fingerprint": "0.1.0+ffffffffffff"},
        {**now, "package_versions": '{"numpy": "0.0.1"}'},
        {"run_id": "b"},
    ):
        with pytest.raises(FolderMismatch) as err:
            provenance.check_resume([*same_code, bad], now, tmp_path)
        assert isinstance(err.value, ContoptError) and err.value.argument == "code revision"
        assert err.value.got == now["code_fingerprint"]
    assert "no provenance recorded" in str(err.value)


def test_seed_other_than_the_folders_is_refused(
    reference: tuple[Path, dict[str, dict]], tmp_path: Path
) -> None:
    """A sweep file of another seed on a folder of rows: a contopt error naming the
    argument and both values, before anything is written (sweep.toml kept)."""
    from contopt.exceptions import ContoptError
    from contopt.sweep import provenance
    from contopt.sweep.spec import FolderMismatch

    out, _ = copy_out(reference, tmp_path)
    other = tmp_path / "seed4.toml"
    other.write_text(SWEEP.format(duration=0.6, samples=6).replace("seed = 3", "seed = 4"))
    toml_before = (out / "sweep.toml").read_text()
    for extra in ((), ("--plan",), ("--report-only",)):
        r = sweep(str(other), "--out", str(out), *extra)
        assert r.returncode == 2, r.stderr
        assert r.stderr.count("\n") == 1, r.stderr
        assert f"{other}: seed: expected 3" in r.stderr and "got 4" in r.stderr, r.stderr
    assert (out / "sweep.toml").read_text() == toml_before
    rows = read_rows(out, quiet=True).rows
    with pytest.raises(FolderMismatch) as err:
        provenance.check_seed(rows, 4, out, str(other))
    assert isinstance(err.value, ContoptError)
    assert (err.value.argument, err.value.folder, err.value.got) == ("seed", [3], 4)
    # rows written before the seed was recorded: the folder's sweep.toml says it
    for r in rows:
        r.pop("sweep_seed")
    with pytest.raises(FolderMismatch):
        provenance.check_seed(rows, 4, out, str(other))
    provenance.check_seed(rows, 3, out, str(other))


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
    }


def test_plan_writes_nothing(reference: tuple[Path, dict[str, dict]], tmp_path: Path) -> None:
    """--plan creates no folder; on a sweep's folder (a corrupt part included) it
    changes no file, moves none and creates none."""
    spec, _ = reference
    fresh = tmp_path / "fresh" / "out"
    r = sweep(str(spec), "--out", str(fresh), "--plan")
    assert r.returncode == 0, r.stderr
    assert not fresh.exists() and not fresh.parent.exists()
    out, bigger = copy_out(reference, tmp_path)
    bad = out / "results" / "part-00000000000000000001-1-000000.parquet"
    bad.write_bytes(b"not parquet")
    before = snapshot(out)
    r = sweep(str(bigger), "--out", str(out), "--plan")
    assert r.returncode == 0, r.stderr
    assert "unreadable part" in r.stderr
    assert snapshot(out) == before


@pytest.mark.parametrize("blocker", ["file", "loop"])
def test_unwritable_results_found_before_the_cluster(tmp_path: Path, blocker: str) -> None:
    """results/ a file, or a symbolic link to itself: one line naming it, before any
    cluster (the unreachable --scheduler is never tried)."""
    out = tmp_path / "out"
    out.mkdir()
    if blocker == "file":
        (out / "results").write_text("in the way")
    else:
        (out / "results").symlink_to(out / "results")
    spec = spec_file(tmp_path, samples=1)
    r = sweep(str(spec), "--out", str(out), "--scheduler", "tcp://127.0.0.1:1")
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot write the sweep's results" in r.stderr and "results" in r.stderr
    assert "cannot reach" not in r.stderr
    assert not (out / "sessions.jsonl").exists()


class _Interrupting:
    """A stand-in for a Dask client whose first call on the workers is interrupted."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc
        self.scheduler = type("S", (), {"address": "tcp://fake:1"})()

    def scheduler_info(self) -> dict[str, Any]:
        return {"workers": {"tcp://fake:2": {"nthreads": 1}}}

    def run(self, f: Any) -> Any:
        raise self.exc

    def cancel(self, futures: Any) -> None:
        pass


@pytest.mark.parametrize("signal_name", ["KeyboardInterrupt", "Terminated"])
def test_interrupted_session_is_recorded(tmp_path: Path, signal_name: str) -> None:
    from contopt.cli import Terminated
    from contopt.sweep.cli import read_sessions
    from contopt.sweep.run import execute

    spec = read_sweep(spec_file(tmp_path, samples=1))
    exc = KeyboardInterrupt() if signal_name == "KeyboardInterrupt" else Terminated()
    with pytest.raises(type(exc)):
        execute(spec, make_plan(spec), tmp_path, _Interrupting(exc), earlier=0, total=2)
    (s,) = read_sessions(tmp_path)
    assert s["interrupted"] is True and s["interrupted_by"] == signal_name
    assert s["done"] == 0 and s["code_fingerprint"]


def test_sigterm_session_is_recorded(tmp_path: Path) -> None:
    """SIGTERM as the cluster starts or runs: exit 143 and the session recorded."""
    from contopt.sweep.cli import read_sessions

    spec = spec_file(tmp_path, samples=2)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        sweep_command(str(spec), "--out", str(out), "--workers", "1"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/tmp",
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / "sessions.jsonl").exists():
        time.sleep(0.02)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    sessions = read_sessions(out)
    assert sessions and sessions[-1]["interrupted"] is True, sessions
    assert sessions[-1]["interrupted_by"] == "Terminated"


def test_page_says_where_the_rows_come_from(tmp_path: Path) -> None:
    from contopt.sweep import provenance
    from contopt.sweep.page import provenance_blocks

    now = provenance.current(tmp_path)
    (one,) = provenance_blocks([{"run_id": "a", **now}])
    assert now["code_revision"] in one.text and now["code_fingerprint"] in one.text
    (old,) = provenance_blocks([{"run_id": "a"}])
    assert old.text.startswith("The rows record no provenance")
    same_code = provenance_blocks([{**now}, {**now, "code_revision": "1234567"}])
    assert same_code[0].text == "Rows from more than one revision"
    assert "the same code under different revisions" in same_code[1].text
