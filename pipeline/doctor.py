"""The checks behind ``robosaber doctor``: what a user runs first when something is off.

Each check is one function ``check_<name>(opts) -> Check`` with a status (``ok``, ``warn`` or
``fail``), a one-line detail and, unless ok, a one-line fix. :func:`run_check` guards every check, so
one broken component (a torch that does not import, a GL driver that crashes, an unreadable lake)
becomes a ``fail`` carrying its error instead of taking the doctor down. Warnings never fail: a
machine without CUDA gives ``warn: no GPU``, since everything runs on the CPU, only slower.

This module imports only the standard library at the top; every check imports what it examines, so
a missing or broken library is reported by its own check and never stops the others.

Cost: a few seconds once Warp's kernel cache is warm. Checks that may compile kernels:

* ``mujoco_warp`` steps a tiny model with MuJoCo Warp on a CUDA device (its first run compiles
  MuJoCo Warp's kernels into Warp's kernel cache, tens of seconds; later runs load them). On a
  machine without a GPU it only imports MuJoCo Warp, unless ``mujoco_warp_cpu`` asks for a CPU step
  (about 40 s of compiling on a slow core).

``render`` tries MuJoCo offscreen rendering in a child process with a timeout (the ``MUJOCO_GL`` that
:func:`robosaber.tracker.render.render_clip` would use, default EGL, then OSMesa), so a crashing GL
driver cannot take the doctor down. ``quick`` skips the stepping and rendering.

The lake's writer lock is :mod:`pipeline.lock`'s (``<lake>/_writer.lock``); :func:`lake_lock` asks
it who holds the lock without taking it.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Literal

from pipeline.lock import LOCK_NAME

Status = Literal["ok", "warn", "fail"]
STATUSES: tuple[Status, ...] = ("ok", "warn", "fail")

GIB = 1024**3
#: Warn when the lake's disk has less free space than this (GiB); ``--min-free-gb`` changes it.
DEFAULT_MIN_FREE_GB = 5.0
#: Warn when less memory than this is available (GiB): a local Ray with its object store and a few
#: workers that import torch need about this much.
MIN_AVAILABLE_MEMORY_GB = 2.0
#: Seconds one offscreen-rendering attempt (one GL backend, in a child process) may take.
RENDER_TIMEOUT_S = 30.0
#: The lake's writer lock file, relative to the lake root (see :func:`lake_lock`).
LOCK_FILE = LOCK_NAME

REINSTALL = "reinstall the project's packages: pip install -e . (on a CUDA machine see README, GPU machines)"
NEW_LAKE = "create one: robosaber demo (the demo corpus), or robosaber add PATH... then robosaber run"

#: A box on a plane: after 1 s (500 steps of 2 ms) it has fallen 0.4 m and rests with its centre
#: at z = 0.1 m. Light enough to step on any backend in milliseconds, with a contact to solve.
TINY_MJCF = """<mujoco model="doctor">
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3"/>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="box" pos="0 0 0.5">
      <freejoint/>
      <geom type="box" size="0.1 0.1 0.1" mass="1"/>
    </body>
  </worldbody>
</mujoco>"""
TINY_STEPS = 500
TINY_REST_Z = 0.1


@dataclass(frozen=True)
class Check:
    """One check's result: ``fix`` is one line (empty when ok); ``seconds`` is what it took and
    ``budget_s`` what it may take (filled in by :func:`run_check`)."""

    name: str
    status: Status
    detail: str
    fix: str = ""
    seconds: float = 0.0
    budget_s: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DoctorOptions:
    """What the doctor looks at and how far it goes."""

    lake: str = "./lake"
    #: Skip stepping MuJoCo / MuJoCo Warp and offscreen rendering (versions are still reported).
    quick: bool = False
    #: Step MuJoCo Warp on the CPU when there is no CUDA device (compiles its kernels, ~40 s).
    mujoco_warp_cpu: bool = False
    #: Start a local Ray (or connect to ``RAY_ADDRESS``) and run one task.
    ray_start: bool = False
    min_free_gb: float = DEFAULT_MIN_FREE_GB


def ok(name: str, detail: str) -> Check:
    return Check(name, "ok", detail)


def warn(name: str, detail: str, fix: str) -> Check:
    return Check(name, "warn", detail, fix)


def fail(name: str, detail: str, fix: str) -> Check:
    return Check(name, "fail", detail, fix)


def one_line(text: object, limit: int = 300) -> str:
    """``text`` on one line (whitespace collapsed), cut to ``limit`` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


# ----------------------------------------------------------------------------- machine
def _cgroup_memory_limit() -> int | None:
    """The container's memory limit (cgroup v2 or v1) in bytes, None when unlimited or unknown."""
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as fh:
                text = fh.read().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 1 << 60:  # v1 reports "no limit" as a huge number
            return int(text)
    return None


def memory_bytes() -> tuple[int | None, int | None]:
    """(total, available) memory in bytes, from /proc/meminfo where there is one; (None, None) if
    unknown. A container's cgroup limit caps both, as it is what the processes here can use."""
    total = avail = None
    try:
        with open("/proc/meminfo") as fh:
            fields = dict(line.split(":", 1) for line in fh if ":" in line)
        total = int(fields["MemTotal"].split()[0]) * 1024
        avail = int(fields.get("MemAvailable", fields["MemFree"]).split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        try:
            page = os.sysconf("SC_PAGE_SIZE")
            total, avail = os.sysconf("SC_PHYS_PAGES") * page, os.sysconf("SC_AVPHYS_PAGES") * page
        except (AttributeError, ValueError, OSError):
            return None, None
    limit = _cgroup_memory_limit()
    if limit is not None and limit < total:
        total, avail = limit, min(avail, limit)
    return total, avail


def check_system(opts: DoctorOptions) -> Check:
    """Python, CPU cores (all and usable by this process) and memory."""
    import platform

    cores = os.cpu_count() or 1
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cores
    total, avail = memory_bytes()
    mem = "memory unknown" if total is None else f"{avail / GIB:.1f} of {total / GIB:.1f} GiB memory available"
    detail = f"Python {platform.python_version()} on {platform.system()} {platform.machine()}; {usable} of {cores} CPU cores usable; {mem}"
    if avail is not None and avail < MIN_AVAILABLE_MEMORY_GB * GIB:
        return warn("system", detail, f"under {MIN_AVAILABLE_MEMORY_GB:g} GiB free: close other programs, or lower "
                    "runtime.num_cpus and runtime.object_store_mb (--set runtime.num_cpus=1)")
    return ok("system", detail)


# ----------------------------------------------------------------------------- torch and Warp
def _torch_build(torch) -> str:
    if torch.version.cuda:
        return f"CUDA {torch.version.cuda} build"
    if getattr(torch.version, "hip", None):
        return f"ROCm {torch.version.hip} build"
    return "CPU build"


def check_torch(opts: DoctorOptions) -> Check:
    """torch's version and build (CPU or CUDA, and which CUDA)."""
    import torch

    return ok("torch", f"torch {torch.__version__}, {_torch_build(torch)}, {torch.get_num_threads()} CPU threads")


def check_torch_gpu(opts: DoctorOptions) -> Check:
    """The GPUs torch sees, and that a tensor op runs on the first one."""
    import torch

    if not (torch.version.cuda or getattr(torch.version, "hip", None)):
        return warn("torch_gpu", "no GPU: torch is a CPU build",
                    "everything runs on the CPU, slower; for GPU work install a CUDA build of torch (README, GPU machines)")
    if not torch.cuda.is_available() or torch.cuda.device_count() == 0:
        return warn("torch_gpu", f"no GPU: torch's {_torch_build(torch)} sees no device",
                    "check the NVIDIA driver (nvidia-smi) and CUDA_VISIBLE_DEVICES")
    gpus = []
    for i in range(torch.cuda.device_count()):
        p = torch.cuda.get_device_properties(i)
        gpus.append(f"cuda:{i} {p.name} ({p.total_memory / GIB:.0f} GiB, sm_{p.major}{p.minor})")
    x = torch.arange(8.0, device="cuda:0")
    if float((x * 2).sum().item()) != 56.0:
        return fail("torch_gpu", "a tensor op on cuda:0 gave a wrong result", "check the NVIDIA driver and torch's CUDA build")
    return ok("torch_gpu", "; ".join(gpus))


def _warp():
    """Warp initialised the way TorchSaber initialises it (kernel cache from WARP_CACHE_PATH)."""
    from robosaber.torchsaber.warp_setup import init_warp

    return init_warp()


def check_warp(opts: DoctorOptions) -> Check:
    """Warp's version and the devices it initialised."""
    wp = _warp()
    devices = ", ".join(str(d) for d in wp.get_devices())
    return ok("warp", f"warp-lang {wp.__version__}; devices: {devices}")


def _cuda_device_count_torch() -> int:
    try:
        import torch

        return torch.cuda.device_count() if torch.cuda.is_available() else 0
    except Exception:  # noqa: BLE001  (torch's own check reports a broken torch)
        return 0


def check_warp_gpu(opts: DoctorOptions) -> Check:
    """The CUDA devices Warp sees (and whether torch sees the same number)."""
    wp = _warp()
    n = wp.get_cuda_device_count()
    n_torch = _cuda_device_count_torch()
    if n == 0:
        if n_torch:
            return warn("warp_gpu", f"no GPU for Warp, while torch sees {n_torch}",
                        "Warp could not load the CUDA driver: update the NVIDIA driver to one Warp supports")
        return warn("warp_gpu", "no GPU: Warp runs on the CPU only",
                    "TorchSaber runs on the CPU, slower; GPU work needs an NVIDIA GPU and driver")
    driver = wp.get_cuda_driver_version()
    drv = f"driver CUDA {driver // 1000}.{driver % 1000 // 10}" if driver else "driver unknown"
    gpus = "; ".join(f"{d} {d.name}" for d in wp.get_cuda_devices())
    if n != n_torch:
        return warn("warp_gpu", f"{gpus} ({drv}); torch sees {n_torch}",
                    "torch and Warp should see the same devices: check CUDA_VISIBLE_DEVICES and torch's CUDA build")
    return ok("warp_gpu", f"{gpus} ({drv})")


def _nearest_existing(path: str) -> str:
    """``path`` or its closest existing parent folder."""
    path = os.path.abspath(path)
    while not os.path.exists(path) and os.path.dirname(path) != path:
        path = os.path.dirname(path)
    return path


def _folder_size(path: str) -> tuple[int, int]:
    """(files, bytes) under ``path``."""
    files = size = 0
    for root, _dirs, names in os.walk(path):
        for n in names:
            try:
                size += os.path.getsize(os.path.join(root, n))
                files += 1
            except OSError:
                pass
    return files, size


def check_warp_cache(opts: DoctorOptions) -> Check:
    """Where Warp's kernel cache is, whether it is writable, and how much it holds."""
    wp = _warp()
    cache = str(wp.config.kernel_cache_dir)
    src = "WARP_CACHE_PATH" if os.environ.get("WARP_CACHE_PATH") else "Warp's default"
    if not os.access(_nearest_existing(cache), os.W_OK):
        return fail("warp_cache", f"{cache} ({src}) is not writable: Warp cannot compile kernels",
                    "point WARP_CACHE_PATH at a writable folder")
    if not os.path.isdir(cache):
        return ok("warp_cache", f"{cache} ({src}): empty; the first run of each kernel compiles it")
    modules = sum(1 for e in os.scandir(cache) if e.is_dir())
    files, size = _folder_size(cache)
    return ok("warp_cache", f"{cache} ({src}): {modules} compiled modules, {files} files, {size / 1024**2:.0f} MiB")


# ----------------------------------------------------------------------------- MuJoCo
def step_c_mujoco() -> float:
    """Step :data:`TINY_MJCF` with C MuJoCo; returns the box's final height (m)."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(TINY_MJCF)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, nstep=TINY_STEPS)
    return float(d.qpos[2])


def step_mujoco_warp(device: str) -> float:
    """Step :data:`TINY_MJCF` with MuJoCo Warp on ``device`` (``cuda:0``, ``cpu``); returns the box's
    final height (m). The first call on a device compiles MuJoCo Warp's kernels."""
    import mujoco
    import mujoco_warp as mjw

    wp = _warp()
    m = mujoco.MjModel.from_xml_string(TINY_MJCF)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    with wp.ScopedDevice(device):
        # room for the box's 4 corner contacts (pyramidal cone: 4 rows each) with margin
        md = mjw.put_model(m)
        dd = mjw.put_data(m, d, nconmax=16, njmax=64)
        for _ in range(TINY_STEPS):
            mjw.step(md, dd)
        wp.synchronize_device(device)
        return float(dd.qpos.numpy()[0, 2])


def _rests(z: float) -> bool:
    return abs(z - TINY_REST_Z) < 0.05


def check_mujoco(opts: DoctorOptions) -> Check:
    """C MuJoCo's version, and that a box dropped on a plane comes to rest on it."""
    import mujoco

    if opts.quick:
        return ok("mujoco", f"mujoco {mujoco.__version__} (not stepped: --quick)")
    t = time.perf_counter()
    z = step_c_mujoco()
    ms = (time.perf_counter() - t) * 1000
    if not _rests(z):
        return fail("mujoco", f"mujoco {mujoco.__version__}: the box ended at z={z:.3f} m, not on the plane", REINSTALL)
    return ok("mujoco", f"mujoco {mujoco.__version__}: box on a plane, {TINY_STEPS} steps in {ms:.0f} ms, rests at z={z:.3f} m")


def _mujoco_warp_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mujoco-warp")
    except PackageNotFoundError:
        return "(version unknown)"


def check_mujoco_warp(opts: DoctorOptions) -> Check:
    """MuJoCo Warp's version, that it imports, and that the box steps with it on a CUDA device (on
    the CPU only when asked: there the tracker uses C MuJoCo, and MuJoCo Warp's CPU kernels take
    ~40 s to compile)."""
    import importlib

    importlib.import_module("mujoco_warp")  # a broken install fails here, stepped or not
    v = _mujoco_warp_version()
    gpu = _warp().get_cuda_device_count() > 0
    if not gpu and not (opts.mujoco_warp_cpu and not opts.quick):
        return warn("mujoco_warp", f"no GPU; MuJoCo Warp runs on CUDA (mujoco-warp {v} imports, not stepped)",
                    "on the CPU the tracker uses C MuJoCo; robosaber doctor --mujoco-warp-cpu steps it on the CPU (~40 s)")
    if opts.quick:
        return ok("mujoco_warp", f"mujoco-warp {v} imports (not stepped: --quick)")
    device = "cuda:0" if gpu else "cpu"
    t = time.perf_counter()
    z = step_mujoco_warp(device)
    s = time.perf_counter() - t
    if not _rests(z):
        return fail("mujoco_warp", f"mujoco-warp {v} on {device}: the box ended at z={z:.3f} m, not on the plane", REINSTALL)
    detail = f"mujoco-warp {v}: box on a plane, {TINY_STEPS} steps on {device} in {s:.1f} s (incl. kernel load or compile), rests at z={z:.3f} m"
    return ok("mujoco_warp", detail)


# ----------------------------------------------------------------------------- offscreen rendering
_RENDER_CHILD = """
import json, sys
import mujoco
m = mujoco.MjModel.from_xml_string(sys.argv[1])
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
with mujoco.Renderer(m, 32, 32) as r:
    r.update_scene(d)
    img = r.render()
print(json.dumps({"mean": float(img.mean())}))
"""


def try_render(gl: str, timeout_s: float = RENDER_TIMEOUT_S) -> str | None:
    """Render a 32x32 frame of :data:`TINY_MJCF` in a child process with ``MUJOCO_GL=gl`` (the
    environment :func:`robosaber.tracker.render.render_clip` gives its renderer); None when it
    worked, else why not (one line)."""
    import json
    import subprocess

    env = dict(os.environ, MUJOCO_GL=gl)
    if gl in ("egl", "osmesa"):
        env.setdefault("PYOPENGL_PLATFORM", gl)
    try:
        proc = subprocess.run([sys.executable, "-c", _RENDER_CHILD, TINY_MJCF], env=env, capture_output=True,
                              text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout_s:g} s"
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or [f"exit code {proc.returncode}"]
        return one_line(f"exit code {proc.returncode}: {tail[0]}", 200)
    try:
        mean = json.loads(proc.stdout.strip().splitlines()[-1])["mean"]
    except (ValueError, KeyError, IndexError):
        return one_line(f"unexpected output: {proc.stdout[-200:]}", 200)
    return None if mean > 0 else "rendered an all-black frame"


def gl_backends() -> list[str]:
    """GL backends to try, in order: the one ``render_clip`` uses (``MUJOCO_GL``, default egl),
    then the other headless ones."""
    first = os.environ.get("MUJOCO_GL", "egl")
    return [first] + [b for b in ("egl", "osmesa") if b != first]


def check_render(opts: DoctorOptions) -> Check:
    """Offscreen rendering (``track --video``, playtest clips): EGL, then OSMesa, each in a child."""
    if opts.quick:
        return ok("render", "not tried (--quick)")
    backends = gl_backends()
    errors: list[str] = []
    for gl in backends:
        t = time.perf_counter()
        why = try_render(gl)
        if why is None:
            detail = f"MUJOCO_GL={gl} renders ({time.perf_counter() - t:.1f} s in a child process)"
            if not errors:
                return ok("render", detail)
            extra = f" PYOPENGL_PLATFORM={gl}" if gl in ("egl", "osmesa") else ""
            return warn("render", f"{detail}; {'; '.join(errors)}", f"export MUJOCO_GL={gl}{extra}")
        errors.append(f"{gl} failed: {why}")
    return warn("render", "no offscreen rendering: " + "; ".join(errors),
                "only clips need it: install Mesa EGL (libegl1, libgl1-mesa-dri) or OSMesa (libosmesa6)")


# ----------------------------------------------------------------------------- Ray, DuckDB, pyarrow
def _ray_probe(x: int) -> int:
    """A Ray task: proves a worker started and ran code."""
    return x + 1


def check_ray(opts: DoctorOptions) -> Check:
    """Ray's version and that it imports; with ``ray_start``, a local Ray (or the cluster at
    ``RAY_ADDRESS``) runs one task."""
    import ray

    address = os.environ.get("RAY_ADDRESS")
    if not opts.ray_start:
        where = f"; RAY_ADDRESS={address} (not contacted)" if address else ""
        return ok("ray", f"ray {ray.__version__} imports{where}; no cluster started (--ray starts one)")
    from pipeline.config import RuntimeConfig
    from pipeline.runtime import Runtime

    t = time.perf_counter()
    with Runtime(RuntimeConfig(num_cpus=1, object_store_mb=128), quiet=True) as rt:
        nodes = rt.cluster_nodes()
        result = rt.map(_ray_probe, [1], desc="doctor")
    if result != [2]:
        return fail("ray", f"ray {ray.__version__}: a task returned {result!r}, expected [2]", REINSTALL)
    how = f"connected to {address}" if address else "started a local Ray"
    return ok("ray", f"ray {ray.__version__}: {how}, {len(nodes)} node(s), ran a task ({time.perf_counter() - t:.1f} s)")


def check_duckdb(opts: DoctorOptions) -> Check:
    """DuckDB's version and a query over an Arrow table (how the lake's SQL reads Parquet)."""
    import duckdb
    import pyarrow as pa

    con = duckdb.connect()
    try:
        con.register("t", pa.table({"x": [1, 2, 3]}))
        total = con.sql("SELECT sum(x) FROM t").fetchall()[0][0]
    finally:
        con.close()
    if total != 6:
        return fail("duckdb", f"duckdb {duckdb.__version__}: SELECT sum(x) gave {total!r}, expected 6", REINSTALL)
    return ok("duckdb", f"duckdb {duckdb.__version__}: a query over an Arrow table works")


def check_pyarrow(opts: DoctorOptions) -> Check:
    """pyarrow's version and a Parquet round trip with zstd (the lake's compression)."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    t = pa.table({"x": [1.5, 2.5], "s": ["a", "b"]})
    buf = io.BytesIO()
    pq.write_table(t, buf, compression="zstd")
    back = pq.read_table(io.BytesIO(buf.getvalue()))
    if not back.equals(t):
        return fail("pyarrow", f"pyarrow {pa.__version__}: a Parquet round trip changed the data", REINSTALL)
    return ok("pyarrow", f"pyarrow {pa.__version__}: Parquet (zstd) round trip works")


# ----------------------------------------------------------------------------- the lake
def lake_fs(uri: str):
    """(pyarrow filesystem, base path, is local) of a lake root, as :class:`pipeline.lake.Lake`
    resolves it, without creating anything."""
    import pyarrow.fs as pafs

    if "://" in uri:
        fs, base = pafs.FileSystem.from_uri(uri)
        return fs, base, isinstance(fs, pafs.LocalFileSystem)
    return pafs.LocalFileSystem(), os.path.abspath(uri), True


def _kind(fs, path: str) -> str:
    """``missing``, ``file`` or ``dir``."""
    import pyarrow.fs as pafs

    t = fs.get_file_info(path).type
    return {pafs.FileType.NotFound: "missing", pafs.FileType.Directory: "dir"}.get(t, "file")


def lake_state(uri: str) -> str:
    """``missing``, ``file`` (not a folder), ``empty`` (a folder without a commit log) or ``lake``."""
    fs, base, _ = lake_fs(uri)
    kind = _kind(fs, base)
    if kind != "dir":
        return kind
    return "lake" if _kind(fs, base.rstrip("/") + "/_log") == "dir" else "empty"


def _open_lake(uri: str):
    """The lake at ``uri`` when there is one (opening creates its standard folders), else None."""
    if lake_state(uri) != "lake":
        return None
    from pipeline.lake import Lake

    return Lake(uri)


def unreadable_commits(lake) -> list[str]:
    """Names of commit files in ``<lake>/_log`` that do not parse."""
    import pyarrow.fs as pafs

    from pipeline.lake import Commit

    sel = pafs.FileSelector(lake._p("_log"), allow_not_found=True)
    bad = []
    for info in lake.fs.get_file_info(sel):
        if info.type != pafs.FileType.File or not info.path.endswith(".json"):
            continue
        try:
            with lake.fs.open_input_stream(info.path) as f:
                Commit.from_json(f.read().decode())
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            bad.append(os.path.basename(info.path))
    return sorted(bad)


def check_lake(opts: DoctorOptions) -> Check:
    """Where the lake is, whether it exists, and that its commit log reads."""
    state = lake_state(opts.lake)
    if state == "missing":
        return warn("lake", f"no lake at {opts.lake}", NEW_LAKE)
    if state == "file":
        return fail("lake", f"{opts.lake} is a file, not a lake folder", "point --lake (or ROBOSABER_LAKE) at a folder")
    if state == "empty":
        return warn("lake", f"{opts.lake} is a folder without a lake (no _log/)", NEW_LAKE)
    lake = _open_lake(opts.lake)
    bad = unreadable_commits(lake)
    if bad:
        return fail("lake", f"{lake.uri}: {len(bad)} unreadable commit file(s) in _log/: {', '.join(bad[:3])}",
                    "move the damaged commit file(s) out of <lake>/_log (robosaber writes them atomically)")
    commits = lake.commits()
    if not commits:
        return ok("lake", f"{lake.uri}: no commits yet")
    last = commits[-1]
    written = len({t for c in commits for t in c.tables})
    return ok("lake", f"{lake.uri}: {len(commits)} commits, {written} tables written, last {last.stage} at {last.created_at[:19]}")


def check_disk(opts: DoctorOptions) -> Check:
    """Free disk where the lake is (or would be created)."""
    import shutil

    _fs, base, local = lake_fs(opts.lake)
    if not local:
        return ok("disk", f"{opts.lake} is an object store: free space not measured")
    where = _nearest_existing(base)
    usage = shutil.disk_usage(where)
    detail = f"{usage.free / GIB:.1f} GiB free of {usage.total / GIB:.1f} GiB at {where}"
    if usage.free < opts.min_free_gb * GIB:
        return warn("disk", f"{detail} (under {opts.min_free_gb:g} GiB)",
                    "free space there, or put the lake on a bigger disk (--lake)")
    return ok("disk", detail)


_VERSION_DIR = re.compile(r"^tables/[^/]+/v(\d+)/")


def lake_schema_versions(lake) -> dict[str, set[int]]:
    """Per table in the lake's commits, the schema versions of its visible files (``tables/<t>/v<n>/``)."""
    names = {t for c in lake.commits() for t in c.tables}
    out: dict[str, set[int]] = {}
    for name in sorted(names):
        out[name] = {int(m.group(1)) for f in lake.table_files(name, all_versions=True) if (m := _VERSION_DIR.match(f))}
    return out


def rebuild_fix(tables: list[str]) -> str:
    """The command that rewrites ``tables`` at the code's schema versions."""
    from pipeline.graph import BOOKKEEPING, default_graph

    if any(t in BOOKKEEPING for t in tables):
        return "rebuild the lake's tables: robosaber run --force (or start a fresh lake)"
    writers = default_graph().writers
    stages = sorted({writers[t] for t in tables if t in writers})
    if not stages:
        return "rebuild the lake's tables: robosaber run --force (or start a fresh lake)"
    return "rebuild them: robosaber run --force " + " ".join(f"--only {s}" for s in stages)


def check_schemas(opts: DoctorOptions) -> Check:
    """Each table's schema version in the lake against the code's registry (``schemas/``)."""
    import schemas

    lake = _open_lake(opts.lake)
    if lake is None:
        return ok("schemas", "no lake: nothing to compare")
    code = {name: spec.version for name, spec in schemas.all_tables().items()}
    in_lake = lake_schema_versions(lake)
    wrong = {t: vs for t, vs in in_lake.items() if t in code and vs and vs != {code[t]}}
    unknown = sorted(t for t in in_lake if t not in code)
    if wrong:
        diffs = "; ".join(f"{t}: lake v{'+v'.join(map(str, sorted(vs)))}, code v{code[t]}" for t, vs in sorted(wrong.items()))
        return fail("schemas", diffs, rebuild_fix(sorted(wrong)))
    written = sum(1 for t, vs in in_lake.items() if vs)
    detail = f"{written} of {len(code)} tables hold data, all at the code's schema versions"
    if unknown:
        return warn("schemas", f"{detail}; tables the code does not know: {', '.join(unknown)}",
                    "the lake was written by another robosaber version: use that version for those tables")
    return ok("schemas", detail)


def lake_lock(uri: str) -> str | None:
    """Who holds the lake's writer lock (:func:`pipeline.lock.current_holder`), or None."""
    from pipeline.lake import Lake
    from pipeline.lock import current_holder

    return current_holder(Lake(uri))


def check_lock(opts: DoctorOptions) -> Check:
    """Whether a writing command holds the lake's writer lock (a warning, not a failure)."""
    if lake_state(opts.lake) != "lake":
        return ok("lock", "no lake, no lock")
    holder = lake_lock(opts.lake)
    if holder is None:
        return ok("lock", "no writer holds the lake's lock")
    return warn("lock", f"held by {holder}", "another command is writing the lake: wait for it to finish "
                "(a dead writer releases the lock itself on local disks)")


# ----------------------------------------------------------------------------- running
@dataclass(frozen=True)
class CheckSpec:
    """A check: its name, function, time budget (s, generous upper bound on a slow core, including
    first imports) and the fix when it raises."""

    name: str
    fn: Callable[[DoctorOptions], Check]
    budget_s: float
    error_fix: str = REINSTALL


#: Every check, in the order the doctor runs and prints them.
CHECKS: list[CheckSpec] = [
    CheckSpec("system", check_system, 2.0),
    CheckSpec("torch", check_torch, 30.0),
    CheckSpec("torch_gpu", check_torch_gpu, 30.0, "check the NVIDIA driver (nvidia-smi) and torch's CUDA build"),
    CheckSpec("warp", check_warp, 30.0),
    CheckSpec("warp_gpu", check_warp_gpu, 10.0, "check the NVIDIA driver (nvidia-smi)"),
    CheckSpec("warp_cache", check_warp_cache, 10.0, "point WARP_CACHE_PATH at a writable folder"),
    CheckSpec("mujoco", check_mujoco, 15.0),
    CheckSpec("mujoco_warp", check_mujoco_warp, 300.0),
    CheckSpec("render", check_render, 2 * RENDER_TIMEOUT_S + 5.0),
    CheckSpec("ray", check_ray, 120.0),
    CheckSpec("duckdb", check_duckdb, 10.0),
    CheckSpec("pyarrow", check_pyarrow, 5.0),
    CheckSpec("lake", check_lake, 15.0, "check the lake path and its permissions (--lake or ROBOSABER_LAKE)"),
    CheckSpec("disk", check_disk, 5.0, "check the lake path (--lake or ROBOSABER_LAKE)"),
    CheckSpec("schemas", check_schemas, 30.0, "check the lake with robosaber tables; a fresh lake always matches"),
    CheckSpec("lock", check_lock, 5.0, f"check <lake>/{LOCK_FILE} is readable"),
]


def run_check(spec: CheckSpec, opts: DoctorOptions) -> Check:
    """Run one check; an exception becomes a ``fail`` with the error and the spec's fix."""
    t = time.perf_counter()
    try:
        result = spec.fn(opts)
    except Exception as exc:  # noqa: BLE001  (one broken component must never crash the doctor)
        result = fail(spec.name, one_line(f"{type(exc).__name__}: {exc}"), spec.error_fix)
    return replace(result, name=spec.name, detail=one_line(result.detail, 400), fix=one_line(result.fix),
                   seconds=round(time.perf_counter() - t, 3), budget_s=spec.budget_s)


def run_all(opts: DoctorOptions, on_start: Callable[[str], None] | None = None) -> list[Check]:
    """Run every check in :data:`CHECKS` in order; ``on_start(name)`` is called before each."""
    results = []
    for spec in CHECKS:
        if on_start is not None:
            on_start(spec.name)
        results.append(run_check(spec, opts))
    return results


def overall(checks: list[Check]) -> Status:
    """The worst status of ``checks``."""
    return max((c.status for c in checks), key=STATUSES.index, default="ok")


def report(checks: list[Check], opts: DoctorOptions) -> dict:
    """The ``--json`` document: every check and a summary (counts, overall status, seconds)."""
    counts = {s: sum(1 for c in checks if c.status == s) for s in STATUSES}
    return {
        "checks": [c.to_dict() for c in checks],
        "summary": {**counts, "status": overall(checks), "seconds": round(sum(c.seconds for c in checks), 3),
                    "lake": opts.lake, "quick": opts.quick},
    }
