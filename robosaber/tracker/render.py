"""Rendered clips of the physics humanoid playing: MuJoCo offscreen rendering to MP4 and GIF.

``render_clip`` takes the body's joint trajectory (``qpos`` per frame, as
:func:`robosaber.tracker.track.track` returns it) and, optionally, the map's objects
(:class:`ClipNotes`: colour notes with their cut directions, bombs, walls), and writes a clip of the
humanoid swinging its red (left) and blue (right) sabers at the objects flying toward it, 640x480 by
default: an MP4 (H.264 through imageio-ffmpeg) for viewing and an animated GIF (Pillow) for the
HTML report, from one set of frames. What the scene shows is :mod:`robosaber.tracker.render_scene`.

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robosaber.errors import InputError
from robosaber.tracker.body import BodyParams

#: Clip formats by file suffix.
CLIP_SUFFIXES = (".gif", ".mp4")


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True)
class ClipNotes:
    """The map objects to draw, TorchSaber frame (metres, +y left, z up), song times in seconds.

    Colour notes: ``time_s``, lane ``y``, layer ``z``, ``colour`` (0 left / red, 1 right / blue),
    ``rot_deg`` (the note frame's turn about +x: local up is the cut direction) and ``dot``
    (any-direction notes). Bombs: ``bomb_time_s``, ``bomb_y``, ``bomb_z``. Walls: ``wall_time_s``,
    ``wall_duration_s`` and their extent ``wall_y0..wall_y1``, ``wall_z0..wall_z1``. ``njs`` (m/s)
    and the hit-plane ``hit_x`` (m) place an object at ``x = hit_x + (time - t) * njs``."""

    time_s: np.ndarray
    y: np.ndarray
    z: np.ndarray
    colour: np.ndarray
    njs: float
    hit_x: float = 0.9
    rot_deg: np.ndarray = field(default_factory=_empty)
    dot: np.ndarray = field(default_factory=_empty)
    bomb_time_s: np.ndarray = field(default_factory=_empty)
    bomb_y: np.ndarray = field(default_factory=_empty)
    bomb_z: np.ndarray = field(default_factory=_empty)
    wall_time_s: np.ndarray = field(default_factory=_empty)
    wall_duration_s: np.ndarray = field(default_factory=_empty)
    wall_y0: np.ndarray = field(default_factory=_empty)
    wall_y1: np.ndarray = field(default_factory=_empty)
    wall_z0: np.ndarray = field(default_factory=_empty)
    wall_z1: np.ndarray = field(default_factory=_empty)

    @classmethod
    def from_difficulty(cls, diff, player_height_m: float | None = None) -> "ClipNotes":
        """The notes, bombs and walls of a parsed difficulty (``robosaber.game.objects.Difficulty``)
        on the TorchSaber grid for a player of ``player_height_m`` (the grid follows the height)."""
        from dataclasses import replace

        from robosaber.torchsaber import TorchSaberConfig
        from robosaber.torchsaber.geometry import DOT, lane_y, layer_z, note_rotation_deg, wall_box

        cfg = TorchSaberConfig.torchsaber()
        if player_height_m is not None:
            cfg = replace(cfg, player_height=player_height_m)
        n, b, w = diff.notes, diff.bombs, diff.walls
        direction = np.asarray(n.direction, dtype=np.int64)
        y0, y1, z0, z1 = wall_box(w.lane, w.layer, w.width, w.height, cfg)
        return cls(time_s=np.asarray(n.time_s, dtype=np.float64), y=lane_y(np.asarray(n.lane), cfg),
                   z=layer_z(np.asarray(n.layer), cfg), colour=np.asarray(n.colour, dtype=np.int64),
                   njs=float(diff.njs or 16.0), hit_x=float(cfg.x_offset),
                   rot_deg=note_rotation_deg(direction, np.asarray(n.angle, dtype=np.float64), cfg),
                   dot=(direction < 0) | (direction >= DOT),
                   bomb_time_s=np.asarray(b.time_s, dtype=np.float64), bomb_y=lane_y(np.asarray(b.lane), cfg),
                   bomb_z=layer_z(np.asarray(b.layer), cfg), wall_time_s=np.asarray(w.time_s, dtype=np.float64),
                   wall_duration_s=np.asarray(w.duration_s, dtype=np.float64), wall_y0=y0, wall_y1=y1,
                   wall_z0=z0, wall_z1=z1)

    def arrays(self) -> dict[str, np.ndarray]:
        """The objects as the render child reads them (``robosaber.tracker.render_scene.add_objects``)."""
        n = len(self.time_s)
        out = {"note_t": self.time_s, "note_y": self.y, "note_z": self.z, "note_c": self.colour,
               "note_rot": self.rot_deg if len(self.rot_deg) == n else np.zeros(n),
               "note_dot": self.dot if len(self.dot) == n else np.zeros(n, dtype=bool)}
        if len(self.bomb_time_s):
            out |= {"bomb_t": self.bomb_time_s, "bomb_y": self.bomb_y, "bomb_z": self.bomb_z}
        if len(self.wall_time_s):
            out |= {"wall_t": self.wall_time_s, "wall_d": self.wall_duration_s, "wall_y0": self.wall_y0,
                    "wall_y1": self.wall_y1, "wall_z0": self.wall_z0, "wall_z1": self.wall_z1}
        return out


def render_clip(qpos: np.ndarray, fps: float, path: str | Path, body: BodyParams | None = None,
                t0: float = 0.0, notes: ClipNotes | None = None, seconds: float = 6.0, start_s: float | None = None,
                width: int = 640, height: int = 480, clip_fps: float = 15.0, gl: str | None = None,
                timeout_s: float = 300.0, also: tuple[str | Path, ...] = ()) -> Path:
    """Write a clip of the body following ``qpos`` ``(N, nq)`` (frames at ``fps``, frame 0 at song
    time ``t0``): ``seconds`` long from song time ``start_s`` (default: the first note, else ``t0``),
    at ``clip_fps``, ``width`` x ``height`` pixels, to ``path`` and to each of ``also`` (the same
    frames; ``.mp4`` or ``.gif`` each; MP4 sizes are rounded up to a multiple of 16). Returns
    ``path``. Raises ``InputError`` for bad input and ``RuntimeError`` (with the renderer's
    message) when offscreen rendering or the MP4 encoder is not available."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or len(qpos) < 1 or not np.all(np.isfinite(qpos)):
        raise InputError("render_clip", f"qpos must be a finite (frames, nq) array, got shape {qpos.shape}")
    if fps <= 0 or clip_fps <= 0 or seconds <= 0:
        raise InputError("render_clip", "fps, clip_fps and seconds must be positive")
    path = Path(path)
    outs = [path, *(Path(p) for p in also)]
    for p in outs:
        if p.suffix.lower() not in CLIP_SUFFIXES:
            raise InputError(str(p), f"clips are written as {' or '.join(CLIP_SUFFIXES)}: not {p.suffix!r}")
    if width < 16 or height < 16:
        raise InputError("render_clip", f"a clip needs at least 16x16 pixels, got {width}x{height}")
    body = body or BodyParams()
    if start_s is None:
        ahead = notes.time_s[notes.time_s >= t0] if notes is not None and len(notes.time_s) else np.zeros(0)
        start_s = max(t0, float(ahead[0]) - 1.0) if len(ahead) else t0
    idx = np.arange(start_s, min(start_s + seconds, t0 + (len(qpos) - 1) / fps) + 1e-9, 1.0 / clip_fps)
    frames = np.clip(np.round((idx - t0) * fps).astype(int), 0, len(qpos) - 1)
    if len(frames) == 0:
        raise InputError("render_clip", f"no frame between {start_s:.2f} s and the motion's end")
    for p in outs:
        p.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        job = Path(tmp) / "job.npz"
        arrays = {"qpos": qpos[frames], "times": idx[: len(frames)]}
        if notes is not None:
            arrays |= notes.arrays()
        np.savez(job, **arrays)
        meta = {"body": body.to_dict(), "width": width, "height": height, "clip_fps": clip_fps,
                "out": [str(p) for p in outs],
                "njs": notes.njs if notes else 0.0, "hit_x": notes.hit_x if notes else 0.0}
        (Path(tmp) / "job.json").write_text(json.dumps(meta))
        env = dict(os.environ, MUJOCO_GL=gl or os.environ.get("MUJOCO_GL", "egl"))
        if env["MUJOCO_GL"] == "osmesa":
            env.setdefault("PYOPENGL_PLATFORM", "osmesa")
        elif env["MUJOCO_GL"] == "egl":
            env.setdefault("PYOPENGL_PLATFORM", "egl")
        proc = subprocess.run([sys.executable, "-m", "robosaber.tracker.render", tmp], env=env,
                              capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not all(p.exists() for p in outs):
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise RuntimeError(f"offscreen rendering failed (MUJOCO_GL={env['MUJOCO_GL']}): " + " | ".join(tail))
    return path


def _render_job(folder: Path) -> None:
    """Child-process side of :func:`render_clip` (``MUJOCO_GL`` is set before mujoco is imported)."""
    import mujoco

    from robosaber.tracker.body import SimConfig, build_model
    from robosaber.tracker.render_scene import add_objects, colour_sabers

    meta = json.loads((folder / "job.json").read_text())
    data = dict(np.load(folder / "job.npz"))
    body = BodyParams.from_dict(meta["body"])
    model = build_model(body, SimConfig())
    colour_sabers(model)
    w, h = int(meta["width"]), int(meta["height"])
    if any(str(p).lower().endswith(".mp4") for p in meta["out"]):  # H.264 wants 16-pixel blocks
        w, h = -(-w // 16) * 16, -(-h // 16) * 16
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, w)
    model.vis.global_.offheight = max(model.vis.global_.offheight, h)
    d = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.8, 0.0, 1.0)
    # the camera sits at lookat - distance * (cos az cos el, sin az cos el, sin el): behind the
    # player (who faces +x), a little to the right and above, so the incoming arrows face it
    cam.distance, cam.azimuth, cam.elevation = 3.6, 15.0, -14.0
    opt = mujoco.MjvOption()
    opt.geomgroup[3] = 1  # the saber blades (visual-only group 3)
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    images = []
    with mujoco.Renderer(model, h, w) as r:
        for q, t in zip(data["qpos"], data["times"]):
            d.qpos[:] = q
            mujoco.mj_kinematics(model, d)
            r.update_scene(d, cam, opt)
            add_objects(r.scene, data, float(t), float(meta["njs"]), float(meta["hit_x"]))
            images.append(r.render().copy())
    for out in meta["out"]:
        _write(Path(out), images, float(meta["clip_fps"]))


def _write(path: Path, images: list[np.ndarray], clip_fps: float) -> None:
    """One clip file from RGB frames: MP4 (H.264, imageio-ffmpeg's bundled encoder) or GIF (Pillow)."""
    if path.suffix.lower() == ".mp4":
        import imageio.v2 as imageio

        with imageio.get_writer(path, fps=clip_fps, codec="libx264", quality=7, pixelformat="yuv420p",
                                macro_block_size=16) as writer:
            for im in images:
                writer.append_data(im)
        return
    from PIL import Image

    frames = [Image.fromarray(im) for im in images]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / clip_fps), loop=0, optimize=True)


if __name__ == "__main__":
    _render_job(Path(sys.argv[1]))
