"""The TorchSaber adapter of the scorer protocol: note indexing, dead notes, outcomes -> hits."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("robosaber.torchsaber.simulate", reason="TorchSaber (robosaber.torchsaber) is not importable")

from conftest import make_difficulty  # noqa: E402
from test_generator_infer import _sweep  # noqa: E402

from robosaber.generator.config import tiny  # noqa: E402
from robosaber.generator.infer import play  # noqa: E402
from robosaber.generator.model import Generator  # noqa: E402
from robosaber.generator.scorer import CandidateBatch  # noqa: E402
from robosaber.generator.ts_scorer import TorchSaberScorer  # noqa: E402


def _three_note_map():
    d = make_difficulty(duration_s=2.0, bombs=False)
    keep = 3
    for f in ("time_s", "beat", "lane", "layer", "colour", "direction", "angle", "scoring_type", "kind", "note_id"):
        setattr(d.notes, f, getattr(d.notes, f)[:keep].copy())
    # only note 1 falls in the simulated chunk: a blue down note in lane 2, layer 1
    d.notes.time_s[:] = [0.1, 0.5 + 7 / 60.0, 1.9]
    d.notes.lane[1], d.notes.layer[1], d.notes.colour[1], d.notes.direction[1] = 2, 1, 1, 1
    d.walls.time_s[:] = [10.0]
    return d


def test_adapter_maps_outcomes_to_global_note_indices_and_respects_dead():
    d = _three_note_map()
    z_note = 0.525 + 1.5044 / 2
    down = _sweep(z_note + 0.4, z_note - 0.4)
    up = _sweep(z_note - 0.4, z_note + 0.4)
    far = _sweep(z_note + 1.5, z_note + 1.2)
    frames = torch.stack([down, up, far])[None].float()
    sc = TorchSaberScorer.from_generator_config(tiny(), backend="reference")
    sc.prepare([d], torch.device("cpu"))
    batch = CandidateBatch(
        frames=frames,
        context=frames[:, 0, :1],
        t0_s=torch.tensor([0.5], dtype=torch.float64),
        fps=60.0,
        dead=torch.zeros(1, 3, dtype=torch.bool),
    )
    out = sc(batch)
    assert out.reward.shape == (1, 3) and torch.isfinite(out.reward).all()
    assert out.hit[0].tolist() == [[False, True, False], [False, True, False], [False, False, False]]
    batch.dead[0, 1] = True
    assert not sc(batch).hit.any()


def test_play_with_torchsaber_marks_only_cut_notes_dead():
    torch.manual_seed(0)
    model = Generator(tiny()).eval()
    d = make_difficulty(duration_s=1.0)
    sc = TorchSaberScorer.from_generator_config(model.cfg, backend="reference")
    res = play(model, d, n_candidates=4, scorer=sc, end_s=1.0)
    assert res.note_dead.shape == (len(d.notes),)
    assert int(res.note_dead.sum()) == int(res.notes_hit.sum())
    assert np.all(np.isfinite(res.reward))


def test_play_metrics_reports_the_whole_play_torchsaber_score():
    from robosaber.generator.evaluate import play_metrics
    from robosaber.torchsaber.config import TorchSaberConfig

    torch.manual_seed(0)
    model = Generator(tiny()).eval()
    m = play_metrics(model, [make_difficulty(duration_s=1.0)], n_candidates=2, ts_config=TorchSaberConfig.torchsaber())
    assert 0.0 <= m["ts"] <= 1.0 and set(m) == {"reward", "cut", "ts"}
