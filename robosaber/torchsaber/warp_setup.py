"""The one place where Warp is initialised for TorchSaber (kernel cache, log level, devices).

Warp compiles each kernel module on first launch (about 5 s on a slow CPU core, cached on disk
afterwards). The cache lives in ``$WARP_CACHE_PATH`` when set (tests set it to ``.warp_cache`` in the
repository), else Warp's default under the user's cache folder. ``wp.from_torch`` / ``wp.to_torch``
share memory with torch tensors, so no copies or host round trips happen on CUDA.
"""

from __future__ import annotations

import functools
import os
import threading
import warnings

import torch

_lock = threading.Lock()
_ready = False


def init_warp():
    """Initialise Warp once (idempotent, thread safe) and return the ``warp`` module."""
    global _ready
    import warp as wp

    if _ready:
        return wp
    with _lock:
        if not _ready:
            cache = os.environ.get("WARP_CACHE_PATH")
            if cache:
                wp.config.kernel_cache_dir = cache
            # Warp 1.19 has no config.quiet: silence the init banner and module-load lines this way.
            wp.config.log_level = 30  # logging.WARNING
            wp.init()
            _ready = True
    return wp


def warp_device(device: torch.device | str):
    """The Warp device for a torch device (``cpu`` or ``cuda:N``)."""
    wp = init_warp()
    dev = torch.device(device)
    if dev.type == "cuda":
        return wp.get_device(f"cuda:{dev.index if dev.index is not None else torch.cuda.current_device()}")
    if dev.type != "cpu":
        raise ValueError(f"TorchSaber runs on cpu or cuda, not {dev}")
    return wp.get_device("cpu")


def warm_up(device: torch.device | str = "cpu") -> float:
    """Compile (or load from the cache) every TorchSaber kernel for ``device``; returns seconds taken.

    Benchmarks call this before timing so compile cost is not counted.
    """
    import time

    from robosaber.torchsaber import kernels

    t = time.perf_counter()
    kernels.load_module(device)
    return time.perf_counter() - t


@functools.cache
def cpu_compiler_available() -> bool:
    """Whether this Warp build compiles kernels for the CPU (warns once when it cannot: some
    CUDA-only installs leave out Warp's CPU compiler)."""
    ok = bool(init_warp().is_cpu_available())
    if not ok:
        warnings.warn("Warp has no CPU compiler in this install: TorchSaber runs its torch reference "
                      "tests on CPU tensors (same results, slower)", RuntimeWarning, stacklevel=3)
    return ok
