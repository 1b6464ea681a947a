"""Stride keyframes of 3p chunks and their expansion back to full frame rate (torch, batched).

A chunk of ``T`` frames starting right after an *anchor* frame (the last executed frame) holds
``K = T / stride`` keyframes at chunk indices ``stride - 1, 2*stride - 1, ..., T - 1``; the anchor is
keyframe 0 at chunk index ``-1``. Expansion interpolates between consecutive keyframes: positions
linearly, rotations by quaternion slerp (rotations stored as 6-D, Zhou et al. 2019). Frames at the
keyframe indices equal the (orthonormalised) keyframes exactly.

Poses are ``(..., 27)``: per device (head, left, right) xyz in metres then 6-D rotation, in the
TorchSaber frame (+x forward, +y left, +z up).
"""

from __future__ import annotations

import torch

POSE_DIM = 27
DEVICES = 3


def keyframe_indices(chunk_frames: int, stride: int) -> list[int]:
    """Chunk-relative frame indices of the keyframes (``stride - 1`` ... ``chunk_frames - 1``)."""
    return list(range(stride - 1, chunk_frames, stride))


def subsample(frames: torch.Tensor, stride: int) -> torch.Tensor:
    """Keyframes ``(..., K, 27)`` of chunk frames ``(..., T, 27)`` (every ``stride``-th, ending at T-1)."""
    return frames[..., stride - 1 :: stride, :]


def sixd_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` from 6-D rotations ``(..., 6)`` (Gram-Schmidt, columns)."""
    a, b = r6[..., 0:3], r6[..., 3:6]
    c0 = torch.nn.functional.normalize(a, dim=-1)
    b = b - (c0 * b).sum(-1, keepdim=True) * c0
    c1 = torch.nn.functional.normalize(b, dim=-1)
    c2 = torch.cross(c0, c1, dim=-1)
    return torch.stack([c0, c1, c2], dim=-1)


def matrix_to_sixd(m: torch.Tensor) -> torch.Tensor:
    """6-D rotations: the first two columns of ``m``, column by column."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


def matrix_to_quat(m: torch.Tensor) -> torch.Tensor:
    """Unit quaternions ``(x, y, z, w)`` from rotation matrices, branch-free (best-conditioned pivot)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate solutions, each accurate when its pivot component is large.
    qabs = torch.sqrt(
        torch.clamp(
            torch.stack(
                [1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22], dim=-1
            ),
            min=1e-12,
        )
    )  # 2|x|, 2|y|, 2|z|, 2|w|
    r21_12 = m[..., 2, 1] - m[..., 1, 2]
    r02_20 = m[..., 0, 2] - m[..., 2, 0]
    r10_01 = m[..., 1, 0] - m[..., 0, 1]
    r10p01 = m[..., 1, 0] + m[..., 0, 1]
    r02p20 = m[..., 0, 2] + m[..., 2, 0]
    r21p12 = m[..., 2, 1] + m[..., 1, 2]
    cands = torch.stack(
        [
            torch.stack([qabs[..., 0] ** 2, r10p01, r02p20, r21_12], dim=-1),
            torch.stack([r10p01, qabs[..., 1] ** 2, r21p12, r02_20], dim=-1),
            torch.stack([r02p20, r21p12, qabs[..., 2] ** 2, r10_01], dim=-1),
            torch.stack([r21_12, r02_20, r10_01, qabs[..., 3] ** 2], dim=-1),
        ],
        dim=-2,
    ) / (2 * qabs[..., :, None])
    best = qabs.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = torch.nn.functional.normalize(q, dim=-1)
    return torch.where(q[..., 3:4] < 0, -q, q)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices from quaternions ``(x, y, z, w)`` (normalised first)."""
    q = torch.nn.functional.normalize(q, dim=-1)
    x, y, z, w = q.unbind(-1)
    row0 = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], dim=-1)
    row1 = torch.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], dim=-1)
    row2 = torch.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def slerp(q0: torch.Tensor, q1: torch.Tensor, frac: torch.Tensor) -> torch.Tensor:
    """Shortest-path spherical interpolation of unit quaternions; ``frac`` broadcasts as ``(..., 1)``."""
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin_t = torch.sin(theta)
    near = sin_t < 1e-6
    safe = torch.where(near, torch.ones_like(sin_t), sin_t)
    w0 = torch.where(near, 1 - frac, torch.sin((1 - frac) * theta) / safe)
    w1 = torch.where(near, frac, torch.sin(frac * theta) / safe)
    return torch.nn.functional.normalize(w0 * q0 + w1 * q1, dim=-1)


def orthonormalise(pose: torch.Tensor) -> torch.Tensor:
    """Poses ``(..., 27)`` with every 6-D rotation replaced by its Gram-Schmidt orthonormal version."""
    p = pose.unflatten(-1, (DEVICES, 9))
    r6 = matrix_to_sixd(sixd_to_matrix(p[..., 3:9]))
    return torch.cat([p[..., 0:3], r6], dim=-1).flatten(-2)


def expand(anchor: torch.Tensor, keys: torch.Tensor, stride: int) -> torch.Tensor:
    """Full-rate chunk ``(..., K * stride, 27)`` from the anchor ``(..., 27)`` and keyframes ``(..., K, 27)``.

    Frame ``i`` lies between keyframe ``i // stride`` (0 = anchor) and the next, at fraction
    ``(i % stride + 1) / stride``; so the last frame of each interval is the next keyframe itself.
    """
    anchor = orthonormalise(anchor)
    keys = orthonormalise(keys)
    seq = torch.cat([anchor[..., None, :], keys], dim=-2).unflatten(-1, (DEVICES, 9))  # (..., K+1, 3, 9)
    q = matrix_to_quat(sixd_to_matrix(seq[..., 3:9]))  # once per keyframe, not per frame
    frac = torch.arange(1, stride + 1, dtype=keys.dtype, device=keys.device) / stride
    f = frac[:, None, None]  # (stride, device, 1)
    p0, p1 = seq[..., :-1, None, :, 0:3], seq[..., 1:, None, :, 0:3]  # (..., K, 1, 3, 3)
    pos = p0 + (p1 - p0) * f
    rot = slerp(q[..., :-1, None, :, :], q[..., 1:, None, :, :], f)
    r6 = matrix_to_sixd(quat_to_matrix(rot))
    frames = torch.cat([pos, r6], dim=-1).flatten(-2)  # (..., K, stride, 27)
    # Interval ends are the keyframes themselves: copy them so expansion is exact there.
    frames = torch.cat([frames[..., :-1, :], keys[..., :, None, :]], dim=-2)
    return frames.flatten(-3, -2)
