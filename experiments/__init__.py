"""Experiments: the scripts that trained and evaluated the shipped models (``models/``) and the
studies their model cards cite. Unlike ``benchmarks/`` (speed and quality tables of the code as it
is), an experiment produces weights or research numbers. Run from the repository root as modules,
e.g. ``python -m experiments.generator_eval --help``; none of them is part of the test run."""
