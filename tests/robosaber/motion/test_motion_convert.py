"""Unity <-> TorchSaber conversion identities, resampling and recording -> Motion3p."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosaber.errors import InputError
from robosaber.formats.recording import read_recording
from robosaber.formats.xror import read_xror, write_xror
from robosaber.motion.convert import frames_to_motion, motion_to_frames, motion_to_recording, recording_to_motion
from robosaber.motion.frames import (
    M_UNITY_TO_TS,
    ts_to_unity_pos,
    ts_to_unity_quat,
    unity_to_ts_pos,
    unity_to_ts_quat,
)
from robosaber.motion.normalize import normalize_height, recenter
from robosaber.motion.resample import clean_times, resample_poses, slerp, uniform_grid
from robosaber.motion.types import HEAD, LEFT, REFERENCE_HEIGHT_M, RIGHT, Motion3p, quat_to_matrix
from robosaber.synthetic.recording import make_synthetic_recording

unit = st.floats(-1, 1, allow_nan=False)


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_rotation_identity_random():
    rng = np.random.default_rng(0)
    q = _random_quats(rng, 500)
    v = rng.normal(size=(500, 3))
    lhs = np.einsum("nij,nj->ni", quat_to_matrix(unity_to_ts_quat(q)), v @ M_UNITY_TO_TS.T)
    rhs = np.einsum("nij,nj->ni", quat_to_matrix(q), v) @ M_UNITY_TO_TS.T
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)
    # the matrix form R_ts = M R M^T
    np.testing.assert_allclose(
        quat_to_matrix(unity_to_ts_quat(q)), M_UNITY_TO_TS @ quat_to_matrix(q) @ M_UNITY_TO_TS.T, atol=1e-12
    )


@settings(max_examples=50, deadline=None)
@given(st.tuples(unit, unit, unit, unit).filter(lambda q: sum(x * x for x in q) > 1e-3),
       st.tuples(unit, unit, unit))
def test_rotation_identity_property(q, v):
    q = np.asarray(q) / np.linalg.norm(q)
    v = np.asarray(v)
    lhs = quat_to_matrix(unity_to_ts_quat(q)) @ (M_UNITY_TO_TS @ v)
    rhs = M_UNITY_TO_TS @ (quat_to_matrix(q) @ v)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_axes_and_inverses():
    # Unity right (+x), up (+y), forward (+z) -> TorchSaber -y (right), +z (up), +x (forward)
    np.testing.assert_array_equal(unity_to_ts_pos(np.eye(3)), [[0, -1, 0], [0, 0, 1], [1, 0, 0]])
    rng = np.random.default_rng(1)
    p, q = rng.normal(size=(50, 3)), _random_quats(rng, 50)
    np.testing.assert_array_equal(ts_to_unity_pos(unity_to_ts_pos(p)), p)
    np.testing.assert_array_equal(ts_to_unity_quat(unity_to_ts_quat(q)), q)
    np.testing.assert_array_equal(unity_to_ts_pos(p), p @ M_UNITY_TO_TS.T)
    # blade: Unity local +z -> TorchSaber local +x
    blade_u = np.einsum("nij,j->ni", quat_to_matrix(q), [0, 0, 1.0])
    blade_ts = np.einsum("nij,j->ni", quat_to_matrix(unity_to_ts_quat(q)), [1.0, 0, 0])
    np.testing.assert_allclose(blade_ts, unity_to_ts_pos(blade_u), atol=1e-12)


def test_clean_times():
    t = np.array([0, 0, 0, 0.1, 0.2, 0.2, 0.2, 0.3, 0.25, 0.4, np.nan, 0.5])
    keep = clean_times(t)
    np.testing.assert_array_equal(t[keep], [0.1, 0.2, 0.3, 0.4, 0.5])
    assert np.flatnonzero(keep)[1] == 4  # the first of the run of equal times


def test_uniform_grid_and_linear_resampling():
    grid = uniform_grid(1.0, 2.0, 60)
    assert len(grid) == 61 and grid[-1] == pytest.approx(2.0)
    t = np.array([0.0, 0.013, 0.031, 0.05, 0.061])
    pos = np.stack([np.stack([3 * t + 1, -2 * t, t * 0 + 0.5], 1)] * 3, 1)  # linear in t
    quat = np.tile([0, 0, 0, 1.0], (len(t), 3, 1))
    times = np.linspace(0, 0.061, 17)
    p, q = resample_poses(t, pos, quat, times)
    np.testing.assert_allclose(p[:, 0, 0], 3 * times + 1, atol=1e-12)
    np.testing.assert_allclose(p[:, 2, 1], -2 * times, atol=1e-12)
    np.testing.assert_allclose(q[..., 3], 1.0)


def test_slerp_constant_angular_velocity_and_sign():
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q0 = np.array([0, 0, 0, 1.0])
    angle = 1.2
    q1 = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])
    alphas = np.linspace(0, 1, 11)
    qs = slerp(np.tile(q0, (11, 1)), np.tile(-q1, (11, 1)), alphas)  # -q1: same rotation, far sign
    ang = 2 * np.arccos(np.clip(np.abs(qs[:, 3]), -1, 1))
    np.testing.assert_allclose(ang, angle * alphas, atol=1e-9)
    np.testing.assert_allclose(qs[:, :3] / np.maximum(np.sin(ang / 2), 1e-12)[:, None] * np.sign(qs[:, 3:4])
                               [:, :], np.where(alphas[:, None] > 0, axis, qs[:, :3] * 0), atol=1e-9)


def test_resampling_commutes_with_frame_change():
    rec = make_synthetic_recording(seed=2, n_frames=400)
    motion = recording_to_motion(rec)
    t = rec.frames[:, 0]
    keep = clean_times(t)
    dev = rec.frames[keep, 1:].reshape(-1, 3, 7)
    p_ts, q_ts = resample_poses(t[keep], unity_to_ts_pos(dev[..., :3]), unity_to_ts_quat(dev[..., 3:]), motion.times)
    np.testing.assert_allclose(motion.pos, p_ts, atol=1e-5)
    dots = np.abs(np.sum(motion.quat * q_ts, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-5)


def test_recording_to_motion_synthetic():
    rec = make_synthetic_recording(seed=0, n_frames=901)
    m = recording_to_motion(rec)
    assert isinstance(m, Motion3p) and m.fps == 60
    t = rec.frames[:, 0].astype(np.float64)
    assert m.t0 == pytest.approx(t[t > 0].min())
    assert len(m) == int(np.floor((t.max() - m.t0) * 60 + 1e-3)) + 1
    # standing player, Unity y up -> TorchSaber z up; left hand at +y (TorchSaber left)
    assert np.median(m.pos[:, HEAD, 2]) == pytest.approx(1.65, abs=0.05)
    assert np.median(m.pos[:, LEFT, 1]) > 0 > np.median(m.pos[:, RIGHT, 1])
    np.testing.assert_allclose(np.linalg.norm(m.quat, axis=-1), 1, atol=1e-5)
    n = recenter(normalize_height(m))
    assert np.median(n.pos[:, HEAD, 2]) == pytest.approx(REFERENCE_HEIGHT_M, abs=1e-5)
    np.testing.assert_allclose(np.median(n.pos[:, HEAD, 0:2], axis=0), 0, atol=1e-6)
    both = recording_to_motion(rec, normalize_height=True, recenter=True)
    np.testing.assert_allclose(both.pos, n.pos, atol=1e-6)
    # the translation is rigid: hand-head offsets are unchanged
    np.testing.assert_allclose(n.pos[:, LEFT] - n.pos[:, HEAD], m.pos[:, LEFT] - m.pos[:, HEAD], atol=1e-5)


def test_inverse_conversion_and_xror_write_back():
    rec = make_synthetic_recording(seed=4, n_frames=300)
    m = recording_to_motion(rec)
    frames = motion_to_frames(m)
    assert frames.shape == (len(m), 22) and frames.dtype == np.float32
    np.testing.assert_allclose(frames[:, 0], m.times, atol=1e-6)
    again = frames_to_motion(frames)
    np.testing.assert_allclose(again.pos, m.pos, atol=1e-5)
    np.testing.assert_allclose(np.abs(np.sum(again.quat * m.quat, -1)), 1, atol=1e-5)
    gen = motion_to_recording(m, "generated-1", template=rec)
    assert gen.synthetic and gen.map_hash == rec.map_hash and len(gen.notes) == 0
    back = read_xror(write_xror(gen), "generated-1.xror")
    np.testing.assert_array_equal(back.frames, gen.frames)
    assert back.map_hash == rec.map_hash


def test_too_few_frames():
    rec = make_synthetic_recording(seed=5, n_frames=12)
    rec.frames[3:, 0] = 0.0
    with pytest.raises(InputError, match="usable frames"):
        recording_to_motion(rec)


def test_real_replay_motion(real_data):
    rec = read_recording(real_data / "metaguard-simsaber/naughty-little-demon/replay.bsor")
    m = recording_to_motion(rec, normalize_height=True, recenter=True)
    t = rec.frames[:, 0]
    assert m.duration_s == pytest.approx(t.max() - t[t > 0].min(), abs=2 / 60)
    assert np.isfinite(m.pos).all() and np.isfinite(m.quat).all()
    # at a good cut the cutting hand (saber 0 = left) is in front of the head (TorchSaber +x) and on
    # its own side (+y = left), and below the head (+z up)
    ev = rec.notes
    good = ev.event_type == 0
    k = np.clip(np.rint((ev.event_time[good] - m.t0) * m.fps).astype(int), 0, len(m) - 1)
    hand = np.where(ev.saber_type[good] == 0, LEFT, RIGHT)
    assert np.median(m.pos[k, hand, 0] - m.pos[k, HEAD, 0]) > 0.2
    assert np.median(m.pos[k, hand, 1] * np.where(hand == LEFT, 1, -1)) > 0.1
    assert np.median(m.pos[:, RIGHT, 2] - m.pos[:, HEAD, 2]) < 0
    # speeds stay human (no placeholder jumps): < 30 m/s for hands, 5 m/s for the head
    v = np.linalg.norm(np.diff(m.pos, axis=0), axis=-1) * m.fps
    assert v[:, HEAD].max() < 5 and v[:, 1:].max() < 30


def test_scale_to_height_and_body_frame_round_trip():
    from robosaber.motion.normalize import from_body_frame, scale_to_height, to_body_frame

    rng = np.random.default_rng(2)
    pos = rng.normal(size=(50, 3, 3)) * 0.2 + np.array([0.3, -0.2, 1.6])
    quat = rng.normal(size=(50, 3, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    m = Motion3p(pos=pos, quat=quat, t0=1.0, fps=60.0)
    s = scale_to_height(m, 1.2)
    assert np.median(s.pos[:, 0, 2]) == pytest.approx(1.2)
    # uniform scaling about the floor point under the head: distances scale by the same factor
    f = 1.2 / np.median(pos[:, 0, 2])
    np.testing.assert_allclose(np.linalg.norm(s.pos[:, 1] - s.pos[:, 0], axis=-1),
                               f * np.linalg.norm(m.pos[:, 1] - m.pos[:, 0], axis=-1), rtol=1e-6)
    b, centre, k = to_body_frame(m, 1.2)
    assert k == pytest.approx(f) and centre[2] == 0.0
    np.testing.assert_allclose(np.median(b.pos[:, 0, :2], axis=0), 0.0, atol=1e-5)
    np.testing.assert_allclose(from_body_frame(b, centre, k).pos, m.pos, atol=1e-5)
    with pytest.raises(ValueError):
        scale_to_height(Motion3p(pos=pos * np.array([1, 1, -1]), quat=quat), 1.5)


def test_first_seconds_keeps_whole_frames_start_and_rate():
    from robosaber.motion.types import Motion3p

    n = 120
    q = np.tile(np.array([0.0, 0.0, 0.0, 1.0], dtype=np.float32), (n, 3, 1))
    m = Motion3p(pos=np.arange(n * 9, dtype=np.float32).reshape(n, 3, 3), quat=q, t0=1.5, fps=60.0)
    head = m.first_seconds(0.51)
    assert len(head) == 30 and head.t0 == 1.5 and head.fps == 60.0
    np.testing.assert_array_equal(head.pos, m.pos[:30])
    assert len(m.first_seconds(0.0)) == 2  # never fewer than two frames
