"""``contopt report``: the paper's experiments with every solver, and their comparison.

:mod:`contopt.report.build` plans the runs and writes the page; :mod:`.runs` runs them
(cached, in worker processes); :mod:`.figures` and :mod:`.render` draw; :mod:`.verify`
adds the verification summary; :mod:`.config`, :mod:`.page` and :mod:`.write` make
``config.json``, the page's content and its Markdown / HTML.
"""

from contopt.report.build import (
    QUICK_SOLVERS,
    Plan,
    ReportResult,
    build_report,
    main_report,
    make_plan,
)

__all__ = ["QUICK_SOLVERS", "Plan", "ReportResult", "build_report", "main_report", "make_plan"]
