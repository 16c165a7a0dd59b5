r"""Observation angle ``alpha`` <-> egocentric yaw, and angle wrapping.

**Rotation.** :func:`alpha_to_yaw` / :func:`yaw_to_alpha`: ``yaw = alpha + theta_ray`` with
the ray angle ``theta_ray = atan2(x, z)`` of the object centre, estimated from the pixel
column ``u`` of the projected centre as ``atan2(u - c_x, f_x)``.
"""
import math
from typing import Optional

import torch
from torch import Tensor

from .intrinsics import Cam2Img, camera_entries

__all__ = ['alpha_to_yaw', 'wrap_to_pi', 'yaw_to_alpha']


def wrap_to_pi(angle: Tensor) -> Tensor:
    """Wrap angles to ``[-pi, pi)`` (differentiable, gradient 1)."""
    out = torch.remainder(angle + math.pi, 2 * math.pi) - math.pi
    # float rounding of remainder can land exactly on +pi
    return torch.where(out >= math.pi, out - 2 * math.pi, out)


def _ray_angle(u_center: Tensor, cam2img: Cam2Img, depth: Optional[Tensor],
               where: str) -> Tensor:
    p = camera_entries(cam2img, u_center, where)
    fx, cx = p[..., 0, 0], p[..., 0, 2]
    if depth is None:
        return torch.atan2(u_center - cx, fx)
    depth = torch.as_tensor(depth, dtype=u_center.dtype, device=u_center.device)
    # K [I | t] form: u (P22 z + P23) = P00 x + P02 z + P03
    x = (u_center * (p[..., 2, 2] * depth + p[..., 2, 3]) - cx * depth - p[..., 0, 3]) / fx
    return torch.atan2(x, depth)


def alpha_to_yaw(alpha: Tensor, u_center: Tensor, cam2img: Cam2Img,
                 depth: Optional[Tensor] = None) -> Tensor:
    r"""Egocentric yaw from the observation angle: ``yaw = alpha + theta_ray``.

    ``theta_ray = atan2(x, z)`` is the angle of the ray to the object centre in the x-z
    plane (KITTI: ``alpha = rotation_y - atan2(x, z)``). From the centre's pixel column:

        theta_ray ~= atan2(u - c_x, f_x),

    exact for a 3x3 ``K`` (or a zero translation column) and ``z > 0``, since then
    ``u - c_x = f_x x / z``. With a translation column (KITTI ``P2``:
    ``u = (f_x x + c_x z + P03) / (z + P23)``) it is the ray angle from the point
    ``(-(P03 - c_x P23) / f_x, ., -P23)`` instead of the frame origin: an error of about
    ``|P03 / f_x| / z`` rad (KITTI ``P2``: 0.06 m baseline offset -> 3 mrad at 20 m, 0.06 rad
    at 1 m). Give ``depth`` (the centre's camera-frame ``z``) for the exact angle: ``x``
    is recovered from ``u`` and ``z`` for a ``K [I | t]`` projection.

    Args:
        alpha: ``(N,)`` (any shape) observation angles.
        u_center: pixel column of the projected centre, shape of ``alpha``.
        cam2img: one matrix, or ``(N, r, c)`` paired with the leading dim of ``alpha``.
        depth: optional camera-frame ``z`` of the centre, shape of ``alpha``.

    Returns:
        Tensor: yaw wrapped to ``[-pi, pi)``.
    """
    return wrap_to_pi(alpha + _ray_angle(u_center, cam2img, depth, 'alpha_to_yaw'))


def yaw_to_alpha(yaw: Tensor, u_center: Tensor, cam2img: Cam2Img,
                 depth: Optional[Tensor] = None) -> Tensor:
    """Observation angle from yaw: ``alpha = yaw - theta_ray`` (see :func:`alpha_to_yaw`)."""
    return wrap_to_pi(yaw - _ray_angle(u_center, cam2img, depth, 'yaw_to_alpha'))
