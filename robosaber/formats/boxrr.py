"""BOXRR-23 shards: streaming readers and synthetic-shard writers (docs/replay-formats.md section 2).

Layout of a shard root::

    users/<first char of user UUID>/<user UUID>.tar   # members <user UUID>/<recording UUID>.xror
    metadata/replays.bson.gz                          # concatenated BSON documents, gzip

Everything streams with bounded memory: user tars are read in tarfile stream mode (``r|*``, never
extracted to disk, one member in memory at a time), the metadata through a gzip stream one BSON
document at a time. BOXRR-23's data-use agreement forbids redistributing recordings or
per-recording derivatives: the writers exist for synthetic test shards only.
"""

from __future__ import annotations

import gzip
import io
import tarfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO, Any, Iterator, Mapping, Optional, Union

import bson

from robosaber.errors import InputError
from robosaber.game.recording import Recording

METADATA_PATH = "metadata/replays.bson.gz"
#: Real records are 1.0-1.5 MB; anything far larger is refused instead of loaded.
MAX_MEMBER_BYTES = 256 * 1024 * 1024
MAX_METADATA_DOC_BYTES = 16 * 1024 * 1024


@dataclass
class TarMember:
    """One ``.xror`` member of a user tar: its bytes, or the reason it could not be read."""

    name: str  # member name inside the tar, "<user>/<recording>.xror"
    user_id: str
    recording_id: str
    data: Optional[bytes] = None
    error: Optional[InputError] = None

    @property
    def key(self) -> str:
        """The webdataset key ``"<user>/<recording>"``."""
        return f"{self.user_id}/{self.recording_id}"


def _split_member_name(name: str) -> tuple[str, str]:
    parts = PurePosixPath(name).parts
    if len(parts) != 2 or not parts[1].endswith(".xror"):
        return "", ""
    return parts[0], parts[1][: -len(".xror")]


def iter_tar_recordings(
    tar: Union[str, Path, IO[bytes]],
    max_member_bytes: int = MAX_MEMBER_BYTES,
    source: Optional[str] = None,
) -> Iterator[TarMember]:
    """Stream the ``<user>/<recording>.xror`` members of a BOXRR user tar, one at a time.

    Yields a :class:`TarMember` per regular-file member ending in ``.xror``; a member with a bad
    name layout or over ``max_member_bytes`` comes with ``error`` set (and no data) so the caller
    can quarantine it and go on. Other members (folders, ``.json`` sidecars) are skipped. A corrupt
    or truncated tar raises :class:`InputError` (the stream cannot be resumed past it).
    """
    if isinstance(tar, (str, Path)):
        source = source or str(tar)
        try:
            fileobj: IO[bytes] = open(tar, "rb")
        except OSError as exc:
            raise InputError(source, f"cannot open tar: {exc}") from exc
        close = True
    else:
        fileobj, close = tar, False
        source = source or getattr(tar, "name", "<tar stream>")
    try:
        try:
            stream = tarfile.open(fileobj=fileobj, mode="r|*")
        except (tarfile.TarError, OSError, EOFError) as exc:
            raise InputError(str(source), f"not a readable tar: {exc}") from exc
        with stream:
            while True:
                try:
                    member = stream.next()
                except (tarfile.TarError, OSError, EOFError, ValueError) as exc:
                    raise InputError(str(source), f"corrupt tar stream: {exc}") from exc
                if member is None:
                    break
                if not member.isfile() or not member.name.endswith(".xror"):
                    continue
                user, rec_id = _split_member_name(member.name)
                where = f"{source}:{member.name}"
                if not user:
                    yield TarMember(
                        member.name, "", "", error=InputError(where, "member is not <user>/<recording>.xror")
                    )
                    continue
                if member.size > max_member_bytes:
                    yield TarMember(
                        member.name, user, rec_id,
                        error=InputError(where, f"member of {member.size} bytes exceeds {max_member_bytes}"),
                    )  # fmt: skip
                    continue
                try:
                    handle = stream.extractfile(member)
                    data = handle.read() if handle is not None else b""
                except (tarfile.TarError, OSError, EOFError) as exc:
                    raise InputError(str(source), f"corrupt tar stream in {member.name}: {exc}") from exc
                if len(data) != member.size:
                    raise InputError(where, f"truncated member: {len(data)} of {member.size} bytes")
                yield TarMember(member.name, user, rec_id, data=data)
    finally:
        if close:
            fileobj.close()


def read_member(member: TarMember) -> Recording:
    """Parse a tar member as a Beat Saber recording (ids from the member name).

    Raises the member's stored error, :class:`InputError` for bad XROR or
    :class:`~robosaber.errors.NotBeatSaberError` for Tilt Brush records.
    """
    from robosaber.formats.xror import read_xror

    if member.error is not None:
        raise member.error
    assert member.data is not None
    return read_xror(member.data, member.name, recording_id=member.recording_id, user_id=member.user_id)


def iter_user_tars(root: Union[str, Path]) -> Iterator[Path]:
    """The user tars of a shard root (``users/<c>/<user>.tar``), sorted by path."""
    yield from sorted(Path(root).glob("users/*/*.tar"))


def iter_metadata(
    path: Union[str, Path, IO[bytes]], max_doc_bytes: int = MAX_METADATA_DOC_BYTES
) -> Iterator[dict[str, Any]]:
    """Stream the BSON documents of ``metadata/replays.bson.gz`` (or an open binary stream of it).

    Each document is ``{_id, user_id, info, duration, num_frames, corrupt_user}``; memory stays
    bounded by one document. Truncated or corrupt input raises :class:`InputError` naming the
    document index and byte offset (of the uncompressed stream).
    """
    source = str(path) if isinstance(path, (str, Path)) else getattr(path, "name", "<metadata>")
    raw: IO[bytes] = gzip.open(path, "rb") if isinstance(path, (str, Path)) else gzip.GzipFile(fileobj=path)
    offset = 0
    index = 0
    try:
        while True:
            try:
                head = raw.read(4)
            except (OSError, EOFError) as exc:
                raise InputError(source, f"corrupt gzip stream at document {index}: {exc}") from exc
            if not head:
                return
            if len(head) < 4:
                raise InputError(source, f"truncated document length at offset {offset}")
            size = int.from_bytes(head, "little", signed=True)
            if size < 5 or size > max_doc_bytes:
                raise InputError(source, f"implausible BSON document size {size} at offset {offset}")
            try:
                body = raw.read(size - 4)
            except (OSError, EOFError) as exc:
                raise InputError(source, f"corrupt gzip stream in document {index}: {exc}") from exc
            if len(body) != size - 4:
                raise InputError(source, f"truncated document {index} at offset {offset}")
            try:
                doc = bson.decode(head + body)
            except Exception as exc:  # bson raises several error types on garbage
                raise InputError(source, f"bad BSON document {index} at offset {offset}: {exc}") from exc
            yield doc
            offset += size
            index += 1
    finally:
        raw.close()


def user_tar_path(root: Union[str, Path], user_id: str) -> Path:
    """``<root>/users/<first char>/<user>.tar``."""
    if not user_id or "/" in user_id:
        raise ValueError(f"bad user id {user_id!r}")
    return Path(root) / "users" / user_id[0] / f"{user_id}.tar"


def write_user_tar(root: Union[str, Path], user_id: str, recordings: Mapping[str, bytes]) -> Path:
    """Write a synthetic user tar ``users/<c>/<user>.tar`` holding ``<user>/<recording>.xror``."""
    path = user_tar_path(root, user_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tarfile.open(path, "w") as tar:
        for rec_id, data in recordings.items():
            info = tarfile.TarInfo(f"{user_id}/{rec_id}.xror")
            info.size = len(data)
            info.mtime = 0
            tar.addfile(info, io.BytesIO(data))
    return path


def write_metadata(root: Union[str, Path], docs: Iterator[Mapping[str, Any]] | list) -> Path:
    """Write ``metadata/replays.bson.gz``: the documents as concatenated BSON, gzip-compressed."""
    path = Path(root) / METADATA_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(path, "wb") as out:
        for doc in docs:
            out.write(bson.encode(dict(doc)))
    return path


def metadata_doc(rec: Recording, corrupt_user: int = 0) -> dict[str, Any]:
    """The BOXRR metadata document of a recording (the XROR ``info`` with a string timestamp)."""
    from robosaber.formats.xror import xror_info

    info = xror_info(rec)
    if "timestamp" in info:
        info["timestamp"] = info["timestamp"].strftime("%Y-%m-%d %H:%M:%S")
    t = rec.frames[:, 0]
    return {
        "_id": rec.recording_id,
        "user_id": rec.user_id,
        "info": info,
        "duration": float(t.max() - t[t > 0].min()) if (t > 0).any() else 0.0,
        "num_frames": rec.frame_count,
        "corrupt_user": int(corrupt_user),
    }
