"""The lake's writer lock: one writing ``robosaber`` process per lake at a time.

Every command that writes the lake (``run``, ``demo``, ``add``, ``fetch``, ``vacuum``) holds this lock for its
whole duration; readers (``sql``, ``tables``) never take it. A second writer waits up to a timeout
(``lock.timeout_s``), printing who holds the lock, then fails with :class:`LakeLockTimeout`, whose
message names the holder (pid, host, command, since when).

Two backends, chosen by the lake's filesystem:

* **local disk** (:class:`_LocalLock`): an exclusive ``flock`` on ``<lake>/_writer.lock``. The kernel
  drops the lock when the holding process ends, however it ends (SIGKILL included), so a lock can
  never be left stale by a dead writer. The file also holds the holder's description, for messages.
* **object stores** (:class:`_ObjectStoreLock`): a lock object ``<lake>/_writer.lock`` created when
  absent, then read back after a settle delay to confirm ownership, and refreshed by a heartbeat
  thread. pyarrow's filesystems offer no conditional ("if absent") PUT, so this is mutual exclusion
  for writers that start more than the settle delay apart, not an atomic compare-and-swap; a writer
  that died leaves an object that expires ``stale_s`` seconds after its last heartbeat.

The lock is re-entrant within a process (``demo`` holds it while its inner ``run`` takes it again).
"""

from __future__ import annotations

import json
import logging
import os
import socket
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import UTC, datetime

import pyarrow.fs as pafs

from pipeline.lake import Lake, LakeError

LOCK_NAME = "_writer.lock"
log = logging.getLogger(__name__)


class LakeLockTimeout(LakeError):
    """Another process held the lake's writer lock for longer than we were willing to wait."""


def _holder_info(purpose: str, token: str) -> dict:
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "purpose": purpose,
        "command": " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))[:300],
        "since": datetime.now(UTC).isoformat(timespec="seconds"),
        "token": token,
    }


def describe_holder(info: dict | None, unknown_hint: str = "") -> str:
    """``pid 123 on host h (robosaber run), since 2026-...`` from a lock file's content."""
    if not info:
        return "an unknown process (the lock holds no readable owner description" + (f"; {unknown_hint})" if unknown_hint else ")")
    alive = ""
    if info.get("host") == socket.gethostname() and isinstance(info.get("pid"), int):
        alive = "" if _pid_alive(info["pid"]) else " (not running any more; a child process it started may still hold the lock)"
    return (f"pid {info.get('pid')} on host {info.get('host')} ({info.get('purpose', '?')}: "
            f"{info.get('command', '?')}), since {info.get('since', '?')}{alive}")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _LocalLock:
    """``flock`` on a file in the lake folder (see module docstring)."""

    #: Read between a new holder's truncate and write: it names itself a moment later.
    unknown_hint = ""

    def __init__(self, path: str) -> None:
        self.path = path
        self._fd: int | None = None

    def try_acquire(self, info: dict) -> bool:
        import fcntl

        # O_CLOEXEC (Python's default): processes exec'd later (Ray) never inherit the lock
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        self._fd = fd
        return True

    def holder(self) -> dict | None:
        try:
            with open(self.path, "rb") as f:
                return json.loads(f.read().decode() or "null")
        except (OSError, ValueError):
            return None

    def release(self) -> None:
        import fcntl

        if self._fd is None:
            return
        # the file stays (unlinking a flock'ed file races with a waiter that opened it already)
        os.ftruncate(self._fd, 0)
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None


class _ObjectStoreLock:
    """Create-if-absent lock object with read-back and heartbeat (see module docstring)."""

    unknown_hint = f"if no writer is running, delete the object {LOCK_NAME} in the lake"

    def __init__(self, fs: pafs.FileSystem, path: str, stale_s: float = 120.0, settle_s: float = 1.0) -> None:
        self.fs = fs
        self.path = path
        self.stale_s = stale_s
        self.settle_s = settle_s
        self._token: str | None = None
        self._stop = threading.Event()
        self._beat: threading.Thread | None = None

    def _write(self, info: dict) -> None:
        with self.fs.open_output_stream(self.path) as f:
            f.write(json.dumps({**info, "heartbeat": time.time()}).encode())

    def holder(self) -> dict | None:
        try:
            with self.fs.open_input_stream(self.path) as f:
                return json.loads(f.read().decode() or "null")
        except (OSError, ValueError):
            return None

    def try_acquire(self, info: dict) -> bool:
        if self.fs.get_file_info(self.path).type != pafs.FileType.NotFound:
            held = self.holder()
            # an unreadable lock object counts as held: exclusion matters more than progress
            if held is None or time.time() - float(held.get("heartbeat", 0)) < self.stale_s:
                return False
            # a writer that died without releasing: its heartbeat stopped stale_s ago
            self.fs.delete_file(self.path)
        self._write(info)
        time.sleep(self.settle_s)  # a writer that checked before our PUT has written by now
        held = self.holder()
        if (held or {}).get("token") != info["token"]:
            return False
        self._token = info["token"]
        self._stop.clear()
        self._beat = threading.Thread(target=self._heartbeat, args=(info,), daemon=True, name="lake-lock-heartbeat")
        self._beat.start()
        return True

    def _heartbeat(self, info: dict) -> None:
        while not self._stop.wait(self.stale_s / 4):
            try:
                if (self.holder() or {}).get("token") == self._token:
                    self._write(info)
            except OSError as exc:  # keep beating: one failed PUT must not let the lock expire
                log.warning("lake lock heartbeat failed (%s); retrying", exc)

    def release(self) -> None:
        if self._token is None:
            return
        self._stop.set()
        if self._beat is not None:
            self._beat.join(timeout=5)
        if (self.holder() or {}).get("token") == self._token:
            self.fs.delete_file(self.path)
        self._token = None


# Held locks of this process by lock path: [depth, backend] (re-entrancy).
_HELD: dict[str, list] = {}
_HELD_GUARD = threading.Lock()


def _backend(lake: Lake, stale_s: float):
    path = lake._p(LOCK_NAME)
    if lake.local:
        return path, _LocalLock(path)
    return lake.abspath(LOCK_NAME), _ObjectStoreLock(lake.fs, path, stale_s=stale_s)


@contextmanager
def writer_lock(
    lake: Lake,
    purpose: str,
    timeout_s: float = 600.0,
    stale_s: float = 120.0,
    on_wait: Callable[[str], None] | None = None,
    poll_s: float = 0.25,
) -> Iterator[None]:
    """Hold the lake's writer lock for the ``with`` block (re-entrant within one process).

    Waits up to ``timeout_s`` seconds for another writer (``on_wait`` is told once who holds it),
    then raises :class:`LakeLockTimeout` naming the holder. ``timeout_s=0`` fails at once.
    """
    key, backend = _backend(lake, stale_s)
    with _HELD_GUARD:
        held = _HELD.get(key)
        if held is not None:
            held[0] += 1
    if held is not None:
        try:
            yield
        finally:
            with _HELD_GUARD:
                held[0] -= 1
        return
    info = _holder_info(purpose, uuid.uuid4().hex)
    deadline = time.monotonic() + max(0.0, timeout_s)
    told = False
    while not backend.try_acquire(info):
        holder = describe_holder(backend.holder(), backend.unknown_hint)
        if time.monotonic() >= deadline:
            raise LakeLockTimeout(
                f"lake {lake.uri} is being written by {holder}; gave up after {timeout_s:g} s "
                "(only one writing command per lake at a time: wait for it to finish, or raise "
                "--set lock.timeout_s=SECONDS)"
            )
        if on_wait is not None and not told:
            on_wait(f"waiting up to {timeout_s:g} s for the lake's writer lock, held by {holder}")
            told = True
        time.sleep(poll_s)
    with _HELD_GUARD:
        _HELD[key] = [1, backend]
    try:
        yield
    finally:
        with _HELD_GUARD:
            _HELD.pop(key, None)
        backend.release()


def holds_lock(lake: Lake) -> bool:
    """Whether this process holds ``lake``'s writer lock now."""
    key, _ = _backend(lake, 0.0)
    with _HELD_GUARD:
        return key in _HELD


def current_holder(lake: Lake, stale_s: float = 120.0) -> str | None:
    """Who holds ``lake``'s writer lock now (a one-line description), or None; takes nothing.

    Local disk: a non-blocking ``flock`` probe on the lock file (the file stays after a release, so
    its existence means nothing). Object stores: the lock object, unless its heartbeat is older than
    ``stale_s``. For ``robosaber doctor`` and messages."""
    key, backend = _backend(lake, stale_s)
    with _HELD_GUARD:
        if key in _HELD:
            return describe_holder(_holder_info("this process", ""), "")
    if isinstance(backend, _LocalLock):
        import fcntl

        if not os.path.exists(backend.path):
            return None
        fd = os.open(backend.path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return describe_holder(backend.holder())
        else:
            fcntl.flock(fd, fcntl.LOCK_UN)
            return None
        finally:
            os.close(fd)
    held = backend.holder()
    if backend.fs.get_file_info(backend.path).type == pafs.FileType.NotFound:
        return None
    if held is not None and time.time() - float(held.get("heartbeat", 0)) >= stale_s:
        return None
    return describe_holder(held, backend.unknown_hint)
