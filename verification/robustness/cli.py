"""Campaign 6 of the robustness suite: the command line, in real subprocesses.

Each case runs ``python -m contopt.cli ...`` as a user would and checks what the user
sees: the exit status, that stderr ends with **one** line naming the problem (the
file, the field and what was expected, for a scenario file), and, for a command
interrupted half-way by SIGTERM, that no output is left looking complete (a run's
``metrics.json``, a report's ``index.html``, both written last). A well-formed short
run is the control. The figure is the number of cases passed, with each case's status,
message and time.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

_PROGRESS = re.compile(r"(: t = [0-9.]+ / [0-9.]+ s \(wall)|(\[[#.]+\] *\d+/\d+)|^\s*$")
#: Lines some native libraries print at interpreter exit (nanobind's leak report of
#: proxsuite): not contopt's messages, and not counted.
_FOREIGN_NOISE = re.compile(r"nanobind|leaked (function|type|instance)|skipped remainder|refleaks")


@dataclass(frozen=True)
class CliCase:
    """One command line and what it must give.

    ``files`` are written into the case's folder before the command runs (``{dir}`` in
    ``argv`` is that folder); ``expect`` are substrings the error line must hold;
    ``kill_after`` (a substring of stderr) sends SIGTERM once it shows; ``absent`` are
    files that must not exist afterwards, ``present`` files that must.
    """

    name: str
    argv: tuple[str, ...]
    status: int
    expect: tuple[str, ...] = ()
    files: dict[str, str] = field(default_factory=dict)
    kill_after: str | None = None
    absent: tuple[str, ...] = ()
    present: tuple[str, ...] = ()


def _scenario_text(edit: Callable[[str], str]) -> str:
    from contopt.sim.scenario import scenario_dir

    return edit((scenario_dir() / "exp1.toml").read_text(encoding="utf-8"))


def cases(full: bool = True) -> list[CliCase]:
    """The catalogue; ``full=False`` keeps one case of each kind (for the tests)."""
    bad_type = _scenario_text(lambda s: s.replace("duration = 10.0", 'duration = "long"'))
    bad_kind = _scenario_text(lambda s: s.replace('kind = "visual"', 'kind = "visul"'))
    bad_field = _scenario_text(lambda s: s + '\ncolour = "red"\n')
    bad_gain = _scenario_text(lambda s: s.replace("gain = 1.0", "gain = -1.0"))
    out = [
        CliCase("unknown flag", ("run", "exp1", "--bogus"), 2, ("--bogus",)),
        CliCase("unknown command", ("frobnicate",), 2, ("frobnicate",)),
        CliCase("bad flag value", ("report", "--jobs", "two"), 2, ("--jobs", "two")),
        CliCase("bad level", ("run", "exp1", "--level", "force"), 2, ("--level",)),
        CliCase(
            "missing scenario file",
            ("run", "{dir}/nowhere.toml"),
            2,
            ("nowhere.toml", "not found"),
        ),
        CliCase("unknown scenario name", ("run", "exp9"), 2, ("exp9", "built-in")),
        CliCase(
            "malformed TOML",
            ("run", "{dir}/broken.toml"),
            2,
            ("broken.toml", "TOML"),
            files={"broken.toml": 'level = "velocity"\nduration = [\n'},
        ),
        CliCase(
            "field of the wrong type",
            ("run", "{dir}/typed.toml"),
            2,
            ("typed.toml", "duration", "expected a finite number", "long"),
            files={"typed.toml": bad_type},
        ),
        CliCase(
            "unknown task kind",
            ("run", "{dir}/kind.toml"),
            2,
            ("kind.toml", "stack[1].kind", "expected one of", "visul"),
            files={"kind.toml": bad_kind},
        ),
        CliCase(
            "unknown field",
            ("run", "{dir}/field.toml"),
            2,
            ("field.toml", "colour", "unknown field"),
            files={"field.toml": bad_field},
        ),
        CliCase(
            "out-of-range value",
            ("run", "{dir}/gain.toml"),
            2,
            ("gain.toml", "stack[1].gain", "> 0"),
            files={"gain.toml": bad_gain},
        ),
        CliCase(
            "unknown solver",
            ("run", "exp1", "--solver", "nosuch", "--out", "{dir}/run"),
            2,
            ("nosuch",),
        ),
        CliCase(
            "run killed half-way",
            ("run", "exp1", "--out", "{dir}/run"),
            143,
            ("terminated",),
            files={"run/metrics.json": "{}\n"},  # a stale one from an earlier run
            kill_after="t = 1.00 /",
            absent=("run/metrics.json",),
        ),
        CliCase(
            "report killed half-way",
            (
                "report",
                "--no-verify",
                "--scenarios",
                "exp1",
                "--solvers",
                "continuous",
                "pinv",
                "--level",
                "velocity",
                "--duration-scale",
                "1",
                "--out",
                "{dir}/rep",
            ),
            143,
            ("terminated",),
            kill_after="exp1 velocity",
            absent=("rep/index.html", "rep/report.md"),
        ),
        CliCase(
            "control: a short run",
            ("run", "exp1", "--duration", "0.05", "--out", "{dir}/ok"),
            0,
            present=("ok/metrics.json", "ok/trace.npz"),
        ),
    ]
    if full:
        return out
    keep = {"unknown flag", "field of the wrong type", "run killed half-way"}
    return [c for c in out if c.name in keep]


def _messages(stderr: str) -> list[str]:
    """The lines of stderr that are messages (not progress, not native exit noise)."""
    lines = re.split(r"[\r\n]+", stderr)
    return [ln for ln in lines if not _PROGRESS.search(ln) and not _FOREIGN_NOISE.search(ln)]


def run_cli_case(case: CliCase, timeout_s: float = 120.0) -> dict[str, Any]:
    """Run one case in a fresh folder; return what happened and whether it is right."""
    with tempfile.TemporaryDirectory(prefix="contopt-cli-") as tmp:
        folder = Path(tmp)
        for rel, text in case.files.items():
            p = folder / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
        argv = [a.replace("{dir}", tmp) for a in case.argv]
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "MUJOCO_GL": "disable"}
        t0 = time.perf_counter()
        out_path = folder / ".stdout"
        with out_path.open("wb") as out_fh:
            proc = subprocess.Popen(
                [sys.executable, "-m", "contopt.cli", *argv],
                cwd=tmp,
                env=env,
                stdout=out_fh,
                stderr=subprocess.PIPE,
                start_new_session=True,  # a timed-out case is killed with its workers
            )
            stderr, killed = _collect(proc, case.kill_after, timeout_s)
        stdout = out_path.read_text(errors="replace")
        seconds = time.perf_counter() - t0
        msgs = _messages(stderr)
        last = msgs[-1] if msgs else ""
        problems = []
        if proc.returncode != case.status:
            problems.append(f"exit status {proc.returncode}, expected {case.status}")
        if case.status != 0:
            if len(msgs) != 1:
                problems.append(f"{len(msgs)} message lines on stderr, expected 1")
            missing = [e for e in case.expect if e not in last]
            if missing:
                problems.append(f"message lacks {missing}")
        if case.kill_after is not None and not killed:
            problems.append(f"never showed {case.kill_after!r} before it ended")
        for rel in case.absent:
            if (folder / rel).exists():
                problems.append(f"{rel} left behind")
        for rel in case.present:
            if not (folder / rel).exists():
                problems.append(f"{rel} missing")
        return {
            "case": case.name,
            "command": "contopt " + " ".join(case.argv),
            "status": proc.returncode,
            "expected_status": case.status,
            "message": last,
            "message_lines": len(msgs),
            "stdout_lines": len(stdout.splitlines()),
            "seconds": seconds,
            "ok": not problems,
            "problems": problems,
        }


def _collect(
    proc: subprocess.Popen[bytes], kill_after: str | None, timeout_s: float
) -> tuple[str, bool]:
    """Read stderr to the end, sending SIGTERM once ``kill_after`` shows in it."""
    assert proc.stderr is not None
    fd = proc.stderr.fileno()
    os.set_blocking(fd, False)
    buf = b""
    killed = False
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            chunk = b""
        buf += chunk
        if kill_after is not None and not killed and kill_after.encode() in buf:
            proc.send_signal(signal.SIGTERM)
            killed = True
        if not chunk and proc.poll() is not None:
            try:
                while rest := os.read(fd, 65536):
                    buf += rest
            except BlockingIOError:
                pass
            break
        if time.monotonic() > deadline:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            buf += b"\n(case timed out)\n"
            break
        if not chunk:
            time.sleep(0.02)
    proc.stderr.close()
    return buf.decode(errors="replace"), killed


def cli_campaign(full: bool = True, timeout_s: float = 120.0) -> dict[str, Any]:
    """Every case of :func:`cases`, one subprocess each."""
    t0 = time.perf_counter()
    rows = [run_cli_case(c, timeout_s) for c in cases(full)]
    return {
        "cases": len(rows),
        "passed": sum(r["ok"] for r in rows),
        "rows": rows,
        "seconds": time.perf_counter() - t0,
        "ok": all(r["ok"] for r in rows),
    }
