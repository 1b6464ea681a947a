"""Text from inputs is printed as text: rich markup in names, reasons and cells is never rendered."""

from __future__ import annotations

from pathlib import Path

from cli_helpers import invoke as _invoke

import pipeline.commands  # noqa: F401  (registers the domain commands)

SONG = "[/] Evil [link=https://example.com/x]click[/link] [bold red]loud"


def _squash(text: str) -> str:
    return "".join(text.split())


def _map(folder: Path) -> Path:
    from robosaber.formats.mapgen import generate_map, write_map_folder

    return write_map_folder(generate_map(3, difficulties=("Normal",), duration_s=6.0, song_name=SONG), folder)


def test_markup_in_file_names_song_names_and_reasons_prints_as_text(tmp_path):
    lk = str(tmp_path / "lk")
    junk = tmp_path / "bad[" / "]name [link=x]y.txt"  # its path holds "bad[/]name": "/" cannot be in a name
    junk.parent.mkdir()
    junk.write_text("not an input")
    res = _invoke("--lake", lk, "add", str(junk), str(_map(tmp_path / "m[" / "]ap")))
    assert res.exit_code == 1  # the junk file is rejected, the map is added
    assert "bad[/]name [link=x]y.txt" in res.output.replace("\n", "")
    raw_replays = tmp_path / "lk" / "raw" / "replays"
    raw_replays.mkdir(parents=True)
    (raw_replays / "[bold]junk[link=x].bin").write_bytes(b"\x00junk")
    res = _invoke("--lake", lk, "run", "--until", "ingest_maps", "--set", "runtime.use_ray=false")
    assert res.exit_code == 0, res.output
    res = _invoke("--lake", lk, "sql", "SELECT song_name FROM maps")
    assert res.exit_code == 0 and SONG in res.output
    res = _invoke("--lake", lk, "sql", "SELECT source FROM quarantine")
    assert res.exit_code == 0 and "replays/[bold]junk[link=x].bin" in res.output
    res = _invoke("--lake", lk, "sql", "SELECT '[/]' AS \"[b]col\"")
    assert "[/]" in res.output and "[b]col" in res.output


def test_a_song_name_with_markup_in_a_title(tmp_path):
    """`score` titles its table with the song name."""
    from robosaber.formats.bsor import write_bsor
    from robosaber.formats.mapgen import generate_map, write_map_folder
    from robosaber.synthetic.recording import make_synthetic_recording

    m = write_map_folder(generate_map(3, difficulties=("Expert",), duration_s=6.0, song_name=SONG), tmp_path / "map")
    rec = tmp_path / "take.bsor"
    rec.write_bytes(write_bsor(make_synthetic_recording(n_frames=300)))
    res = _invoke("score", str(rec), "--map", str(m))
    assert res.exit_code == 0, res.output
    assert _squash(SONG) in _squash(res.output)  # the title wraps over lines
