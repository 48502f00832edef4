"""``contopt bench [what ...] [--out DIR] [--repeat N]``: timing benchmarks and their report.

Benchmarks (all measured in one run, with fixed seeds, BLAS limited to one thread):

* ``inverse`` (:mod:`contopt.bench.inverse`): the continuous inverse in its library
  form, the literal :math:`2^m` sum of eq. (7) and ``pinv(diag(h) J) diag(h)``,
  against the number k of partially active rows, for coupled and orthogonal rows;
* ``stack`` (:mod:`contopt.bench.stack`): one control step of every registered solver
  on the 7-joint stack (joint limits, a 3-row task, posture), velocity and torque level
  (timed in a watched child process, :mod:`contopt.bench.guard`, so that a solver that
  never returns is recorded as an error instead of stopping the benchmark);
* ``scaling``: the same against the number of joints (7 to 56);
* ``runs`` (:mod:`contopt.bench.runs`): whole simulated runs
  (:func:`contopt.sim.simulate`), timed the same way;
* ``peers`` (:mod:`contopt.bench.peers`): pink's and mink's ``solve_ik`` beside
  contopt's ``wqp-daqp`` on a matched IK problem (the same answer).

``stack`` and ``scaling`` also time external anchors (:mod:`contopt.bench.anchors`): the
bare lexicographic cascade on ``daqp.solve`` (DAQP's defaults on a regularised Hessian,
and with contopt's proximal settings), the same through ``qpsolvers.solve_qp``, and
DAQP's hierarchical mode in one call; each anchor's settings are printed, and its
answers are checked against ``hqp-daqp`` (an anchor that disagrees is flagged).

Each writes ``<out>/<name>.csv`` (long format), ``<name>.md`` and ``<name>.png``;
``<out>/README.md`` links them with the command, the date, the machine and the seed.
Absolute times depend on the machine (``OPENBLAS_CORETYPE`` slows numpy down): compare
ratios measured in one run.
"""

from __future__ import annotations

import datetime as _dt
import importlib.util
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from contopt.bench.common import BenchConfig, BenchResult, write_result
from contopt.exceptions import InputError, MissingDependency
from contopt.runtime.provenance import BASE_PACKAGES, machine_info
from contopt.runtime.threads import blas_threads
from contopt.solvers import backends

NAMES = ("inverse", "stack", "scaling", "transition", "runs", "peers")
DEFAULT = NAMES
TITLES = {
    "inverse": "continuous inverse: library vs literal 2^m vs pinv",
    "stack": "one control step of every solver, 7 joints",
    "scaling": "velocity step against the number of joints",
    "transition": "a continuous step against the rows in transition",
    "runs": "whole simulated runs",
    "peers": "pink and mink against wqp-daqp on a matched IK problem",
}


def _selected(what: Sequence[str]) -> list[str]:
    names = list(what) or list(DEFAULT)
    for name in names:
        if name not in NAMES:
            raise InputError("benchmark", f"one of {', '.join(NAMES)}", repr(name))
    return list(dict.fromkeys(names))


def _command(names: list[str], out: str, repeat: int | None, explicit: bool) -> str:
    cmd = "contopt bench" + ("".join(f" {n}" for n in names) if explicit else "")
    cmd += f" --out {out}"
    return cmd + (f" --repeat {repeat}" if repeat is not None else "")


def main(
    what: Sequence[str],
    out: str = "reports/bench",
    repeat: int | None = None,
    *,
    config: BenchConfig | None = None,
) -> int:
    """Run the benchmarks ``what`` (default: all).

    Parameters
    ----------
    what : sequence of str
        Names among ``inverse``, ``stack``, ``scaling``, ``transition``, ``runs``,
        ``peers``; empty for all.
    out : str
        Output folder (created).
    repeat : int, optional
        Timing repetitions per case (timed control steps for ``stack`` / ``scaling``);
        default: each benchmark's own.
    config : BenchConfig, optional
        Sizes and counts (default :class:`~contopt.bench.common.BenchConfig`); tests pass
        :meth:`BenchConfig.tiny`.

    Returns
    -------
    int
        0. Unknown names raise :class:`~contopt.exceptions.InputError` before anything runs.
    """
    names = _selected(what)
    if "runs" in names:
        _check_runs_dependencies()
    if "peers" in names:
        from contopt.bench.peers import _check

        _check()
    if repeat is not None and (not isinstance(repeat, int) or repeat < 1):
        raise InputError("--repeat", "an integer >= 1", repr(repeat))
    cfg = config or BenchConfig()
    folder = Path(out)
    date = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    command = _command(names, out, repeat, explicit=bool(what))
    header = [f"command: `{command}`", f"date: {date}", f"seed: {cfg.seed}"]
    ran: list[BenchResult] = []
    with blas_threads(cfg.blas_threads) as threads:
        header.append(f"BLAS threads while timing: {threads}")
        for name in names:
            res = _run_one(name, cfg, repeat)
            write_result(res, folder, header)
            ran.append(res)
    write_readme(folder, header, ran)
    print(f"\n(report: {folder / 'README.md'})")
    return 0


#: Modules the ``runs`` benchmark needs beside the others' (the simulation).
RUNS_NEED = ("mujoco", "pinocchio")


def _check_runs_dependencies() -> None:
    """Refuse ``runs`` before anything is timed when the simulation is not installed."""
    for module in RUNS_NEED:
        if importlib.util.find_spec(module) is None:
            raise MissingDependency("the runs benchmark", module, "sim")


def _run_one(name: str, cfg: BenchConfig, repeat: int | None) -> BenchResult:
    runner: Callable[[BenchConfig, int | None], BenchResult]
    if name == "runs":
        from contopt.bench.runs import run_runs as runner
    elif name == "peers":
        from contopt.bench.peers import run_peers as runner
    elif name == "inverse":
        from contopt.bench.inverse import run_inverse as runner
    elif name == "stack":
        from contopt.bench.stack import run_stack as runner
    elif name == "transition":
        from contopt.bench.transition import run_transition as runner
    else:
        from contopt.bench.stack import run_scaling as runner
    return runner(cfg, repeat)


def write_readme(folder: Path, header: list[str], ran: list[BenchResult]) -> Path:
    """``<folder>/README.md``: this run's benchmarks, the machine, and earlier results."""
    folder.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Benchmarks",
        "",
        *[f"- {h}" for h in header],
        f"- python: `{sys.executable}`",
        "",
        "Times are medians in microseconds after warm-up (time.perf_counter around each "
        "call). Absolute times depend on the machine and its load; compare ratios "
        "measured in one run.",
        "",
        "## This run",
        "",
    ]
    for res in ran:
        files = ", ".join(
            f"[{ext}]({res.name}.{ext})"
            for ext in ("md", "csv", "png")
            if (folder / f"{res.name}.{ext}").exists()
        )
        lines.append(f"- **{res.name}**: {res.title} ({files})")
        lines += [f"  - {n}" for n in res.notes]
    earlier = [n for n in NAMES if n not in {r.name for r in ran} and (folder / f"{n}.md").exists()]
    if earlier:
        lines += ["", "## From earlier runs in this folder (see each file for its date)", ""]
        lines += [f"- [{n}]({n}.md): {TITLES[n]}" for n in earlier]
    lines += ["", "## Machine", ""]
    packages = [*BASE_PACKAGES, *(d for s in backends.specs() for d in s.distributions)]
    lines += [f"- {k}: {v}" for k, v in machine_info(list(dict.fromkeys(packages))).items()]
    path = folder / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path
