"""Rule-set configuration of TorchSaber (docs/beatsaber.md sections 2-10).

Rule sets are named presets of :class:`TorchSaberConfig`, looked up with :func:`rule_set` in
:data:`RULE_SETS`:

* ``torchsaber``: the Robo-Saber paper's simplified simulator with the values of the released code
  (``namheegordonkim/robo-saber``, ``vendor/torch_saber/torch_saber.py``).
* ``torchsaber_paper``: the same simulator with the values the paper's text gives.
* ``game``: the real game as far as it can be reconstructed (jump arc, jump offset, 0.18 m bomb
  spheres, +-60 degree direction window, 2 m/s speed gate, accumulated swing angles, accuracy,
  combo multiplier, energy).

Every rule where the presets differ is a named field that the presets set (``layer_base``,
``wall_far_offsets``, ``small_box_good``, ...), so the simulator reads fields, never the preset's
name. One choice stays a family: ``rules`` (``torchsaber`` or ``game``) picks how a good cut is
scored (the released swing score and eq. 8, or the game's cut ratings, accuracy, multiplier and
energy), because those are two different scoring pipelines with different outputs, not a value.

All lengths in metres, times in seconds, angles in degrees. Positions are in the TorchSaber frame
(+x forward toward the incoming notes, +y left, +z up).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal, get_args

from robosaber.motion.types import REFERENCE_HEIGHT_M

#: The scoring family: which swing score, totals and outputs a simulation produces.
Rules = Literal["torchsaber", "game"]
#: Height added to the layer heights: half the player height, or the game's ``jumpOffsetY``.
LayerBase = Literal["half_height", "jump_offset"]
#: NJS used when the map gives none: BPM / 10, or the game's fallback per difficulty rank.
NjsFallback = Literal["bpm", "difficulty"]
#: Vertical wall extents: whole layer steps from the layer heights, or the game's floor heights.
WallHeights = Literal["layer_steps", "floor_heights"]
#: Velocity of the cut rules: a Gaussian-smoothed central difference, or the frame's segment.
VelocityRule = Literal["smoothed_gradient", "backward_difference"]


@dataclass(frozen=True)
class TorchSaberConfig:
    """Every tunable of the simulator. Build a named rule set with :func:`rule_set` (or
    :meth:`torchsaber`, :meth:`torchsaber_paper`, :meth:`game`), then ``with_``.

    Geometry (TorchSaber frame, metres):

    * ``lane_width`` lateral lane spacing; lane ``i`` sits at ``y = 1.5*lane_width - lane_width*i + y_offset``.
    * ``layer_heights`` hit heights of layers 0-2 before the layer base is added; ``layer_base``
      picks it: ``"half_height"`` adds ``player_height/2`` (torchsaber), ``"jump_offset"`` the game's
      ``jumpOffsetY(player_height)``, see :func:`robosaber.torchsaber.geometry.layer_base`.
      ``z_offset`` is an extra free offset.
    * ``njs_fallback`` the NJS (m/s) of a map that gives 0: ``"bpm"`` BPM/10 (released code) or
      ``"difficulty"`` the game's fallback per difficulty rank.
    * ``wall_heights`` vertical wall extents: ``"layer_steps"`` (released code: whole steps of the
      layer spacing from half a step below the layer) or ``"floor_heights"`` (the game's
      ``LineYPos`` floor heights, 0.6 m per height unit, capped at 3.1 m), see
      :func:`robosaber.torchsaber.geometry.wall_box`. ``wall_far_offsets``: how many ``x_offset`` the
      far face of a wall carries (2 in the released code, which adds it twice; 1 in the game).
    * ``x_offset`` forward distance of the note centre from the origin at its hit time; a note is at
      ``x = dt*NJS + x_offset`` where ``dt`` is its time to arrival. With ``x_follows_head`` the head's
      x of that frame is added (the game moves notes toward the head).
    * ``jump`` (game): notes rise from ``floor_heights`` to the hit height on a gravity arc over the
      half-jump duration RT; ``njs_multiplier`` scales every NJS (map and events; modifiers that
      move notes at another speed per song second, ``robosaber.game.modifiers``);
      ``jump_distance`` (m, BSOR ``info.jumpDistance``, the player's setting)
      gives RT = JD / (2 NJS); ``None`` computes RT from the map (docs/beatsaber.md section 4). RT also
      sets how much of the head's forward offset a note carries before its hit time (game
      ``MoveTowardsHead``: weight ``3t - 2t^2`` of the jump fraction t, 1 from the hit on).
    * ``good_box_arrow`` / ``good_box_dot`` full edge lengths (forward, lateral, vertical) of the
      good-cut box, shifted ``good_box_shift`` toward the player; ``bad_box`` the centred bad-cut cube.
    * ``bomb_radius`` > 0: bombs are spheres; 0: bombs are ``bomb_box`` cubes.
    * ``moving_boxes``: test each keypoint's motion relative to the moving object; otherwise both
      segment ends are tested against the object at the later frame (released code, and the game).
    * ``rect_sweep``: the game's swept volume instead of keypoint segments: per frame, a flat
      rectangle along the current blade reaching back toward the previous blade midpoint
      (decompiled ``Saber.Update`` / ``GeometryTools.ThreePointsToBox`` + ``Physics.OverlapBox``),
      tested exactly against boxes (separating axes) and spheres.
    * ``look_at_head``: notes turn toward the head as they arrive (game ``NoteJump``): the collider's
      forward axis points from the head (its height pulled 80 % toward the note's) to the note; the
      direction rule uses the same turned frame. From the hit time on the turn is frozen.
    * ``note_turn`` (with ``look_at_head``): the notes' axes come from the game's own rotation
      recurrence over the approach (:mod:`robosaber.torchsaber.note_turn`: turn toward the head
      keeping the previous up, blended with the cut-direction rotation and its random tilt); needs
      the frames of a note's whole approach, else the plain turn above is used.

    Cut decision: a saber that touches a note with the right colour, direction and speed cuts it
    well when it touches the good-cut box, and also when it only touches the small (bad-cut) box
    with ``small_box_good`` (game); a touch of the small box with a wrong colour, direction or speed
    is a bad cut. The first frame with a cut decides; ``good_wins_tie`` (game) lets a good cut win
    over a bad one in the same frame (otherwise a good cut must come strictly first).

    Cut velocity (``velocity_rule``): ``"smoothed_gradient"`` is the released code's
    ``np.gradient(tip) * fps`` smoothed by a Gaussian of ``velocity_sigma_frames``;
    ``"backward_difference"`` the tip's motion over the frame's own segment divided by its duration.

    Speed gate: the blade speed must exceed ``min_speed`` (m/s). With ``speed_smoothing`` (game) it is
    the game's ``SaberMovementData`` blade speed: the tip speed of each frame's segment, capped at
    ``speed_cap``, through a filter rising at ``speed_up_rate`` and falling at ``speed_down_rate``
    (per second, times the frame time); BSOR ``saberSpeed`` is this value. Otherwise the cut
    velocity's norm.

    Timing windows (seconds of time to arrival ``dt = t_object - t_frame``):

    * ``appear_dt`` an object is "in purview" (appears, may collide, its angles count) while
      ``appear_dt[0] < dt < appear_dt[1]``. The released candidate loop uses (-0.1, 2.0).
    * ``collide_dt`` collisions are only tested inside this window (a cheap upper bound of where a
      saber can reach the object); it is intersected with ``appear_dt``.
    """

    rules: Rules = "torchsaber"
    device: str = "cpu"
    fps: float = 60.0
    # saber
    saber_length: float = 1.0
    n_keypoints: int = 5
    # player and grid
    player_height: float = REFERENCE_HEIGHT_M
    lane_width: float = 0.6
    layer_heights: tuple[float, float, float] = (0.0, 0.525, 1.05)
    layer_base: LayerBase = "half_height"
    njs_fallback: NjsFallback = "bpm"
    y_offset: float = 0.0
    z_offset: float = 0.0
    x_offset: float = 0.9
    x_follows_head: bool = False
    # jump (game): the note rises from the floor heights to the hit height with gravity
    jump: bool = False
    jump_distance: float | None = None
    njs_multiplier: float = 1.0
    floor_heights: tuple[float, float, float] = (0.25, 0.85, 1.45)
    # colliders, full edge lengths (forward, lateral, vertical)
    good_box_arrow: tuple[float, float, float] = (1.0, 0.8, 0.5)
    good_box_dot: tuple[float, float, float] = (1.0, 0.8, 0.5)
    good_box_shift: float = 0.25
    bad_box: tuple[float, float, float] = (0.4, 0.4, 0.4)
    bomb_box: tuple[float, float, float] = (0.4, 0.4, 0.4)
    bomb_radius: float = 0.0
    # walls
    wall_heights: WallHeights = "layer_steps"
    wall_far_offsets: float = 2.0
    moving_boxes: bool = False
    rect_sweep: bool = False
    look_at_head: bool = False
    note_turn: bool = False
    # windows
    appear_dt: tuple[float, float] = (-0.1, 2.0)
    collide_dt: tuple[float, float] = (-0.5, 0.6)
    # cut rules
    small_box_good: bool = False
    good_wins_tie: bool = False
    direction_tolerance_deg: float = 90.0
    stab_ratio: float = 0.0
    min_speed: float = 0.0
    speed_smoothing: bool = False
    speed_up_rate: float = 24.0
    speed_down_rate: float = 2.0
    speed_cap: float = 100.0
    velocity_rule: VelocityRule = "smoothed_gradient"
    velocity_sigma_frames: float = 2.0
    use_angle_offset: bool = False
    # swing score (torchsaber rules)
    pre_frames: int = 24
    post_frames: int = 24
    pre_full_deg: float = 100.0
    post_full_deg: float = 60.0
    pre_weight: float = 0.7
    post_weight: float = 0.3
    angle_quantise: bool = True
    # swing rating (game rules)
    swing_window_s: float = 0.4
    plane_crossing: bool = True
    pre_through_next: bool = True
    normal_full_deg: float = 75.0
    normal_stop_deg: float = 90.0
    accuracy_full_distance: float = 0.3
    miss_delay_s: float = 0.15
    # reward (eq. 8); released code: 1 + r_TS - 10 r_Bomb + 10 r_Obstacle
    reward_constant: float = 1.0
    lambda_bomb: float = 10.0
    lambda_obstacle: float = 10.0
    obstacle_default: float = 10.0
    # energy (game)
    energy_start: float = 0.5
    no_fail: bool = False

    @staticmethod
    def torchsaber(**overrides: object) -> TorchSaberConfig:
        """The released Robo-Saber simulator (docs/beatsaber.md section 9 'released code' column)."""
        return replace(TorchSaberConfig(), **overrides)

    @staticmethod
    def torchsaber_paper(**overrides: object) -> TorchSaberConfig:
        """The paper's text: 1.2 m blade, grid offset 1.05 - h/2, 0.5/0.5 swing, lambdas 1, no constant."""
        cfg = TorchSaberConfig(
            saber_length=1.2,
            z_offset=1.05 - REFERENCE_HEIGHT_M,  # 1.05 - h/2 in place of + h/2
            pre_weight=0.5,
            post_weight=0.5,
            reward_constant=0.0,
            lambda_bomb=1.0,
            lambda_obstacle=1.0,
        )
        return replace(cfg, **overrides)

    @staticmethod
    def game(**overrides: object) -> TorchSaberConfig:
        """The real game's rules (docs/beatsaber.md sections 2-8, 'game' columns)."""
        cfg = TorchSaberConfig(
            rules="game",
            n_keypoints=11,
            layer_heights=(0.85, 1.40, 1.90),
            layer_base="jump_offset",
            njs_fallback="difficulty",
            x_offset=0.9,
            x_follows_head=True,
            jump=True,
            good_box_arrow=(1.0, 0.8, 0.5),
            good_box_dot=(1.0, 0.8, 0.8),
            # measured on the real replays (benchmarks/torchsaber_validation.py, "bad-cut box"): a
            # 0.40 m cube registers small-box touches the game never did, 0.30 m loses real bad cuts
            bad_box=(0.35, 0.35, 0.35),
            bomb_radius=0.18,
            wall_heights="floor_heights",
            wall_far_offsets=1.0,
            moving_boxes=False,
            rect_sweep=True,
            look_at_head=True,
            note_turn=True,
            appear_dt=(-0.6, 2.0),
            collide_dt=(-0.6, 0.6),
            small_box_good=True,
            good_wins_tie=True,
            direction_tolerance_deg=60.0,
            stab_ratio=10.0,
            min_speed=2.0,
            speed_smoothing=True,
            velocity_rule="backward_difference",
            velocity_sigma_frames=0.0,
            use_angle_offset=True,
        )
        return replace(cfg, **overrides)

    def with_(self, **overrides: object) -> TorchSaberConfig:
        """A copy with some fields changed."""
        return replace(self, **overrides)

    @property
    def is_game(self) -> bool:
        """The ``game`` scoring family (cut ratings, accuracy, multiplier, energy)."""
        return self.rules == "game"

    def __post_init__(self) -> None:
        for name, choices in _CHOICES.items():
            allowed = get_args(choices)
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {getattr(self, name)!r}")
        if self.n_keypoints < 2:
            raise ValueError("n_keypoints must be >= 2 (hilt and tip)")
        if self.fps <= 0:
            raise ValueError("fps must be positive")


#: Fields whose value is one of a few named rules (checked when a config is built).
_CHOICES = {
    "rules": Rules,
    "layer_base": LayerBase,
    "njs_fallback": NjsFallback,
    "wall_heights": WallHeights,
    "velocity_rule": VelocityRule,
}

#: The named rule sets: name -> factory taking field overrides (``robosaber score --rules NAME``,
#: the ``score_replays`` stage's ``rules`` list, benchmarks).
RULE_SETS: dict[str, Callable[..., TorchSaberConfig]] = {
    "torchsaber": TorchSaberConfig.torchsaber,
    "torchsaber_paper": TorchSaberConfig.torchsaber_paper,
    "game": TorchSaberConfig.game,
}


def rule_set(name: str, **overrides: object) -> TorchSaberConfig:
    """The rule set ``name`` of :data:`RULE_SETS` with some fields changed; a clear ``ValueError``
    naming the known rule sets for any other name."""
    try:
        factory = RULE_SETS[name]
    except KeyError:
        raise ValueError(f"unknown rule set {name!r}; known: {', '.join(RULE_SETS)}") from None
    return factory(**overrides)
