"""Skill parameters of a scripted player.

Every field has a documented unit; presets are hand-set from what Beat Saber players of that level
do (full 100/60 degree swings for experts, shorter and later ones for novices) and are the anchors the
synthetic population (:mod:`robosaber.players.population`) interpolates between.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Literal

from robosaber.errors import InputError

Hand = Literal["right", "left"]


@dataclass(frozen=True)
class Skill:
    """How well a scripted player plays. Units in brackets.

    * ``lookahead_s`` [s]: reaction time / planning horizon. The player starts moving toward a note
      (leaving the rest or ready pose) at most this long before its hit time.
    * ``timing_noise_s`` [s]: standard deviation of the hit-time error of each swing.
    * ``timing_bias_s`` [s]: mean hit-time error (positive = late).
    * ``aim_noise_m`` [m]: standard deviation of the aim error (note centre to blade) per swing.
    * ``pre_swing_deg`` / ``post_swing_deg`` [deg]: wind-up and follow-through amplitude the player aims
      for, measured as the TorchSaber angle (docs/beatsaber.md section 9) in the cut plane; the game gives full
      credit at 100 and 60.
    * ``swing_reach_m`` [m]: hand travel along the cut direction before and after the hit (each side).
    * ``swing_snap`` [-]: exponent ``p`` of the swing's time profile (angle ``A (1 - f^p)`` into the hit,
      ``A (1 - (1 - f)^p)`` out of it); larger is a snappier cut, fastest at the hit (peak speed
      ``p A / tau``). TorchSaber's released code only counts follow-through frames up to 0.1 s after
      the note's time, so snap decides most of its post-swing term.
    * ``speed_accuracy`` [s]: speed-accuracy trade-off. With the hand swinging ``r`` times per second
      (around each note, +-1 s), timing and aim noise are multiplied by ``1 + speed_accuracy * r`` and
      swing amplitudes divided by ``1 + speed_accuracy * r / 2``.
    * ``max_hand_speed`` [m/s]: hard limit on controller (hand) speed.
    * ``max_hand_accel`` [m/s^2]: hard limit on controller acceleration.
    * ``max_swing_rate_dps`` [deg/s]: limit on the blade's angular speed (wrist + forearm rotation).
    * ``fatigue_per_min`` [1/min]: stamina. After ``m`` minutes of song, amplitudes are multiplied by
      ``1 - fatigue * m`` (at least 0.5) and noise by ``1 + fatigue * m``.
    * ``height_m`` [m]: player-height setting (the HMD is 0.1 m lower).
    * ``handedness``: dominant hand. The off hand aims ``off_hand_noise`` times worse and rests low at
      the side when idle for more than ``rest_after_s`` [s]; the dominant hand stays up in a ready pose.
    * ``off_hand_noise`` [-]: noise multiplier of the off hand (amplitude is divided by its square root).
    * ``rest_after_s`` [s]: idle time after which the off hand drops to the rest pose (the dominant hand
      after four times as long).
    * ``read_time_s`` [s]: time to read one object of the map (a note; jumps, crossovers, bombs and
      walls weigh differently), one at a time, no earlier than ``lookahead_s`` before it arrives
      (:mod:`robosaber.players.reading`); 0 turns reading limits off.
    * ``reaction_s`` [s]: least time between having read a note and hitting it; a note read later is
      swung at late by the difference.
    * ``late_limit_s`` [s]: a note that would be swung at later than this is let pass (a miss).
    """

    lookahead_s: float = 1.0
    timing_noise_s: float = 0.015
    timing_bias_s: float = 0.0
    aim_noise_m: float = 0.05
    pre_swing_deg: float = 110.0
    post_swing_deg: float = 70.0
    swing_reach_m: float = 0.15
    swing_snap: float = 2.5
    speed_accuracy: float = 0.2
    max_hand_speed: float = 5.0
    max_hand_accel: float = 90.0
    max_swing_rate_dps: float = 1500.0
    fatigue_per_min: float = 0.02
    height_m: float = 1.75
    handedness: Hand = "right"
    off_hand_noise: float = 1.25
    rest_after_s: float = 1.5
    read_time_s: float = 0.15
    reaction_s: float = 0.3
    late_limit_s: float = 0.08

    def __post_init__(self) -> None:
        if self.handedness not in ("right", "left"):
            raise InputError("Skill", f"handedness must be 'right' or 'left', got {self.handedness!r}")
        for f in fields(self):
            if f.name == "handedness":
                continue
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or v != v:
                raise InputError("Skill", f"{f.name} must be a number, got {v!r}")
            if f.name != "timing_bias_s" and v < 0:
                raise InputError("Skill", f"{f.name} must be >= 0, got {v}")
        if not 1.0 <= self.height_m <= 2.5:
            raise InputError("Skill", f"height_m must be within 1.0-2.5 m, got {self.height_m}")
        for name in ("max_hand_speed", "max_hand_accel", "max_swing_rate_dps", "lookahead_s", "swing_snap"):
            if getattr(self, name) <= 0:
                raise InputError("Skill", f"{name} must be > 0")

    @property
    def dominant(self) -> int:
        """Device index of the dominant hand: 1 left, 2 right (motion device order)."""
        return 2 if self.handedness == "right" else 1

    def with_(self, **changes: object) -> "Skill":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, object]:
        return asdict(self)

    @staticmethod
    def expert(**changes: object) -> "Skill":
        """A strong player: big snappy swings, tight timing (8 ms) and aim (2.5 cm), hands near human peak speeds."""
        return replace(
            Skill(
                lookahead_s=1.2,
                timing_noise_s=0.008,
                timing_bias_s=0.0,
                aim_noise_m=0.025,
                pre_swing_deg=135.0,
                post_swing_deg=95.0,
                swing_reach_m=0.16,
                swing_snap=3.0,
                speed_accuracy=0.06,
                max_hand_speed=9.0,
                max_hand_accel=400.0,
                max_swing_rate_dps=3000.0,
                fatigue_per_min=0.01,
                height_m=1.78,
                off_hand_noise=1.15,
                read_time_s=0.11,
                reaction_s=0.25,
            ),
            **changes,
        )

    @staticmethod
    def intermediate(**changes: object) -> "Skill":
        """A regular player: nearly full swings, 20 ms timing, 6 cm aim."""
        return replace(
            Skill(
                lookahead_s=0.9,
                timing_noise_s=0.02,
                timing_bias_s=0.005,
                aim_noise_m=0.06,
                pre_swing_deg=100.0,
                post_swing_deg=70.0,
                swing_reach_m=0.13,
                swing_snap=2.5,
                speed_accuracy=0.2,
                max_hand_speed=6.5,
                max_hand_accel=200.0,
                max_swing_rate_dps=1800.0,
                fatigue_per_min=0.03,
                height_m=1.75,
                off_hand_noise=1.3,
                read_time_s=0.15,
                reaction_s=0.3,
            ),
            **changes,
        )

    @staticmethod
    def novice(**changes: object) -> "Skill":
        """A beginner: short, late swings, 45 ms timing, 12 cm aim, slow hands."""
        return replace(
            Skill(
                lookahead_s=0.6,
                timing_noise_s=0.045,
                timing_bias_s=0.02,
                aim_noise_m=0.12,
                pre_swing_deg=70.0,
                post_swing_deg=45.0,
                swing_reach_m=0.10,
                swing_snap=2.0,
                speed_accuracy=0.35,
                max_hand_speed=4.0,
                max_hand_accel=100.0,
                max_swing_rate_dps=1000.0,
                fatigue_per_min=0.06,
                height_m=1.72,
                off_hand_noise=1.5,
                rest_after_s=1.0,
                read_time_s=0.21,
                reaction_s=0.36,
            ),
            **changes,
        )


#: The three presets by name (for CLIs and benchmarks).
PRESETS = {"expert": Skill.expert, "intermediate": Skill.intermediate, "novice": Skill.novice}
