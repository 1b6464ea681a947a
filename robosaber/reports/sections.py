"""Where along the song agents miss: per-section miss rates of simulated plays.

Input: per-note outcomes of one or more agent runs, a table with ``time_s`` (song time of the note,
seconds) and the outcome, given either as ``outcome`` (``"good"``, ``"bad"``, ``"miss"``, ``"bomb"``,
the names of :mod:`robosaber.formats.recording`), as ``event_type`` (0 good, 1 bad, 2 miss, 3 bomb) or
as a boolean ``hit`` (true = good cut). Bomb hits are not note attempts and are counted separately.

The song is cut into consecutive windows of ``window_s`` seconds starting at 0; a section's miss rate
is (bad cuts + misses) / note attempts, over all runs pooled.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from robosaber.errors import InputError
from robosaber.psp.tables import TableLike, as_str, column_names, columns

OUTCOME_CODES = {"good": 0, "bad": 1, "miss": 2, "bomb": 3}

SECTION_SCHEMA = pa.schema(
    [
        ("section", pa.int64()),
        ("start_s", pa.float64()),
        ("end_s", pa.float64()),
        ("n_attempts", pa.int64()),
        ("n_good", pa.int64()),
        ("n_bad", pa.int64()),
        ("n_miss", pa.int64()),
        ("n_bomb", pa.int64()),
        ("miss_rate", pa.float64()),
    ]
)


def outcome_codes(per_note_outcomes: TableLike) -> tuple[np.ndarray, np.ndarray]:
    """``(time_s, code)`` arrays with codes 0 good, 1 bad, 2 miss, 3 bomb."""
    names = set(column_names(per_note_outcomes))
    kind = next((c for c in ("outcome", "event_type", "hit") if c in names), None)
    if kind is None:
        raise InputError("per_note_outcomes", f"needs an 'outcome', 'event_type' or 'hit' column; has {sorted(names)}")
    cols = columns(per_note_outcomes, ["time_s", kind], source="per_note_outcomes", numeric=["time_s"])
    raw = cols[kind]
    if kind == "outcome":
        labels = as_str(raw)
        bad = sorted(set(labels.tolist()) - set(OUTCOME_CODES))
        if bad:
            raise InputError("per_note_outcomes", f"unknown outcome(s) {bad[:5]}; expected {sorted(OUTCOME_CODES)}")
        code = np.asarray([OUTCOME_CODES[x] for x in labels.tolist()], dtype=np.int64)
    elif kind == "event_type":
        code = np.asarray(raw, dtype=np.int64)
        if code.size and (code.min() < 0 or code.max() > 3):
            raise InputError("per_note_outcomes", "event_type must be 0 good, 1 bad, 2 miss or 3 bomb")
    else:
        code = np.where(np.asarray(raw, dtype=bool), 0, 2).astype(np.int64)
    if cols["time_s"].size and cols["time_s"].min() < 0:
        raise InputError("per_note_outcomes", "negative note times")
    return cols["time_s"], code


def section_miss_rates(per_note_outcomes: TableLike, window_s: float = 5.0, song_length_s: float | None = None) -> pa.Table:
    """Every section of the song in time order (schema :data:`SECTION_SCHEMA`).

    Sections without note attempts have ``miss_rate`` NaN. ``song_length_s`` extends the sections
    to the song's end (default: up to the last event).
    """
    if not window_s > 0:
        raise InputError("section_miss_rates", f"window_s must be positive, got {window_s}")
    t, code = outcome_codes(per_note_outcomes)
    end = max(float(t.max()) if t.size else 0.0, float(song_length_s or 0.0))
    # The last window is closed on the right, so an event at exactly the song's end stays in it.
    n_sections = max(1, int(np.ceil(end / window_s)))
    sec = np.minimum((t // window_s).astype(np.int64), n_sections - 1)
    counts = np.zeros((n_sections, 4), dtype=np.int64)
    np.add.at(counts, (sec, code), 1)
    attempts = counts[:, :3].sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(attempts > 0, (counts[:, 1] + counts[:, 2]) / attempts, np.nan)
    idx = np.arange(n_sections)
    return pa.table(
        [idx, idx * window_s, (idx + 1) * window_s, attempts, counts[:, 0], counts[:, 1], counts[:, 2], counts[:, 3], rate],
        schema=SECTION_SCHEMA,
    )


def hardest_sections(per_note_outcomes: TableLike, window_s: float = 5.0, top: int = 10) -> pa.Table:
    """The ``top`` sections with the highest miss rate (ties: more attempts first, then earlier)."""
    table = section_miss_rates(per_note_outcomes, window_s)
    rate = table.column("miss_rate").to_numpy(zero_copy_only=False)
    attempts = table.column("n_attempts").to_numpy()
    played = np.flatnonzero(attempts > 0)
    order = played[np.lexsort((played, -attempts[played], -rate[played]))]
    return table.take(pa.array(order[: max(0, int(top))], pa.int64()))
