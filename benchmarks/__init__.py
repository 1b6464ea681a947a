"""Benchmarks: speed and quality tables (and JSON results under ``benchmarks/results/``) of the code
as it is, each printing its machine, versions and commit. Run from the repository root as modules,
e.g. ``python -m benchmarks.torchsaber_speed --help``; none of them is part of the test run."""
