"""Object tensors for the simulator, built from a :class:`robosaber.game.objects.Difficulty`.

:func:`prepare_objects` places every note, bomb and wall once per (difficulty, config) and uploads
them to the config's device; :meth:`SimObjects.window` then cuts a time window out of it without
copying (the generator's candidate loop calls it once per chunk). Times are stored relative to
``t_ref`` (s) so float32 keeps sub-millisecond precision over a whole song.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from robosaber.game.njs_events import MIN_NJS, half_jump_s
from robosaber.game.objects import (
    Bombs,
    Difficulty,
    NoteKind,
    Notes,
    ScoringType,
    Walls,
    lane_positions,
    layer_positions,
    object_njs,
    wall_sizes,
)
from robosaber.torchsaber import geometry as geo
from robosaber.torchsaber import kernels as K
from robosaber.torchsaber.config import TorchSaberConfig


@dataclass
class SimObjects:
    """Placed objects on one device.

    ``note_f`` (N, ``N_OBJ_F``) / ``note_i`` (N, ``N_OBJ_I``), ``bomb_f`` / ``bomb_i`` and ``wall_f``
    (M, ``N_WALL_F``) are the kernel inputs (see :mod:`robosaber.torchsaber.kernels`). Host-side
    numpy copies keep what reports need: note times (s, absolute), ids, scoring types, kinds,
    colours. ``note_slice`` / ``bomb_slice`` / ``wall_index`` locate this window in the parent
    (whole-difficulty) objects, so a caller can keep one global dead mask.
    """

    config: TorchSaberConfig
    t_ref: float
    #: The difficulty's NJS (m/s) and half-jump duration (s) for this config; objects carry their own
    #: (``F_NJS``, ``F_RT``, ``W_NJS``), which differ through the song with map NJS events.
    njs: float
    reaction_time: float
    note_f: torch.Tensor
    note_i: torch.Tensor
    bomb_f: torch.Tensor
    bomb_i: torch.Tensor
    wall_f: torch.Tensor
    note_time: np.ndarray
    note_id: np.ndarray
    note_scoring: np.ndarray
    note_kind: np.ndarray
    note_colour: np.ndarray
    note_direction: np.ndarray
    bomb_time: np.ndarray
    wall_time: np.ndarray
    wall_end: np.ndarray
    note_slice: slice = field(default_factory=lambda: slice(0, None))
    bomb_slice: slice = field(default_factory=lambda: slice(0, None))
    wall_index: np.ndarray | None = None
    scoring_t: torch.Tensor | None = None  # (N,) int64 scoring types on device
    link_t: torch.Tensor | None = None  # (N,) bool chain link on device
    note_time_t: torch.Tensor | None = None  # (N,) float32 relative times on device

    @property
    def n_notes(self) -> int:
        return int(self.note_f.shape[0])

    @property
    def n_bombs(self) -> int:
        return int(self.bomb_f.shape[0])

    @property
    def n_walls(self) -> int:
        return int(self.wall_f.shape[0])

    @property
    def device(self) -> torch.device:
        return self.note_f.device

    def window(self, t_start: float, t_end: float) -> "SimObjects":
        """Objects that can appear to frames in ``[t_start, t_end]`` (s): a view, no copies.

        Notes and bombs are kept when ``t_start + appear_dt[0] < t < t_end + appear_dt[1]``; walls
        when their span overlaps that window. Slices are relative to this object's rows and are
        composed, so ``window`` of a window still points into the original difficulty.
        """
        lo, hi = self.config.appear_dt
        a, b = np.searchsorted(self.note_time, [t_start + lo, t_end + hi], side="right")
        a2, b2 = np.searchsorted(self.bomb_time, [t_start + lo, t_end + hi], side="right")
        keep = np.nonzero((self.wall_time < t_end + hi) & (self.wall_end > t_start + lo))[0]
        base_n = self.note_slice.start or 0
        base_b = self.bomb_slice.start or 0
        widx = keep if self.wall_index is None else self.wall_index[keep]
        keep_t = torch.as_tensor(keep, dtype=torch.long).to(self.device)
        return replace(
            self,
            note_f=self.note_f[a:b],
            note_i=self.note_i[a:b],
            bomb_f=self.bomb_f[a2:b2],
            bomb_i=self.bomb_i[a2:b2],
            wall_f=self.wall_f.index_select(0, keep_t) if len(keep) != self.n_walls else self.wall_f,
            note_time=self.note_time[a:b],
            note_id=self.note_id[a:b],
            note_scoring=self.note_scoring[a:b],
            note_kind=self.note_kind[a:b],
            note_colour=self.note_colour[a:b],
            note_direction=self.note_direction[a:b],
            bomb_time=self.bomb_time[a2:b2],
            wall_time=self.wall_time[keep],
            wall_end=self.wall_end[keep],
            note_slice=slice(base_n + int(a), base_n + int(b)),
            bomb_slice=slice(base_b + int(a2), base_b + int(b2)),
            wall_index=widx,
            scoring_t=self.scoring_t[a:b] if self.scoring_t is not None else None,
            link_t=self.link_t[a:b] if self.link_t is not None else None,
            note_time_t=self.note_time_t[a:b] if self.note_time_t is not None else None,
        )


@dataclass(frozen=True)
class _Placed:
    """Per-object inputs of :func:`_note_rows`: times (s, absolute), lane and layer positions (lane /
    layer units), cut directions, angle offsets (degrees), colours, any-direction flags, NJS (m/s) and
    half-jump durations (s)."""

    time: np.ndarray
    lane: np.ndarray
    layer: np.ndarray
    direction: np.ndarray
    angle: np.ndarray
    colour: np.ndarray
    any_dir: np.ndarray
    njs: np.ndarray
    rt: np.ndarray


def _note_rows(o: _Placed, is_bomb: bool, t_ref: float, cfg: TorchSaberConfig) -> tuple[np.ndarray, np.ndarray]:
    n = len(o.time)
    f = np.zeros((n, K.N_OBJ_F), dtype=np.float64)
    i = np.zeros((n, K.N_OBJ_I), dtype=np.int32)
    f[:, K.F_TIME] = o.time - t_ref
    f[:, K.F_Y] = geo.lane_y(o.lane, cfg)
    f[:, K.F_Z] = geo.layer_z(o.layer, cfg)
    f[:, K.F_G] = geo.jump_gravity(o.layer, o.rt, cfg)
    f[:, K.F_NJS] = o.njs
    f[:, K.F_RT] = o.rt if cfg.jump else 0.0
    if is_bomb:
        rot = np.zeros(n)
        i[:, K.I_KIND] = K.KIND_BOMB
        i[:, K.I_COLOUR] = -1
        i[:, K.I_ANYDIR] = 1
        if cfg.bomb_radius > 0:
            f[:, K.F_RADIUS] = cfg.bomb_radius
            f[:, K.F_REACH] = cfg.bomb_radius
        else:
            f[:, K.F_BX:K.F_BZ + 1] = 0.5 * np.asarray(cfg.bomb_box)
            f[:, K.F_REACH] = geo.box_circumradius(cfg.bomb_box)
    else:
        rot = geo.note_rotation_deg(o.direction, o.angle, cfg)
        i[:, K.I_KIND] = K.KIND_NOTE
        i[:, K.I_COLOUR] = o.colour
        i[:, K.I_ANYDIR] = o.any_dir.astype(np.int32)
        box = np.where(o.any_dir[:, None] & (o.direction[:, None] == geo.DOT), cfg.good_box_dot, cfg.good_box_arrow)
        f[:, K.F_GX:K.F_GZ + 1] = 0.5 * box
        f[:, K.F_BX:K.F_BZ + 1] = 0.5 * np.asarray(cfg.bad_box)
        f[:, K.F_REACH] = max(
            geo.box_circumradius(cfg.good_box_arrow, cfg.good_box_shift),
            geo.box_circumradius(cfg.good_box_dot, cfg.good_box_shift),
            geo.box_circumradius(cfg.bad_box),
        )
    f[:, K.F_COS] = np.cos(np.radians(rot))
    f[:, K.F_SIN] = np.sin(np.radians(rot))
    return f, i


def object_jumps(
    objs: Notes | Bombs | Walls, difficulty: Difficulty, njs: float, rt: float, base_njs: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-object NJS (m/s) and half-jump duration (s) for this config.

    ``njs`` / ``rt`` are the config's NJS and half-jump duration of the difficulty (fallback, the
    player's jump distance); an object whose own NJS differs from the difficulty's (map NJS events)
    gets the same change on top of ``njs`` (scaled by ``njs / base_njs``: ``base_njs`` is the NJS
    before ``cfg.njs_multiplier``, default ``njs``), and its half-jump duration follows by the
    game's rule (:func:`robosaber.game.njs_events.half_jump_s`).
    """
    base_njs = njs if base_njs is None else base_njs
    own = object_njs(objs, difficulty.njs)
    # njs already carries cfg.njs_multiplier; the events' changes are scaled the same way
    v = np.maximum(njs + (own - float(difficulty.njs)) * (njs / max(base_njs, MIN_NJS)), MIN_NJS)
    if rt <= 0:
        return v, np.zeros(len(objs))
    return v, half_jump_s(rt, njs, v)


def prepare_objects(
    difficulty: Difficulty,
    config: TorchSaberConfig,
    t_start: float | None = None,
    t_end: float | None = None,
) -> SimObjects:
    """Place the difficulty's colour notes (and chain links), bombs and walls for ``config``.

    ``t_start`` / ``t_end`` (song seconds of the first and last frame to simulate) restrict the
    objects to those that can appear in that span (see :meth:`SimObjects.window`); ``None`` keeps
    everything. Notes of scoring type Ignore / NoScore stay in (they can still be cut) and score 0.
    Chain links accept any cut direction in both rule sets. Objects are placed at their exact
    positions (off the 4x3 grid too) with their own NJS and half-jump duration (:func:`object_jumps`).
    """
    cfg = config
    base_njs = geo.effective_njs(difficulty.njs, difficulty.bpm, difficulty.rank, cfg)
    njs = base_njs * cfg.njs_multiplier
    if cfg.jump_distance is not None and cfg.jump_distance > 0:
        rt = cfg.jump_distance / (2.0 * njs)  # the player's own jump distance (game setting / mods)
    else:
        rt = geo.half_jump_duration(difficulty.bpm, njs, difficulty.njs_offset) if difficulty.bpm > 0 else 0.0
    notes, bombs, walls = difficulty.notes, difficulty.bombs, difficulty.walls
    times = [a for a in (notes.time_s, bombs.time_s, walls.time_s) if len(a)]
    t_ref = float(math.floor(min(float(a.min()) for a in times))) if times else 0.0

    direction = np.asarray(notes.direction, dtype=np.int64)
    kind = np.asarray(notes.kind, dtype=np.int64)
    any_dir = (direction == geo.DOT) | (direction < 0) | (direction > 8) | (kind == NoteKind.CHAIN_LINK)
    nf, ni = _note_rows(
        _Placed(
            np.asarray(notes.time_s, dtype=np.float64), lane_positions(notes), layer_positions(notes), direction,
            np.asarray(notes.angle, dtype=np.float64), np.asarray(notes.colour, dtype=np.int32), any_dir,
            *object_jumps(notes, difficulty, njs, rt, base_njs),
        ),
        False, t_ref, cfg,
    )
    nb = len(bombs)
    bf, bi = _note_rows(
        _Placed(
            np.asarray(bombs.time_s, dtype=np.float64), lane_positions(bombs), layer_positions(bombs),
            np.zeros(nb, dtype=np.int64), np.zeros(nb), np.full(nb, -1, dtype=np.int32), np.ones(nb, dtype=bool),
            *object_jumps(bombs, difficulty, njs, rt, base_njs),
        ),
        True, t_ref, cfg,
    )
    wf = np.zeros((len(walls), K.N_WALL_F), dtype=np.float64)
    if len(walls):
        width, height = wall_sizes(walls)
        y0, y1, z0, z1 = geo.wall_box(lane_positions(walls), layer_positions(walls), width, height, cfg)
        wf[:, K.W_TIME] = np.asarray(walls.time_s) - t_ref
        wf[:, K.W_DUR] = np.asarray(walls.duration_s)
        # negative sizes (Mapping Extensions) flip a box; the head test needs min <= max
        wf[:, K.W_YMIN], wf[:, K.W_YMAX] = np.minimum(y0, y1), np.maximum(y0, y1)
        wf[:, K.W_ZMIN], wf[:, K.W_ZMAX] = np.minimum(z0, z1), np.maximum(z0, z1)
        wf[:, K.W_NJS] = object_jumps(walls, difficulty, njs, rt, base_njs)[0]
    dev = torch.device(cfg.device)
    scoring = np.asarray(notes.scoring_type, dtype=np.int64)
    scoring = np.where(scoring == ScoringType.NOT_RECORDED, int(ScoringType.NORMAL), scoring)

    def t32(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32)).to(dev)

    def i32(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.ascontiguousarray(a, dtype=np.int32)).to(dev)

    wall_time = np.asarray(walls.time_s, dtype=np.float64)
    objs = SimObjects(
        config=cfg,
        t_ref=t_ref,
        njs=njs,
        reaction_time=rt,
        note_f=t32(nf),
        note_i=i32(ni),
        bomb_f=t32(bf),
        bomb_i=i32(bi),
        wall_f=t32(wf),
        note_time=np.asarray(notes.time_s, dtype=np.float64),
        note_id=np.asarray(notes.note_id, dtype=np.int64),
        note_scoring=scoring,
        note_kind=kind,
        note_colour=np.asarray(notes.colour, dtype=np.int64),
        note_direction=direction,
        bomb_time=np.asarray(bombs.time_s, dtype=np.float64),
        wall_time=wall_time,
        wall_end=wall_time + np.asarray(walls.duration_s, dtype=np.float64),
        scoring_t=torch.as_tensor(scoring, dtype=torch.long).to(dev),
        link_t=torch.as_tensor(kind == NoteKind.CHAIN_LINK).to(dev),
        note_time_t=t32(nf[:, K.F_TIME]),
    )
    if t_start is not None or t_end is not None:
        lo = -1e9 if t_start is None else t_start
        hi = 1e9 if t_end is None else t_end
        objs = objs.window(lo, hi)
    return objs
