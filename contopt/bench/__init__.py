"""``contopt bench``: timing benchmarks of the laws and their report (:mod:`.main`)."""

from contopt.bench.main import NAMES, main

__all__ = ["NAMES", "main"]
