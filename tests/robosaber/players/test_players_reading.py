import dataclasses

import numpy as np
import pytest

from robosaber.formats.mapgen import generate_map, write_map_folder
from robosaber.formats.maps import read_map
from robosaber.game.objects import NoteKind
from robosaber.players.player import plan_play
from robosaber.players.reading import note_weights
from robosaber.players.reading import read_map as read_notes
from robosaber.players.skill import Skill


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    files = generate_map(11, difficulties=("Easy", "ExpertPlus"), version="3", bpm=150.0, duration_s=40.0,
                         nps={"Easy": 1.2, "ExpertPlus": 7.5}, njs={"Easy": 10.0, "ExpertPlus": 18.0})
    bm = read_map(write_map_folder(files, tmp_path_factory.mktemp("reading") / "m"))
    return bm.difficulty("Easy"), bm.difficulty("ExpertPlus")


def _read(diff, lookahead_s, read_time_s=0.15, reaction_s=0.3):
    return read_notes(diff, lookahead_s=lookahead_s, read_time_s=read_time_s, reaction_s=reaction_s, late_limit_s=0.08)


def test_sparse_maps_cost_little(maps):
    easy, dense = maps
    r = _read(easy, 1.0)
    assert r.n_dropped == 0 and np.all(r.late_s == 0.0)
    # a 0.5 s horizon leaves 0.2 s to read: a jump or a wall beside a note is a little late, rarely lost
    short = _read(easy, 0.5)
    assert short.n_dropped / len(easy.notes) < 0.05 < _read(dense, 0.5).n_dropped / len(dense.notes)


def test_dense_maps_cost_short_lookaheads_and_slow_readers_more(maps):
    _, dense = maps
    drops = [_read(dense, la).n_dropped for la in (2.0, 1.0, 0.5)]
    assert drops[0] <= drops[1] < drops[2]
    assert _read(dense, 0.5, read_time_s=0.2).n_dropped > _read(dense, 0.5, read_time_s=0.1).n_dropped
    assert _read(dense, 2.0, read_time_s=0.0).n_dropped == 0  # reading limits off


def test_chain_links_are_free_and_never_misread(maps):
    _, dense = maps
    links = np.asarray(dense.notes.kind) == NoteKind.CHAIN_LINK
    w = note_weights(dense)
    assert np.all(w[links] == 0.0) and np.all(w[~links] > 0.0)
    assert not _read(dense, 0.5, read_time_s=0.3).dropped[links].any()


def test_queue_by_hand():
    """Four notes 0.1 s apart, visible 0.5 s ahead, 0.15 s each to read, 0.3 s reaction: reading ends
    at 0.65, 0.80, 0.95 s; the third is due read at 0.90 s (0.05 s late: swung late), the fourth would
    end at 1.10 s, 0.1 s after its 1.0 s deadline (over the 0.08 s limit: misread, no time spent)."""
    from types import SimpleNamespace

    from robosaber.game.objects import Bombs, Notes, Walls

    t = np.array([1.0, 1.1, 1.2, 1.3])
    n = len(t)
    notes = Notes(time_s=t, beat=t, lane=np.array([1, 2, 1, 2], np.int32), layer=np.zeros(n, np.int32),
                  colour=np.array([0, 1, 0, 1], np.int32), direction=np.ones(n, np.int32), angle=np.zeros(n),
                  scoring_type=np.zeros(n, np.int32), kind=np.zeros(n, np.int32), note_id=np.zeros(n, np.int64),
                  lane_pos=np.zeros(n), layer_pos=np.zeros(n), njs=np.full(n, 16.0))
    r = _read(SimpleNamespace(notes=notes, bombs=Bombs(), walls=Walls()), 0.5)
    np.testing.assert_allclose(r.late_s, [0.0, 0.0, 0.05, 0.0], atol=1e-12)
    assert r.dropped.tolist() == [False, False, False, True]


def test_short_lookahead_scores_worse_on_dense_maps_only(maps):
    from robosaber.torchsaber import TorchSaberConfig, score_motion

    def score(diff, la):
        sk = Skill.intermediate(lookahead_s=la)
        perf = plan_play(diff, sk, 0)
        r = score_motion(perf.motion, diff, dataclasses.replace(TorchSaberConfig.game(), player_height=sk.height_m)).to_numpy()
        return int(np.asarray(r["score"])[0]) / max(int(r["max_score"] or 0), 1)

    easy, dense = maps
    assert score(dense, 0.5) < score(dense, 2.0) - 0.03
    assert score(easy, 0.5) == pytest.approx(score(easy, 2.0), abs=0.01)


def test_a_row_of_walls_is_read_as_one_formation():
    """Real maps place hundreds of short walls in rows (one per beat): each row is read once, a wall
    after a gap longer than WALL_GROUP_S starts a new formation, and overlapping walls join one."""
    from types import SimpleNamespace

    from robosaber.game.objects import Walls
    from robosaber.players.reading import WALL_GROUP_S, WALL_WEIGHT, wall_weights

    row = [10.0 + 0.35 * k for k in range(20)]  # 0.02 s walls every 0.35 s: one formation
    later = [row[-1] + 0.02 + WALL_GROUP_S + 0.1, 30.0]  # a new one after the gap; a lone wall
    t = np.array(row + later)
    dur = np.array([0.02] * 20 + [3.0, 0.5])
    w = wall_weights(SimpleNamespace(walls=Walls(time_s=t, duration_s=dur)))
    assert w.sum() == 3 * WALL_WEIGHT
    assert w[0] == w[20] == w[21] == WALL_WEIGHT and not w[1:20].any()
    # a long wall holds its formation open until it ends: a wall inside it costs nothing
    w2 = wall_weights(SimpleNamespace(walls=Walls(time_s=np.array([0.0, 2.5]), duration_s=np.array([3.0, 0.1]))))
    assert w2.tolist() == [WALL_WEIGHT, 0.0]
