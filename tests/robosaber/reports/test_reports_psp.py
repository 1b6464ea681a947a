import base64
import re

import numpy as np
import pyarrow as pa
import pytest
from psp_tables import one_split_tables

from robosaber.errors import InputError
from robosaber.psp.data import training_rows
from robosaber.psp.fit import FitConfig, fit
from robosaber.psp.profiles import predict_profiles, skill_profiles
from robosaber.psp.synthetic import synthetic_psp
from robosaber.reports import render_playtest_report, render_psp_report

QUICK = FitConfig(epochs=30, lr=1e-2)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def study():
    return synthetic_psp(n_players=50, n_maps=20, n_human_maps=8, n_seeds=2, seed=3)


def _pngs(text):
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)]


def _protocol_tables(study):
    """Ablation, sweep, scatter and baselines tables of one protocol split (the stage's table shapes)."""
    ablation, sweep, base, scatter = one_split_tables(study, QUICK, (2, 4), shuffled_control=False)
    return ablation, sweep, scatter, base


def test_psp_report_from_experiment_tables(study, tmp_path):
    ablation, sweep, scatter, base = _protocol_tables(study)
    index = render_psp_report(tmp_path / "psp", ablation=ablation, sweep=sweep, scatter=scatter, baselines=base,
                              synthetic=True)
    text = index.read_text()
    assert 'class="synthetic-banner"' in text
    figs = sorted(p.name for p in (index.parent / "figures").iterdir())
    assert figs == ["fig13_embedding_sweep.png", "fig5_scatter.png", "fig6_ablation.png"]
    assert len(_pngs(text)) == 3 and all(p.startswith(PNG) for p in _pngs(text))
    abl = text.split('class="ablation"')[1].split("</table>")[0]
    assert abl.count("<tr>") == 1 + 6  # header + the per-player mean + five populations
    first = ablation.to_pylist()[0]
    assert f"{first['value']:.3f}" in abl.split("</tr>")[1]
    assert "per-map agent mean" in text
    only = render_psp_report(tmp_path / "only", baselines=base).read_text()
    assert "<img" not in only and 'class="synthetic-banner"' not in only
    with pytest.raises(InputError):
        render_psp_report(tmp_path / "none")


def test_designer_flow_predictions_into_playtest_report(study, tmp_path):
    model = fit(training_rows(study.human_scores, study.agent_scores, study.split), FitConfig(epochs=60, lr=1e-2), seed=0)
    new_map = sorted(study.split.novel_maps)[0]
    profiles = predict_profiles(model, new_map, skill_profiles(model, n_groups=5))
    runs = study.agent_scores.filter(pa.compute.equal(study.agent_scores.column("map_id"), new_map))
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 30, 200))
    outcomes = pa.table({"time_s": t, "hit": rng.random(200) > 0.1})
    index = render_playtest_report(tmp_path / "designer", map_meta={"map_id": new_map}, agent_scores=runs,
                                   per_note_outcomes=outcomes, predictions=profiles, synthetic=True)
    text = index.read_text()
    assert all(f"group {i}/5" in text for i in range(1, 6))
    assert f"{runs.num_rows}</td>" in text
