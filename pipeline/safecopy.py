"""Copies into the inbox that follow no links, read no special files, stay bounded and appear atomically.

``robosaber add`` copies untrusted folders (a downloaded map may hold a link to ``/etc/passwd`` or
``/dev/urandom``), so every copy here:

* never follows a symbolic link inside a folder (the link is left out and reported); a link named on
  the command line is the user's own choice and is followed, to a regular file or folder only;
* reads regular files only (devices, FIFOs and sockets are refused: they may never end);
* stops at a size bound (per file, and per folder in total), checked before and during the copy;
* writes under a temporary name (:data:`PARTIAL_PREFIX`) in the destination folder and renames it into
  place, so an interrupted copy leaves only a partial entry that the inbox listing ignores and
  ``robosaber vacuum`` (or the next writer) removes.
"""

from __future__ import annotations

import os
import shutil
import stat
import uuid
from pathlib import Path

#: Name prefix of copies in progress (never listed as inbox entries).
PARTIAL_PREFIX = ".robosaber-partial-"
_CHUNK = 1 << 20


class CopyRefused(Exception):
    """An input that is not copied, with the reason (shown to the user)."""


def _partial(dest: Path) -> Path:
    return dest.parent / f"{PARTIAL_PREFIX}{uuid.uuid4().hex[:8]}-{dest.name}"


def _mib(n: int) -> str:
    return f"{n / 2**20:.0f} MiB"


def _copy_fd(src: Path, tmp: Path, max_bytes: int, follow: bool) -> None:
    flags = os.O_RDONLY | os.O_NONBLOCK | (0 if follow else os.O_NOFOLLOW)
    try:
        fd = os.open(src, flags)
    except OSError as exc:
        raise CopyRefused(f"cannot open {src}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as fin:
        st = os.fstat(fin.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise CopyRefused(f"{src} is not a regular file")
        if st.st_size > max_bytes:
            raise CopyRefused(f"{src} is {_mib(st.st_size)}, over the {_mib(max_bytes)} limit")
        copied = 0
        with open(tmp, "wb") as fout:
            while block := fin.read(_CHUNK):
                copied += len(block)
                if copied > max_bytes:  # a file that grows while we copy it
                    raise CopyRefused(f"{src} grew past the {_mib(max_bytes)} limit while being copied")
                fout.write(block)
    shutil.copystat(src, tmp, follow_symlinks=follow)


def copy_file(src: Path, dest: Path, max_bytes: int, follow: bool = False) -> None:
    """Copy the regular file ``src`` to ``dest`` atomically, refusing it over ``max_bytes``.

    ``follow``: whether ``src`` itself may be a symbolic link (a path the user named)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _partial(dest)
    try:
        _copy_fd(src, tmp, max_bytes, follow)
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def copy_tree(src: Path, dest: Path, max_file_bytes: int, max_total_bytes: int) -> list[str]:
    """Copy folder ``src`` to ``dest`` atomically without following links inside it.

    Returns notes on what was left out (links, special files); raises :class:`CopyRefused` when a
    file or the whole folder is over its bound (nothing is left behind then).
    """
    src = Path(src)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _partial(dest)
    skipped: list[str] = []
    total = 0
    try:
        tmp.mkdir()
        for root, dirs, files in os.walk(src, followlinks=False):
            here = Path(root)
            out = tmp / here.relative_to(src)
            out.mkdir(exist_ok=True)
            for name in sorted(dirs):
                if (here / name).is_symlink():  # os.walk does not descend into it; say so
                    skipped.append(_link_note(src, here / name))
                    dirs.remove(name)
            for name in sorted(files):
                path = here / name
                st = os.lstat(path)
                if stat.S_ISLNK(st.st_mode):
                    skipped.append(_link_note(src, path))
                    continue
                if not stat.S_ISREG(st.st_mode):
                    skipped.append(f"{path.relative_to(src)}: not a regular file, left out")
                    continue
                total += st.st_size
                if total > max_total_bytes:
                    raise CopyRefused(f"{src} holds more than the {_mib(max_total_bytes)} a map may hold")
                if st.st_size > max_file_bytes:
                    raise CopyRefused(f"{path.relative_to(src)} in {src} is {_mib(st.st_size)}, over the "
                                      f"{_mib(max_file_bytes)} limit for one file of a map")
                _copy_fd(path, out / name, max_file_bytes, follow=False)
        os.rename(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return skipped


def _link_note(root: Path, link: Path) -> str:
    try:
        target = os.readlink(link)
    except OSError:
        target = "?"
    return f"{link.relative_to(root)}: symbolic link to {target}, not followed (links inside an input are left out)"


def regular_or_dir(path: Path) -> bool:
    """Whether ``path`` (following a link the user named) is a regular file or a folder."""
    try:
        st = path.stat()
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)
