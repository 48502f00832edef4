"""The runs of a sweep: every sample with every solver, each named by a hash.

``run_id`` is a hash of the sample (its ``sample_id``, itself a hash of the sample's
scenario file) and the solver: what decides the run's outcome, nothing else (not the
sweep's name, nor the code's revision, which each row records: ``code_revision``,
``code_fingerprint``, ``package_versions``, see :mod:`contopt.sweep.provenance`).
The store (:mod:`contopt.sweep.store`) keeps rows by ``run_id``; a run whose row is
there is not run again.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

from contopt.sweep.sample import Sample, make_samples
from contopt.sweep.spec import SweepSpec


def run_id(sample_id: str, solver: str) -> str:
    """The hash that names a (sample, solver) run."""
    return hashlib.sha256(f"{sample_id}\x00{solver}".encode()).hexdigest()[:20]


@dataclass(frozen=True)
class RunTask:
    """One run of the sweep."""

    run_id: str
    sample: Sample
    solver: str
    level: str

    def payload(self, spec: SweepSpec, folder: str | None = None) -> dict[str, Any]:
        """The task as sent to a worker (:func:`contopt.sweep.worker.run_one`); ``folder``,
        the sweep's output, is left out of the worker's ``+dirty`` count."""
        return {
            "run_id": self.run_id,
            "sample_id": self.sample.sample_id,
            "sweep": spec.name,
            "cell": self.sample.cell,
            "index": self.sample.index,
            "solver": self.solver,
            "level": self.level,
            "base": spec.base.name,
            "base_priority": spec.base.limits_priority,
            "time_scale": spec.duration_scale,
            "seed": spec.seed,
            "out": folder,
            "values": self.sample.values,
            "text": self.sample.text,
        }

    def command(self, folder: str) -> str:
        """The ``contopt run`` command that runs it alone."""
        return (
            f"contopt run {folder}/samples/{self.sample.sample_id}.toml --solver {self.solver} "
            f"--level {self.level}"
        )


def make_plan(spec: SweepSpec) -> list[RunTask]:
    """Every run of ``spec``: sample by sample, each with every solver (paired)."""
    return [
        RunTask(run_id(s.sample_id, solver), s, solver, s.level)
        for s in make_samples(spec)
        for solver in spec.solvers
    ]
