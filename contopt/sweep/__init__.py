"""``contopt sweep``: statistical comparison of the control laws over many drawn runs, on Dask.

A sweep file (:mod:`.spec`) names a base scenario, the parameters to draw, the number of
samples, the seed and the solvers; :mod:`.sample` turns each draw into a scenario file
and :mod:`.plan` pairs every sample with every solver, each run named by a hash.
:mod:`.run` runs what is missing on a Dask cluster (a LocalCluster by default, or
``--scheduler``), :mod:`.worker` is what a worker runs, :mod:`.store` keeps the rows as a
Parquet dataset written in parts as runs finish; :mod:`.stats` (bootstrap) and
:mod:`.page` write the sweep's page, :mod:`.scale` its plan and projection;
:mod:`.options` declares the command's options (importing nothing heavy) and
:mod:`.cli` runs it (``main(args)``); ``python -m contopt.sweep`` is the same command
without the ``contopt`` entry point.

``main`` and ``add_arguments`` are imported on first use, so that importing this
package (for its options) needs neither Dask nor the simulation.
"""

from __future__ import annotations

from typing import Any

__all__ = ["add_arguments", "main"]


def __getattr__(name: str) -> Any:
    if name == "main":
        from contopt.sweep.cli import main

        return main
    if name == "add_arguments":
        from contopt.sweep.options import add_arguments

        return add_arguments
    raise AttributeError(f"module 'contopt.sweep' has no attribute {name!r}")
