"""The lake's inbox (``<lake>/raw``): adding inputs by kind, and finding what is new.

``robosaber add PATH...`` copies inputs into ``raw/<kind>s/`` with the kind detected from content,
never from the name alone:

* ``map``: a folder or zip holding an ``Info.dat`` (any case) at its root or in one top folder;
* ``bsor``: a file starting with the BSOR magic ``69 3D 2D 44``;
* ``xror``: a BSON document whose keys include ``info`` and ``frames``;
* ``boxrr_tar``: a tar archive (a BOXRR-23 user shard ``users/<c>/<user>.tar``);
* ``boxrr_metadata``: a gzip stream of BSON documents (``metadata/replays.bson.gz``);
* ``synthetic_truth``: JSON lines whose first line carries ``robosaber_synthetic_truth`` (the demo
  corpus's hidden skill vectors, kept apart from everything the predicting stages read).

A folder that is not a map is walked and each entry added by its own kind; a BOXRR-23 root
(``users/`` + ``metadata/``) keeps its layout. Anything unrecognised is reported, never dropped
silently.

Placement is atomic: every entry is first copied (or hard-linked, for ``robosaber fetch``'s cached
downloads) under ``raw/.incoming/``, which :func:`list_inbox` never reads, then renamed to its inbox
path, so a concurrent ``scan_inbox`` sees either nothing or the whole file or folder.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import shutil
import struct
import tarfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

BSOR_MAGIC = b"\x69\x3d\x2d\x44"
KIND_DIRS = {
    "map": "maps",
    "bsor": "replays",
    "xror": "replays",
    "boxrr_tar": "boxrr",
    "boxrr_metadata": "boxrr",
    "synthetic_truth": "truth",
}


def _is_map_zip(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            names = [n.lower().rstrip("/") for n in z.namelist()]
    except (zipfile.BadZipFile, OSError):
        return False
    if "info.dat" in names:
        return True
    tops = {n.split("/", 1)[0] for n in names if n}
    return len(tops) == 1 and any(n.count("/") == 1 and n.endswith("/info.dat") for n in names)


def _is_map_folder(path: Path) -> bool:
    try:
        return any(p.is_file() and p.name.lower() == "info.dat" for p in path.iterdir())
    except OSError:
        return False


def detect_kind(path: Path) -> str | None:
    """The inbox kind of ``path`` (see module docstring), or None if it is none of them."""
    if path.is_dir():
        return "map" if _is_map_folder(path) else None
    try:
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError:
        return None
    if head[:4] == BSOR_MAGIC:
        return "bsor"
    if head[:2] == b"PK":
        return "map" if _is_map_zip(path) else None
    if head[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as g:
                inner = g.read(64)
        except OSError:
            return None
        return "boxrr_metadata" if len(inner) >= 5 and _looks_like_bson(inner) else None
    if head.startswith(b"{") and b"robosaber_synthetic_truth" in head.split(b"\n", 1)[0]:
        return "synthetic_truth"
    if len(head) >= 262 and head[257:262] == b"ustar":
        return "boxrr_tar"
    if _looks_like_bson(head) and (b"info\x00" in head or b"$schema\x00" in head):
        return "xror"
    if path.suffix.lower() == ".tar" and tarfile.is_tarfile(path):
        return "boxrr_tar"
    return None


def _looks_like_bson(head: bytes) -> bool:
    if len(head) < 5:
        return False
    (length,) = struct.unpack("<i", head[:4])
    return length >= 5 and head[4] in (0x01, 0x02, 0x03, 0x04, 0x05, 0x08, 0x09, 0x10, 0x12)


@dataclass
class Added:
    source: str
    kind: str | None
    dest: str | None
    note: str = ""
    #: Named on the command line (a rejected top-level input is an error; a stray file inside a
    #: walked folder, e.g. a LICENSE, is only reported).
    top_level: bool = True


GENERIC_NAMES = {"map", "replay", "recording", "song", "level"}
#: Staging folder under the inbox for atomic placement (same filesystem, so a rename is atomic).
INCOMING_DIR = ".incoming"


def place(raw_dir: str | os.PathLike, src: str | os.PathLike, dest_rel: str, *, link: bool = False) -> Path:
    """Put a copy of ``src`` (file or folder) at ``<raw>/<dest_rel>`` atomically; returns the path.

    The copy is made under ``raw/.incoming/`` and renamed into place, replacing a file already
    there. ``link=True`` hard-links a file instead of copying it (the fetch cache and the inbox then
    share the bytes) and falls back to a copy across filesystems.
    """
    raw, src = Path(raw_dir), Path(src)
    dest = raw / dest_rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging = raw / INCOMING_DIR
    staging.mkdir(parents=True, exist_ok=True)
    tmp = staging / f"{uuid.uuid4().hex}-{dest.name}"
    try:
        if src.is_dir():
            shutil.copytree(src, tmp)
        else:
            linked = False
            if link:
                try:
                    os.link(src, tmp)
                    linked = True
                except OSError:  # another filesystem, or links not supported: copy
                    pass
            if not linked:
                shutil.copy2(src, tmp)
        os.replace(tmp, dest)
    except BaseException:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.exists():
            tmp.unlink()
        raise
    return dest


def add_inputs(raw_dir: str | os.PathLike, paths: list[str | os.PathLike], _top: bool = True) -> list[Added]:
    """Copy inputs into the inbox by kind; returns one entry per input found (kind None = rejected)."""
    raw = Path(raw_dir)
    out: list[Added] = []
    for p in map(Path, paths):
        if not p.exists():
            out.append(Added(str(p), None, None, "does not exist"))
            continue
        if p.is_dir() and (p / "users").is_dir() and (p / "metadata").is_dir():
            out.extend(_add_boxrr_root(raw, p))
            continue
        kind = detect_kind(p)
        if kind is not None:
            out.append(_copy(raw, p, kind))
        elif p.is_dir():
            entries = sorted(p.iterdir())
            if not entries:
                out.append(Added(str(p), None, None, "empty folder"))
            out.extend(add_inputs(raw, entries, _top=False))
        else:
            out.append(Added(str(p), None, None, "not a map, replay, BOXRR-23 tar or metadata stream", _top))
    return out


def add_input(raw_dir: str | os.PathLike, path: str | os.PathLike, *, name: str | None = None, link: bool = False) -> Added:
    """Add one file or map folder by its detected kind, under ``name`` instead of its own file name
    when given (``link``: see :func:`place`); kind None = rejected, nothing placed."""
    p = Path(path)
    kind = detect_kind(p) if p.exists() else None
    if kind is None or kind in ("boxrr_tar", "boxrr_metadata"):
        return Added(str(p), None, None, "not a map, BSOR or XROR recording" if p.exists() else "does not exist")
    return _copy(Path(raw_dir), p, kind, name=name, link=link)


def add_boxrr_file(raw_dir: str | os.PathLike, path: str | os.PathLike, shard: str, rel: str, *, link: bool = False) -> Added:
    """Add a BOXRR-23 user tar or metadata stream at ``raw/boxrr/<shard>/<rel>`` (the dataset's own
    layout, e.g. ``users/0/<user>.tar``); the same bytes already there are left alone."""
    raw, p = Path(raw_dir), Path(path)
    kind = detect_kind(p)
    if kind not in ("boxrr_tar", "boxrr_metadata"):
        return Added(str(p), None, None, "not a BOXRR-23 tar or metadata stream")
    dest_rel = str(Path("boxrr") / shard / rel)
    dest = raw / dest_rel
    if dest.is_file() and _same(p, dest):
        return Added(str(p), kind, dest_rel, "already in the inbox")
    place(raw, p, dest_rel, link=link)
    return Added(str(p), kind, dest_rel)


def _add_boxrr_root(raw: Path, root: Path) -> list[Added]:
    out = []
    for p in sorted(root.rglob("*")):
        if p.is_file():
            out.append(add_boxrr_file(raw, p, root.name, str(p.relative_to(root))))
    return out


def _copy(raw: Path, src: Path, kind: str, name: str | None = None, link: bool = False) -> Added:
    dest_dir = raw / KIND_DIRS[kind]
    dest_dir.mkdir(parents=True, exist_ok=True)
    if name is None:
        name = src.name
        if src.stem.lower() in GENERIC_NAMES and src.resolve().parent.name:
            # "king-for-a-day/replay.bsor" -> "king-for-a-day-replay.bsor": the id readers derive
            # from the file name should say which recording it is
            name = f"{src.resolve().parent.name}-{src.name}"
    dest = dest_dir / name
    if dest.exists():
        if _same(src, dest):
            return Added(str(src), kind, str(dest.relative_to(raw)), "already in the inbox")
        stem, suffix = dest.stem, dest.suffix
        dest = dest_dir / f"{stem}-{_digest(src)[:8]}{suffix}"
        if dest.exists() and _same(src, dest):
            return Added(str(src), kind, str(dest.relative_to(raw)), "already in the inbox")
    place(raw, src, str(dest.relative_to(raw)), link=link)
    return Added(str(src), kind, str(dest.relative_to(raw)))


def _same(a: Path, b: Path) -> bool:
    return _digest(a) == _digest(b)


def _digest(p: Path) -> str:
    """sha256 of a file, or of a folder's files (relative names + contents, sorted)."""
    h = hashlib.sha256()
    if p.is_dir():
        for f in sorted(x for x in p.rglob("*") if x.is_file()):
            h.update(str(f.relative_to(p)).encode() + b"\0")
            h.update(_digest(f).encode())
        return h.hexdigest()
    with open(p, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def content_hash(p: str | os.PathLike) -> str:
    return _digest(Path(p))


def entry_size(p: Path) -> int:
    if p.is_dir():
        return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    return p.stat().st_size


def list_inbox(raw_dir: str | os.PathLike) -> list[tuple[str, str, Path]]:
    """Every inbox entry as (relative path, kind, absolute path); maps are folders or zips."""
    raw = Path(raw_dir)
    entries: list[tuple[str, str, Path]] = []
    maps = raw / "maps"
    if maps.is_dir():
        for p in sorted(maps.iterdir()):
            entries.append((str(p.relative_to(raw)), "map", p))
    rep = raw / "replays"
    if rep.is_dir():
        for p in sorted(rep.iterdir()):
            if p.is_file():
                entries.append((str(p.relative_to(raw)), detect_kind(p) or "unknown", p))
    truth = raw / "truth"
    if truth.is_dir():
        for p in sorted(truth.glob("*.jsonl")):
            entries.append((str(p.relative_to(raw)), detect_kind(p) or "unknown", p))
    box = raw / "boxrr"
    if box.is_dir():
        for p in sorted(box.rglob("*")):
            if p.is_file():
                entries.append((str(p.relative_to(raw)), detect_kind(p) or "unknown", p))
    return entries
