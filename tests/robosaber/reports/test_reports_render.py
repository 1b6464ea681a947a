import base64
import re

import numpy as np
import pyarrow as pa
import pytest

from robosaber.errors import InputError
from robosaber.reports import hardest_sections, render_corpus_report, render_playtest_report, section_miss_rates

PNG = b"\x89PNG\r\n\x1a\n"
# a 1x1 GIF, enough to stand in for a rendered clip
GIF = base64.b64decode("R0lGODlhAQABAIAAAAAAAP///ywAAAAAAQABAAACAUwAOw==")


def outcomes():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 60, 600))
    p_miss = np.where((t >= 20) & (t < 25), 0.6, 0.05)  # one hard stretch
    miss = rng.random(t.size) < p_miss
    outcome = np.where(miss, np.where(rng.random(t.size) < 0.5, "miss", "bad"), "good")
    return pa.table({"agent_id": ["kin-la2"] * t.size, "time_s": t, "outcome": outcome.tolist()})


def test_sections_counts_and_ordering():
    table = pa.table({"time_s": [0.5, 1.0, 4.9, 5.0, 6.0, 12.0, 12.5], "event_type": [0, 2, 1, 0, 0, 3, 2]})
    secs = section_miss_rates(table, window_s=5.0)
    assert secs.column("start_s").to_pylist() == [0.0, 5.0, 10.0]
    assert secs.column("n_attempts").to_pylist() == [3, 2, 1]
    assert secs.column("n_bomb").to_pylist() == [0, 0, 1]
    assert secs.column("miss_rate").to_pylist() == pytest.approx([2 / 3, 0.0, 1.0])
    hard = hardest_sections(table, window_s=5.0, top=2)
    assert hard.column("section").to_pylist() == [2, 0]
    # boolean hits and outcome names give the same sections
    hits = pa.table({"time_s": [0.5, 1.0, 4.9], "hit": [True, False, False]})
    assert section_miss_rates(hits).column("miss_rate").to_pylist() == pytest.approx([2 / 3])
    empty_middle = section_miss_rates(pa.table({"time_s": [1.0, 11.0], "outcome": ["good", "miss"]}))
    assert np.isnan(empty_middle.column("miss_rate")[1].as_py())
    assert hardest_sections(pa.table({"time_s": [1.0, 11.0], "outcome": ["good", "miss"]})).num_rows == 2


def test_hardest_section_is_found():
    hard = hardest_sections(outcomes(), window_s=5.0, top=3)
    assert hard.column("start_s")[0].as_py() == 20.0


@pytest.mark.parametrize("bad", [{"time_s": [1.0], "outcome": ["perfect"]}, {"time_s": [1.0]}, {"time_s": [-1.0], "hit": [True]}])
def test_bad_outcomes_raise(bad):
    with pytest.raises(InputError):
        section_miss_rates(bad)


def _pngs_in(html_text):
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html_text)]


def test_playtest_report(tmp_path):
    clip = tmp_path / "play.gif"
    clip.write_bytes(GIF)
    rng = np.random.default_rng(1)
    agent_scores = pa.table({"agent_id": [f"a{i % 12}" for i in range(60)], "score": rng.beta(8, 2, 60)})
    predictions = pa.table({"profile": [f"decile {i}" for i in range(1, 11)], "n_players": [30] * 10,
                            "predicted_score": np.linspace(0.5, 0.95, 10), "predicted_z": np.linspace(-1.5, 1.5, 10)})
    meta = {"title": "Jungle <Fury>", "mapper": "someone", "difficulty": "ExpertPlus", "notes_per_second": 6.2}
    index = render_playtest_report(tmp_path / "report", map_meta=meta, agent_scores=agent_scores,
                                   per_note_outcomes=outcomes(), predictions=predictions, clip_path=clip, synthetic=True)
    assert index.name == "index.html" and index.is_file()
    text = index.read_text()
    assert "Jungle &lt;Fury&gt;" in text and "<Fury>" not in text  # escaped
    assert 'class="synthetic-banner"' in text
    figs = sorted(p.name for p in (index.parent / "figures").iterdir())
    assert figs == ["agent_scores.png", "profile_predictions.png", "section_miss_rates.png"]
    embedded = _pngs_in(text)
    assert len(embedded) == 3 and all(b.startswith(PNG) and len(b) > 3000 for b in embedded)
    assert embedded == [(index.parent / "figures" / n).read_bytes() for n in
                        ("agent_scores.png", "section_miss_rates.png", "profile_predictions.png")]
    assert (index.parent / "clip.gif").read_bytes() == GIF and 'src="clip.gif"' in text
    hard_table = text.split('class="hardest-sections"')[1].split("</table>")[0]
    assert "<td class=\"num\">20.000</td>" in hard_table.split("</tr>")[1]  # first data row: the 20-25 s stretch
    assert "decile 10" in text


def test_playtest_report_lists_every_run_and_marks_failures(tmp_path):
    from robosaber.reports.agents import ENTRY_KEYS, agent_entries

    base = {"ts_score": 0.5, "n_good": 10, "n_bad": 1, "n_miss": 2, "walls_hit": 0, "bombs_hit": 0, "lookahead_s": 1.0}
    results = [
        {**base, "agent_id": "phys-hm20", "kind": "physics", "hand_mass_scale": 20.0, "seed": 0, "score": 0.01,
         "failed": True, "failed_at_s": 3.25, "fail_reason": "fall", "mean_hand_error_m": 0.14, "mean_head_error_m": 0.09,
         "resets": 3, "falls": 1, "sim_unstable": 0},
        {**base, "agent_id": "kin", "kind": "kinematic", "hand_mass_scale": 1.0, "seed": 1, "score": 0.9,
         "failed": False, "failed_at_s": None, "fail_reason": None, "mean_hand_error_m": None, "mean_head_error_m": None,
         "resets": None, "falls": None, "sim_unstable": None},
    ]
    entries = agent_entries(results)
    assert [e["agent_id"] for e in entries] == ["kin", "phys-hm20"] and set(entries[0]) == set(ENTRY_KEYS)
    assert entries[1]["good"] == 10 and entries[1]["failed_at_s"] == 3.25
    video = tmp_path / "play.mp4"
    video.write_bytes(b"not really a video")
    clip = tmp_path / "play.gif"
    clip.write_bytes(GIF)
    index = render_playtest_report(tmp_path / "r", map_meta={"title": "m"}, agent_scores=pa.table({"score": [0.01, 0.9]}),
                                   per_note_outcomes=outcomes(), predictions=pa.table({"profile": ["p"], "predicted_score": [0.5]}),
                                   agents=entries, clip_path=clip, clip_video=video)
    text = index.read_text()
    table = text.split('class="agent-runs"')[1].split("</table>")[0]
    rows = table.split("<tr")[2:]
    assert "kin" in rows[0] and 'class="failed"' not in rows[0]
    assert 'class="failed"' in rows[1] and "FELL at 3.2 s" in rows[1] and "0.140" in rows[1]
    assert "1 of 2 run(s) failed" in text
    assert (index.parent / "clip.mp4").read_bytes() == video.read_bytes() and 'href="clip.mp4"' in text


def test_playtest_report_without_banner_and_bad_clip(tmp_path):
    kw = dict(map_meta={"map_id": "abc"}, agent_scores={"score": [0.8, 0.9]}, per_note_outcomes=outcomes(),
              predictions={"profile": ["alice"], "predicted_score": [0.7]})
    text = render_playtest_report(tmp_path / "r", **kw).read_text()
    assert "class=\"synthetic-banner\"" not in text and "<video" not in text and "Playtest report: abc" in text
    bad = tmp_path / "clip.avi"
    bad.write_bytes(b"x")
    with pytest.raises(InputError, match="unsupported clip"):
        render_playtest_report(tmp_path / "r2", clip_path=bad, **kw)
    with pytest.raises(InputError, match="does not exist"):
        render_playtest_report(tmp_path / "r3", clip_path=tmp_path / "none.mp4", **kw)
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()  # nothing written on bad input


def test_corpus_report(tmp_path):
    rng = np.random.default_rng(2)
    n = 300
    skill = rng.normal(size=n)
    nps = rng.uniform(1, 9, n)
    scores = pa.table({"player_id": rng.integers(0, 40, n), "map_id": rng.integers(0, 25, n), "notes_per_second": nps,
                       "skill": skill, "score": 1 / (1 + np.exp(-(1.5 + skill - 0.4 * (nps - 5))))})
    index = render_corpus_report(tmp_path / "corpus", scores)
    text = index.read_text()
    assert 'class="synthetic-banner"' in text
    (png,) = _pngs_in(text)
    assert png.startswith(PNG) and png == (index.parent / "figures" / "corpus_scores.png").read_bytes()
    assert "<td class=\"num\">300</td>" in text
    assert "class=\"synthetic-banner\"" not in render_corpus_report(tmp_path / "c2", scores, synthetic=False).read_text()
    with pytest.raises(InputError, match="missing column"):
        render_corpus_report(tmp_path / "c3", {"score": [1.0], "skill": [0.0]})
