"""Batched physics backends for the humanoid: C MuJoCo (CPU threads) and MuJoCo Warp (CUDA or CPU).

Both take one compiled ``MjModel`` per world (worlds may differ in body parameters) and expose the
same torch view of the state after each control step, so the environment, the policy and the
tests never see which one runs:

* ``qpos`` ``(W, nq)``, ``qvel`` ``(W, nv)``: MuJoCo conventions (root quaternion ``w, x, y, z``).
* ``xpos`` ``(W, 24, 3)`` metres and ``xmat`` ``(W, 24, 3, 3)``: the 24 bodies in BODY_NAMES order.
* ``site_pos`` ``(W, 3, 3)``, ``site_mat`` ``(W, 3, 3, 3)``: head, left saber, right saber.
* ``actuator_force`` ``(W, 69)`` N m of the last physics step; ``qfrc_power`` is its product with
  the joint speed.

``unstable`` ``(W,)`` counts each world's numerical failures since the backend was made: C MuJoCo's
bad-qacc / qvel / qpos warnings (it then resets the world to the model's T-pose at the origin and
prints "Nan, Inf or huge value in QACC ... simulation is unstable" once), or on MuJoCo Warp a
non-finite state. The tracker counts them per run so an instability is never silent.

A control step holds ``ctrl`` for ``substeps`` physics steps, then recomputes the kinematics so
``xpos``/``site_pos`` match ``qpos`` (``mj_step`` leaves them one integration behind).

C MuJoCo is 5-10x faster than mujoco_warp on CPU (docs/installation.md section 4): use ``MuJoCoBackend`` on CPU and
``WarpBackend`` on CUDA. With ``device='cuda'`` the substep loop is captured once as a CUDA graph.
MuJoCo Warp is not bit-for-bit deterministic, so the two agree to a tolerance, not exactly.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

import mujoco
import numpy as np
import torch

from robosaber.errors import InputError
from robosaber.tracker.body import ids

STATE_KEYS = ("qpos", "qvel", "xpos", "xmat", "site_pos", "site_mat", "actuator_force")
#: C MuJoCo warnings that mean the physics broke down (the world was reset by MuJoCo itself).
UNSTABLE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                     mujoco.mjtWarning.mjWARN_BADQPOS)


class Backend(Protocol):
    """What the tracking environment needs from a physics engine."""

    nworld: int
    device: torch.device

    def set_state(self, worlds: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite the state of ``worlds`` (index tensor) and recompute their kinematics."""

    def step(self, ctrl: torch.Tensor) -> None:
        """Hold ``ctrl`` ``(W, nu)`` (PD targets, radians) for one control step."""

    def state(self) -> dict[str, torch.Tensor]:
        """Current state tensors (see the module docstring); do not modify them."""

    @property
    def unstable(self) -> np.ndarray:
        """``(W,)`` numerical failures per world so far (see the module docstring)."""


class MuJoCoBackend:
    """C MuJoCo, one ``MjData`` per world, stepped in a thread pool (``mj_step`` drops the GIL)."""

    def __init__(self, models: list[mujoco.MjModel], substeps: int, threads: int | None = None):
        if not models:
            raise InputError("MuJoCoBackend", "needs at least one world")
        self.models = models
        self.datas = [mujoco.MjData(m) for m in models]
        self.nworld = len(models)
        self.substeps = int(substeps)
        self.device = torch.device("cpu")
        m0 = models[0]
        self._ids = ids(m0)
        self.nq, self.nv, self.nu = m0.nq, m0.nv, m0.nu
        self._buf = {
            "qpos": np.zeros((self.nworld, m0.nq)), "qvel": np.zeros((self.nworld, m0.nv)),
            "xpos": np.zeros((self.nworld, 24, 3)), "xmat": np.zeros((self.nworld, 24, 3, 3)),
            "site_pos": np.zeros((self.nworld, 3, 3)), "site_mat": np.zeros((self.nworld, 3, 3, 3)),
            "actuator_force": np.zeros((self.nworld, m0.nu)),
        }
        self._t = {k: torch.from_numpy(v) for k, v in self._buf.items()}
        self._unstable = np.zeros(self.nworld, dtype=np.int64)
        n = threads or min(self.nworld, os.cpu_count() or 1)
        self._chunks = np.array_split(np.arange(self.nworld), max(1, n))
        self._pool = ThreadPoolExecutor(max_workers=len(self._chunks)) if len(self._chunks) > 1 else None
        for d, m in zip(self.datas, models):
            mujoco.mj_forward(m, d)
        self._read(np.arange(self.nworld))

    def _read(self, worlds) -> None:
        b, bodies, sites = self._buf, self._ids["bodies"], self._ids["track_sites"]
        for w in worlds:
            d = self.datas[w]
            b["qpos"][w], b["qvel"][w] = d.qpos, d.qvel
            b["xpos"][w] = d.xpos[bodies]
            b["xmat"][w] = d.xmat[bodies].reshape(-1, 3, 3)
            b["site_pos"][w] = d.site_xpos[sites]
            b["site_mat"][w] = d.site_xmat[sites].reshape(-1, 3, 3)
            b["actuator_force"][w] = d.actuator_force

    def _run(self, worlds: np.ndarray, ctrl: np.ndarray) -> None:
        for w in worlds:
            m, d = self.models[w], self.datas[w]
            d.ctrl[:] = ctrl[w]
            mujoco.mj_step(m, d, nstep=self.substeps)
            mujoco.mj_kinematics(m, d)
            self._count_warnings(w, d)
        self._read(worlds)

    def _count_warnings(self, w: int, d: mujoco.MjData) -> None:
        for kind in UNSTABLE_WARNINGS:
            n = int(d.warning[kind].number)
            if n:
                self._unstable[w] += n
                d.warning[kind].number = 0

    @property
    def unstable(self) -> np.ndarray:
        return self._unstable.copy()

    def step(self, ctrl: torch.Tensor) -> None:
        c = ctrl.detach().to("cpu", torch.float64).numpy()
        if self._pool is None:
            self._run(self._chunks[0], c)
        else:
            list(self._pool.map(lambda ws: self._run(ws, c), self._chunks))

    def set_state(self, worlds: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        ws = worlds.detach().cpu().numpy()
        qp = qpos.detach().cpu().double().numpy()
        qv = qvel.detach().cpu().double().numpy()
        for i, w in enumerate(ws):
            m, d = self.models[w], self.datas[w]
            mujoco.mj_resetData(m, d)
            d.qpos[:], d.qvel[:] = qp[i], qv[i]
            mujoco.mj_forward(m, d)
        self._read(ws)

    def state(self) -> dict[str, torch.Tensor]:
        return self._t

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()


# Fields that hand-mass scaling changes; put_model copies them to the device unchanged, so their
# per-world values can be written straight into batched device arrays.
_MASS_FIELDS = ("body_mass", "body_inertia", "body_subtreemass", "body_invweight0", "dof_invweight0",
                "actuator_acc0")


def _batched_fields(models: list[mujoco.MjModel]) -> dict[str, np.ndarray]:
    """Per-world values of the mass fields that differ between ``models``.

    Raises InputError if worlds differ in anything else (height, saber length, sim options): run
    such worlds as separate groups (``robosaber.tracker.track`` does)."""
    from mujoco_warp._src import types

    on_device = {f.name for f in dataclasses.fields(types.Model)}
    batchable = set(_MASS_FIELDS)
    uniq = {id(m): m for m in models}
    if len(uniq) == 1:
        return {}
    ref = models[0]
    out = {}
    for name in dir(ref):
        if name.startswith("_"):
            continue
        v0 = getattr(ref, name, None)
        if not isinstance(v0, np.ndarray) or v0.size == 0:
            continue
        if all(np.array_equal(getattr(m, name), v0) for m in uniq.values()):
            continue
        if name not in on_device:  # compile-time quantities (e.g. dof_M0) never reach the device
            continue
        if name not in batchable:
            raise InputError("WarpBackend", f"worlds differ in {name!r}, which is not batched here; "
                             "simulate them as separate groups")
        out[name] = np.stack([getattr(m, name) for m in models])
    return out


class WarpBackend:
    """MuJoCo Warp: all worlds in one batched ``Data``; fields that differ between the worlds'
    models (hand masses, segment lengths) are batched on the device ``Model``."""

    def __init__(self, models: list[mujoco.MjModel], substeps: int, device: str = "cuda",
                 nconmax: int = 32, njmax: int = 160):
        import mujoco_warp as mjw
        import warp as wp

        if not models:
            raise InputError("WarpBackend", "needs at least one world")
        self._wp, self._mjw = wp, mjw
        wp.init()
        self.nworld = len(models)
        self.substeps = int(substeps)
        self.device = torch.device(device)
        self._wpdev = "cuda:0" if device.startswith("cuda") and ":" not in device else device
        m0 = models[0]
        self._ids = ids(m0)
        self.nq, self.nv, self.nu = m0.nq, m0.nv, m0.nu
        batched = _batched_fields(models)
        d0 = mujoco.MjData(m0)
        mujoco.mj_forward(m0, d0)
        with wp.ScopedDevice(self._wpdev):
            self.m = mjw.put_model(m0, batch_sizes={k: self.nworld for k in batched})
            for k, v in batched.items():
                arr = getattr(self.m, k)
                arr.assign(wp.array(v, dtype=arr.dtype, device=arr.device))
            self.d = mjw.put_data(m0, d0, nworld=self.nworld, nconmax=nconmax, njmax=njmax)
        # A few of thousands of worlds hit the 8 solver / line-search iterations now and then (mean
        # 1.07 iterations measured on an H200); the per-step print would flood training logs, while
        # contact and constraint overflows, which lose physics, keep warning.
        self.m.opt.warn_overflow = self.m.opt.warn_overflow & ~int(mjw.OverflowType.ITERATIONS) & ~int(
            mjw.OverflowType.LS_ITERATIONS)
        self._graph = None
        self._unstable = torch.zeros(self.nworld, dtype=torch.long, device=self.device)
        T = wp.to_torch
        self._qpos, self._qvel, self._ctrl = T(self.d.qpos), T(self.d.qvel), T(self.d.ctrl)
        self._xpos, self._xmat = T(self.d.xpos), T(self.d.xmat)
        self._sxpos, self._sxmat = T(self.d.site_xpos), T(self.d.site_xmat)
        self._force = T(self.d.actuator_force)
        self._warm = T(self.d.qacc_warmstart)
        self._act_ids = torch.as_tensor(self._ids["bodies"], device=self.device)
        self._site_ids = torch.as_tensor(self._ids["track_sites"], device=self.device)
        self.kinematics()

    # torch and warp run on different CUDA streams; these host-side fences order their work on the
    # shared buffers (a few microseconds per control step, next to milliseconds of physics).
    def _torch_done(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.current_stream(self.device).synchronize()

    def _warp_done(self) -> None:
        if self.device.type == "cuda":
            self._wp.synchronize_device(self._wpdev)

    def kinematics(self) -> None:
        self._torch_done()
        with self._wp.ScopedDevice(self._wpdev):
            self._mjw.kinematics(self.m, self.d)
        self._warp_done()

    def _substeps(self) -> None:
        for _ in range(self.substeps):
            self._mjw.step(self.m, self.d)
        self._mjw.kinematics(self.m, self.d)

    def step(self, ctrl: torch.Tensor) -> None:
        wp = self._wp
        self._ctrl.copy_(ctrl.to(self.device, self._ctrl.dtype))
        self._torch_done()
        with wp.ScopedDevice(self._wpdev):
            if self.device.type != "cuda":
                self._substeps()
            elif self._graph is None:
                self._substeps()  # compile every kernel before capture
                with wp.ScopedCapture() as cap:
                    self._substeps()
                self._graph = cap.graph  # capture records without running: one step was taken
            else:
                wp.capture_launch(self._graph)
        self._warp_done()
        # MuJoCo Warp has no per-world warnings: a blown-up world shows as a non-finite state
        bad = ~(torch.isfinite(self._qpos).all(-1) & torch.isfinite(self._qvel).all(-1))
        self._unstable += bad.long()

    @property
    def unstable(self) -> np.ndarray:
        return self._unstable.cpu().numpy().copy()

    def set_state(self, worlds: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        w = worlds.to(self.device)
        self._qpos[w] = qpos.to(self.device, self._qpos.dtype)
        self._qvel[w] = qvel.to(self.device, self._qvel.dtype)
        self._warm[w] = 0.0
        self.kinematics()

    def state(self) -> dict[str, torch.Tensor]:
        return {
            "qpos": self._qpos, "qvel": self._qvel,
            "xpos": self._xpos[:, self._act_ids], "xmat": self._xmat[:, self._act_ids],
            "site_pos": self._sxpos[:, self._site_ids], "site_mat": self._sxmat[:, self._site_ids],
            "actuator_force": self._force,
        }

    def close(self) -> None:
        self._graph = None


def backend_for(device: str) -> str:
    """The physics backend for a torch device: ``mujoco_warp`` (many worlds batched on the GPU) for
    CUDA devices, ``mujoco`` (C MuJoCo, 5-10x faster than mujoco_warp on a CPU) otherwise."""
    return "mujoco_warp" if str(device).startswith("cuda") else "mujoco"


def make_backend(models: list[mujoco.MjModel], substeps: int, backend: str = "mujoco",
                 device: str = "cpu", **kw) -> MuJoCoBackend | WarpBackend:
    """``backend``: ``'mujoco'`` (C MuJoCo, CPU only) or ``'mujoco_warp'`` (``device`` cpu or cuda)."""
    if backend == "mujoco":
        if device != "cpu":
            raise InputError("make_backend", "backend 'mujoco' runs on the CPU only; use 'mujoco_warp' for cuda")
        return MuJoCoBackend(models, substeps, **kw)
    if backend == "mujoco_warp":
        return WarpBackend(models, substeps, device=device, **kw)
    raise InputError("make_backend", f"unknown backend {backend!r} (use 'mujoco' or 'mujoco_warp')")
