"""Demo corpus: deterministic by seed, the corpus shape PSP needs, judged recordings read back exactly."""

from __future__ import annotations

import numpy as np

from robosaber.formats.mapgen import write_map_folder
from robosaber.formats.maps import read_map
from robosaber.formats.recording import read_recording
from robosaber.game.replay_score import recompute_score
from robosaber.synthetic.corpus import CorpusSpec, build_maps, play_and_judge, sample_users


def _spec(**kw):
    return CorpusSpec(**{"seed": 3, "n_maps": 6, "n_users": 8, "plays_per_user": 3, "min_duration_s": 20, "max_duration_s": 25, **kw})


def test_maps_and_users_are_deterministic_and_shaped_for_psp():
    a, b = build_maps(_spec()), build_maps(_spec())
    assert [m.files for m in a] == [m.files for m in b]
    assert {m.version for m in a} == {"2", "3", "4"}
    assert build_maps(_spec(seed=4))[0].files != a[0].files
    users = sample_users(_spec(), a)
    again = sample_users(_spec(), a)
    assert [(u.user_id, u.ability, u.plays) for u in users] == [(u.user_id, u.ability, u.plays) for u in again]
    played = np.zeros(len(a), int)
    for u in users:
        assert 1 <= len(u.plays) <= 3 and len(set(mi for mi, _ in u.plays)) == len(u.plays)
        for mi, d in u.plays:
            assert d in a[mi].difficulties
            played[mi] += 1
    novel = [i for i, m in enumerate(a) if m.popularity == 0]
    assert novel and all(played[i] == 0 for i in novel)  # some maps have no players at all
    assert played.max() > played[played > 0].min()  # some maps many players, some few
    # skill follows ability: the strongest user has the tighter aim
    lo, hi = min(users, key=lambda u: u.ability), max(users, key=lambda u: u.ability)
    assert hi.skill.aim_noise_m < lo.skill.aim_noise_m


def test_a_judged_play_reads_back_with_its_score_reproducible(tmp_path):
    maps = build_maps(_spec(n_maps=3))
    users = sample_users(_spec(n_maps=3), maps)
    mi, diff = users[0].plays[0]
    folder = write_map_folder(maps[mi].files, tmp_path / "m")
    data = play_and_judge(folder, diff, users[0], "rec-1", seed=11)
    assert data == play_and_judge(folder, diff, users[0], "rec-1", seed=11)  # deterministic by seed
    rec = read_recording(data, "rec-1.xror")
    bm = read_map(folder)
    assert rec.synthetic and rec.map_hash == bm.hash and rec.difficulty == diff
    assert rec.stored_score == recompute_score(rec) > 0
    # every colour note of the difficulty is accounted for exactly once (good, bad or miss)
    note_events = rec.notes.event_type != 3
    assert sorted(rec.notes.note_id[note_events]) == sorted(bm.difficulty(diff).notes.note_id)
