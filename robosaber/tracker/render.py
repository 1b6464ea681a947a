"""Short rendered clips of the physics humanoid playing: MuJoCo offscreen rendering to an animated GIF.

``render_clip`` takes the body's joint trajectory (``qpos`` per frame, as
:func:`robosaber.tracker.track.track` returns it) and, optionally, the map's colour notes, and writes
a GIF (Pillow) of the humanoid swinging its sabers at the notes flying toward it. Notes are boxes
placed where TorchSaber puts them (lane and layer grid of ``TorchSaberConfig``, x = the hit plane
plus time-to-arrival x NJS; +x forward, +y left, z up, metres), red for colour 0 (left saber) and
blue for colour 1.

Why a subprocess: MuJoCo picks its OpenGL platform (``MUJOCO_GL``: ``egl`` for headless GPUs and
Mesa's software EGL, ``osmesa``, ``glfw``) when ``mujoco`` is first imported, and the default
(``glfw``) needs a display. The caller's process has usually imported mujoco already (physics), so
the frames are rendered by ``python -m robosaber.tracker.render`` with ``MUJOCO_GL`` set (default
``egl``), which also keeps a crashing GL driver out of the caller's process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robosaber.errors import InputError
from robosaber.tracker.body import BodyParams

NOTE_RGBA = {0: (0.85, 0.1, 0.1, 1.0), 1: (0.1, 0.35, 0.95, 1.0)}
NOTE_SIZE_M = 0.4  # edge of a note cube, as in the game


@dataclass(frozen=True)
class ClipNotes:
    """Colour notes to draw: song time (s), lane y (m), layer z (m), colour (0/1); and the NJS (m/s)
    and hit-plane x (m) that place a note at ``x = hit_x + (time - t) * njs``."""

    time_s: np.ndarray
    y: np.ndarray
    z: np.ndarray
    colour: np.ndarray
    njs: float
    hit_x: float = 0.9

    @classmethod
    def from_difficulty(cls, diff, player_height_m: float | None = None) -> "ClipNotes":
        """The colour notes of a parsed difficulty (``robosaber.game.objects.Difficulty``) on the
        TorchSaber grid for a player of ``player_height_m`` (the grid follows the player's height)."""
        from dataclasses import replace

        from robosaber.torchsaber import TorchSaberConfig
        from robosaber.torchsaber.geometry import lane_y, layer_z

        cfg = TorchSaberConfig.torchsaber()
        if player_height_m is not None:
            cfg = replace(cfg, player_height=player_height_m)
        n = diff.notes
        return cls(time_s=np.asarray(n.time_s, dtype=np.float64), y=lane_y(np.asarray(n.lane), cfg),
                   z=layer_z(np.asarray(n.layer), cfg), colour=np.asarray(n.colour, dtype=np.int64),
                   njs=float(diff.njs or 16.0), hit_x=float(cfg.x_offset))


def render_clip(qpos: np.ndarray, fps: float, path: str | Path, body: BodyParams | None = None,
                t0: float = 0.0, notes: ClipNotes | None = None, seconds: float = 6.0, start_s: float | None = None,
                width: int = 320, height: int = 240, clip_fps: float = 15.0, gl: str | None = None,
                timeout_s: float = 300.0) -> Path:
    """Write a GIF of the body following ``qpos`` ``(N, nq)`` (frames at ``fps``, frame 0 at song
    time ``t0``): ``seconds`` long from song time ``start_s`` (default: the first note, else ``t0``),
    at ``clip_fps``. Returns ``path``. Raises ``InputError`` for bad input and ``RuntimeError``
    (with the renderer's message) when offscreen rendering is not available."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or len(qpos) < 1 or not np.all(np.isfinite(qpos)):
        raise InputError("render_clip", f"qpos must be a finite (frames, nq) array, got shape {qpos.shape}")
    if fps <= 0 or clip_fps <= 0 or seconds <= 0:
        raise InputError("render_clip", "fps, clip_fps and seconds must be positive")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise InputError(str(path), "clips are written as animated GIF: use a .gif file name")
    body = body or BodyParams()
    if start_s is None:
        ahead = notes.time_s[notes.time_s >= t0] if notes is not None and len(notes.time_s) else np.zeros(0)
        start_s = max(t0, float(ahead[0]) - 1.0) if len(ahead) else t0
    idx = np.arange(start_s, min(start_s + seconds, t0 + (len(qpos) - 1) / fps) + 1e-9, 1.0 / clip_fps)
    frames = np.clip(np.round((idx - t0) * fps).astype(int), 0, len(qpos) - 1)
    if len(frames) == 0:
        raise InputError("render_clip", f"no frame between {start_s:.2f} s and the motion's end")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        job = Path(tmp) / "job.npz"
        arrays = {"qpos": qpos[frames], "times": idx[: len(frames)]}
        if notes is not None:
            arrays |= {"note_t": notes.time_s, "note_y": notes.y, "note_z": notes.z, "note_c": notes.colour}
        np.savez(job, **arrays)
        meta = {"body": body.to_dict(), "width": width, "height": height, "clip_fps": clip_fps, "out": str(path),
                "njs": notes.njs if notes else 0.0, "hit_x": notes.hit_x if notes else 0.0}
        (Path(tmp) / "job.json").write_text(json.dumps(meta))
        env = dict(os.environ, MUJOCO_GL=gl or os.environ.get("MUJOCO_GL", "egl"))
        if env["MUJOCO_GL"] == "osmesa":
            env.setdefault("PYOPENGL_PLATFORM", "osmesa")
        elif env["MUJOCO_GL"] == "egl":
            env.setdefault("PYOPENGL_PLATFORM", "egl")
        proc = subprocess.run([sys.executable, "-m", "robosaber.tracker.render", tmp], env=env,
                              capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not path.exists():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f"offscreen rendering failed (MUJOCO_GL={env['MUJOCO_GL']}): " + " | ".join(tail))
    return path


def _add_box(scene, pos, size, rgba) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(size, dtype=np.float64),
                        np.asarray(pos, dtype=np.float64), np.eye(3).reshape(-1), np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def _render_job(folder: Path) -> None:
    """Child-process side of :func:`render_clip` (``MUJOCO_GL`` is set before mujoco is imported)."""
    import mujoco
    from PIL import Image

    from robosaber.tracker.body import SimConfig, build_model

    meta = json.loads((folder / "job.json").read_text())
    data = np.load(folder / "job.npz")
    body = BodyParams.from_dict(meta["body"])
    model = build_model(body, SimConfig())
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, meta["width"])
    model.vis.global_.offheight = max(model.vis.global_.offheight, meta["height"])
    d = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.6, 0.0, 1.0)
    # the camera sits at lookat - distance * (cos az cos el, sin az cos el, sin el): behind the
    # player (who faces +x), a little to the right, looking slightly down
    cam.distance, cam.azimuth, cam.elevation = 3.4, 20.0, -12.0
    opt = mujoco.MjvOption()
    opt.geomgroup[3] = 1  # the saber blades (visual-only group 3)
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    images = []
    with mujoco.Renderer(model, meta["height"], meta["width"]) as r:
        for q, t in zip(data["qpos"], data["times"]):
            d.qpos[:] = q
            mujoco.mj_kinematics(model, d)
            r.update_scene(d, cam, opt)
            if "note_t" in data:
                dt = data["note_t"] - t
                # notes fly in from 1.5 s out and vanish at the hit plane (cut or missed, they are past)
                for j in np.nonzero((dt > -0.03) & (dt < 1.5))[0]:
                    x = meta["hit_x"] + dt[j] * meta["njs"]
                    rgba = NOTE_RGBA.get(int(data["note_c"][j]), (0.8, 0.8, 0.8, 1.0))
                    _add_box(r.scene, (x, data["note_y"][j], data["note_z"][j]), [NOTE_SIZE_M / 2] * 3, rgba)
            images.append(Image.fromarray(r.render()))
    images[0].save(meta["out"], save_all=True, append_images=images[1:], duration=int(1000 / meta["clip_fps"]),
                   loop=0, optimize=True)


if __name__ == "__main__":
    _render_job(Path(sys.argv[1]))
