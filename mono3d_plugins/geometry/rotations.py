r"""Rotations in ApolloCar3D's conventions: Euler (roll, pitch, yaw) <-> matrix <-> quaternion.

Pure torch, batched over any leading dims, differentiable (every function is built from
``sin`` / ``cos`` / ``atan2`` / ``sqrt`` / ``acos``; the only non-smooth points are the
ones the maths has: gimbal lock in :func:`matrix_to_euler`, ``acos`` at 0 deg in
:func:`rotation_distance_deg`).

**Euler convention** (ApolloScape ``dataset-api``, ``utils/utils.py``; the poses of
``car_poses/*.json`` are ``[roll, pitch, yaw, x, y, z]`` in the camera frame, radians and
metres): the rotation matrix is

    R = R_z(yaw) R_y(pitch) R_x(roll),

with the right-handed elementary rotations ``R_x(a) = [[1, 0, 0], [0, c, -s], [0, s, c]]``,
``R_y(a) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]``, ``R_z(a) = [[c, -s, 0], [s, c, 0],
[0, 0, 1]]``, and a model vertex ``v`` is posed as ``R v + t``. The inverse
(:func:`matrix_to_euler`) is the official one: ``roll = atan2(R21, R22)``,
``pitch = atan2(-R20, sqrt(R00^2 + R10^2))`` (in ``[-pi/2, pi/2]``),
``yaw = atan2(R10, R00)``; at gimbal lock (``sqrt(R00^2 + R10^2) < 1e-6``)
``roll = atan2(-R12, R11)``, ``yaw = 0``.

**Quaternions** are ``(w, x, y, z)``, scalar first, as the official
``euler_angles_to_quaternions``; :func:`euler_to_quaternion` is its closed form (the
half-angle product of the three elementary quaternions) and equals
``matrix_to_quaternion(euler_to_matrix(e))`` up to sign.

**Rotation distance** (the official evaluator, ``utils/eval_utils.py``): for unit
quaternions ``q1``, ``q2``,

    d = 2 * acos(|1 - |q1 - q2|^2 / 2|)   [degrees],

which is ``2 acos |q1 . q2|``, the angle of the relative rotation ``R1^T R2`` in
``[0, 180]``. The official code does not clip the ``acos`` argument; here it is clamped to
``[0, 1]`` so that rounding never gives NaN.
"""
import math
from typing import Tuple

import torch
from torch import Tensor

__all__ = ['euler_to_matrix', 'euler_to_quaternion', 'matrix_to_euler', 'matrix_to_quaternion',
           'pose_vertices', 'quaternion_to_euler', 'quaternion_to_matrix', 'rotation_distance_deg']

_GIMBAL_EPS = 1e-6


def _check_last(t: Tensor, size: int, name: str, where: str) -> None:
    if t.shape[-1:] != (size,):
        raise ValueError(f'{where}: {name} must have shape (..., {size}), got {tuple(t.shape)}')


def euler_to_matrix(euler: Tensor) -> Tensor:
    """``R = R_z(yaw) R_y(pitch) R_x(roll)`` (ApolloCar3D's convention, see the module doc).

    Args:
        euler: ``(..., 3)`` ``[roll, pitch, yaw]`` in radians.

    Returns:
        Tensor: ``(..., 3, 3)`` rotation matrices (object -> camera frame).
    """
    _check_last(euler, 3, 'euler', 'euler_to_matrix')
    cr, cp, cy = torch.cos(euler).unbind(-1)
    sr, sp, sy = torch.sin(euler).unbind(-1)
    rows = (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def pose_vertices(vertices: Tensor, euler: Tensor, translation: Tensor) -> Tensor:
    """Object-frame vertices to the camera frame: ``R(euler) v + t`` (differentiable in all).

    Args:
        vertices: ``(..., V, 3)`` object-frame vertices.
        euler: ``(..., 3)`` ``[roll, pitch, yaw]``.
        translation: ``(..., 3)`` ``[x, y, z]`` in metres, camera frame.

    Returns:
        Tensor: ``(..., V, 3)``.
    """
    _check_last(translation, 3, 'translation', 'pose_vertices')
    rot = euler_to_matrix(euler)
    return vertices @ rot.transpose(-1, -2) + translation[..., None, :]


def matrix_to_euler(matrix: Tensor) -> Tensor:
    """The official inverse of :func:`euler_to_matrix` (``pitch`` in ``[-pi/2, pi/2]``).

    Args:
        matrix: ``(..., 3, 3)`` rotation matrices.

    Returns:
        Tensor: ``(..., 3)`` ``[roll, pitch, yaw]``; at gimbal lock (``|pitch| = pi/2``)
        ``yaw = 0`` and the whole in-plane angle goes to ``roll``.
    """
    if matrix.shape[-2:] != (3, 3):
        raise ValueError(f'matrix_to_euler: matrix must have shape (..., 3, 3), '
                         f'got {tuple(matrix.shape)}')
    r00, r10, r20 = matrix[..., 0, 0], matrix[..., 1, 0], matrix[..., 2, 0]
    # hypot is differentiable at 0 (torch defines its gradient there), sqrt is not
    sy = torch.hypot(r00, r10)
    singular = sy < _GIMBAL_EPS
    pitch = torch.atan2(-r20, sy)
    roll = torch.where(singular, torch.atan2(-matrix[..., 1, 2], matrix[..., 1, 1]),
                       torch.atan2(matrix[..., 2, 1], matrix[..., 2, 2]))
    yaw = torch.where(singular, torch.zeros_like(r00), torch.atan2(r10, r00))
    return torch.stack([roll, pitch, yaw], dim=-1)


def euler_to_quaternion(euler: Tensor) -> Tensor:
    """Unit quaternion ``(w, x, y, z)`` of ``R_z(yaw) R_y(pitch) R_x(roll)`` (official form).

    Args:
        euler: ``(..., 3)`` ``[roll, pitch, yaw]`` in radians.

    Returns:
        Tensor: ``(..., 4)``.
    """
    _check_last(euler, 3, 'euler', 'euler_to_quaternion')
    cr, cp, cy = torch.cos(euler / 2).unbind(-1)
    sr, sp, sy = torch.sin(euler / 2).unbind(-1)
    return torch.stack([cy * cr * cp + sy * sr * sp,
                        cy * sr * cp - sy * cr * sp,
                        cy * cr * sp + sy * sr * cp,
                        sy * cr * cp - cy * sr * sp], dim=-1)


def quaternion_to_matrix(quaternion: Tensor) -> Tensor:
    """Rotation matrix of a quaternion ``(w, x, y, z)``; normalised first (any norm > 0).

    Args:
        quaternion: ``(..., 4)``.

    Returns:
        Tensor: ``(..., 3, 3)``; ``q`` and ``-q`` give the same matrix.
    """
    _check_last(quaternion, 4, 'quaternion', 'quaternion_to_matrix')
    w, x, y, z = (quaternion / quaternion.norm(dim=-1, keepdim=True)).unbind(-1)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)


def _candidates(matrix: Tensor) -> Tuple[Tensor, Tensor]:
    """Shepperd's four quaternion candidates, each from the largest of 4|w|^2, 4|x|^2, ..."""
    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4 q_i^2 for i = w, x, y, z
    four_sq = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                           1 - m00 + m11 - m22, 1 - m00 - m11 + m22], dim=-1)
    # clamp keeps sqrt and its gradient finite in the unused branches
    two_q = torch.sqrt(four_sq.clamp_min(1e-12))
    m21, m12, m02 = m[..., 2, 1], m[..., 1, 2], m[..., 0, 2]
    m20, m10, m01 = m[..., 2, 0], m[..., 1, 0], m[..., 0, 1]
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    s21, s02, s10 = m21 + m12, m02 + m20, m10 + m01
    # row i: (w, x, y, z) * 4 q_i computed from the off-diagonals, divided by 2 * (2 q_i)
    num = torch.stack([
        torch.stack([two_q[..., 0] ** 2, d21, d02, d10], dim=-1),
        torch.stack([d21, two_q[..., 1] ** 2, s10, s02], dim=-1),
        torch.stack([d02, s10, two_q[..., 2] ** 2, s21], dim=-1),
        torch.stack([d10, s02, s21, two_q[..., 3] ** 2], dim=-1),
    ], dim=-2)
    return num / (2 * two_q[..., None]), four_sq


def matrix_to_quaternion(matrix: Tensor) -> Tensor:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix, with ``w >= 0``.

    Shepperd's method: of the four algebraically equal formulas the one dividing by the
    largest of ``4 w^2, 4 x^2, 4 y^2, 4 z^2`` is used, so it is stable for every rotation
    (also 180 deg, where ``w = 0``).

    Args:
        matrix: ``(..., 3, 3)`` rotation matrices.

    Returns:
        Tensor: ``(..., 4)``.
    """
    if matrix.shape[-2:] != (3, 3):
        raise ValueError(f'matrix_to_quaternion: matrix must have shape (..., 3, 3), '
                         f'got {tuple(matrix.shape)}')
    cands, four_sq = _candidates(matrix)
    best = four_sq.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_to_euler(quaternion: Tensor) -> Tensor:
    """``[roll, pitch, yaw]`` of a quaternion ``(w, x, y, z)`` (via the matrix, official inverse).

    Args:
        quaternion: ``(..., 4)``.

    Returns:
        Tensor: ``(..., 3)``.
    """
    return matrix_to_euler(quaternion_to_matrix(quaternion))


def rotation_distance_deg(q1: Tensor, q2: Tensor) -> Tensor:
    """The official ApolloCar3D rotation distance ``2 acos(|1 - |q1 - q2|^2 / 2|)`` in degrees.

    Both quaternions are normalised first (as the official evaluator does); ``q`` and ``-q``
    are at distance 0. Broadcasts: pass ``q1[:, None]`` and ``q2[None]`` for the
    ``(D, G)`` matrix of all pairs.

    Args:
        q1: ``(..., 4)`` quaternions ``(w, x, y, z)``.
        q2: ``(..., 4)``, broadcastable against ``q1``.

    Returns:
        Tensor: ``(...)`` angles in ``[0, 180]`` degrees.
    """
    _check_last(q1, 4, 'q1', 'rotation_distance_deg')
    _check_last(q2, 4, 'q2', 'rotation_distance_deg')
    q1 = q1 / q1.norm(dim=-1, keepdim=True)
    q2 = q2 / q2.norm(dim=-1, keepdim=True)
    cos_half = (1 - ((q1 - q2) ** 2).sum(-1) / 2).abs().clamp(max=1.0)
    return 2 * torch.acos(cos_half) * (180.0 / math.pi)
