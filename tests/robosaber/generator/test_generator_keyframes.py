"""Keyframe subsampling and lerp/slerp expansion."""

from __future__ import annotations

import numpy as np
import torch

from robosaber.generator.keyframes import (
    expand,
    keyframe_indices,
    matrix_to_quat,
    orthonormalise,
    quat_to_matrix,
    sixd_to_matrix,
    subsample,
)
from robosaber.motion.types import matrix_to_quat as np_matrix_to_quat
from robosaber.motion.types import quat_to_matrix as np_quat_to_matrix


def random_quats(n: int, seed: int = 0) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_poses(shape: tuple[int, ...], seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape)) * 3
    rot = np_quat_to_matrix(random_quats(n, seed))
    r6 = np.concatenate([rot[..., :, 0], rot[..., :, 1]], -1).reshape(*shape, 3, 6)
    pos = rng.normal(size=(*shape, 3, 3))
    return torch.as_tensor(np.concatenate([pos, r6], -1).reshape(*shape, 27))


def test_keyframe_indices_end_at_last_frame():
    assert keyframe_indices(16, 4) == [3, 7, 11, 15]


def test_expand_is_exact_at_keyframes_and_subsample_recovers_them():
    keys = random_poses((5, 4), seed=1)
    anchor = random_poses((5,), seed=2)
    frames = expand(anchor, keys, 4)
    assert frames.shape == (5, 16, 27)
    assert torch.equal(subsample(frames, 4), orthonormalise(keys))
    for j, i in enumerate(keyframe_indices(16, 4)):
        assert torch.equal(frames[:, i], orthonormalise(keys)[:, j])


def test_expand_interpolates_positions_linearly_and_rotations_on_the_short_arc():
    anchor = torch.zeros(27, dtype=torch.float64)
    key = torch.zeros(1, 27, dtype=torch.float64)
    for dev in range(3):
        anchor[dev * 9 + 3 : dev * 9 + 9] = torch.tensor([1.0, 0, 0, 0, 1, 0])
        key[0, dev * 9 : dev * 9 + 3] = torch.tensor([4.0, 0, 0])
        # 90 degrees about +z: x -> y, y -> -x
        key[0, dev * 9 + 3 : dev * 9 + 9] = torch.tensor([0.0, 1, 0, -1, 0, 0])
    frames = expand(anchor, key, 4)  # fractions 1/4, 1/2, 3/4, 1
    assert torch.allclose(frames[:, 0], torch.tensor([1.0, 2, 3, 4], dtype=torch.float64))
    rot = sixd_to_matrix(frames[:, 3:9])
    angles = torch.rad2deg(torch.atan2(rot[:, 1, 0], rot[:, 0, 0]))
    assert torch.allclose(angles, torch.tensor([22.5, 45, 67.5, 90], dtype=torch.float64), atol=1e-6)


def test_quaternion_conversions_match_the_numpy_reference():
    q = random_quats(200, seed=3)
    m = np_quat_to_matrix(q)
    qt = matrix_to_quat(torch.as_tensor(m)).numpy()
    assert np.allclose(qt, np_matrix_to_quat(m), atol=1e-9)
    assert np.allclose(quat_to_matrix(torch.as_tensor(q)).numpy(), m, atol=1e-12)
