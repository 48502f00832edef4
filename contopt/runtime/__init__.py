"""Process supervision, BLAS threads and provenance: what the tools need from the machine.

Nothing here imports the rest of contopt; the report, the benchmarks and the
verification campaigns all build on it.
"""
