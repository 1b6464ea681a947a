"""Audio-data files (docs/map-formats.md section 6): v2 ``BPMInfo.dat`` and v4 ``AudioData.dat`` BPM regions."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robosaber.formats.maps.fields import Fields, version_of


@dataclass
class AudioData:
    """Sample rate (Hz), sample count and BPM regions ``(start_sample, end_sample, start_beat, end_beat)``."""

    version: str
    frequency: float
    sample_count: int
    regions: list[tuple[float, float, float, float]] = field(default_factory=list)


def parse_audio(doc: dict[str, Any], source: str) -> AudioData:
    """Parse BPMInfo.dat (2.x, underscore keys) or AudioData.dat (4.x)."""
    version, (major, _minor) = version_of(doc, source)
    f = Fields(source)
    if major == 2:
        keys = ("_songFrequency", "_songSampleCount", "_regions", "_startSampleIndex", "_endSampleIndex", "_startBeat", "_endBeat")
    elif major == 4:
        keys = ("songFrequency", "songSampleCount", "bpmData", "si", "ei", "sb", "eb")
    else:
        raise f.fail(f"unsupported audio-data version {version!r} (supported: 2.0.0 BPMInfo, 4.0.0 AudioData)")
    kf, kn, kr, ksi, kei, ksb, keb = keys
    regions = []
    for k, r in enumerate(f.array(doc, kr)):
        w = f"{kr}[{k}]"
        r = f.obj(r, w)
        si, ei, sb, eb = f.num(r, ksi, w), f.num(r, kei, w), f.num(r, ksb, w), f.num(r, keb, w)
        if not eb > sb:
            raise f.fail(f"{w}: end beat {eb:g} is not after start beat {sb:g}")
        if ei < si:
            raise f.fail(f"{w}: end sample {ei:g} is before start sample {si:g}")
        regions.append((si, ei, sb, eb))
    freq = f.num(doc, kf, "audio data") if doc.get(kf) is not None else 0.0
    if regions and not freq > 0:
        raise f.fail(f"{kf} is {freq:g}; BPM regions need a positive sample rate")
    count = f.int(doc, kn, "audio data") if doc.get(kn) is not None else 0
    return AudioData(version=version, frequency=freq, sample_count=count, regions=regions)
