"""Stopping every process a local Ray started, even when the run that started it was killed.

``ray.shutdown()`` stops a local Ray's processes when the driver ends normally, on Ctrl-C or on
SIGTERM. A driver killed outright (SIGKILL, OOM killer) cannot clean up, and Ray's dashboard and
runtime-env agents then outlive it. So while a local Ray runs, :class:`SessionRecord` keeps a small
file naming its session folder and listing the processes it started (pid and kernel start time,
from ``/proc``), and the next local run (:func:`reap_stale`) stops, for records whose driver is gone,
the recorded processes and the Ray processes that still have files open in that session's folder
(which catches those started after the record was last written). The start time makes this safe:
a pid the kernel has since given to another process is never signalled. The record is also used at
a normal exit, to stop anything ``ray.shutdown()`` left behind.

Records live in ``$ROBOSABER_STATE_DIR`` (default ``~/.cache/robosaber/ray-sessions``). Without a
``/proc`` filesystem (macOS) nothing is recorded and only ``ray.shutdown()`` cleans up.
"""

from __future__ import annotations

import json
import logging
import os
import re
import signal
import threading
import time
from pathlib import Path

log = logging.getLogger(__name__)
PROC = Path("/proc")
#: A Ray session folder in a command line (``.../session_2026-01-01_10-00-00_123456_4242``).
SESSION_DIR = re.compile(r"[^\s=]*/session_\d{4}-\d{2}-\d{2}_\d{2}-\d{2}-\d{2}_\d+_\d+")


def state_dir() -> Path:
    """Where session records are kept (one JSON file per local Ray started)."""
    return Path(os.environ.get("ROBOSABER_STATE_DIR") or Path.home() / ".cache" / "robosaber" / "ray-sessions")


def _stat(pid: int) -> tuple[int, str] | None:
    """(parent pid, start time in clock ticks) of a live, non-zombie process, or None."""
    try:
        data = (PROC / str(pid) / "stat").read_text()
    except OSError:
        return None
    rest = data[data.rindex(")") + 2 :].split()  # the command name may hold spaces and parentheses
    if rest[0] in ("Z", "X"):
        return None
    return int(rest[1]), rest[19]


def start_time(pid: int) -> str | None:
    s = _stat(pid)
    return s[1] if s else None


def descendants(pid: int) -> list[int]:
    """Every live process below ``pid`` in the process tree."""
    children: dict[int, list[int]] = {}
    for entry in PROC.iterdir():
        if entry.name.isdigit():
            s = _stat(int(entry.name))
            if s is not None:
                children.setdefault(s[0], []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _cmdline(pid: int) -> str:
    try:
        return (PROC / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _name(pid: int) -> str:
    return _cmdline(pid).split(" ", 1)[0][:120] or "?"


def _is_ray_process(pid: int) -> bool:
    """Ray's own processes: ``ray::...`` workers and agents, its binaries and its Python modules."""
    try:
        argv = (PROC / str(pid) / "cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    text = b" ".join(argv).decode(errors="replace")
    binary = os.path.basename(argv[0].decode(errors="replace"))
    return text.startswith("ray::") or binary in ("raylet", "gcs_server") or (
        f"{os.sep}ray{os.sep}" in text and "site-packages" in text
    )


def session_processes(session_dir: str) -> list[dict]:
    """Ray processes (other than this one) with a file open under ``session_dir``."""
    prefix = session_dir.rstrip(os.sep) + os.sep
    found = []
    for entry in PROC.iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            fds = list((entry / "fd").iterdir())
        except OSError:  # another user's process, or gone
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith(prefix):
                pid = int(entry.name)
                st = start_time(pid)
                if st is not None and _is_ray_process(pid):
                    found.append({"pid": pid, "start": st, "name": _name(pid)})
                break
    return found


def current_session_dir() -> str | None:
    """The session folder of the Ray this process started (Ray's private API; None if unknown)."""
    try:
        import ray

        return ray._private.worker._global_node.get_session_dir_path()
    except Exception:  # noqa: BLE001 - a private API that may move: the pid record still works
        return None


def terminate(procs: list[dict], grace_s: float = 5.0) -> list[int]:
    """SIGTERM, then SIGKILL after ``grace_s``, every recorded process still alive with the recorded
    start time; returns the pids signalled."""
    alive = [p for p in procs if start_time(p["pid"]) == p["start"]]
    for p in alive:
        try:
            os.kill(p["pid"], signal.SIGTERM)
        except OSError:
            pass
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline and any(start_time(p["pid"]) == p["start"] for p in alive):
        time.sleep(0.1)
    for p in alive:
        if start_time(p["pid"]) == p["start"]:
            try:
                os.kill(p["pid"], signal.SIGKILL)
            except OSError:
                pass
    return [p["pid"] for p in alive]


class SessionRecord:
    """The record of one local Ray started by this process (see module docstring)."""

    def __init__(self, refresh_s: float = 0.5) -> None:
        self.enabled = PROC.is_dir()
        self.pid = os.getpid()
        self.start = start_time(self.pid) if self.enabled else None
        self.path = state_dir() / f"{self.pid}-{self.start}.json"
        self.procs: dict[int, dict] = {}
        self.session_dir: str | None = None
        self._refresh_s = refresh_s
        self._stop = threading.Event()
        # update() runs on the refresh thread and on the caller's (attach_session): one at a time
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def begin(self) -> None:
        """Start recording, before ``ray.init``: a thread keeps the record current while Ray starts
        its processes (a run killed during ``ray.init`` leaves them too) and its workers later."""
        if not self.enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.update()
        self._thread = threading.Thread(target=self._refresh, daemon=True, name="ray-session-record")
        self._thread.start()

    def attach_session(self, session_dir: str | None) -> None:
        """Once ``ray.init`` returned: add its session folder to the record."""
        if self.enabled:
            self.session_dir = session_dir or self.session_dir
            self.update()

    def update(self) -> None:
        """Add the processes below this one to the record and rewrite its file."""
        with self._lock:
            self._update()

    def _update(self) -> None:
        for pid in descendants(self.pid):
            if pid not in self.procs and _is_ray_process(pid):
                st = start_time(pid)
                if st is not None:
                    self.procs[pid] = {"pid": pid, "start": st, "name": _name(pid)}
                if self.session_dir is None:  # known before ray.init returns: raylet's arguments name it
                    m = SESSION_DIR.search(_cmdline(pid))
                    self.session_dir = m.group(0) if m else None
        body = {"driver": {"pid": self.pid, "start": self.start}, "session_dir": self.session_dir,
                "processes": list(self.procs.values())}
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(body))
        os.replace(tmp, self.path)

    def _refresh(self) -> None:
        t0 = time.monotonic()
        while not self._stop.wait(self._refresh_s if time.monotonic() - t0 < 10 else 20 * self._refresh_s):
            try:
                self.update()
            except OSError as exc:  # a full disk must not break the run
                log.debug("ray session record: %s", exc)

    def end(self) -> list[int]:
        """After ``ray.shutdown()``: stop what is still alive of the recorded processes, drop the record."""
        if not self.enabled:
            return []
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        procs = list(self.procs.values()) + (session_processes(self.session_dir) if self.session_dir else [])
        left = terminate(list({p["pid"]: p for p in procs}.values()), grace_s=2.0)
        self.path.unlink(missing_ok=True)
        return left


def reap_stale() -> list[int]:
    """Stop the leftover processes of local Rays whose driver is gone; returns the pids signalled."""
    folder = state_dir()
    if not PROC.is_dir() or not folder.is_dir():
        return []
    signalled: list[int] = []
    for rec in sorted(folder.glob("*.json")):
        try:
            body = json.loads(rec.read_text())
            driver = body["driver"]
        except (OSError, ValueError, KeyError):
            rec.unlink(missing_ok=True)
            continue
        if start_time(int(driver["pid"])) == driver["start"]:
            continue  # that run is still going
        procs = list(body.get("processes", []))
        if body.get("session_dir"):
            procs += session_processes(body["session_dir"])
        signalled += terminate(list({p["pid"]: p for p in procs}.values()))
        rec.unlink(missing_ok=True)
    if signalled:
        log.warning("stopped %d process(es) left by a killed run's local Ray: %s", len(signalled), signalled)
    return signalled
