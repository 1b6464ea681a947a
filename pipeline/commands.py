"""Domain commands of the ``robosaber`` CLI: ``score`` (and the others registered below it).

They attach to the Typer app of :mod:`pipeline.cli`; each resolves a map either from a path or from
the lake (by the replay's hash), calls the library, and prints a table or one JSON object.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from pipeline.cli import _config, _lake, app, console, out
from pipeline.richtext import esc


def resolve_map(map_path: Optional[Path], map_hash: str, lake_opt: bool = True):
    """A map from ``--map`` or, without it, from the lake by hash (via the map's inbox source)."""
    from robosaber.errors import InputError
    from robosaber.formats.maps import read_map

    try:
        if map_path is not None:
            return read_map(map_path)
        cfg = _config(None, [])
        lake = _lake(cfg)
        maps = lake.read("maps", columns=["map_hash", "source"]).to_pylist()
        src = next((m["source"] for m in maps if m["map_hash"] == map_hash), None)
        if src is None:
            console.print(f"[red]error:[/red] map {esc(map_hash)} is not in the lake {esc(lake.uri)}; pass --map MAP")
            raise typer.Exit(2)
        return read_map(Path(lake.raw_dir) / src)
    except InputError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None


def _read_recording(path: Path):
    from robosaber.errors import InputError
    from robosaber.formats.recording import read_recording

    try:
        return read_recording(path)
    except InputError as exc:
        console.print(f"[red]error:[/red] {esc(exc)}")
        raise typer.Exit(2) from None


@app.command()
def score(
    replay: Path = typer.Argument(..., help=".bsor or .xror recording"),
    map_path: Optional[Path] = typer.Option(None, "--map", help="map folder or zip (default: from the lake by hash)"),
    rules: str = typer.Option("game", "--rules", help="rule set: torchsaber | torchsaber_paper | game (torchsaber.config.RULE_SETS)"),
    as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
    notes: bool = typer.Option(False, "--notes", help="also list per-note outcomes"),
) -> None:
    """Score a replay's own motion with TorchSaber and compare with what the game recorded."""
    from rich.table import Table

    from robosaber.torchsaber.config import rule_set
    from robosaber.torchsaber.validate import compare_with_recording

    try:
        cfg = rule_set(rules)
    except ValueError as exc:
        console.print(f"[red]error:[/red] --rules: {esc(exc)}")
        raise typer.Exit(2) from None
    rec = _read_recording(replay)
    bm = resolve_map(map_path, rec.map_hash)
    if bm.hash != rec.map_hash:
        console.print(f"[yellow]warning:[/yellow] map hash {esc(bm.hash)} differs from the replay's {esc(rec.map_hash)}")
    try:
        diff = bm.difficulty(rec.difficulty, rec.mode or "Standard")
    except KeyError as exc:
        console.print(f"[red]error:[/red] {esc(exc.args[0])}")
        raise typer.Exit(2) from None
    result = compare_with_recording(rec, diff, cfg)
    if as_json:
        if not notes:  # per-note rows only on request, as in the table output
            result = {k: v for k, v in result.items() if k != "notes"}
        print(json.dumps(result, default=str))
        return
    t = Table(title=esc(f"{replay.name}: {bm.song_name} ({rec.difficulty}), rules={rules}"))
    t.add_column("quantity")
    t.add_column("value")
    for key in ("ts_score", "simulated_score", "stored_score", "recomputed_score", "n_notes", "note_agreement",
                "mistakes", "mistakes_caught", "good_flagged", "points_exact", "sim_seconds"):
        v = result.get(key)
        t.add_row(key, f"{v:.4f}" if isinstance(v, float) else esc(json.dumps(v) if isinstance(v, dict) else v))
    out.print(t)
    if notes:
        nt = Table(title="notes")
        cols = list(result["notes"][0].keys()) if result["notes"] else []
        for c in cols:
            nt.add_column(esc(c))
        for n in result["notes"]:
            nt.add_row(*[f"{n[c]:.3f}" if isinstance(n[c], float) else esc(n[c]) for c in cols])
        out.print(nt)
