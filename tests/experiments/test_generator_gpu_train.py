"""experiments.generator_gpu_train: merging corpora and shipping a run's weights with provenance."""

from __future__ import annotations

import gzip
import json
import pickle

import torch

from experiments.generator_gpu_train import eval_maps, merge, ship
from robosaber.formats.mapgen import generate_map, write_map_folder
from robosaber.generator import Generator, load_generator, tiny


def _corpus(path, n: int, tag: str) -> None:
    with gzip.open(path, "wb") as f:
        pickle.dump({"pairs": [(tag, i) for i in range(n)], "val": [f"val-{tag}"], "scripted_data": {"id": tag}}, f)


def test_merge_keeps_every_pair_and_both_descriptions(tmp_path):
    _corpus(tmp_path / "a.pkl.gz", 3, "a")
    _corpus(tmp_path / "b.pkl.gz", 2, "b")
    merge(str(tmp_path / "m.pkl.gz"), [str(tmp_path / "a.pkl.gz"), str(tmp_path / "b.pkl.gz")])
    with gzip.open(tmp_path / "m.pkl.gz", "rb") as f:
        m = pickle.load(f)
    assert m["pairs"] == [("a", 0), ("a", 1), ("a", 2), ("b", 0), ("b", 1)]
    assert m["val"] == ["val-a"] and [p["id"] for p in m["parts"]] == ["a", "b"]
    assert m["scripted_data"]["count"] == 5


def test_ship_writes_loadable_weights_and_names_what_it_fine_tuned(tmp_path):
    cfg = tiny()
    run, dest = tmp_path / "run", tmp_path / "models"
    run.mkdir()
    dest.mkdir()
    model = Generator(cfg)
    torch.save({"model": model.state_dict(), "config": cfg.to_dict(), "step": 7, "metrics": []}, run / "generator.pt")
    (dest / "generator.json").write_text(json.dumps({"version": "old-s10-abc", "total_steps": 10}))
    _corpus(tmp_path / "c.pkl.gz", 4, "c")
    ship(str(run), str(dest), "ft-test", "a test", str(tmp_path / "c.pkl.gz"), "cpu")
    meta = json.loads((dest / "generator.json").read_text())
    assert meta["fine_tune_of"] == "old-s10-abc" and meta["total_steps"] == 17 and meta["step"] == 7
    assert meta["version"].startswith("ft-test-s7-") and meta["training_data"]["recordings"] == 4
    loaded = load_generator(dest / "generator.pt")
    for k, v in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v)


def test_eval_maps_plays_the_hardest_difficulty_of_each_map_with_every_seed(tmp_path):
    folder = write_map_folder(generate_map(3, difficulties=("Normal", "Expert"), duration_s=6.0), tmp_path / "short" / "map")
    torch.manual_seed(0)
    rows = eval_maps(Generator(tiny()).eval(), [str(folder)], [0, 1], candidates=4, rescue=1, hand_rounds=1,
                     lookahead_s=2.0, device="cpu")
    assert [(r["map"], r["difficulty"], r["seed"]) for r in rows] == [("short", "Expert", 0), ("short", "Expert", 1)]
    for r in rows:
        assert r["notes"] > 0 and 0 <= r["misses"] + r["bad_cuts"] <= r["notes"]
        assert r["failed"] == (r["failed_at_s"] is not None) and 0.0 <= r["score_fraction"] <= 1.0
        assert 0.0 <= r["ts"] <= 1.0 and r["wall_s"] > 0
