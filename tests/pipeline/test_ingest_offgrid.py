"""The ingest_maps stage on maps with objects off the grid, Mapping Extensions precise placement and
v4.1 NJS events: nothing is quarantined, and the lake's counts equal an independent count of the
files (the hand-written maps and their counts of ``tests/robosaber/formats/test_maps_offgrid.py``)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from typer.testing import CliRunner

import pipeline.commands  # noqa: F401
from pipeline.cli import app, main  # noqa: F401  (main registers the domain commands)


def _maps_module():
    """The hand-written maps of the format tests, loaded by path (the tests are not a package)."""
    path = Path(__file__).resolve().parents[1] / "robosaber" / "formats" / "test_maps_offgrid.py"
    spec = importlib.util.spec_from_file_location("_offgrid_maps", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


T = _maps_module()

runner = CliRunner()


def _invoke(*args: str):
    res = runner.invoke(app, list(args), catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res


def test_off_grid_precise_and_njs_event_maps_ingest_with_matching_counts(tmp_path):
    v3 = T._write(tmp_path, {"Info.dat": T._info_v2("E.dat"), "E.dat": T._dump(T.V3_OFFGRID)}, name="v3-offgrid")
    me = T._write(tmp_path, {"Info.dat": T._info_v2("E.dat", requirements=["Mapping Extensions"]), "E.dat": T._dump(T.V2_ME)},
                  name="v2-mapping-extensions")
    doc = T._v4_njs_doc(T.NJS_EVENTS, T.NJS_DATA)
    v4 = T._write(tmp_path, {"Info.dat": T._info_v4(16.0), "Expert.dat": T._dump(doc), "ExpertPlus.dat": T._dump(doc),
                             "AudioData.dat": T._dump(T.AUDIO_120), "L.dat": T._dump({"version": "4.0.0"})}, name="v41-njs")
    lake = tmp_path / "lake"
    _invoke("--lake", str(lake), "add", str(v3), str(me), str(v4))
    _invoke("--lake", str(lake), "run", "--until", "ingest_maps", "--set", "runtime.num_cpus=1")

    def q(sql: str) -> list[dict]:
        return json.loads(_invoke("--lake", str(lake), "sql", sql, "--format", "json").output)

    assert q("SELECT COUNT(*) AS n FROM quarantine")[0]["n"] == 0
    rows = q("SELECT m.source, d.difficulty, d.n_out_of_grid, d.n_njs_events, d.n_walls, d.njs_min, d.njs_max "
             "FROM difficulties d JOIN maps m USING (map_hash) ORDER BY m.source, d.difficulty")
    by = {(r["source"].split("/")[-1], r["difficulty"]): r for r in rows}
    assert by[("v3-offgrid", "ExpertPlus")]["n_out_of_grid"] == T._independent_v3(T.V3_OFFGRID)
    assert by[("v3-offgrid", "ExpertPlus")]["n_walls"] == len(T.V3_OFFGRID["obstacles"])
    assert by[("v2-mapping-extensions", "ExpertPlus")]["n_out_of_grid"] == 6
    for diff in ("Expert", "ExpertPlus"):
        r = by[("v41-njs", diff)]
        assert r["n_out_of_grid"] == T._independent_v4(doc)
        assert r["n_njs_events"] == len(doc["njsEvents"]) and (r["njs_min"], r["njs_max"]) == (10.0, 20.0)
    objs = q("SELECT o.njs FROM map_objects o JOIN maps m USING (map_hash) "
             "WHERE m.source LIKE '%v41-njs' AND o.kind = 'note' AND o.difficulty = 'ExpertPlus' ORDER BY o.time_s")
    want = [T._independent_njs(16.0, T.NJS_EVENTS, T.NJS_DATA, b) for b in (2, 4, 6, 8, 10, 12)]
    assert [r["njs"] for r in objs] == want
