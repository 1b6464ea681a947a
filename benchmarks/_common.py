"""Helpers every benchmark shares: the commit a table was measured at, the machine it ran on, and
JSON result files written as the rows come.

Benchmarks run as modules from the repository root (`python -m benchmarks.NAME`), so
`from benchmarks._common import ...` works without installing anything or editing `sys.path`.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def git_commit(*dirty_paths: str) -> str:
    """The commit a table was measured at (:func:`robosaber.run_support.git_commit`: short HEAD,
    ``+dirty`` when ``dirty_paths`` have uncommitted changes, ``GIT_COMMIT`` without a checkout), or
    "unknown"."""
    from robosaber.run_support import git_commit as commit

    return commit(*dirty_paths) or "unknown"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> str | None:
    try:
        mod = __import__(module)
    except ImportError:
        return None
    return str(getattr(mod, "__version__", "?"))


def machine_info(device: str, *dirty_paths: str) -> dict[str, Any]:
    """What a result was measured on: ``device`` (the GPU's name, or the CPU's for ``cpu``),
    ``driver`` (NVIDIA driver, or None), package ``versions``, ``commit`` and the host's cores."""
    import torch

    info: dict[str, Any] = {"device": _cpu_name(), "device_kind": "cpu", "driver": None,
                            "cpu": _cpu_name(), "cores": os.cpu_count(), "host": platform.node()}
    if device.startswith("cuda") and torch.cuda.is_available():
        info["device"] = torch.cuda.get_device_name(0)
        info["device_kind"] = "cuda"
        props = torch.cuda.get_device_properties(0)
        info["gpu_memory_gib"] = round(props.total_memory / 2**30, 1)
        try:
            info["driver"] = subprocess.run(["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"],
                                            capture_output=True, text=True, timeout=30).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            pass
    info["versions"] = {"python": platform.python_version(), "torch": torch.__version__,
                        "cuda": torch.version.cuda, "numpy": _version("numpy"), "warp": _version("warp"),
                        "mujoco": _version("mujoco"), "mujoco_warp": _version("mujoco_warp")}
    info["commit"] = git_commit(*dirty_paths)
    return info


class ResultFile:
    """A benchmark's JSON result, rewritten atomically after every row so that a run cut short (a
    device machine taken back, a timeout) leaves every row measured so far on disk.

    The file holds ``{"benchmark", "machine": machine_info(...), "args", "rows": [...], ...}`` plus
    whatever summary keys the benchmark sets with ``set``; ``complete`` is true only after
    ``finish``.
    """

    def __init__(self, path: str | os.PathLike | None, benchmark: str, machine: dict, args: dict | None = None,
                 append: bool = False):
        """``append``: keep the rows of an existing file of the same benchmark measured on the same
        device (several invocations with different settings make one result)."""
        self.path = Path(path) if path else None
        self.data: dict[str, Any] = {"benchmark": benchmark, "measured_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                                     "machine": machine, "args": args or {}, "rows": [], "complete": False}
        if append and self.path is not None and self.path.is_file():
            try:
                old = json.loads(self.path.read_text())
            except ValueError:
                old = {}
            if old.get("benchmark") == benchmark and old.get("machine", {}).get("device") == machine.get("device"):
                self.data["rows"] = list(old.get("rows", []))
        self._write()

    def add(self, row: dict) -> None:
        self.data["rows"].append(row)
        self._write()

    def set(self, **keys: Any) -> None:
        self.data.update(keys)
        self._write()

    def finish(self, **keys: Any) -> None:
        self.data.update(keys)
        self.data["complete"] = True
        self._write()

    def _write(self) -> None:
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.data, indent=1, default=str) + "\n")
        os.replace(tmp, self.path)
