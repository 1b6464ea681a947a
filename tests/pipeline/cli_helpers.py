"""Helpers the pipeline tests share: invoking the CLI in-process and reading a lake through its
``sql`` command. A plain module, imported by name (``from cli_helpers import invoke``): a
``conftest.py`` cannot be imported so, as pytest loads every one of them under the name ``conftest``."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner, Result

from pipeline.cli import app, main  # noqa: F401  (main registers the domain commands)

runner = CliRunner()


def invoke(*args: str, input: str | None = None) -> Result:
    """``robosaber ARGS...`` in this process; an exception the CLI does not handle fails the test."""
    return runner.invoke(app, list(args), input=input, catch_exceptions=False)


def sql_rows(lake: Path | str, query: str) -> list[dict]:
    """The rows of ``query`` against ``lake``, read through ``robosaber sql --format json``."""
    res = invoke("--lake", str(lake), "sql", query, "--format", "json")
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def last_run(lake: Path | str, stage: str, status: str | None = None) -> dict:
    """The latest ``runs`` row of ``stage`` (of that ``status`` when given)."""
    where = f"stage = '{stage}'" + (f" AND status = '{status}'" if status else "")
    return sql_rows(lake, f"SELECT * FROM runs WHERE {where} ORDER BY started_at DESC LIMIT 1")[0]
