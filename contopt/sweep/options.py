"""The options of ``contopt sweep``, declared without importing the sweep's machinery
(the command line builds its parser on a core install too, where Dask, pyarrow and the
simulation may be absent)."""

from __future__ import annotations

import argparse
import math

#: Schemes of Dask's comms that reach a scheduler in another process
#: (``distributed.comm.registry``: ``inproc`` also, but within one process only).
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")

#: The default of ``--connect-timeout`` [s].
CONNECT_TIMEOUT = 10.0


def scheduler_address(text: str) -> str:
    """``--scheduler``: ``SCHEME://HOST:PORT`` (a bare ``HOST:PORT`` is ``tcp://``), as
    Dask writes a scheduler's address; anything else is a usage error naming what was
    expected (Dask itself would end in a traceback or a wait of 30 s)."""
    example = "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    scheme, sep, loc = text.rpartition("://")
    if not sep:
        scheme, loc = "tcp", text
    if scheme in ("http", "https"):
        raise argparse.ArgumentTypeError(
            f"expected a scheduler's address ({example}), got {text!r}: an http address is "
            "the dashboard's (port 8787), not the scheduler's"
        )
    if scheme not in SCHEMES:
        raise argparse.ArgumentTypeError(
            f"expected {example} (scheme one of {', '.join(SCHEMES)}), got {text!r}"
        )
    host, colon, port = loc.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]  # IPv6, as Dask writes it: [::1]:8786
    elif ":" in host:
        host = ""  # an IPv6 address without brackets is ambiguous
    ok = bool(colon and host and port.isdigit() and 0 < int(port) < 65536)
    if not ok or any(c.isspace() or c in "/?#@\x00" for c in host):
        raise argparse.ArgumentTypeError(
            f"expected {example} (a host and a port 1-65535; IPv6 in brackets), got {text!r}"
        )
    return f"{scheme}://{loc}"


def _seconds(text: str, zero: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
        bound = ">= 0" if zero else "> 0"
        raise argparse.ArgumentTypeError(
            f"expected a finite number of seconds {bound}, got {text!r}"
        )
    return v


def positive_seconds(text: str) -> float:
    """A finite number of seconds > 0."""
    return _seconds(text, zero=False)


def seconds_or_zero(text: str) -> float:
    """A finite number of seconds >= 0."""
    return _seconds(text, zero=True)


def positive_integer(text: str) -> int:
    """An integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``contopt sweep`` (and ``python -m contopt.sweep``)."""
    p.add_argument("spec", help="sweep file (TOML; see contopt/sweep/sweeps/ for examples)")
    p.add_argument("--out", default=None, help="output folder (default reports/sweeps/NAME)")
    p.add_argument(
        "--scheduler",
        type=scheduler_address,
        default=None,
        help="address of an existing Dask scheduler (tcp://host:8786); default: a "
        "LocalCluster on this machine",
    )
    p.add_argument(
        "--connect-timeout",
        type=positive_seconds,
        default=CONNECT_TIMEOUT,
        help="longest wait for the --scheduler to answer and to have a worker "
        f"(default {CONNECT_TIMEOUT:g} s)",
    )
    p.add_argument(
        "--workers",
        type=positive_integer,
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
        type=seconds_or_zero,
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
