r"""The flat-ground model of the GAC3D ground guide (thesis Sec. 5.5, Fig. 5.18).

Model: a level camera (optical axis parallel to the ground, no roll) ``h_cam`` metres
above a flat ground, i.e. the ground plane is ``y = h_cam`` in the mmdet3d camera frame
(y down). Every image row below the horizon then sees the ground at one depth.

**Depth per row** (:func:`ground_depth_per_row`). With ``cam2img`` padded to 4x4 ``P`` in
the ``K [I | t]`` form of mmdet3d / KITTI (``P[1, 0] = P[2, 0] = 0``: the row does not
depend on ``x``), a ground point ``(x, h_cam, z)`` projects to the row

    v = (P11 h_cam + P12 z + P13) / (P21 h_cam + P22 z + P23)
      = (f_y h_cam + c_y z + P13) / (z + P23)            (K [I | t]: P21 = 0, P22 = 1)

and solving for ``z`` exactly:

    z(v) = (P11 h_cam + P13 - v (P21 h_cam + P23)) / (P22 v - P12)
         = (f_y h_cam + T_y - v P23) / (v - c_y),          T_y = P13.

For a 3x3 ``K`` (``T_y = P23 = 0``) this is ``f_y h_cam / (v - c_y)``; the thesis'
``(f_y h_cam + T_y) / (v - c_y)`` drops the ``v P23`` term, which changes ``z`` by
``v P23 / (v - c_y)`` (KITTI ``P2``: ``P23`` = 5 mm, 1-5 cm for the rows of cars); here
it is kept, so ``z(v)`` is exact for points on the plane. The horizon is the row
``v_h = P12 / P22`` (``c_y``). Rows below it (``P22 v - P12 > 0``) give ``z(v)`` clipped
to ``[0, max_depth]``; rows at or above the horizon, where the ray never meets the
ground, give ``max_depth`` (the farthest depth the guide trusts), so the result is
finite for every finite row (a NaN / inf row gives NaN: bad input stays visible).

**Camera height** (:func:`camera_height_from_extrinsics`). Given the rigid transform from
the camera to a z-up frame ``F`` (``cam2frame``; or its inverse ``frame2cam``) whose origin
lies ``h_0`` metres above the ground, the camera centre is ``c_F = cam2frame[:3, 3]``
(``= -R^-1 t`` for ``frame2cam = [R | t]``) and its height is

    h_cam = c_F,z + h_0.

nuScenes: ``cam2ego`` with ``h_0 = 0`` (the ego frame's origin is on the ground).
KITTI: ``frame2cam = lidar2cam`` with ``h_0 = 1.73`` (the Velodyne is 1.73 m above the
ground; KITTI's camera comes out at ~1.65-1.67 m).
"""
from typing import Optional, Union

import numpy as np
import torch
from torch import Tensor

from .intrinsics import Cam2Img, CameraInputError, camera_entries, per_leading

__all__ = ['camera_height_from_extrinsics', 'ground_depth_per_row']


def ground_depth_per_row(rows: Tensor, cam2img: Cam2Img, camera_height: Union[float, Tensor],
                         max_depth: float = 75.0) -> Tensor:
    """Depth ``z`` of the flat ground seen at pixel row ``v`` (module docstring).

    Args:
        rows: pixel rows ``v`` of any shape (in the image ``cam2img`` maps to).
        cam2img: one ``(3, 3)`` / ``(3, 4)`` / ``(4, 4)`` matrix for all rows, or a batch
            ``(B, r, c)`` paired with the leading dimension ``B`` of ``rows``.
        camera_height: metres above the ground: a float, a 0-d tensor, a ``(B,)`` tensor
            paired with the leading dimension of ``rows``, or a tensor of ``rows``' ndim
            (broadcast).
        max_depth: the clip; also the depth of rows at or above the horizon.

    Returns:
        Tensor: ``z`` of the broadcast shape of ``rows`` (and ``camera_height``), in
        ``[0, max_depth]`` for finite rows (NaN for non-finite rows); differentiable in
        ``rows`` and ``camera_height`` (zero gradient where clipped).
    """
    if not max_depth > 0:
        raise ValueError(f'ground_depth_per_row: max_depth must be positive, got {max_depth}')
    rows = torch.as_tensor(rows)
    if not rows.is_floating_point():
        rows = rows.float()
    p = camera_entries(cam2img, rows, 'ground_depth_per_row')
    h = torch.as_tensor(camera_height, dtype=rows.dtype, device=rows.device)
    h = per_leading(h, rows)
    num = p[..., 1, 1] * h + p[..., 1, 3] - rows * (p[..., 2, 1] * h + p[..., 2, 3])
    den = p[..., 2, 2] * rows - p[..., 1, 2]
    below = den > 0
    depth = num / torch.where(below, den, torch.ones_like(den))
    far = torch.full_like(depth, float(max_depth))
    depth = torch.where(below, depth.clamp(0.0, float(max_depth)), far)
    # a non-finite row is bad input, not a row above the horizon: keep it visible
    return torch.where(torch.isfinite(rows), depth, torch.full_like(depth, float('nan')))


def camera_height_from_extrinsics(cam2frame: Optional[Union[Tensor, np.ndarray]] = None,
                                  ground_height_of_frame_origin: Union[float, Tensor] = 0.0,
                                  *, frame2cam: Optional[Union[Tensor, np.ndarray]] = None,
                                  check_upright: bool = True,
                                  where: str = 'camera_height_from_extrinsics') -> Tensor:
    """Height of the camera centre above the ground from its extrinsics.

    Args:
        cam2frame: ``(4, 4)`` or ``(B, 4, 4)`` camera -> z-up frame (e.g. nuScenes
            ``cam2ego``, a ``cam2ground``). Give exactly one of ``cam2frame`` /
            ``frame2cam``.
        ground_height_of_frame_origin: ``h_0``, metres of the frame's origin above the
            ground (0 for nuScenes ego, 1.73 for the KITTI Velodyne); float or ``(B,)``.
        frame2cam: ``(4, 4)`` or ``(B, 4, 4)`` z-up frame -> camera (KITTI ``lidar2cam``);
            inverted exactly (``c = -R^-1 t``).
        check_upright: check that the camera's down axis (``y``) points down in the frame
            (its ``z`` component is below ``-0.5``, i.e. within 60 degrees of vertical);
            catches a transform given the wrong way round (``lidar2cam`` as ``cam2frame``).
        where: names the sample in error messages.

    Returns:
        Tensor: ``()`` or ``(B,)``, float64 for array input, else the input's dtype /
        device.

    Raises:
        CameraInputError: missing / malformed / non-finite matrices, a failed upright
        check.
    """
    if (cam2frame is None) == (frame2cam is None):
        raise CameraInputError(f'{where}: give exactly one of cam2frame and frame2cam')
    given = cam2frame if cam2frame is not None else frame2cam
    name = 'cam2frame' if cam2frame is not None else 'frame2cam'
    mat = given if isinstance(given, Tensor) else torch.as_tensor(
        np.asarray(given, dtype=np.float64))
    if not mat.is_floating_point():
        mat = mat.double()
    if mat.shape[-2:] != (4, 4) or mat.ndim not in (2, 3):
        raise CameraInputError(f'{where}: {name} must be (4, 4) or (B, 4, 4), got '
                               f'{tuple(mat.shape)}')
    if not bool(torch.isfinite(mat).all()):
        raise CameraInputError(f'{where}: {name} has non-finite entries')
    if cam2frame is not None:
        center = mat[..., :3, 3]
        down = mat[..., :3, 1]  # camera y axis in the frame
    else:
        rot, trans = mat[..., :3, :3], mat[..., :3, 3]
        center = -torch.linalg.solve(rot, trans[..., None])[..., 0]
        down = torch.linalg.solve(rot, torch.eye(3, dtype=mat.dtype, device=mat.device))[..., 1]
        # R^-1 e_y: the camera y axis expressed in the frame
    if check_upright:
        cos_down = -down[..., 2] / down.norm(dim=-1)
        if not bool((cos_down > 0.5).all()):
            raise CameraInputError(
                f'{where}: the camera y (down) axis is not pointing down in the frame of '
                f'{name} (cos to vertical {cos_down.tolist()}); is the transform the wrong '
                'way round (KITTI lidar2cam is frame2cam=) or the frame not z-up?')
    h0 = torch.as_tensor(ground_height_of_frame_origin, dtype=mat.dtype, device=mat.device)
    return center[..., 2] + h0
