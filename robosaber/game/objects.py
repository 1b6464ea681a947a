"""The normalised map object model every other part of Robo-Saber consumes.

Readers of every map format (v2, v3, v4) produce these types; TorchSaber, the players, the generator
and the lake tables read only these. Units: time in seconds of song time (after BPM changes, see
``robosaber.game.timing``), beats as written in the file, lanes 0-3 left to right as seen by the
player, layers 0-2 bottom to top. Walls use the unified ``(lane, layer, width, height)`` form of
docs/map-formats.md section 9 (widths in lanes, heights in layers).

Objects may sit off the 4x3 grid (lanes below 0 or above 3, layers outside 0-2, Mapping Extensions'
precise positions between cells). ``lane`` / ``layer`` / ``width`` / ``height`` are then the nearest
whole cell or size, and the float columns ``lane_pos`` / ``layer_pos`` / ``width_lanes`` /
``height_layers`` hold the exact values (same units). ``njs`` is each object's note jump speed
(m/s) at its own time (map v4.1 NJS events; the difficulty's NJS otherwise). These float columns
may be left empty by code that builds objects by hand: empty means "the whole-cell values" and
"the difficulty's NJS"; read them through :func:`lane_positions`, :func:`layer_positions`,
:func:`wall_sizes` and :func:`object_njs`.

Objects are stored column-wise (one numpy array per field) because every consumer is vectorised.
All arrays of one object kind have the same length and are sorted by ``time_s`` (stable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

DIFFICULTY_RANKS: dict[str, int] = {"Easy": 1, "Normal": 3, "Hard": 5, "Expert": 7, "ExpertPlus": 9}
RANK_DIFFICULTIES: dict[int, str] = {v: k for k, v in DIFFICULTY_RANKS.items()}

CHARACTERISTICS = (
    "Standard",
    "OneSaber",
    "NoArrows",
    "360Degree",
    "90Degree",
    "Lawless",
    "Legacy",
    "Lightshow",
)


class ScoringType(IntEnum):
    """BSOR scoring-type digit (the game's enum + 2), as in BSOR note ids."""

    NOT_RECORDED = 0
    IGNORE = 1
    NO_SCORE = 2
    NORMAL = 3
    ARC_HEAD = 4
    ARC_TAIL = 5
    CHAIN_HEAD = 6
    CHAIN_LINK = 7
    ARC_HEAD_ARC_TAIL = 8
    CHAIN_HEAD_ARC_TAIL = 9
    CHAIN_LINK_ARC_HEAD = 10
    CHAIN_HEAD_ARC_HEAD = 11
    CHAIN_HEAD_ARC_HEAD_ARC_TAIL = 12


class NoteKind(IntEnum):
    """What a row of :class:`Notes` is."""

    NOTE = 0
    CHAIN_LINK = 1


def note_id(scoring_type: int, lane: int, layer: int, colour: int, direction: int) -> int:
    """BSOR note id of a colour note or chain link (short form, or long form for codes >= 10)."""
    if scoring_type >= 10 or lane > 9 or layer > 9 or lane < 0 or layer < 0:
        return scoring_type * 10_000_000 + lane * 1_000_000 + layer * 100_000 + colour * 10 + direction
    return scoring_type * 10000 + lane * 1000 + layer * 100 + colour * 10 + direction


def _f64(n: int = 0) -> np.ndarray:
    return np.zeros(n, dtype=np.float64)


def _i32(n: int = 0) -> np.ndarray:
    return np.zeros(n, dtype=np.int32)


@dataclass
class Notes:
    """Colour notes and expanded chain links (scoring elements), sorted by time.

    ``direction`` is the cut direction code 0-8 (8 = dot); ``angle`` the v3/v4 angle offset in
    counter-clockwise degrees; ``colour`` 0 left/red, 1 right/blue.
    """

    time_s: np.ndarray = field(default_factory=_f64)
    beat: np.ndarray = field(default_factory=_f64)
    lane: np.ndarray = field(default_factory=_i32)
    layer: np.ndarray = field(default_factory=_i32)
    colour: np.ndarray = field(default_factory=_i32)
    direction: np.ndarray = field(default_factory=_i32)
    angle: np.ndarray = field(default_factory=_f64)
    scoring_type: np.ndarray = field(default_factory=_i32)
    kind: np.ndarray = field(default_factory=_i32)
    note_id: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    lane_pos: np.ndarray = field(default_factory=_f64)
    layer_pos: np.ndarray = field(default_factory=_f64)
    njs: np.ndarray = field(default_factory=_f64)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


@dataclass
class Bombs:
    """Bombs, sorted by time."""

    time_s: np.ndarray = field(default_factory=_f64)
    beat: np.ndarray = field(default_factory=_f64)
    lane: np.ndarray = field(default_factory=_i32)
    layer: np.ndarray = field(default_factory=_i32)
    lane_pos: np.ndarray = field(default_factory=_f64)
    layer_pos: np.ndarray = field(default_factory=_f64)
    njs: np.ndarray = field(default_factory=_f64)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


@dataclass
class Walls:
    """Obstacles in the unified form: left edge lane, bottom layer, width (lanes), height (layers).

    ``duration_s`` is ``t(beat + duration_beats) - t(beat)`` (both ends converted, never an affine
    shift of the duration).
    """

    time_s: np.ndarray = field(default_factory=_f64)
    beat: np.ndarray = field(default_factory=_f64)
    duration_s: np.ndarray = field(default_factory=_f64)
    duration_beats: np.ndarray = field(default_factory=_f64)
    lane: np.ndarray = field(default_factory=_i32)
    layer: np.ndarray = field(default_factory=_i32)
    width: np.ndarray = field(default_factory=_i32)
    height: np.ndarray = field(default_factory=_i32)
    lane_pos: np.ndarray = field(default_factory=_f64)
    layer_pos: np.ndarray = field(default_factory=_f64)
    width_lanes: np.ndarray = field(default_factory=_f64)
    height_layers: np.ndarray = field(default_factory=_f64)
    njs: np.ndarray = field(default_factory=_f64)

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


def _exact(exact: np.ndarray, whole: np.ndarray) -> np.ndarray:
    """The exact float column when it is filled, else the whole-cell one as float64."""
    if len(exact) == len(whole):
        return np.asarray(exact, dtype=np.float64)
    return np.asarray(whole, dtype=np.float64)


def lane_positions(objs: Notes | Bombs | Walls) -> np.ndarray:
    """Exact lane positions (lane units; a wall's left edge lane) of notes, bombs or walls."""
    return _exact(objs.lane_pos, objs.lane)


def layer_positions(objs: Notes | Bombs | Walls) -> np.ndarray:
    """Exact layer positions (layer units; a wall's bottom layer) of notes, bombs or walls."""
    return _exact(objs.layer_pos, objs.layer)


def wall_sizes(walls: Walls) -> tuple[np.ndarray, np.ndarray]:
    """Exact wall widths (lanes) and heights (layers)."""
    return _exact(walls.width_lanes, walls.width), _exact(walls.height_layers, walls.height)


def object_njs(objs: Notes | Bombs | Walls, njs: float) -> np.ndarray:
    """Each object's NJS (m/s): its own column when filled, else the difficulty's ``njs``."""
    if len(objs.njs) == len(objs):
        return np.asarray(objs.njs, dtype=np.float64)
    return np.full(len(objs), float(njs))


@dataclass
class Arc:
    """An arc (slider): it scores nothing by itself but changes its end notes' scoring types."""

    colour: int
    head_beat: float
    head_time_s: float
    head_lane: int
    head_layer: int
    head_direction: int
    tail_beat: float
    tail_time_s: float
    tail_lane: int
    tail_layer: int
    tail_direction: int
    mid_anchor: int = 0
    #: Exact head and tail positions (lane, layer units) when they are off whole cells; None: the cells.
    head_pos: tuple[float, float] | None = None
    tail_pos: tuple[float, float] | None = None


@dataclass
class Chain:
    """A chain (burst slider) as written; its links are expanded into :class:`Notes` rows."""

    colour: int
    head_beat: float
    head_time_s: float
    head_lane: int
    head_layer: int
    head_direction: int
    tail_beat: float
    tail_time_s: float
    tail_lane: int
    tail_layer: int
    slice_count: int
    squish: float
    #: Exact head and tail positions (lane, layer units) when they are off whole cells; None: the cells.
    head_pos: tuple[float, float] | None = None
    tail_pos: tuple[float, float] | None = None


@dataclass
class Difficulty:
    """One playable difficulty of a map (one characteristic + difficulty name)."""

    characteristic: str
    difficulty: str
    rank: int
    filename: str
    version: str
    njs: float
    njs_offset: float
    bpm: float
    notes: Notes = field(default_factory=Notes)
    bombs: Bombs = field(default_factory=Bombs)
    walls: Walls = field(default_factory=Walls)
    arcs: list[Arc] = field(default_factory=list)
    chains: list[Chain] = field(default_factory=list)
    requirements: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    #: Objects as written (colour notes, bombs, walls, arcs, chains) off the 4x3 grid.
    n_out_of_grid: int = 0
    #: Map v4.1 NJS events (``robosaber.game.njs_events.NjsEvent``), sorted by beat.
    njs_events: list = field(default_factory=list)

    @property
    def is_standard(self) -> bool:
        return self.characteristic == "Standard"


@dataclass
class BeatMap:
    """A whole map: metadata plus its difficulties in Info order.

    ``hash`` is the BeatSaver version hash (40 upper-case hex characters).
    """

    hash: str
    song_name: str
    song_sub_name: str
    song_author: str
    mapper: str
    bpm: float
    song_time_offset: float
    info_version: str
    source: str
    difficulties: list[Difficulty] = field(default_factory=list)
    duration_s: float = 0.0
    synthetic: bool = False

    def difficulty(self, name: str, characteristic: str = "Standard") -> Difficulty:
        """The difficulty with this name (e.g. ``ExpertPlus``) and characteristic."""
        for d in self.difficulties:
            if d.difficulty.lower() == name.lower() and d.characteristic.lower() == characteristic.lower():
                return d
        have = ", ".join(f"{d.characteristic}/{d.difficulty}" for d in self.difficulties)
        raise KeyError(f"map {self.hash} has no {characteristic}/{name} (has {have})")
