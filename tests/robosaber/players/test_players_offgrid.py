"""The scripted player on a map with objects off the 4x3 grid: it reaches off-grid and precisely
placed notes and keeps its head out of off-grid walls, as TorchSaber (game rules) scores it."""

from __future__ import annotations

import json

import numpy as np

from robosaber.formats.maps import read_map
from robosaber.players.checks import head_in_walls
from robosaber.players.player import play
from robosaber.players.skill import Skill
from robosaber.torchsaber.config import TorchSaberConfig
from robosaber.torchsaber.simulate import score_motion

INFO = {"_version": "2.0.0", "_songName": "S", "_beatsPerMinute": 60,
        "_difficultyBeatmapSets": [{"_beatmapCharacteristicName": "Standard", "_difficultyBeatmaps": [
            {"_difficulty": "Expert", "_difficultyRank": 7, "_beatmapFilename": "E.dat", "_noteJumpMovementSpeed": 16,
             "_noteJumpStartBeatOffset": 0, "_customData": {"_requirements": ["Mapping Extensions"]}}]}]}
# 60 BPM: beats are seconds
DIFF = {"version": "3.2.0",
        "colorNotes": [{"b": 2, "x": 4, "y": 1, "c": 1, "d": 1},          # right of the grid
                       {"b": 3.5, "x": -1, "y": 1, "c": 0, "d": 1},       # left of the grid
                       {"b": 5, "x": 1500, "y": 2500, "c": 0, "d": 0},    # precise: lane 0.5, layer 1.5
                       {"b": 6.5, "x": 2, "y": 3, "c": 1, "d": 0},        # above the top row
                       {"b": 11, "x": 3, "y": 0, "c": 1, "d": 1}],
        "obstacles": [{"b": 8, "d": 1.5, "x": -1, "y": 0, "w": 4500, "h": 5}]}  # lanes -1 to 2.5 (precise width): over the head


def test_player_reaches_off_grid_notes_and_avoids_off_grid_walls(tmp_path):
    (tmp_path / "Info.dat").write_text(json.dumps(INFO))
    (tmp_path / "E.dat").write_text(json.dumps(DIFF))
    d = read_map(tmp_path).difficulty("Expert")
    assert d.n_out_of_grid == 5
    skill = Skill.expert()
    motion = play(d, skill, 0)
    assert np.all(head_in_walls(motion, d, skill.height_m) == 0)
    # the wall reaches 0.3 m right of the centre line: the head has leant out of it
    t = motion.times
    assert motion.pos[(t > 8.0) & (t < 9.0), 0, 1].max() < -0.3
    res = score_motion(motion, d, TorchSaberConfig.game(player_height=skill.height_m)).to_numpy()
    assert int(res["n_good"][0]) == len(d.notes), res["outcome"]
    assert not bool(res["wall_head_inside"][0].any())
