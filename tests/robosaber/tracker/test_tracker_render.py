"""Offscreen clip of the humanoid with notes (MuJoCo EGL rendering in a child process)."""

import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.tracker.body import BodyParams
from robosaber.tracker.render import ClipNotes, render_clip
from robosaber.tracker.retarget import Retargeter


def _standing(n: int) -> np.ndarray:
    rt = Retargeter()
    q = rt.qpos0.copy()
    return np.repeat(q[None], n, axis=0)


def test_clip_frames_and_notes(tmp_path):
    from PIL import Image

    qpos = _standing(30)  # 1 s at 30 fps
    notes = ClipNotes(time_s=np.array([0.5, 0.8]), y=np.array([0.3, -0.3]), z=np.array([1.0, 1.2]),
                      colour=np.array([0, 1]), njs=16.0)
    try:
        path = render_clip(qpos, 30.0, tmp_path / "c.gif", t0=0.0, notes=notes, start_s=0.0, seconds=1.0,
                           width=96, height=72, clip_fps=10.0)
    except RuntimeError as exc:
        if "OpenGL" in str(exc) or "EGL" in str(exc) or "gl" in str(exc).lower():
            pytest.skip(f"no offscreen OpenGL here: {exc}")
        raise
    im = Image.open(path)
    assert im.n_frames == 10 and im.size == (96, 72)
    plain = render_clip(qpos, 30.0, tmp_path / "plain.gif", t0=0.0, start_s=0.0, seconds=1.0,
                        width=96, height=72, clip_fps=10.0)

    def red_pixels(p) -> int:
        g = Image.open(p)
        n = 0
        for i in range(g.n_frames):
            g.seek(i)
            rgb = np.asarray(g.convert("RGB"), dtype=np.int32)
            n += int(np.sum((rgb[..., 0] > 120) & (rgb[..., 1] < 60) & (rgb[..., 2] < 60)))
        return n

    # the left-colour note adds red (the body is grey; of the blades only the left one is red)
    assert red_pixels(path) > red_pixels(plain) + 20


def test_clip_input_errors(tmp_path):
    with pytest.raises(InputError):
        render_clip(np.zeros((0, 76)), 30.0, tmp_path / "a.gif")
    with pytest.raises(InputError):
        render_clip(_standing(3), 30.0, tmp_path / "a.avi")
    with pytest.raises(InputError):
        render_clip(_standing(3), 30.0, tmp_path / "a.gif", also=(tmp_path / "b.png",))
    with pytest.raises(InputError):
        render_clip(_standing(3), -1.0, tmp_path / "a.gif", body=BodyParams())


def test_default_clip_is_a_readable_640x480_mp4_with_arrows_walls_bombs_and_coloured_sabers(tmp_path):
    """The mapper's clip: 640x480 MP4 plus the same frames as GIF; a down-arrow note shows its white
    chevron, a wall and a bomb are drawn, and the left saber is red while the right is blue."""
    import imageio.v2 as imageio
    from PIL import Image

    qpos = _standing(15)
    notes = ClipNotes(time_s=np.array([0.3]), y=np.array([0.0]), z=np.array([1.2]), colour=np.array([1]), njs=10.0,
                      rot_deg=np.array([180.0]), dot=np.array([False]),
                      bomb_time_s=np.array([0.3]), bomb_y=np.array([0.6]), bomb_z=np.array([0.9]),
                      wall_time_s=np.array([0.2]), wall_duration_s=np.array([0.3]), wall_y0=np.array([-1.2]),
                      wall_y1=np.array([-0.6]), wall_z0=np.array([0.1]), wall_z1=np.array([1.5]))
    try:
        path = render_clip(qpos, 30.0, tmp_path / "c.mp4", t0=0.0, notes=notes, start_s=0.0, seconds=0.5,
                           clip_fps=10.0, also=(tmp_path / "c.gif",))
    except RuntimeError as exc:
        detail = str(exc).split("): ", 1)[-1]  # the renderer's own words, not the MUJOCO_GL it ran with
        if any(k in detail for k in ("OpenGL", "EGL", "GLFW", "glfw", "OSMesa", "gladLoad")):
            pytest.skip(f"no offscreen OpenGL here: {exc}")
        raise
    frames = [f for f in imageio.get_reader(path)]
    assert len(frames) == 5 and frames[0].shape == (480, 640, 3)
    gif = Image.open(tmp_path / "c.gif")
    assert gif.n_frames == 5 and gif.size == (640, 480)
    rgb = frames[0].astype(np.int32)  # t = 0: note 0.3 s, bomb 0.3 s and wall 0.2 s away, all in view
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    white = (r > 220) & (g > 220) & (b > 220)
    blue = (b > 150) & (r < 90) & (g < 150)
    red_blade = (r > 180) & (g < 90) & (b < 90)
    dark = (r < 45) & (g < 45) & (b < 50)
    pink = (r > 150) & (r - g > 50) & (r - b > 30) & (g > 60)  # the translucent wall over the grey floor
    assert blue.sum() > 500 and white.sum() > 30 and red_blade.sum() > 30 and pink.sum() > 500
    assert dark[120:, :].sum() > 200  # the bomb (the sky is black, so only below the horizon)
    plain = render_clip(qpos, 30.0, tmp_path / "plain.mp4", t0=0.0, start_s=0.0, seconds=0.5, clip_fps=10.0)
    p0 = next(iter(imageio.get_reader(plain))).astype(np.int32)
    assert (((p0[..., 0] > 150) & (p0[..., 0] - p0[..., 1] > 50) & (p0[..., 1] > 60)).sum()) < pink.sum() / 5
