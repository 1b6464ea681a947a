"""``read_map``: a BeatSaver zip or an unpacked map folder -> :class:`robosaber.game.objects.BeatMap`.

Difficulty files are found only through Info; each file is dispatched on its own version. Every
problem (unsafe or unreadable archive, malformed JSON, unknown version, missing file, object off the
grid, non-finite number, Mapping/Noodle Extensions) raises :class:`robosaber.errors.InputError`
naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import os
from collections import Counter
from typing import Any

import numpy as np

from robosaber.errors import InputError
from robosaber.formats.maps import limits, v2, v3, v4
from robosaber.formats.maps.archive import DEFAULT_MAX_FILE_BYTES, DEFAULT_MAX_TOTAL_BYTES, MapFiles
from robosaber.formats.maps.audio import AudioData, parse_audio
from robosaber.formats.maps.fields import load_json, version_of
from robosaber.formats.maps.info import InfoData, parse_info
from robosaber.formats.maps.normalise import build_difficulty
from robosaber.formats.maps.raw import RawDifficulty
from robosaber.game.objects import BeatMap, Difficulty
from robosaber.game.timing import BeatTimer

INFO_NAME = "Info.dat"
BPMINFO_NAME = "BPMInfo.dat"
#: Disagreement (s) between BPM events and BPMInfo.dat regions that earns a warning.
REGION_TOLERANCE_S = 1e-3


def parse_difficulty(data: bytes, source: str) -> RawDifficulty:
    """Decode one difficulty file of any supported version into beats-level objects."""
    limits.check_json_budget(data, source)
    doc = load_json(data, source)
    version, (major, minor) = version_of(doc, source)
    if major == 2 and minor in v2.SUPPORTED_MINORS:
        return v2.parse_v2(doc, source, version, minor)
    if major == 3 and minor in v3.SUPPORTED_MINORS:
        return v3.parse_v3(doc, source, version)
    if major == 4 and minor in v4.SUPPORTED_MINORS:
        return v4.parse_v4(doc, source, version)
    raise InputError(source, f"unsupported difficulty version {version!r} (supported: 2.0-2.6, 3.0-3.3, 4.0-4.1)")


def choose_timer(raw: RawDifficulty, info_bpm: float, audio: AudioData | None, source: str) -> tuple[BeatTimer, list[str]]:
    """The beat->seconds map of one difficulty (docs/map-formats.md section 7.1) and any timing warnings."""
    warnings: list[str] = []
    regions = audio.regions if audio is not None else []
    v4_file = raw.bpm_events is None and raw.version.split(".")[0] == "4"
    limits.check_bpm_events(raw.bpm_events or [], source)
    try:
        if raw.bpm_events:
            timer = BeatTimer.from_bpm_events(info_bpm, raw.bpm_events)
        elif v4_file and regions:
            timer = BeatTimer.from_regions(info_bpm, regions, audio.frequency)  # type: ignore[union-attr]
        else:
            timer = BeatTimer.constant(info_bpm)
        if regions and not v4_file:
            # v2/v3 maps: the difficulty's events rule; BPMInfo.dat only earns a warning when it disagrees.
            ref = BeatTimer.from_regions(info_bpm, regions, audio.frequency)  # type: ignore[union-attr]
            probe = np.array(sorted({b for r in regions for b in (r[2], r[3])}))
            ours = timer.seconds(probe) - timer.second(probe[0])
            theirs = ref.seconds(probe) - ref.second(probe[0])
            gap = float(np.max(np.abs(ours - theirs)))
            if gap > REGION_TOLERANCE_S:
                warnings.append(f"{source}: BPM events and {BPMINFO_NAME} regions disagree by up to {gap:.3f} s (events used)")
    except ValueError as e:
        raise InputError(source, f"bad tempo data: {e}") from None
    return timer, warnings


def read_map(
    path: str | os.PathLike[str],
    *,
    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES,
    max_total_bytes: int = DEFAULT_MAX_TOTAL_BYTES,
) -> BeatMap:
    """Read a map zip or folder into the normalised model.

    ``max_file_bytes`` caps each file read (uncompressed), ``max_total_bytes`` all of them together.
    The BeatSaver hash, per-difficulty objects in seconds and beats, jump parameters and warnings
    are filled in; ``duration_s`` is Info v4 ``audio.songDuration`` when given, else the end of the
    last object of any difficulty.
    """
    with MapFiles(path, max_file_bytes=max_file_bytes, max_total_bytes=max_total_bytes) as files:
        return _read(files)


def _read(files: MapFiles) -> BeatMap:
    info_name = files.resolve(INFO_NAME)
    if info_name is None:
        raise InputError(files.source, "no Info.dat (or info.dat) at the top level or in a single top folder")
    info_src = files.member_source(info_name)
    info_bytes = files.read(info_name, "Info")
    info = parse_info(load_json(info_bytes, info_src), info_src)

    audio, audio_bytes = _audio(files, info)
    # Bytes of a file referenced several times (a shared lightshow, one file for two difficulties) are
    # kept until their last reference only: no file's bytes outlive their use (memory budget).
    refs = Counter(_key(files, n) for e in info.entries for n in (e.filename, e.lightshow_filename if info.major == 4 else None) if n)
    cache: dict[str, bytes] = {}

    def raw_bytes(name: str, what: str) -> bytes:
        key = _key(files, name)
        data = cache.pop(key, None)
        if data is None:
            data = files.read(name, what)
        refs[key] -= 1
        if refs[key] > 0:
            cache[key] = data
        return data

    # the hash is fed file by file (no list of every file's bytes)
    hasher = hashlib.sha1(info_bytes)
    if info.major == 4 and audio_bytes is not None:
        hasher.update(audio_bytes)
    map_warnings: list[str] = list(info.warnings)
    if info.song_time_offset:
        map_warnings.append(f"{info_src}: _songTimeOffset {info.song_time_offset:g} s recorded, not applied")

    parsed: dict[str, RawDifficulty] = {}
    difficulties: list[Difficulty] = []
    for e in info.entries:
        data = raw_bytes(e.filename, f"difficulty file of {e.characteristic}/{e.difficulty}")
        hasher.update(data)
        if info.major == 4 and e.lightshow_filename:
            if files.has(e.lightshow_filename):
                hasher.update(raw_bytes(e.lightshow_filename, "lightshow file"))
            else:
                map_warnings.append(f"{files.source}: lightshow {e.lightshow_filename!r} missing (hash may differ from BeatSaver's)")
        src = files.member_source(files.resolve(e.filename) or e.filename)
        key = src.lower()
        if key not in parsed:
            parsed[key] = parse_difficulty(data, src)
        raw = parsed[key]
        timer, tw = choose_timer(raw, info.bpm, audio, src)
        difficulties.append(
            build_difficulty(
                raw,
                timer,
                source=src,
                characteristic=e.characteristic,
                difficulty=e.difficulty,
                rank=e.rank,
                filename=e.filename,
                njs=e.njs,
                njs_offset=e.njs_offset,
                requirements=e.requirements,
                warnings=map_warnings + tw,
            )
        )

    duration = info.song_duration_s if info.song_duration_s is not None else max(_last_end(d) for d in difficulties)
    limits.check_song_time(duration, files.source, "map end")
    return BeatMap(
        hash=hasher.hexdigest().upper(),
        song_name=info.song_name,
        song_sub_name=info.song_sub_name,
        song_author=info.song_author,
        mapper=info.mapper,
        bpm=info.bpm,
        song_time_offset=info.song_time_offset,
        info_version=info.version,
        source=files.source,
        difficulties=difficulties,
        duration_s=float(duration),
        synthetic=info.synthetic,
    )


def _key(files: MapFiles, name: str) -> str:
    """Case-insensitive identity of a map member named by Info."""
    return (files.resolve(name) or name).lower()


def _audio(files: MapFiles, info: InfoData) -> tuple[AudioData | None, bytes | None]:
    if info.major == 4:
        if not info.audio_data_filename:
            return None, None
        name = info.audio_data_filename
    else:
        if not files.has(BPMINFO_NAME):
            return None, None
        name = BPMINFO_NAME
    data = files.read(name, "audio-data file")
    src = files.member_source(files.resolve(name) or name)
    doc: dict[str, Any] = load_json(data, src)
    return parse_audio(doc, src), data


def _last_end(d: Difficulty) -> float:
    ends = [0.0]
    if len(d.notes):
        ends.append(float(d.notes.time_s.max()))
    if len(d.bombs):
        ends.append(float(d.bombs.time_s.max()))
    if len(d.walls):
        ends.append(float((d.walls.time_s + np.maximum(d.walls.duration_s, 0.0)).max()))
    ends.extend(a.tail_time_s for a in d.arcs)
    ends.extend(c.tail_time_s for c in d.chains)
    return max(ends)
