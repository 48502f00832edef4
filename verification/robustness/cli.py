"""Campaign 6 of the robustness suite: the command line, in real subprocesses.

Each case runs the ``contopt`` command through its launcher (:mod:`contopt_launch`, as
the installed entry point does; the arguments are passed as JSON, so that a NUL
character can be one) and checks what the user sees: the exit status, that stderr ends
with **one** line naming the problem (the file, the field and what was expected, for a
scenario file), and, for a command interrupted half-way, that no output is left looking
complete (a run's ``metrics.json``, a report's ``index.html``, both written last). A
well-formed short run is the control. The figure is the number of cases passed, with
each case's status, message and time.

The classes covered (:attr:`CliCase.kind`): usage errors, scenario files (missing,
malformed, not UTF-8, fields of the wrong type or value, overrides that the file's
checks refuse), names (unknown, 10,000 characters, a NUL), values (``--duration-scale``
0 or NaN), output paths (a file, a path under a file, ``/dev/null``, a read-only file
system), a report's cache (a stored run corrupted in five ways: made again, not
reused), the kept traces and table that ``contopt figure`` draws from (corrupted in 22
ways: one line naming the file), ``contopt sweep``'s scheduler address, sweep file,
session record and option values, and signals at every phase (SIGINT and SIGTERM while
starting, during the run, during a report and after the command ended; the first and
last are hit deterministically by a hook in the launched process).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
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
    files: Mapping[str, str | bytes] = field(default_factory=dict)
    kill_after: str | None = None
    absent: tuple[str, ...] = ()
    present: tuple[str, ...] = ()
    #: the class of input the case belongs to (the report groups by it)
    kind: str = "usage"
    #: the signal sent by ``kill_after`` or ``phase``
    signal_name: str = "SIGTERM"
    #: ``"starting"``: the signal is sent when ``contopt.cli`` is imported; ``"ended"``:
    #: once the command has returned (a hook in the launched process)
    phase: str | None = None
    #: commands run first, each of which must exit 0 (a report whose cache is corrupted)
    prepare: tuple[tuple[str, ...], ...] = ()
    #: files (globs in the case's folder) overwritten after ``prepare``
    corrupt: dict[str, str | bytes] = field(default_factory=dict)
    #: substrings that stdout or stderr must hold (in any case, also a successful one)
    output_has: tuple[str, ...] = ()


#: What the launched process runs: the launcher, with the arguments from JSON and the
#: optional hooks of :attr:`CliCase.phase`.
_RUNNER = r"""
import importlib.abc, json, os, signal, sys, time
spec = json.loads(sys.argv[1])
sig = getattr(signal, spec["signal"])
if spec["phase"] == "starting":
    class Hook(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "contopt.cli":
                sys.meta_path.remove(self)
                os.kill(os.getpid(), sig)
            return None
    sys.meta_path.insert(0, Hook())
sys.argv = ["contopt", *spec["argv"]]
import contopt_launch
if spec["phase"] == "ended":  # in the launcher's last step, after the command returned
    end, calls = contopt_launch._end, []
    def _end(status, line=None):
        if not calls:
            calls.append(status)
            os.kill(os.getpid(), sig)
            time.sleep(10)
        end(status, line)
    contopt_launch._end = _end
contopt_launch.main()
"""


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
            kind="scenario file",
        ),
        CliCase("unknown scenario name", ("run", "exp9"), 2, ("exp9", "built-in"), kind="names"),
        CliCase(
            "malformed TOML",
            ("run", "{dir}/broken.toml"),
            2,
            ("broken.toml", "TOML"),
            files={"broken.toml": 'level = "velocity"\nduration = [\n'},
            kind="scenario file",
        ),
        CliCase(
            "field of the wrong type",
            ("run", "{dir}/typed.toml"),
            2,
            ("typed.toml", "duration", "expected a finite number", "long"),
            files={"typed.toml": bad_type},
            kind="scenario file",
        ),
        CliCase(
            "unknown task kind",
            ("run", "{dir}/kind.toml"),
            2,
            ("kind.toml", "stack[1].kind", "expected one of", "visul"),
            files={"kind.toml": bad_kind},
            kind="scenario file",
        ),
        CliCase(
            "unknown field",
            ("run", "{dir}/field.toml"),
            2,
            ("field.toml", "colour", "unknown field"),
            files={"field.toml": bad_field},
            kind="scenario file",
        ),
        CliCase(
            "out-of-range value",
            ("run", "{dir}/gain.toml"),
            2,
            ("gain.toml", "stack[1].gain", "> 0"),
            files={"gain.toml": bad_gain},
            kind="scenario file",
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
            kind="signals",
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
            kind="signals",
        ),
        CliCase(
            "control: a short run",
            ("run", "exp1", "--duration", "0.05", "--out", "{dir}/ok"),
            0,
            present=("ok/metrics.json", "ok/trace.npz"),
            kind="control",
        ),
    ]
    out += _path_cases() + _cache_cases() + _signal_cases() + _figure_cases() + _sweep_cases()
    if full:
        return out
    keep = {
        "unknown flag",
        "field of the wrong type",
        "run killed half-way",
        "scenario file not UTF-8",
        "--out is /dev/null",
        "cache: truncated trace.npz",
        "SIGINT after the command ended",
        "figure: trace.npz truncated",
        "sweep: scheduler without a port",
    }
    return [c for c in out if c.name in keep]


_SHORT = ("--duration", "0.01")


def _path_cases() -> list[CliCase]:
    """Encodings, names, values, overrides and output paths (issue: a traceback came out
    of each)."""
    return [
        CliCase(
            "scenario file not UTF-8",
            ("run", "{dir}/latin.toml", *_SHORT),
            2,
            ("latin.toml", "UTF-8"),
            files={"latin.toml": b'description = "\xff\xfe"\n'},
            kind="scenario file",
        ),
        CliCase(
            "override the file refuses",
            ("run", "exp1:servo_gain=1e9", *_SHORT),
            2,
            ("gain",),
            kind="scenario file",
        ),
        CliCase(
            "scenario name of 10,000 characters", ("run", "x" * 10_000), 2, ("4096",), kind="names"
        ),
        CliCase("scenario name with a NUL", ("run", "exp\x001"), 2, ("NUL",), kind="names"),
        CliCase(
            "duration scale 0",
            ("report", "--quick", "--no-verify", "--duration-scale", "0", "--out", "{dir}/r"),
            2,
            ("duration_scale",),
            kind="values",
        ),
        CliCase(
            "duration scale NaN",
            ("report", "--quick", "--no-verify", "--duration-scale", "nan", "--out", "{dir}/r"),
            2,
            ("duration_scale",),
            kind="values",
        ),
        CliCase(
            "--out is a file",
            ("run", "exp1", *_SHORT, "--out", "{dir}/afile"),
            2,
            ("Not a directory",),
            files={"afile": ""},
            kind="output paths",
        ),
        CliCase(
            "--out under a file",
            ("run", "exp1", *_SHORT, "--out", "{dir}/afile/sub"),
            2,
            ("Not a directory",),
            files={"afile": ""},
            kind="output paths",
        ),
        CliCase(
            "--out is /dev/null",
            ("run", "exp1", *_SHORT, "--out", "/dev/null"),
            2,
            ("/dev/null",),
            kind="output paths",
        ),
        CliCase(
            "--out on a read-only file system",
            ("run", "exp1", *_SHORT, "--out", "/proc/contopt-run"),
            2,
            ("/proc/contopt-run",),
            kind="output paths",
        ),
        CliCase(
            "report --out is a file",
            ("report", "--quick", "--no-verify", "--out", "{dir}/afile"),
            2,
            ("afile", "check --out"),
            files={"afile": ""},
            kind="output paths",
        ),
    ]


_REPORT = (
    "report",
    "--no-verify",
    "--scenarios",
    "exp1",
    "--solvers",
    "pinv",
    "--level",
    "velocity",
    "--duration-scale",
    "0.05",
    "--out",
    "{dir}/rep",
)

#: A stored run spoilt in each of the ways the issue found reused or fatal.
_CORRUPTIONS: dict[str, tuple[str, str | bytes]] = {
    "metrics.json holding []": ("metrics.json", "[]"),
    "metrics.json holding {}": ("metrics.json", "{}"),
    "truncated trace.npz": ("trace.npz", b"PK\x03\x04truncated"),
    "empty trace.npz": ("trace.npz", b""),
    "truncated trace_meta.json": ("trace_meta.json", '{"trunc'),
}


def _cache_cases() -> list[CliCase]:
    """A report made, one stored run corrupted, the report made again: exit 0 and the
    run made again (``0 reused``), not reused nor a traceback."""
    return [
        CliCase(
            f"cache: {name}",
            _REPORT,
            0,
            prepare=(_REPORT,),
            corrupt={f"rep/runs/*/{file}": data},
            present=("rep/index.html",),
            output_has=("(1 runs, 0 reused",),
            kind="report cache",
        )
        for name, (file, data) in _CORRUPTIONS.items()
    ]


_RUN = "traces/exp1_velocity_pinv-0"


def figure_report() -> dict[str, str | bytes]:
    """A small report folder that ``contopt figure`` draws from: ``metrics.csv`` and one
    kept trace (exp1 at velocity level, pinv; 40 steps of made-up numbers)."""
    import io

    import numpy as np

    T, n = 40, 7
    t = np.linspace(0.0, 0.4, T)
    wave = np.sin(np.outer(t, np.arange(1, n + 1)))
    arrays = {
        "t": t,
        "q": 0.5 * wave,
        "dq": wave,
        "command": wave,
        "task_error": np.abs(wave[:, :3]) + 1e-6,
        "activations": np.clip(np.hstack([wave, -wave]), 0.0, 1.0),
        "step_time": np.full(T, 1e-4),
        "solve_time": np.full(T, 5e-5),
        "obstacle_distance": np.zeros((T, 0)),
    }
    joints = [f"J{j + 1}" for j in range(n)]
    meta: dict[str, Any] = {
        "scenario": "exp1",
        "solver": "pinv",
        "level": "velocity",
        "joint_names": joints,
        "level_names": ["joint_limits", "visual", "posture"],
        "row_names": [f"{j}_min" for j in joints] + [f"{j}_max" for j in joints],
        "q_min": [-2.0] * n,
        "q_max": [2.0] * n,
        "buffer": None,
        "obstacle_pairs": None,
        "events": {"move_target": [], "force": []},
        "command_unit": "rad/s",
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    csv_text = (
        "scenario,level,solver,failed,diverged,duration,time_scale,run_folder\n"
        f"exp1,velocity,pinv,,false,0.4,0.04,{_RUN}\n"
    )
    return {
        "rep/metrics.csv": csv_text,
        f"rep/{_RUN}/trace.npz": buf.getvalue(),
        f"rep/{_RUN}/trace_meta.json": json.dumps(meta),
    }


def figure_corruptions() -> dict[str, tuple[str, str | bytes]]:
    """The report folder of :func:`figure_report` spoilt in each way the fuzz campaign
    found to end ``contopt figure`` in a traceback: name -> (file, its new content)."""
    import io

    import numpy as np

    good = figure_report()
    raw = good[f"rep/{_RUN}/trace.npz"]
    assert isinstance(raw, bytes)
    npz = raw
    meta = json.loads(good[f"rep/{_RUN}/trace_meta.json"])
    with np.load(io.BytesIO(npz)) as z:
        arrays = {k: z[k] for k in z.files}

    def archive(**change: Any) -> bytes:
        out = io.BytesIO()
        np.savez(out, **{k: v for k, v in {**arrays, **change}.items() if v is not None})
        return out.getvalue()

    def described(**change: Any) -> str:
        return json.dumps({k: v for k, v in {**meta, **change}.items() if v is not ...})

    one = io.BytesIO()
    np.save(one, arrays["q"])
    trace, meta_file = f"rep/{_RUN}/trace.npz", f"rep/{_RUN}/trace_meta.json"
    header = "scenario,level,solver,failed,diverged,duration,time_scale,run_folder\n"
    return {
        "trace.npz truncated": (trace, npz[: len(npz) // 2]),
        "trace.npz empty": (trace, b""),
        "trace.npz binary garbage": (trace, bytes(range(256)) * 8),
        "trace.npz one array (.npy)": (trace, one.getvalue()),
        "trace.npz without q": (trace, archive(q=None)),
        "trace.npz q of strings": (trace, archive(q=np.array(["a"] * 40))),
        "trace.npz q of one dimension": (trace, archive(q=np.zeros(40))),
        "trace.npz t shorter than q": (trace, archive(t=np.zeros(10))),
        "trace.npz object array": (trace, archive(q=np.array([None] * 40, dtype=object))),
        "trace_meta.json truncated": (meta_file, described()[:50]),
        "trace_meta.json a list": (meta_file, "[1, 2]"),
        "trace_meta.json binary garbage": (meta_file, b"\xff\xfe\x00garbage"),
        "trace_meta.json without q_min": (meta_file, described(q_min=...)),
        "trace_meta.json q_max too short": (meta_file, described(q_max=[1.0])),
        "trace_meta.json joint_names a number": (meta_file, described(joint_names=3)),
        "trace_meta.json events without times": (
            meta_file,
            described(events={"move_target": [{}], "force": []}),
        ),
        "metrics.csv empty": ("rep/metrics.csv", ""),
        "metrics.csv header only": ("rep/metrics.csv", header),
        "metrics.csv binary garbage": ("rep/metrics.csv", b"\x00\xff\xfe" * 40),
        "metrics.csv without the solver column": (
            "rep/metrics.csv",
            f"scenario,level,run_folder\nexp1,velocity,{_RUN}\n",
        ),
        "metrics.csv duration not a number": (
            "rep/metrics.csv",
            header + f"exp1,velocity,pinv,,false,long,0.04,{_RUN}\n",
        ),
        "metrics.csv a short row": ("rep/metrics.csv", header + "exp1,velocity\n"),
    }


#: What each corruption's message must name (the file; the field where there is one).
_FIGURE_EXPECT = {"q_min": "q_min", "q_max": "q_max", "joint_names": "joint_names"}


def _figure_cases() -> list[CliCase]:
    """``contopt figure`` on a report whose kept trace or table is corrupt: one line
    naming the file, status 2; the intact report is the control."""
    good = figure_report()
    argv = ("figure", "exp1-velocity-joints", "--from", "{dir}/rep", "--out", "{dir}/fig")
    out = [
        CliCase(
            "figure: control",
            argv,
            0,
            files=good,
            present=("fig/exp1-velocity-joints.png",),
            kind="figure traces",
        )
    ]
    for name, (file, data) in figure_corruptions().items():
        words = [w for k, w in _FIGURE_EXPECT.items() if k in name]
        out.append(
            CliCase(
                f"figure: {name}",
                argv,
                2,
                (Path(file).name, *words),
                files={**good, file: data},
                absent=("fig/exp1-velocity-joints.png",),
                kind="figure traces",
            )
        )
    return out


_SWEEP = """name = "tiny"
scenario = "exp1"
duration = 0.05
samples = {samples}
seed = {seed}
solvers = ["pinv"]

[draw]
gain.visual = {{kind = "uniform", low = 0.8, high = 1.2}}
"""


def _sweep_cases() -> list[CliCase]:
    """``contopt sweep``: the scheduler's address, the sweep file's seed and size, its
    folder's session record, the options' values (issue 26: tracebacks, a wait of 32 s
    that blamed --out, a plan that never ended, values accepted silently)."""
    spec = {"tiny.toml": _SWEEP.format(samples=1, seed=1)}
    run = ("sweep", "{dir}/tiny.toml", "--out", "{dir}/sw")
    cases = [
        ("scheduler without a port", ("--scheduler", "127.0.0.1"), ("--scheduler", "PORT")),
        ("scheduler ftp://", ("--scheduler", "ftp://127.0.0.1:8786"), ("--scheduler", "tcp")),
        ("scheduler http://", ("--scheduler", "http://127.0.0.1:8787"), ("dashboard",)),
        (
            "scheduler unreachable",
            ("--scheduler", "tcp://127.0.0.1:1"),
            ("--scheduler tcp://127.0.0.1:1", "cannot reach"),
        ),
        ("--workers 0", ("--workers", "0"), ("--workers", ">= 1")),
        ("--flush-seconds nan", ("--flush-seconds", "nan"), ("--flush-seconds", "finite")),
        ("--flush-seconds -1", ("--flush-seconds", "-1"), ("--flush-seconds",)),
        ("--flush-seconds inf", ("--flush-seconds", "inf"), ("--flush-seconds",)),
        ("--connect-timeout 0", ("--connect-timeout", "0"), ("--connect-timeout",)),
    ]
    out = [
        CliCase(f"sweep: {name}", (*run, *extra), 2, expect, files=spec, kind="sweep")
        for name, extra, expect in cases
    ]
    out += [
        CliCase(
            "sweep: seed = -1",
            (*run, "--plan"),
            2,
            ("tiny.toml", "seed", ">= 0"),
            files={"tiny.toml": _SWEEP.format(samples=1, seed=-1)},
            kind="sweep",
        ),
        CliCase(
            "sweep: 10^10 samples",
            (*run, "--plan"),
            2,
            ("tiny.toml", "samples", "at most"),
            files={"tiny.toml": _SWEEP.format(samples=10**10, seed=1)},
            kind="sweep",
        ),
        CliCase(
            "sweep: sessions.jsonl not UTF-8",
            (*run, "--plan"),
            2,
            ("sessions.jsonl", "UTF-8"),
            files={
                **spec,
                "sw/sweep.toml": spec["tiny.toml"],
                "sw/sessions.jsonl": b"\xff\xfe{}\n",
            },
            kind="sweep",
        ),
        CliCase(
            "sweep: sweep file path with a NUL",
            ("sweep", "{dir}/ti\x00ny.toml", "--plan"),
            2,
            ("spec", "NUL"),
            kind="names",
        ),
        CliCase(
            "sweep: --out with a NUL",
            ("sweep", "{dir}/tiny.toml", "--plan", "--out", "{dir}/s\x00w"),
            2,
            ("--out", "NUL"),
            files=spec,
            kind="names",
        ),
        CliCase(
            "report --robot: a file MuJoCo cannot read",
            ("report", "--quick", "--no-verify", "--robot", "{dir}/bad.xml", "--out", "{dir}/r"),
            2,
            ("--robot", "bad.xml", "MJCF"),
            files={"bad.xml": "<mujoco><bad\n"},
            absent=("r",),
            kind="values",
        ),
    ]
    return out


def _signal_cases() -> list[CliCase]:
    """SIGINT and SIGTERM at each phase: one line and status 130 / 143."""
    words = {"SIGINT": (130, "interrupted"), "SIGTERM": (143, "terminated")}
    out = []
    for sig, (status, word) in words.items():
        out += [
            CliCase(
                f"{sig} while starting",
                ("run", "exp1", "--out", "{dir}/run"),
                status,
                (word, "while starting"),
                phase="starting",
                signal_name=sig,
                absent=("run/metrics.json",),
                kind="signals",
            ),
            CliCase(
                f"{sig} after the command ended",
                ("run", "exp1", *_SHORT, "--out", "{dir}/run"),
                status,
                (word, "after the command ended"),
                phase="ended",
                signal_name=sig,
                present=("run/metrics.json",),
                kind="signals",
            ),
        ]
    out.append(
        CliCase(
            "SIGINT during the run",
            ("run", "exp1", "--out", "{dir}/run"),
            130,
            ("interrupted", "outputs left incomplete"),
            kill_after="t = 1.00 /",
            signal_name="SIGINT",
            absent=("run/metrics.json",),
            kind="signals",
        )
    )
    return out


def _messages(stderr: str) -> list[str]:
    """The lines of stderr that are messages (not progress, not native exit noise)."""
    lines = re.split(r"[\r\n]+", stderr)
    return [ln for ln in lines if not _PROGRESS.search(ln) and not _FOREIGN_NOISE.search(ln)]


def run_cli_case(case: CliCase, timeout_s: float = 120.0) -> dict[str, Any]:
    """Run one case in a fresh folder; return what happened and whether it is right."""
    with tempfile.TemporaryDirectory(prefix="contopt-cli-") as tmp:
        folder = Path(tmp)
        _write(folder, case.files)
        problems = []
        t0 = time.perf_counter()
        for argv in case.prepare:
            prep = subprocess.run(
                _command(case, argv, tmp, phase=None),
                cwd=tmp,
                env=_ENV,
                capture_output=True,
                timeout=timeout_s,
            )
            if prep.returncode != 0:
                problems.append(f"preparation {' '.join(argv)} ended with {prep.returncode}")
        for pattern, data in case.corrupt.items():
            hits = sorted(folder.glob(pattern))
            if not hits:
                problems.append(f"nothing to corrupt at {pattern}")
            _write(folder, {str(h.relative_to(folder)): data for h in hits})
        out_path = folder / ".stdout"
        with out_path.open("wb") as out_fh:
            proc = subprocess.Popen(
                _command(case, case.argv, tmp, case.phase),
                cwd=tmp,
                env=_ENV,
                stdout=out_fh,
                stderr=subprocess.PIPE,
                start_new_session=True,  # a timed-out case is killed with its workers
            )
            sig = getattr(signal, case.signal_name)
            stderr, killed = _collect(proc, case.kill_after, timeout_s, sig)
        stdout = out_path.read_text(errors="replace")
        seconds = time.perf_counter() - t0
        msgs = _messages(stderr)
        last = msgs[-1] if msgs else ""
        for text in case.output_has:
            if text not in stdout + stderr:
                problems.append(f"the output lacks {text!r}")
        if "Traceback" in stderr:
            problems.append("a traceback on stderr")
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
            "kind": case.kind,
            "command": "contopt " + " ".join(_shown(a) for a in case.argv),
            "status": proc.returncode,
            "expected_status": case.status,
            "message": last,
            "message_lines": len(msgs),
            "stdout_lines": len(stdout.splitlines()),
            "seconds": seconds,
            "ok": not problems,
            "problems": problems,
        }


_ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "MUJOCO_GL": "disable"}


def _write(folder: Path, files: Mapping[str, str | bytes]) -> None:
    for rel, data in files.items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_text(data)


def _command(case: CliCase, argv: tuple[str, ...], tmp: str, phase: str | None) -> list[str]:
    """The launched process: :data:`_RUNNER` with the case's arguments as JSON."""
    spec = {
        "argv": [a.replace("{dir}", tmp) for a in argv],
        "signal": case.signal_name,
        "phase": phase,
    }
    return [sys.executable, "-c", _RUNNER, json.dumps(spec)]


def _shown(arg: str) -> str:
    """An argument as the report shows it (a NUL escaped, a long one cut)."""
    arg = arg.replace("\x00", "\\x00")
    return arg if len(arg) <= 40 else f"{arg[:12]}...({len(arg)} characters)"


def _collect(
    proc: subprocess.Popen[bytes],
    kill_after: str | None,
    timeout_s: float,
    sig: int = signal.SIGTERM,
) -> tuple[str, bool]:
    """Read stderr to the end, sending ``sig`` once ``kill_after`` shows in it."""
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
            proc.send_signal(sig)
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
