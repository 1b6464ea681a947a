"""``robosaber doctor``: check the machine, the libraries and the lake (checks in :mod:`pipeline.doctor`).

Prints a table (check, status, detail, fix) or, with ``--json``, one JSON object; exits 1 when a
check fails (warnings do not fail).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from pipeline.cli import _config, app, console, out
from pipeline.doctor import (
    DEFAULT_MIN_FREE_GB,
    Check,
    DoctorOptions,
    overall,
    report,
    run_all,
)

STATUS_STYLE = {"ok": "green", "warn": "yellow", "fail": "red"}

# Paragraphs are single strings: the help formatter keeps a docstring's line breaks.
DOCTOR_HELP = (
    "Check the machine, the libraries and the lake: each check ok / warn / fail with a one-line fix.\n\n"
    "Checks: CPU and memory; torch (build, GPUs); Warp (devices, kernel cache); MuJoCo and MuJoCo Warp "
    "(a tiny model steps on each); offscreen rendering (EGL, then OSMesa, in a child process with a "
    "timeout); Ray, DuckDB, pyarrow; the lake (path, free disk, schema versions against the code, a held "
    "lock). Exit code 1 when a check fails; warnings (such as no GPU) do not fail.\n\n"
    "A few seconds when Warp's kernel cache is warm. May compile kernels: the MuJoCo Warp step on a GPU "
    "(first run only, tens of seconds, then cached by Warp) and, with --mujoco-warp-cpu, on the CPU "
    "(about 40 s). --quick skips the stepping and rendering."
)


def _table(checks: list[Check], lake: str) -> Table:
    """The checks as a rich table; every piece of data is escaped (details can hold ``[``)."""
    t = Table(title=f"robosaber doctor (lake {escape(lake)})")
    for col in ("check", "status", "detail", "fix", "s"):
        t.add_column(col, justify="right" if col == "s" else "left")
    for c in checks:
        style = STATUS_STYLE[c.status]
        t.add_row(escape(c.name), f"[{style}]{c.status}[/{style}]", escape(c.detail), escape(c.fix), f"{c.seconds:.1f}")
    return t


def _summary_line(checks: list[Check]) -> str:
    counts = {s: sum(1 for c in checks if c.status == s) for s in STATUS_STYLE}
    style = STATUS_STYLE[overall(checks)]
    return f"[{style}]{counts['ok']} ok, {counts['warn']} warn, {counts['fail']} fail[/{style}]"


@app.command(help=DOCTOR_HELP)
def doctor(
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object: every check and a summary")] = False,
    quick: Annotated[bool, typer.Option("--quick", help="skip stepping MuJoCo and MuJoCo Warp and offscreen rendering")] = False,
    mujoco_warp_cpu: Annotated[bool, typer.Option(
        "--mujoco-warp-cpu", help="without a GPU, step MuJoCo Warp on the CPU anyway (compiles its kernels, ~40 s)")] = False,
    ray_start: Annotated[bool, typer.Option("--ray", help="start a local Ray (or connect to RAY_ADDRESS) and run one task")] = False,
    min_free_gb: Annotated[float, typer.Option("--min-free-gb", help="warn when the lake's disk has less free space (GiB)")] = DEFAULT_MIN_FREE_GB,
    config: Annotated[Path | None, typer.Option("--config", help="YAML config file (where the lake is)")] = None,
) -> None:
    """Check the machine, the libraries and the lake (the help text is DOCTOR_HELP)."""
    cfg = _config(config, [])
    opts = DoctorOptions(lake=cfg.lake, quick=quick, mujoco_warp_cpu=mujoco_warp_cpu, ray_start=ray_start,
                         min_free_gb=min_free_gb)
    if as_json:
        checks = run_all(opts)
        print(json.dumps(report(checks, opts), indent=1))
    else:
        with console.status("robosaber doctor") as status:
            checks = run_all(opts, on_start=lambda name: status.update(f"checking {name}"))
        out.print(_table(checks, cfg.lake))
        out.print(_summary_line(checks))
    if overall(checks) == "fail":
        raise typer.Exit(1)
