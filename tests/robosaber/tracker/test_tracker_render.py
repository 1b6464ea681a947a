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

    # only the left-colour note is red (the body is grey, the blades blue)
    assert red_pixels(path) > 20 and red_pixels(plain) == 0


def test_clip_input_errors(tmp_path):
    with pytest.raises(InputError):
        render_clip(np.zeros((0, 76)), 30.0, tmp_path / "a.gif")
    with pytest.raises(InputError):
        render_clip(_standing(3), 30.0, tmp_path / "a.mp4")
    with pytest.raises(InputError):
        render_clip(_standing(3), -1.0, tmp_path / "a.gif", body=BodyParams())
