"""The ``robosaber`` command line.

Global option ``--lake PATH_OR_URI`` (or ``ROBOSABER_LAKE``) on every command picks the lake.
Commands: ``run``, ``demo``, ``add``, ``fetch`` (:mod:`pipeline.commands_fetch`), ``vacuum``, ``sql``,
``tables``, ``stages``, and the commands that later modules register (``doctor``, ``score``, ``play``,
``track``, ``playtest``).

Writing commands (``run``, ``demo``, ``add``, ``fetch``, ``vacuum``) hold the lake's writer lock
(:mod:`pipeline.lock`); reading commands (``sql``, ``tables``) never wait for it. Every value from
inputs or the lake is escaped before rich renders it (:func:`pipeline.richtext.esc`).
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from pipeline.commands_fetch import fetch_app
from pipeline.config import ConfigError, PipelineConfig, load_config
from pipeline.richtext import esc

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Robo-Saber: playtest Beat Saber maps with simulated players.")
# `robosaber fetch ...` fills the inbox as `add` does; attached here rather than with the domain
# commands because scheduled runs (infra/) call it and the manifests' tests import this app alone.
app.add_typer(fetch_app, name="fetch")
# Piped output (CI logs, files) gets a wide fixed width instead of rich's 80-column default.
console = Console(stderr=True, width=None if sys.stderr.isatty() else 160)
out = Console(width=None if sys.stdout.isatty() else 200)


class State:
    lake: Optional[str] = None


state = State()


@app.callback()
def _global(
    lake: Optional[str] = typer.Option(None, "--lake", envvar="ROBOSABER_LAKE", help="lake root: folder or URI"),
) -> None:
    state.lake = lake


def _config(config_file: Optional[Path], overrides: list[str]) -> PipelineConfig:
    try:
        return load_config(config_file, overrides, lake=state.lake)
    except ConfigError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None


def _lake(cfg: PipelineConfig, must_exist: bool = False):
    """The configured lake. A local ``--lake`` that is a file is an error; with ``must_exist``
    (reading commands: ``sql``, ``tables``) so is a folder that holds no lake, instead of creating
    an empty one under a mistyped path."""
    from pipeline.lake import Lake, LakeError

    if "://" not in str(cfg.lake):
        root = Path(cfg.lake)
        if root.exists() and not root.is_dir():
            console.print(f"[red]error:[/red] --lake {esc(str(root))} is a file, not a lake folder")
            raise typer.Exit(2)
        if must_exist and not (root / "_log").is_dir():
            console.print(f"[red]error:[/red] no lake at {esc(str(root.resolve()))} (no _log folder); check the path, or "
                          "create one: robosaber --lake PATH demo, or robosaber --lake PATH add INPUTS... then run")
            raise typer.Exit(2)
    if cfg.inbox:
        # Ray workers (started from this process) open the lake by its URI alone
        os.environ["ROBOSABER_INBOX"] = os.path.abspath(cfg.inbox)
    try:
        return Lake(cfg.lake, inbox=cfg.inbox)
    except (OSError, LakeError) as exc:
        console.print(f"[red]error:[/red] cannot open the lake {esc(str(cfg.lake))}: {esc(exc)}")
        raise typer.Exit(2) from None


def _notify(message: str) -> None:
    console.print(f"[yellow]{esc(message)}[/yellow]")


@contextmanager
def _writing(cfg: PipelineConfig, lake, purpose: str):
    """Hold the lake's writer lock for a writing command; a lock that cannot be had exits with 3."""
    from pipeline.lock import LakeLockTimeout, writer_lock

    try:
        with writer_lock(lake, purpose, timeout_s=cfg.lock.timeout_s, stale_s=cfg.lock.stale_s, on_wait=_notify):
            yield
    except LakeLockTimeout as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(3) from None


def _print_outcomes(outcomes) -> None:
    t = Table(title="stages")
    for col in ("stage", "status", "rows in", "rows out", "quarantined", "duplicates", "time (s)", "note"):
        t.add_column(col)
    colour = {"succeeded": "green", "skipped": "yellow", "failed": "red"}
    for o in outcomes:
        note = o.message or ""
        if o.error:
            note = o.error.splitlines()[0]
        t.add_row(
            esc(o.stage),
            f"[{colour.get(o.status, 'white')}]{esc(o.status)}[/]",
            str(o.rows_in),
            str(o.rows_out),
            str(o.rows_quarantined),
            str(o.rows_duplicate),
            f"{o.wall_time_s:.2f}",
            esc(note),
        )
    out.print(t)


def _report_failures(outcomes) -> None:
    if any(o.status == "failed" for o in outcomes):
        for o in outcomes:
            if o.error:
                console.print(f"[red]{esc(o.stage)} failed:[/red]\n{esc(o.error)}")
        raise typer.Exit(1)


def run_pipeline(cfg: PipelineConfig, only=None, until=None, force=False, address=None):
    from pipeline.graph import default_graph
    from pipeline.runner import Runner
    from pipeline.runtime import Runtime

    if address:
        cfg.runtime.mode = "cluster"
        cfg.runtime.address = address
    lake = _lake(cfg)
    # the lock before Ray: a second writer waits without starting a Ray of its own
    with _writing(cfg, lake, "run"), Runtime(cfg.runtime) as rt:
        runner = Runner(cfg, default_graph(), lake, rt, notify=_notify)
        outcomes = runner.run(only=only, until=until, force=force)
    return outcomes


@app.command()
def run(
    only: list[str] = typer.Option([], "--only", help="run only this stage (repeatable)"),
    until: Optional[str] = typer.Option(None, "--until", help="run this stage and everything it needs"),
    force: bool = typer.Option(False, "--force", help="redo stages even if nothing changed"),
    config: Optional[Path] = typer.Option(None, "--config", help="YAML config file"),
    set_: list[str] = typer.Option([], "--set", help="dotted override, e.g. ingest_maps.max_file_mb=5"),
    address: Optional[str] = typer.Option(None, "--address", envvar="RAY_ADDRESS", help="Ray cluster address"),
) -> None:
    """Run the stage graph (all of it, or --only / --until a stage)."""
    cfg = _config(config, set_)
    try:
        outcomes = run_pipeline(cfg, only=only or None, until=until, force=force, address=address)
    except (KeyError, ValueError) as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    _print_outcomes(outcomes)
    _report_failures(outcomes)


@app.command()
def demo(
    config: Optional[Path] = typer.Option(None, "--config", help="YAML config file"),
    set_: list[str] = typer.Option([], "--set", help="dotted override, e.g. demo.n_users=20"),
    force: bool = typer.Option(False, "--force", help="redo stages even if nothing changed"),
) -> None:
    """Write the embedded demo corpus into the lake's inbox, then run the whole pipeline on it."""
    from pipeline.demo import DemoConfig, write_demo_corpus

    cfg = _config(config, set_)
    lake = _lake(cfg)
    demo_cfg = DemoConfig.model_validate(cfg.stages.get("demo", {}))
    cfg.stages.pop("demo", None)
    with _writing(cfg, lake, "demo"):  # the corpus and the run that ingests it, under one lock
        written = write_demo_corpus(lake.raw_dir, demo_cfg, console=console)
        console.print(f"demo corpus: {esc(written)}")
        outcomes = run_pipeline(cfg, force=force)
    _print_outcomes(outcomes)
    _report_failures(outcomes)
    console.print(f"lake: {esc(lake.uri)}   try: robosaber --lake {esc(lake.uri)} sql \"SELECT * FROM runs\"")


@app.command()
def add(paths: list[Path] = typer.Argument(..., help="maps (folders, zips), .bsor, .xror, BOXRR-23 tars or roots")) -> None:
    """Put inputs into the lake's inbox by kind (detected from content)."""
    from pipeline.inbox import add_inputs

    cfg = _config(None, [])
    lake = _lake(cfg)
    with _writing(cfg, lake, "add"):
        results = add_inputs(lake.raw_dir, [str(p) for p in paths])
    t = Table(title="added")
    for col in ("input", "kind", "inbox path", "note"):
        t.add_column(col)
    bad = 0
    for r in results:
        if r.kind is None and r.top_level:
            bad += 1
        t.add_row(esc(r.source), esc(r.kind) if r.kind else "[red]rejected[/red]", esc(r.dest or ""), esc(r.note))
    out.print(t)
    skipped = sum(1 for r in results if r.kind is None and not r.top_level)
    if skipped:
        console.print(f"[yellow]{skipped} file(s) inside folders are not inputs and were left out[/yellow]")
    if bad or not any(r.kind for r in results):
        console.print(f"[red]{bad} input(s) could not be added[/red]")
        raise typer.Exit(1)


@app.command()
def vacuum(
    older_than: float = typer.Option(0.0, "--older-than", help="only remove leftovers at least this many seconds old"),
) -> None:
    """Remove what interrupted writers left: unreferenced Parquet files, unfinished commits and copies."""
    from pipeline.maintenance import vacuum_lake

    cfg = _config(None, [])
    lake = _lake(cfg)
    with _writing(cfg, lake, "vacuum"):
        report = vacuum_lake(lake, older_than_s=older_than)
    console.print(f"vacuum {esc(lake.uri)}: {esc(report.summary())}")


@app.command()
def sql(
    query: Optional[str] = typer.Argument(None, help="SQL; omit for an interactive shell"),
    format: str = typer.Option("table", "--format", help="table | csv | json | parquet"),
    output: Optional[Path] = typer.Option(None, "--output", help="write the result to this file"),
) -> None:
    """Query the lake read-only with DuckDB (one view per table); several statements: all results or none."""
    import duckdb

    from pipeline.catalog import connect_read_only, run_statements
    from pipeline.sqlguard import ReadOnlySQLError, read_only_statements

    cfg = _config(None, [])
    lake = _lake(cfg, must_exist=True)
    if query is None:
        _shell(lake)
        return
    try:
        n = len(read_only_statements(query))
        if n > 1 and format not in ("table", "json"):
            raise ReadOnlySQLError(f"{n} statements give {n} results: use --format table or json, or one statement")
        con = connect_read_only(lake)
        try:
            results = run_statements(con, query)
        finally:
            con.close()
    except ReadOnlySQLError as exc:
        console.print(f"[red]SQL refused:[/red] {esc(exc)}")
        raise typer.Exit(2) from None
    except duckdb.Error as exc:
        console.print(f"[red]SQL error:[/red] {esc(_sql_error(exc))}")
        raise typer.Exit(2) from None
    if len(results) == 1:
        _emit(results[0][1], format, output)
    elif format == "json":
        text = json.dumps([{"statement": q, "rows": r.to_pylist()} for q, r in results], default=str, indent=1)
        if output:
            output.write_text(text + "\n")
        else:
            print(text)
    else:
        _emit_tables(results, output)


def _sql_error(exc: Exception) -> str:
    text = str(exc)
    if "disabled by configuration" in text:
        text += " (robosaber sql reads the lake's own tables only)"
    return text


def _emit_tables(results, output: Optional[Path]) -> None:
    """Several statements' results as tables, each under its statement."""
    if output:
        with open(output, "w") as fh:
            _print_tables(results, Console(file=fh, width=200))
    else:
        _print_tables(results, out)


def _print_tables(results, target: Console) -> None:
    for stmt, table in results:
        target.print(esc(" ".join(stmt.split())), style="bold")
        target.print(_result_table(table))
        target.print(f"({table.num_rows} row{'s' if table.num_rows != 1 else ''})")


def _result_table(result) -> Table:
    t = Table(show_lines=False)
    for name in result.column_names:
        t.add_column(esc(name))
    for row in result.to_pylist():
        t.add_row(*[_cell(row[n]) for n in result.column_names])
    return t


def _flat_for_csv(result):
    """CSV holds scalars only: list, struct and map columns become JSON text (one cell per value)."""
    import pyarrow as pa

    cols = []
    for _name, col in zip(result.column_names, result.columns):
        t = col.type
        if pa.types.is_nested(t):
            col = pa.array([None if v is None else json.dumps(v, default=str) for v in col.to_pylist()], pa.string())
        cols.append(col)
    return pa.table(cols, names=result.column_names)


def _emit(result, format: str, output: Optional[Path]) -> None:
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    if format == "parquet":
        if output is None:
            console.print("[red]error:[/red] --format parquet needs --output FILE")
            raise typer.Exit(2)
        pq.write_table(result, output)
        return
    if format == "csv":
        result = _flat_for_csv(result)
        if output:
            pacsv.write_csv(result, output)
        else:
            import io

            buf = io.BytesIO()
            pacsv.write_csv(result, buf)
            sys.stdout.write(buf.getvalue().decode())
        return
    if format == "json":
        text = json.dumps(result.to_pylist(), default=str, indent=1)
        if output:
            output.write_text(text + "\n")
        else:
            print(text)
        return
    if format != "table":
        console.print(f"[red]error:[/red] unknown format {esc(repr(format))} (table, csv, json, parquet)")
        raise typer.Exit(2)
    t = _result_table(result)
    if output:
        with open(output, "w") as fh:
            Console(file=fh, width=200).print(t)
    else:
        out.print(t)
        out.print(f"({result.num_rows} row{'s' if result.num_rows != 1 else ''})")


def _cell(v) -> str:
    if v is None:
        return "NULL"
    if isinstance(v, float):
        return f"{v:.6g}"
    s = str(v)
    return esc(s if len(s) <= 80 else s[:77] + "...")


def _shell(lake) -> None:
    """Interactive read-only SQL: each input runs all its statements or none (see ``sql``)."""
    import duckdb

    from pipeline.catalog import connect_read_only, run_statements
    from pipeline.sqlguard import ReadOnlySQLError

    con = connect_read_only(lake)
    names = ", ".join(n for (n,) in con.sql("SHOW TABLES").fetchall())
    console.print("robosaber SQL shell (read-only: queries only). Tables: " + esc(names))
    console.print("End a statement with ';'. Ctrl-D quits.")
    buf = ""
    while True:
        try:
            line = input("sql> " if not buf else "...> ")
        except EOFError:
            break
        buf += line + "\n"
        if not buf.strip().endswith(";"):
            continue
        try:
            results = run_statements(con, buf)
            for stmt, table in results:
                if len(results) > 1:
                    console.print(esc(" ".join(stmt.split())))
                _emit(table, "table", None)
        except ReadOnlySQLError as exc:
            console.print(f"[red]SQL refused:[/red] {esc(exc)}")
        except duckdb.Error as exc:
            console.print(f"[red]SQL error:[/red] {esc(_sql_error(exc))}")
        buf = ""
    con.close()


@app.command()
def tables() -> None:
    """List lake tables with row counts and schema versions."""
    import schemas

    cfg = _config(None, [])
    lake = _lake(cfg, must_exist=True)
    t = Table(title=f"tables in {esc(lake.uri)}")
    for col in ("table", "schema version", "rows", "files", "last commit", "description"):
        t.add_column(col)
    for name, spec in schemas.all_tables().items():
        t.add_row(
            esc(name),
            f"v{spec.version}",
            str(lake.table_rows(name)),
            str(len(lake.table_files(name))),
            esc(lake.table_version(name) or "-"),
            esc(spec.description),
        )
    out.print(t)


@app.command()
def stages() -> None:
    """List the stages of the graph in run order with their inputs and outputs."""
    from pipeline.graph import default_graph

    g = default_graph()
    t = Table(title="stage graph")
    for col in ("stage", "reads", "writes", "inbox kinds", "what"):
        t.add_column(col)
    for s in g.stages:
        t.add_row(*(esc(x) for x in (s.name, ", ".join(s.inputs), ", ".join(s.outputs), ", ".join(s.raw_kinds), s.summary)))
    out.print(t)


def _register_domain_commands() -> None:
    """Domain commands live in their own modules and attach themselves to ``app``."""
    import importlib

    for mod in ("pipeline.commands_doctor", "pipeline.commands", "pipeline.commands_track", "pipeline.commands_generator", "pipeline.commands_playtest"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def main() -> None:
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    _register_domain_commands()
    app()


if __name__ == "__main__":
    main()
