"""``contopt report``: the paper's experiments with every solver, and their comparison.

:mod:`contopt.report.build` plans the runs and writes the page; :mod:`.runs` runs them
(cached, in worker processes); :mod:`.figures` and :mod:`.render` draw; :mod:`.verify`
adds the verification summary; :mod:`.config`, :mod:`.page` and :mod:`.write` make
``config.json``, the page's content and its Markdown / HTML.

The names below are those of :mod:`contopt.report.build`, imported on first use: the
renderer runs as ``python -m contopt.report.render`` in a process of its own, which
must not import the whole report (and matplotlib) first.
"""

from __future__ import annotations

from typing import Any

__all__ = ["QUICK_SOLVERS", "Plan", "ReportResult", "build_report", "main_report", "make_plan"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from contopt.report import build

        return getattr(build, name)
    raise AttributeError(f"module 'contopt.report' has no attribute {name!r}")
