"""``python -m contopt.sweep SPEC.toml --out DIR``: the same as ``contopt sweep``, with
the same exit statuses (2 for a usage or contopt error, 130 for Ctrl-C, 143 for SIGTERM)."""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from types import FrameType

from contopt.exceptions import ContoptError
from contopt.sweep.cli import main
from contopt.sweep.options import build_parser


class Terminated(BaseException):
    """SIGTERM received: unwinds like KeyboardInterrupt."""


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


def run(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return main(args)
    except ContoptError as exc:
        print(f"contopt sweep: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "contopt sweep: interrupted; finished runs are kept (run again to resume)",
            file=sys.stderr,
        )
        return 130
    except Terminated:
        print("contopt sweep: terminated (SIGTERM); finished runs are kept", file=sys.stderr)
        return 143


if __name__ == "__main__":
    sys.exit(run())
