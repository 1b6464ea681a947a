"""Safe, case-insensitive access to the files of a map: a BeatSaver zip or an unpacked folder.

BeatSaver matches names case-insensitively (docs/map-formats.md section 12), so both sources build a lower-case
index first. ``Info.dat`` may sit at the root or inside one single top-level folder. Zip safety: any
member with an absolute path, a drive letter, a backslash or a ``..`` component rejects the whole
archive (zip-slip); every read is capped per file and in total (zip bombs), whatever the archive's
own size fields claim.
"""

from __future__ import annotations

import os
import re
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from robosaber.errors import InputError

DEFAULT_MAX_FILE_BYTES = 64 * 1024 * 1024
DEFAULT_MAX_TOTAL_BYTES = 256 * 1024 * 1024
MAX_ZIP_MEMBERS = 10_000

_DRIVE = re.compile(r"^[A-Za-z]:")


class MapFiles:
    """Read-only view of one map's files, looked up case-insensitively by plain file name.

    ``source`` names the zip or folder in error messages; member errors read ``<source>!<name>``
    (zip) or ``<source>/<name>`` (folder).
    """

    def __init__(self, path: str | os.PathLike[str], *, max_file_bytes: int, max_total_bytes: int) -> None:
        self.path = Path(path)
        self.source = str(path)
        self.max_file_bytes = int(max_file_bytes)
        self.max_total_bytes = int(max_total_bytes)
        self.total_read = 0
        self._zip: zipfile.ZipFile | None = None
        # lower-case name -> list of (exact name, handle: ZipInfo or Path)
        self._index: dict[str, list[tuple[str, object]]] = {}
        self._sep = "/"
        if self.path.is_dir():
            self._open_folder()
        elif self.path.is_file():
            self._open_zip()
        else:
            raise InputError(self.source, "no such map zip or folder")

    # -- opening -----------------------------------------------------------------------------
    def _open_folder(self) -> None:
        root = self.path
        files = _folder_files(root)
        if "info.dat" not in {n.lower() for n in files}:
            subdirs = [e for e in os.scandir(root) if e.is_dir(follow_symlinks=False)]
            if len(subdirs) == 1:
                inner = Path(subdirs[0].path)
                inner_files = _folder_files(inner)
                if "info.dat" in {n.lower() for n in inner_files}:
                    root, files = inner, inner_files
        for name in files:
            self._index.setdefault(name.lower(), []).append((name, root / name))

    def _open_zip(self) -> None:
        try:
            zf = zipfile.ZipFile(self.path)
            infos = zf.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, NotImplementedError) as e:
            raise InputError(self.source, f"not a readable zip archive ({e})") from None
        if len(infos) > MAX_ZIP_MEMBERS:
            raise InputError(self.source, f"zip has {len(infos)} members (more than {MAX_ZIP_MEMBERS})")
        for info in infos:
            problem = _unsafe_member(info.filename)
            if problem:
                raise InputError(self.source, f"unsafe zip member {info.filename!r}: {problem}")
        self._zip = zf
        self._sep = "!"
        files = [i for i in infos if not i.is_dir()]
        at_root = [i for i in files if "/" not in i.filename.rstrip("/")]
        prefix = ""
        if not any(i.filename.lower() == "info.dat" for i in at_root):
            # macOS archivers add a __MACOSX/ folder of resource forks beside the real one.
            tops = {i.filename.split("/", 1)[0] for i in files} - {"__MACOSX"}
            if len(tops) == 1 and not at_root:
                top = next(iter(tops))
                if any(i.filename.lower() == f"{top}/info.dat".lower() for i in files):
                    prefix = top + "/"
        for info in files:
            if not info.filename.startswith(prefix):
                continue
            rel = info.filename[len(prefix):]
            if "/" in rel:
                continue  # map files are flat; nested members are never referenced
            self._index.setdefault(rel.lower(), []).append((rel, info))

    # -- lookup and reading --------------------------------------------------------------------
    def member_source(self, name: str) -> str:
        """How a member is named in error messages."""
        return f"{self.source}{self._sep}{name}"

    def resolve(self, name: str) -> str | None:
        """The stored name of ``name`` (exact match first, then case-insensitive), or None if absent."""
        _check_plain_name(self.source, name)
        cands = self._index.get(name.lower(), [])
        for exact, _ in cands:
            if exact == name:
                return exact
        if len(cands) > 1:
            raise InputError(self.source, f"{name!r} is ambiguous: {', '.join(c for c, _ in cands)}")
        return cands[0][0] if cands else None

    def has(self, name: str) -> bool:
        return self.resolve(name) is not None

    def read(self, name: str, what: str = "file") -> bytes:
        """The raw bytes of member ``name``; InputError when absent, too big or unreadable."""
        exact = self.resolve(name)
        if exact is None:
            raise InputError(self.member_source(name), f"{what} {name!r} is missing from the map")
        handle = next(h for n, h in self._index[exact.lower()] if n == exact)
        src = self.member_source(exact)
        limit = min(self.max_file_bytes, self.max_total_bytes - self.total_read)
        try:
            if isinstance(handle, zipfile.ZipInfo):
                assert self._zip is not None
                if handle.file_size > self.max_file_bytes:
                    raise InputError(src, f"{what} is {handle.file_size} bytes uncompressed (limit {self.max_file_bytes})")
                with self._zip.open(handle) as fh:
                    data = fh.read(limit + 1)
            else:
                assert isinstance(handle, Path)
                with open(handle, "rb") as fh:
                    data = fh.read(limit + 1)
        except InputError:
            raise
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError, NotImplementedError, RuntimeError) as e:
            # RuntimeError: encrypted member; NotImplementedError: unsupported compression.
            raise InputError(src, f"cannot read {what} ({type(e).__name__}: {e})") from None
        if len(data) > limit:
            if limit < self.max_file_bytes:
                raise InputError(src, f"map files exceed {self.max_total_bytes} bytes uncompressed in total")
            raise InputError(src, f"{what} is larger than {self.max_file_bytes} bytes")
        self.total_read += len(data)
        return data

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()
            self._zip = None

    def __enter__(self) -> "MapFiles":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _folder_files(folder: Path) -> list[str]:
    try:
        return [e.name for e in os.scandir(folder) if e.is_file(follow_symlinks=False)]
    except OSError as e:
        raise InputError(str(folder), f"cannot list map folder ({e})") from None


def _unsafe_member(name: str) -> str | None:
    if "\\" in name:
        return "backslash in path"
    if name.startswith("/"):
        return "absolute path"
    if _DRIVE.match(name):
        return "drive letter"
    if "\x00" in name:
        return "NUL in name"
    if any(part == ".." for part in PurePosixPath(name).parts):
        return "'..' path component"
    return None


def _check_plain_name(source: str, name: str) -> None:
    """File names from Info must be plain names inside the map (no folders, no traversal)."""
    if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name or "\x00" in name:
        raise InputError(source, f"file name {name!r} from Info is not a plain file name")
