"""Command line: ``contopt verify | bench | run | report | figure | sweep``.

Every failure ends with one line on stderr and a non-zero status: a usage error (2), a
contopt error such as a missing or malformed scenario file (2), a command whose optional
packages are not installed (2: the line names the extra that installs them, e.g.
``pip install contopt[sim]``), an interruption by Ctrl-C (130) or SIGTERM (143).
Outputs are written last (``metrics.json`` of a run, ``index.html`` of a report), so an
interrupted command leaves none that look complete.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn

from contopt.exceptions import ContoptError
from contopt.runtime import proxsuite_build
from contopt.runtime.signals import raised_within


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line (and a pointer to --help)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: The extra that installs what each command needs, and the modules it imports first:
#: a missing optional package raised while importing them (:data:`OPTIONAL`) ends the
#: command with one line naming the extra instead of a traceback.
NEEDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "verify": ("verify", ("contopt.verification.runner",)),
    "bench": ("bench", ("contopt.bench", "matplotlib")),
    "run": ("sim", ("contopt.sim",)),
    "report": ("report", ("contopt.report", "contopt.sim", "contopt.verification.runner")),
    "figure": ("report", ("contopt.report.traces", "matplotlib", "contopt.sim")),
    "sweep": ("sweep", ("contopt.sweep.cli", "distributed", "pyarrow", "matplotlib")),
}

#: The commands that simulate: their ProxQP runs use proxsuite's portable build, whose
#: answers do not depend on heap addresses (:mod:`contopt.runtime.proxsuite_build`),
#: unless ``CONTOPT_PROXSUITE_BUILD`` says otherwise. The bench keeps proxsuite's choice.
REPRODUCIBLE_PROXQP = frozenset({"run", "report", "sweep"})

#: Top-level modules of contopt's optional dependencies (an extra of ``pyproject.toml``).
OPTIONAL = frozenset(
    {
        "mujoco",
        "pinocchio",
        "tomli",
        "hypothesis",
        "matplotlib",
        "qpsolvers",
        "proxsuite",
        "osqp",
        "daqp",
        "quadprog",
        "piqp",
        "clarabel",
        "highspy",
        "scs",
        "cvxpy",
        "qpalm",
        "numba",
        "pink",
        "mink",
        "example_robot_data",  # a data package (robots extra): no module, files only
        "dask",
        "distributed",
        "pyarrow",
    }
)


class MissingExtra(Exception):
    """A command's optional package is not installed."""

    def __init__(self, module: str, extra: str) -> None:
        super().__init__(f"this command needs {module}: pip install contopt[{extra}]")


def import_needs(command: str) -> None:
    """Import the modules that ``command`` needs (:data:`NEEDS`).

    Raises
    ------
    MissingExtra
        One of them, or a module they import, is an optional package that is not
        installed (or does not import); other import errors propagate.
    """
    extra, modules = NEEDS[command]
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            top = (exc.name or "").partition(".")[0]
            if top not in OPTIONAL:
                raise
            raise MissingExtra(top, extra) from exc


class Terminated(BaseException):
    """SIGTERM received: unwinds like KeyboardInterrupt, so that nothing half-written
    is left looking complete."""


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


def _verify(args: argparse.Namespace) -> int:
    from contopt.verification.runner import run_verify

    return run_verify(out=args.out, profile=args.profile, robustness=args.robustness)


def _bench(args: argparse.Namespace) -> int:
    from contopt import bench

    return bench.main(args.what, out=args.out, repeat=args.repeat)


def _run(args: argparse.Namespace) -> int:
    """``contopt run``: simulate, write the outputs, print a one-line summary on stdout.

    A solver without the scenario's level prints a one-line message and returns 0 (the
    metrics record ``failed``); a missing scenario raises ScenarioError, which
    :func:`main` turns into a one-line error and a non-zero status.
    """
    from contopt.sim import load_scenario, simulate

    sc = load_scenario(args.scenario)
    if args.robot is not None:
        sc = sc.with_options(robot=args.robot)
    level = args.level or sc.level
    on = "" if args.robot is None else f"-{Path(args.robot).stem}"
    out = args.out or str(Path("runs") / f"{sc.name}{on}-{args.solver}-{level}")
    (Path(out) / "metrics.json").unlink(missing_ok=True)  # not complete until written again
    t0 = time.perf_counter()
    res = simulate(sc, args.solver, level, out, args.duration, progress=True)
    m = res.metrics
    wall = time.perf_counter() - t0
    if m["failed"] and m["steps"] == 0:
        print(
            f"contopt run {sc.name} --solver {args.solver}: not run: {m['failed']} "
            f"(metrics in {out})"
        )
        return 0
    status = "ok"
    robot = "" if args.robot is None else f" --robot {args.robot}"
    if m["diverged"]:
        status = f"diverged at t = {m['diverged_time']:.3f} s: {m['diverged_cause']}"
    elif m["failed"]:
        status = f"failed: {m['failed']}"
    print(
        f"contopt run {sc.name} --solver {args.solver} --level {level}{robot}: {status}; "
        f"final task error {_fmt(m['final_task_error'])}, max limit violation "
        f"{_fmt(m['max_limit_violation'])} rad, max command jump {_fmt(m['max_command_jump'])}, "
        f"{m['activation_switches']} switches, realtime x{_fmt(m['realtime_factor'])} "
        f"(controller {_fmt(m['controller_share'])}), {wall:.1f} s -> {out}"
    )
    return 0


def _fmt(x: Any) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def _report(args: argparse.Namespace) -> int:
    """``contopt report``; a ``--robot`` model file is read first, as ``contopt run``
    reads it, so that a file the engines cannot read is one line naming it (it would
    otherwise fail every run, each in its worker, and then the figures)."""
    from contopt import report

    if args.robot is not None:
        from contopt.robot.catalog import is_builtin, load_robot

        if not is_builtin(args.robot):
            try:
                load_robot(args.robot)
            except ContoptError as exc:
                raise ContoptError(f"--robot: {exc}") from exc
    return report.main_report(args)


def _sweep(args: argparse.Namespace) -> int:
    """``contopt sweep SPEC.toml --out DIR``: see :mod:`contopt.sweep.cli`."""
    from contopt.sweep.cli import main as sweep_main

    return sweep_main(args)


def _positive_seconds(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (v > 0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return v


def _figure(args: argparse.Namespace) -> int:
    """``contopt figure NAME --from DIR``: one figure of a report again, from its traces."""
    from contopt.report.traces import figure_names, rebuild_figure

    report = Path(args.source)
    if args.name == "list":
        print("\n".join(figure_names(report)))
        return 0
    path = rebuild_figure(args.name, report, None if args.out is None else Path(args.out))
    print(f"{path} (and {path.with_suffix('.pdf').name})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="contopt", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    v = sub.add_parser("verify", help="run the property suite and write its report")
    v.add_argument("--out", default="reports/verify", help="output folder (default reports/verify)")
    v.add_argument(
        "--profile",
        default=None,
        help="hypothesis profile: ci (default; deterministic), quick (10 examples, no "
        "shrinking: a preview) or thorough (400 random examples); default: $CONTOPT_PROFILE",
    )
    v.add_argument("--robustness", action="store_true", help="also run the robustness suite")
    v.set_defaults(func=_verify)

    b = sub.add_parser("bench", help="benchmarks (inverse, stack, scaling, runs)")
    b.add_argument("what", nargs="*", default=[], help="which benchmarks (default: all of them)")
    b.add_argument("--out", default="reports/bench", help="output folder (default reports/bench)")
    b.add_argument("--repeat", type=int, default=None, help="timing repetitions per case")
    b.set_defaults(func=_bench)

    r = sub.add_parser("run", help="simulate one scenario with one solver in MuJoCo")
    r.add_argument("scenario", help="built-in scenario name or path to a TOML file")
    r.add_argument("--solver", default="continuous")
    r.add_argument("--level", choices=["velocity", "torque"], default=None)
    r.add_argument("--out", default=None, help="output folder")
    r.add_argument("--duration", type=float, default=None, help="override the duration [s]")
    r.add_argument(
        "--robot",
        default=None,
        help="run on this robot: pa10, puma560, ur5 or an MJCF / URDF path (a scenario "
        "written for one robot refuses it)",
    )
    r.set_defaults(func=_run)

    rep = sub.add_parser("report", help="comparison report across scenarios and solvers")
    rep.add_argument("--scenarios", nargs="*", default=None)
    rep.add_argument(
        "--solvers",
        nargs="*",
        default=None,
        help="solver names, or 'all' for every available one (default: the paper's two laws "
        "and the QP baselines on the common backends)",
    )
    rep.add_argument("--level", nargs="*", choices=["velocity", "torque"], default=None)
    rep.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel worker processes (default: the number of cores)",
    )
    rep.add_argument(
        "--duration-scale",
        type=float,
        default=None,
        help="time scale of the scenarios (default 1: full length, the paper's claims; "
        "below 1 the verdicts are a preview; --quick: each scenario's own quick scale)",
    )
    rep.add_argument(
        "--timeout",
        type=_positive_seconds,
        default=None,
        help="safety net: a run taking more than this many seconds of wall time is stopped "
        "and is an error (the report exits 1); default: none, every run goes to its end",
    )
    rep.add_argument(
        "--robot",
        default=None,
        help="run on this robot (pa10, puma560, ur5 or an MJCF / URDF path): the portable "
        "scenarios and the robot's own",
    )
    rep.add_argument("--quick", action="store_true", help="short scenarios, main solvers")
    rep.add_argument("--out", default="reports/latest")
    rep.add_argument("--no-verify", action="store_true", help="skip the verification summary")
    rep.set_defaults(func=_report)

    fig = sub.add_parser(
        "figure", help="rebuild one figure of a report from its kept traces (no new run)"
    )
    fig.add_argument("name", help="figure name (its file stem), or 'list'")
    fig.add_argument("--from", dest="source", default="reports/latest", help="report folder")
    fig.add_argument(
        "--out",
        default=None,
        help="output folder (default: the report's redrawn/, never its own figures/)",
    )
    fig.set_defaults(func=_figure)

    from contopt.sweep.options import add_arguments as sweep_arguments  # argparse only

    sw = sub.add_parser(
        "sweep", help="statistical comparison of the laws over many drawn runs, on Dask"
    )
    sweep_arguments(sw)
    sw.set_defaults(func=_sweep)
    return p


def _with_nul(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str | None:
    """The first argument holding a NUL character, as a one-line message (no file name
    nor scenario name can hold one; the OS refuses it with a ValueError)."""
    sub = next(
        (
            a.choices[args.command]
            for a in parser._actions
            if isinstance(a, argparse._SubParsersAction) and args.command in a.choices
        ),
        None,
    )
    for action in [] if sub is None else sub._actions:
        value = getattr(args, action.dest, None)
        values = value if isinstance(value, list) else [value]
        bad = next((v for v in values if isinstance(v, str) and "\x00" in v), None)
        if bad is not None:
            name = action.option_strings[0] if action.option_strings else action.dest
            return f"{name}: expected no NUL character, got {bad!r}"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    nul = _with_nul(parser, args)
    if nul is not None:
        print(f"contopt {args.command}: error: {nul}", file=sys.stderr)
        return 2
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    try:
        try:
            if args.command in REPRODUCIBLE_PROXQP:
                os.environ.setdefault(proxsuite_build.ENV, "portable")
                proxsuite_build.select_build()  # and the worker processes, by inheritance
            import_needs(args.command)
            return int(args.func(args) or 0)
        except SystemError as exc:
            # a signal that landed inside any compiled kernel (the continuous law's, the
            # hqp cascade's, the visual task's): handled below as itself
            inner = raised_within(exc)
            if isinstance(inner, KeyboardInterrupt | Terminated):
                raise inner from None
            raise
    except (ContoptError, MissingExtra) as exc:
        print(f"contopt {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except OSError as exc:  # an output path that cannot be written, a file system error
        where = str(exc.filename) if exc.filename is not None else ""
        where = where if len(where) <= 120 else where[:117] + "..."
        what = exc.strerror or type(exc).__name__
        print(
            f"contopt {args.command}: error: {where + ': ' if where else ''}{what} "
            "(check --out and the paths given)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"contopt {args.command}: interrupted; outputs left incomplete", file=sys.stderr)
        return 130
    except Terminated:
        print(
            f"contopt {args.command}: terminated (SIGTERM); outputs left incomplete",
            file=sys.stderr,
        )
        return 143
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


if __name__ == "__main__":
    sys.exit(main())
