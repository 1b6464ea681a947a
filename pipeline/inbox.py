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

Copies are safe against hostile inputs (:mod:`pipeline.safecopy`): links inside folders are never
followed, only regular files are read, sizes are bounded (:data:`MAX_INPUT_BYTES`,
:data:`MAP_FILE_BYTES`, :data:`MAP_TOTAL_BYTES`) and every entry appears in the inbox atomically
(written under a partial name beside its destination, which :func:`list_inbox` never reads, then
renamed). ``robosaber fetch`` places its verified downloads through :func:`add_input` and
:func:`add_boxrr_file`, hard-linking the download cache's file where it shares the filesystem.
The caller holds the lake's writer lock (``robosaber add`` and ``robosaber fetch`` do).
"""

from __future__ import annotations

import gzip
import hashlib
import os
import stat
import struct
import tarfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from pipeline.safecopy import (
    PARTIAL_PREFIX,
    CopyRefused,
    copy_file,
    copy_tree,
    regular_or_dir,
)

BSOR_MAGIC = b"\x69\x3d\x2d\x44"
KIND_DIRS = {
    "map": "maps",
    "bsor": "replays",
    "xror": "replays",
    "boxrr_tar": "boxrr",
    "boxrr_metadata": "boxrr",
    "synthetic_truth": "truth",
}
MIB = 2**20
#: Largest single file ``add`` copies, by kind (a map here is a zip; BOXRR-23 user tars reach GBs).
MAX_INPUT_BYTES = {
    "map": 256 * MIB,
    "bsor": 256 * MIB,
    "xror": 1024 * MIB,
    "boxrr_tar": 64 * 1024 * MIB,
    "boxrr_metadata": 16 * 1024 * MIB,
    "synthetic_truth": 256 * MIB,
}
#: Bounds of a map folder (the defaults of ``ingest_maps``' ``max_file_mb`` and ``max_total_mb``).
MAP_FILE_BYTES = 64 * MIB
MAP_TOTAL_BYTES = 256 * MIB


def _is_regular(p: Path) -> bool:
    """A regular file that is not a symbolic link."""
    try:
        return stat.S_ISREG(os.lstat(p).st_mode)
    except OSError:
        return False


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
        return any(p.name.lower() == "info.dat" and _is_regular(p) for p in path.iterdir())
    except OSError:
        return False


def detect_kind(path: Path) -> str | None:
    """The inbox kind of ``path`` (see module docstring), or None if it is none of them."""
    if path.is_dir():
        return "map" if _is_map_folder(path) else None
    if not regular_or_dir(path):  # a device or FIFO might never end (or block on open)
        return None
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
#: Kept for callers that check nothing is left half-placed: partial copies live beside their
#: destination under :data:`pipeline.safecopy.PARTIAL_PREFIX` names; this folder stays empty.
INCOMING_DIR = ".incoming"


def place(raw_dir: str | os.PathLike, src: str | os.PathLike, dest_rel: str, *, kind: str | None = None,
          link: bool = False) -> Path:
    """Put ``src`` (file or map folder) at ``<raw>/<dest_rel>`` atomically; returns the path.

    The copy is bounded and link-free as every inbox copy (:mod:`pipeline.safecopy`; ``kind`` picks
    the size bound). ``link=True`` hard-links a regular file instead (the fetch cache and the inbox
    then share the bytes; the cache holds the project's own verified downloads) and falls back to a
    copy across filesystems. Raises :class:`CopyRefused`.
    """
    raw, src = Path(raw_dir), Path(src)
    dest = raw / dest_rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    (raw / INCOMING_DIR).mkdir(parents=True, exist_ok=True)
    if src.is_dir():
        copy_tree(src, dest, MAP_FILE_BYTES, MAP_TOTAL_BYTES)
        return dest
    if link and src.is_file() and not src.is_symlink():
        tmp = dest.parent / f"{PARTIAL_PREFIX}link-{dest.name}"
        try:
            tmp.unlink(missing_ok=True)
            os.link(src, tmp)
            os.replace(tmp, dest)
            return dest
        except OSError:  # another filesystem, or links not supported: copy
            tmp.unlink(missing_ok=True)
    copy_file(src, dest, MAX_INPUT_BYTES.get(kind or "", max(MAX_INPUT_BYTES.values())))
    return dest


def add_input(raw_dir: str | os.PathLike, path: str | os.PathLike, *, name: str | None = None, link: bool = False) -> Added:
    """Add one file or map folder by its detected kind, under ``name`` instead of its own file name
    when given (``link``: see :func:`place`); kind None = rejected, nothing placed."""
    p = Path(path)
    kind = detect_kind(p) if p.exists() and regular_or_dir(p) else None
    if kind is None or kind in ("boxrr_tar", "boxrr_metadata"):
        return Added(str(p), None, None, "not a map, BSOR or XROR recording" if p.exists() else "does not exist")
    return _copy(Path(raw_dir), p, kind, follow=False, name=name, link=link)


def add_boxrr_file(raw_dir: str | os.PathLike, path: str | os.PathLike, shard: str, rel: str, *, link: bool = False) -> Added:
    """Add a BOXRR-23 user tar or metadata stream at ``raw/boxrr/<shard>/<rel>`` (the dataset's own
    layout, e.g. ``users/0/<user>.tar``); the same bytes already there are left alone."""
    raw, p = Path(raw_dir), Path(path)
    kind = detect_kind(p) if _is_regular(p) else None
    if kind not in ("boxrr_tar", "boxrr_metadata"):
        return Added(str(p), None, None, "not a BOXRR-23 tar or metadata stream")
    dest_rel = str(Path("boxrr") / shard / rel)
    dest = raw / dest_rel
    if dest.is_file() and _same(p, dest):
        return Added(str(p), kind, dest_rel, "already in the inbox")
    try:
        place(raw, p, dest_rel, kind=kind, link=link)
    except CopyRefused as exc:
        return Added(str(p), None, None, str(exc))
    return Added(str(p), kind, dest_rel)


def add_inputs(raw_dir: str | os.PathLike, paths: list[str | os.PathLike], _top: bool = True) -> list[Added]:
    """Copy inputs into the inbox by kind; returns one entry per input found (kind None = rejected).

    A path named here may be a symbolic link (to a regular file or a folder); links met while
    walking a folder are left out and reported.
    """
    raw = Path(raw_dir)
    out: list[Added] = []
    for p in map(Path, paths):
        if not _top and p.is_symlink():
            out.append(Added(str(p), None, None, f"symbolic link to {os.readlink(p)}: not followed", False))
            continue
        if not p.exists():
            out.append(Added(str(p), None, None, "does not exist", _top))
            continue
        if not regular_or_dir(p):
            out.append(Added(str(p), None, None, "not a regular file or folder (device, FIFO or socket)", _top))
            continue
        if p.is_dir() and (p / "users").is_dir() and (p / "metadata").is_dir():
            out.extend(_add_boxrr_root(raw, p))
            continue
        kind = detect_kind(p)
        if kind is not None:
            out.append(_copy(raw, p, kind, follow=_top))
        elif p.is_dir():
            entries = sorted(p.iterdir())
            if not entries:
                out.append(Added(str(p), None, None, "empty folder"))
            out.extend(add_inputs(raw, entries, _top=False))
        else:
            out.append(Added(str(p), None, None, "not a map, replay, BOXRR-23 tar or metadata stream", _top))
    return out


def _add_boxrr_root(raw: Path, root: Path) -> list[Added]:
    out = []
    for folder, dirs, files in os.walk(root, followlinks=False):
        for name in sorted(dirs + files):
            p = Path(folder) / name
            if p.is_symlink():
                out.append(Added(str(p), None, None, f"symbolic link to {os.readlink(p)}: not followed"))
                continue
            if name in dirs:
                continue
            kind = detect_kind(p) if _is_regular(p) else None
            if kind not in ("boxrr_tar", "boxrr_metadata"):
                out.append(Added(str(p), None, None, "not a BOXRR-23 tar or metadata stream"))
                continue
            rel = p.relative_to(root)
            dest = raw / "boxrr" / root.name / rel
            try:
                copy_file(p, dest, MAX_INPUT_BYTES[kind])
            except CopyRefused as exc:
                out.append(Added(str(p), None, None, str(exc)))
                continue
            out.append(Added(str(p), kind, str(dest.relative_to(raw))))
    return out


def _copy(raw: Path, src: Path, kind: str, follow: bool, name: str | None = None, link: bool = False) -> Added:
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
    try:
        if src.is_dir():
            skipped = copy_tree(src, dest, MAP_FILE_BYTES, MAP_TOTAL_BYTES)
        elif link:
            place(raw, src, str(dest.relative_to(raw)), kind=kind, link=True)
            skipped = []
        else:
            copy_file(src, dest, MAX_INPUT_BYTES[kind], follow=follow)
            skipped = []
    except CopyRefused as exc:
        return Added(str(src), None, None, str(exc))
    return Added(str(src), kind, str(dest.relative_to(raw)), "; ".join(skipped))


def _same(a: Path, b: Path) -> bool:
    return _digest(a) == _digest(b)


def _digest(p: Path) -> str:
    """sha256 of a file, or of a folder's files (relative names + contents, sorted)."""
    h = hashlib.sha256()
    if p.is_dir():
        # regular files only, never through links: the same files a copy into the inbox keeps
        for f in sorted(x for x in p.rglob("*") if _is_regular(x)):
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
        return sum(f.lstat().st_size for f in p.rglob("*") if _is_regular(f))
    return p.stat().st_size


def _listed(p: Path) -> bool:
    """Inbox entries exclude copies in progress (:data:`PARTIAL_PREFIX`)."""
    return not p.name.startswith(PARTIAL_PREFIX)


def _file_kind(p: Path) -> str:
    """Kind of an inbox file; ``link`` for a symbolic link (never followed), else by content."""
    if p.is_symlink():
        return "link"
    return detect_kind(p) or "unknown"


def list_inbox(raw_dir: str | os.PathLike) -> list[tuple[str, str, Path]]:
    """Every inbox entry as (relative path, kind, absolute path); maps are folders or zips.

    A symbolic link put into the inbox by hand has kind ``link`` (``scan_inbox`` quarantines it)."""
    raw = Path(raw_dir)
    entries: list[tuple[str, str, Path]] = []
    maps = raw / "maps"
    if maps.is_dir():
        for p in sorted(maps.iterdir()):
            if _listed(p):
                entries.append((str(p.relative_to(raw)), "link" if p.is_symlink() else "map", p))
    rep = raw / "replays"
    if rep.is_dir():
        for p in sorted(rep.iterdir()):
            if _listed(p) and (p.is_file() or p.is_symlink()):
                entries.append((str(p.relative_to(raw)), _file_kind(p), p))
    truth = raw / "truth"
    if truth.is_dir():
        for p in sorted(truth.glob("*.jsonl")):
            if _listed(p):
                entries.append((str(p.relative_to(raw)), _file_kind(p), p))
    box = raw / "boxrr"
    if box.is_dir():
        for p in sorted(box.rglob("*")):
            if _listed(p) and (p.is_symlink() or p.is_file()) and not any(q.name.startswith(PARTIAL_PREFIX) for q in p.parents):
                entries.append((str(p.relative_to(raw)), _file_kind(p), p))
    return entries
