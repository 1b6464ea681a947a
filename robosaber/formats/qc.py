"""Quality control of recordings: which ones the lake quarantines (too short, non-finite, time
going backwards) and which soft flags it keeps (modifiers, mode, score mismatch, reader repairs)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np

from robosaber.errors import InputError
from robosaber.formats.recording import read_recording
from robosaber.game.recording import Recording

#: Robo-Saber keeps replays with at least this many raw frames (docs/replay-formats.md, section 2).
DEFAULT_MIN_FRAMES = 2048
QC_UNREADABLE = "unreadable"
QC_TOO_SHORT = "too_short"
QC_NAN = "nan_or_inf"
QC_NON_MONOTONIC = "non_monotonic_time"


@dataclass
class QCResult:
    """Quality-control verdict: ``quarantine`` reasons make a recording unusable; ``soft`` flags
    keep it but let filters decide (modifiers, non-Standard mode, reader repairs, missing score)."""

    quarantine: list[str] = field(default_factory=list)
    soft: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.quarantine


def qc_check(rec: Recording, min_frames: int = DEFAULT_MIN_FRAMES) -> QCResult:
    """Quarantine reasons and soft flags of a recording that was read successfully.

    Quarantine: fewer than ``min_frames`` raw frames (``too_short:<n><<min>``), non-finite frame or
    note-event values (``nan_or_inf``), frame time going backwards, or a t = 0 frame after the
    leading placeholders (``non_monotonic_time``; runs of equal times are normal and not flagged).
    Soft: ``modifiers:<codes>``, ``mode:<name>``, ``score_mismatch``, and the reader's ``qc_flags``.
    """
    from robosaber.game.replay_score import recompute_score

    out = QCResult()
    if rec.frame_count < min_frames:
        out.quarantine.append(f"{QC_TOO_SHORT}:{rec.frame_count}<{min_frames}")
    ev = rec.notes
    if not np.isfinite(rec.frames).all() or not (
        np.isfinite(ev.event_time).all() and np.isfinite(ev.spawn_time).all()
    ):
        out.quarantine.append(QC_NAN)
    t = rec.frames[:, 0].astype(np.float64)
    t = t[np.isfinite(t)]
    first = int(np.argmax(t != 0)) if (t != 0).any() else len(t)
    body = t[first:]
    if len(body) > 1 and ((np.diff(body) < 0).any() or (body == 0).any()):
        out.quarantine.append(QC_NON_MONOTONIC)
    if rec.modifiers:
        out.soft.append("modifiers:" + ",".join(rec.modifiers))
    if rec.mode != "Standard":
        out.soft.append(f"mode:{rec.mode}")
    if rec.stored_score is not None and QC_NAN not in out.quarantine:
        if recompute_score(rec) != rec.stored_score:
            out.soft.append("score_mismatch")
    out.soft.extend(f for f in rec.qc_flags if f not in out.soft)
    return out


def qc_read(
    path_or_bytes: Union[str, Path, bytes],
    source_name: Optional[str] = None,
    min_frames: int = DEFAULT_MIN_FRAMES,
) -> tuple[Optional[Recording], QCResult]:
    """Read and check in one step: an unreadable input gives ``(None, quarantine=['unreadable: ...'])``
    (a non-Beat-Saber recording included) instead of raising."""
    try:
        rec = read_recording(path_or_bytes, source_name)
    except InputError as exc:
        return None, QCResult(quarantine=[f"{QC_UNREADABLE}: {exc.problem}"])
    return rec, qc_check(rec, min_frames=min_frames)
