"""The options of ``contopt sweep``, declared without importing the sweep's machinery
(the command line builds its parser on a core install too, where Dask, pyarrow and the
simulation may be absent)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``contopt sweep`` (and ``python -m contopt.sweep``)."""
    p.add_argument("spec", help="sweep file (TOML; see contopt/sweep/sweeps/ for examples)")
    p.add_argument("--out", default=None, help="output folder (default reports/sweeps/NAME)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of an existing Dask scheduler (tcp://host:8786); default: a "
        "LocalCluster on this machine",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="LocalCluster worker processes, one thread each (default: the number of cores)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in --out (which must hold one); running the same command "
        "again does the same",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="also run again the runs recorded 'error' or 'lost' (default: kept as results)",
    )
    p.add_argument(
        "--plan",
        action="store_true",
        help="print the plan, what is missing and a 10,000-run projection; run nothing",
    )
    p.add_argument("--report-only", action="store_true", help="write the page; run nothing")
    p.add_argument("--no-report", action="store_true", help="do not write the page")
    p.add_argument(
        "--flush-seconds",
        type=float,
        default=1.0,
        help="longest a finished run's row waits before it is written (default 1 s)",
    )
    return p


def build_parser() -> argparse.ArgumentParser:
    return add_arguments(
        argparse.ArgumentParser(
            prog="contopt sweep", description="statistical comparison of control laws"
        )
    )
