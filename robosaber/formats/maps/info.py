"""Info.dat, v2 (2.0, 2.1) and v4 (4.0, 4.0.1): metadata and the list of difficulties (docs/map-formats.md section 2)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robosaber.errors import InputError
from robosaber.formats.maps import limits
from robosaber.formats.maps.fields import Fields, version_of
from robosaber.game.objects import DIFFICULTY_RANKS

#: Mods whose maps are out of scope (custom coordinates, animated or fake objects): the map is rejected.
#: Mapping Extensions is read (off-grid and precise placement, ``robosaber.formats.maps.grid``).
REJECTED_MODS = ("Noodle Extensions",)
#: Info customData flag that marks a map written by ``robosaber.formats.mapgen``.
SYNTHETIC_FLAG = "_robosaberSynthetic"

#: Supported Info versions: major -> minors (4.0.0 and 4.0.1 are both minor 0).
SUPPORTED_INFO: dict[int, frozenset[int]] = {2: frozenset({0, 1}), 4: frozenset({0})}


@dataclass
class InfoEntry:
    """One difficulty as listed in Info, in Info order. ``njs`` is None when the Info gives none."""

    characteristic: str
    difficulty: str
    rank: int
    filename: str
    njs: float | None
    njs_offset: float
    requirements: list[str] = field(default_factory=list)
    lightshow_filename: str | None = None


@dataclass
class InfoData:
    """What the reader needs from Info.dat. ``song_duration_s`` is v4 ``audio.songDuration`` (else None)."""

    version: str
    major: int
    song_name: str
    song_sub_name: str
    song_author: str
    mapper: str
    bpm: float
    song_time_offset: float
    song_duration_s: float | None
    audio_data_filename: str | None
    synthetic: bool
    entries: list[InfoEntry]
    warnings: list[str] = field(default_factory=list)


def parse_info(doc: dict[str, Any], source: str) -> InfoData:
    """Parse an Info document (already JSON-decoded) of any supported version."""
    version, (major, minor) = version_of(doc, source)
    if minor not in SUPPORTED_INFO.get(major, ()):
        raise InputError(source, f"unsupported Info version {version!r} (supported: 2.0, 2.1, 4.0, 4.0.1)")
    info = _parse_v2(doc, source, version) if major == 2 else _parse_v4(doc, source, version)
    info.warnings.extend(limits.check_info_bpm(info.bpm, source, "Info"))
    if info.song_duration_s is not None:
        limits.check_song_time(info.song_duration_s, source, "Info audio.songDuration")
    if not info.entries:
        raise InputError(source, "Info lists no difficulties")
    for e in info.entries:
        bad = [r for r in e.requirements if r in REJECTED_MODS]
        if bad:
            raise InputError(source, f"{e.characteristic}/{e.difficulty} requires {', '.join(bad)} (out of scope)")
    return info


def _bpm(f: Fields, o: dict[str, Any], key: str, where: str) -> float:
    if o.get(key) is None:
        raise f.fail(f"{where}: {key} is missing")
    bpm = f.num(o, key, where)
    if bpm <= 0:
        raise f.fail(f"{where}: {key} is {bpm}, must be positive")
    return bpm


def _difficulty_name(f: Fields, o: dict[str, Any], key: str, where: str) -> str:
    name = f.str(o, key, where)
    if name not in DIFFICULTY_RANKS:
        raise f.fail(f"{where}: unknown difficulty {name!r} (expected one of {', '.join(DIFFICULTY_RANKS)})")
    return name


def _requirements(f: Fields, custom: Any, where: str) -> list[str]:
    if not isinstance(custom, dict):
        return []
    out: list[str] = []
    for key in ("_requirements", "requirements"):
        v = custom.get(key)
        if v is None:
            continue
        if not isinstance(v, list) or not all(isinstance(r, str) for r in v):
            raise f.fail(f"{where}: {key} is {v!r}, expected a list of strings")
        out.extend(v)
    return out


def _synthetic(custom: Any) -> bool:
    return isinstance(custom, dict) and custom.get(SYNTHETIC_FLAG) is True


def _parse_v2(doc: dict[str, Any], source: str, version: str) -> InfoData:
    f = Fields(source)
    bpm = _bpm(f, doc, "_beatsPerMinute", "Info")
    offset = f.num(doc, "_songTimeOffset", "Info") if doc.get("_songTimeOffset") is not None else 0.0
    entries: list[InfoEntry] = []
    for si, s in enumerate(f.array(doc, "_difficultyBeatmapSets", "_difficultyBeatmapSets")):
        s = f.obj(s, f"_difficultyBeatmapSets[{si}]")
        char = f.str(s, "_beatmapCharacteristicName", f"_difficultyBeatmapSets[{si}]")
        if not char:
            raise f.fail(f"_difficultyBeatmapSets[{si}] has no _beatmapCharacteristicName")
        for bi, b in enumerate(f.array(s, "_difficultyBeatmaps", f"_difficultyBeatmapSets[{si}]._difficultyBeatmaps")):
            where = f"{char} _difficultyBeatmaps[{bi}]"
            b = f.obj(b, where)
            name = _difficulty_name(f, b, "_difficulty", where)
            fn = f.str(b, "_beatmapFilename", where)
            if not fn:
                raise f.fail(f"{where} has no _beatmapFilename")
            rank = f.int(b, "_difficultyRank", where, DIFFICULTY_RANKS[name]) if "_difficultyRank" in b else DIFFICULTY_RANKS[name]
            entries.append(
                InfoEntry(
                    characteristic=char,
                    difficulty=name,
                    rank=rank,
                    filename=fn,
                    njs=f.opt_num(b, "_noteJumpMovementSpeed", where),
                    njs_offset=f.opt_num(b, "_noteJumpStartBeatOffset", where) or 0.0,
                    requirements=_requirements(f, b.get("_customData"), where),
                )
            )
    return InfoData(
        version=version,
        major=2,
        song_name=f.str(doc, "_songName", "Info"),
        song_sub_name=f.str(doc, "_songSubName", "Info"),
        song_author=f.str(doc, "_songAuthorName", "Info"),
        mapper=f.str(doc, "_levelAuthorName", "Info"),
        bpm=bpm,
        song_time_offset=offset,
        song_duration_s=None,
        audio_data_filename=None,
        synthetic=_synthetic(doc.get("_customData")),
        entries=entries,
    )


def _parse_v4(doc: dict[str, Any], source: str, version: str) -> InfoData:
    f = Fields(source)
    song = f.obj(doc.get("song", {}), "song")
    audio = f.obj(doc.get("audio"), "audio") if doc.get("audio") is not None else None
    if audio is None:
        raise f.fail("Info v4 has no audio object")
    bpm = _bpm(f, audio, "bpm", "audio")
    dur = f.opt_num(audio, "songDuration", "audio")
    adf = f.str(audio, "audioDataFilename", "audio") or None
    entries: list[InfoEntry] = []
    mappers: list[str] = []
    for bi, b in enumerate(f.array(doc, "difficultyBeatmaps")):
        where = f"difficultyBeatmaps[{bi}]"
        b = f.obj(b, where)
        char = f.str(b, "characteristic", where)
        if not char:
            raise f.fail(f"{where} has no characteristic")
        name = _difficulty_name(f, b, "difficulty", where)
        fn = f.str(b, "beatmapDataFilename", where)
        if not fn:
            raise f.fail(f"{where} has no beatmapDataFilename")
        authors = b.get("beatmapAuthors")
        if isinstance(authors, dict) and isinstance(authors.get("mappers"), list):
            mappers.extend(m for m in authors["mappers"] if isinstance(m, str) and m not in mappers)
        entries.append(
            InfoEntry(
                characteristic=char,
                difficulty=name,
                rank=DIFFICULTY_RANKS[name],
                filename=fn,
                njs=f.opt_num(b, "noteJumpMovementSpeed", where),
                njs_offset=f.opt_num(b, "noteJumpStartBeatOffset", where) or 0.0,
                requirements=_requirements(f, b.get("customData"), where),
                lightshow_filename=f.str(b, "lightshowDataFilename", where) or None,
            )
        )
    return InfoData(
        version=version,
        major=4,
        song_name=f.str(song, "title", "song"),
        song_sub_name=f.str(song, "subTitle", "song"),
        song_author=f.str(song, "author", "song"),
        mapper=", ".join(mappers),
        bpm=bpm,
        song_time_offset=0.0,
        song_duration_s=dur if dur is not None and dur > 0 else None,
        audio_data_filename=adf,
        synthetic=_synthetic(doc.get("customData")),
        entries=entries,
    )
