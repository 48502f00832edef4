"""The ``contopt`` command's launcher: its signal handling is in place before anything
of contopt is imported.

``import contopt`` (numpy, scipy) and the command's own imports take a few tenths of a
second, and the interpreter's shutdown after the command takes some more; a SIGINT there
used to end in a ``KeyboardInterrupt`` traceback and a SIGTERM in no message at all.
This module, outside the package so that importing it imports nothing else, installs a
SIGTERM handler first, runs :func:`contopt.cli.main` (which handles the signals while
the command runs, and says what the command left incomplete), and ends the process
with ``os._exit`` as soon as the command's outputs are flushed, so that no signal
arrives during the interpreter's shutdown. A signal outside the command ends with one
line on stderr and status 130 (SIGINT) or 143 (SIGTERM), as inside it. Only a signal in
the first milliseconds, before Python has started this module, takes the default action
(the shell reports 130 / 143).
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType


class _Terminated(BaseException):
    pass


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise _Terminated()


def _end(status: int, line: str | None = None) -> None:
    try:
        if line:
            print(line, file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(status)


def _name() -> str:
    args = sys.argv[1:]
    return f"contopt {args[0]}" if args and not args[0].startswith("-") else "contopt"


def main() -> None:
    signal.signal(signal.SIGTERM, _on_sigterm)
    status = 0
    phase = "while starting; nothing was written"
    try:
        from contopt.cli import main as cli_main

        phase = "during the command"  # contopt.cli.main handles its own signals
        status = cli_main()
        phase = "after the command ended"
    except KeyboardInterrupt:
        _end(130, f"{_name()}: interrupted {phase}")
    except _Terminated:
        _end(143, f"{_name()}: terminated (SIGTERM) {phase}")
    except SystemExit as exc:  # argparse: --help, usage errors
        code = exc.code
        _end(code if isinstance(code, int) else (0 if code is None else 2))
    try:
        _end(status)
    except KeyboardInterrupt:
        _end(130, f"{_name()}: interrupted {phase} (status {status})")
    except _Terminated:
        _end(143, f"{_name()}: terminated (SIGTERM) {phase} (status {status})")


if __name__ == "__main__":
    main()
