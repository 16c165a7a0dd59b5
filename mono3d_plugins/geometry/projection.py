r"""Projection and back-projection: camera-frame points <-> pixels and depth.

**Pixel convention** (the package's one convention; every module that maps between
pixels and arrays follows it or says how it converts): image coordinates are continuous,
``u`` to the right and ``v`` down; pixel ``(i, j)`` (column ``i``, row ``j``, array index
``[j, i]``) covers ``[i, i + 1) x [j, j + 1)`` and its centre is ``(i + 0.5, j + 0.5)``;
an image of width ``W`` spans ``[0, W]``. The point ``(u, v)`` lies in pixel
``(floor(u), floor(v))``. ``cam2img`` maps to these coordinates: it is the convention of
mmdet's flip (``u -> W - u``), of mmdet3d's ``RandomFlip3D`` on ``cam2img``
(``c_x -> W - c_x``), of 2D boxes (``[0, W]``) and of ``grid_sample(align_corners=False)``;
a stride-``R`` feature map of it is exactly ``u / R``. OpenCV (``cv2.warpAffine``, hence
upstream ``AffineResize``) indexes pixel centres at integers instead: its coordinate is
``u - 0.5``, so an OpenCV affine ``M`` acts on these coordinates as ``S M S^-1`` with ``S``
the shift by ``+0.5`` (:data:`OPENCV_TO_CONTINUOUS`).

**Projection** (:func:`points_to_pixels`). ``cam2img`` is mmdet3d's 3x3 ``K`` or 3x4 / 4x4
``P`` (KITTI ``P2`` has the translation column ``(f_x t_x, f_y t_y, t_z)``), padded to 4x4;
with its first three rows ``p_1, p_2, p_3`` and ``X~ = [X; 1]``:

    (u, v) = (p_1 . X~, p_2 . X~) / w,     w = p_3 . X~

the projective depth ``w`` (``= z`` for a 3x3 ``K`` or any ``P`` whose third row is
``(0, 0, 1, 0)``; ``z + t_z`` with KITTI's ``P2``, ``t_z`` = 2.7 mm).

**Back-projection** (:func:`pixels_to_points`): the exact inverse. With
``P_3 = [p_1; p_2; p_3][:, :3]`` (invertible for any real camera) and ``p_4`` the last
column of the first three rows,

    X = P_3^-1 ((u w, v w, w) - p_4),

so ``points_to_pixels(pixels_to_points(uv, w)) = (uv, w)`` and the reverse, up to rounding.
:func:`depth_to_points` back-projects a depth map at its pixel centres ``(i + 0.5, j + 0.5)``
(depth = ``w``, the camera ``z`` of a 3x3 ``K``): ``(B, H, W) -> (B, H, W, 3)``, with
non-finite or non-positive depths masked.

**Where the pixel convention is not (yet) followed**: upstream ``AffineResize`` warps the
image with OpenCV and moves the labels with the same matrix, a half-pixel ``(s - 1) / 2``
disagreement of upstream's that the GAC3D depth maps follow on purpose (they must stay
aligned with the image: :mod:`mono3d_plugins.geometry.depth_raster`); the synthetic renderer
casts its rays through ``(i - c_x) / f_x`` and
:func:`~mono3d_plugins.geometry.depth_raster.points_to_depth_map` puts a point at
``(round(u), round(v))``, i.e. both read ``cam2img`` with OpenCV's integer centres (a
0.5 px shift against this convention, kept because changing it changes every rendered
world and stored map).
"""
from typing import Optional, Tuple

import numpy as np
import torch
from torch import Tensor

from .intrinsics import Cam2Img, cam2img_4x4, camera_entries

__all__ = ['OPENCV_TO_CONTINUOUS', 'depth_to_points', 'pixel_centers', 'pixels_to_points',
           'points_to_pixels', 'project_points']

#: ``S``: OpenCV pixel coordinates (centres at integers) -> the package's (centres at
#: ``i + 0.5``); an OpenCV affine ``M`` is ``S M S^-1`` here.
OPENCV_TO_CONTINUOUS = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])


def project_points(points: Tensor, cam2img: Cam2Img, eps: float = 1e-6
                   ) -> Tuple[Tensor, Tensor]:
    """Project camera-frame points of ``N`` objects / images, one camera each, to pixels.

    Args:
        points: ``(N, P, 3)``.
        cam2img: ``(3, 3)``, ``(3, 4)``, ``(4, 4)`` or ``(N or 1, r, c)``.
        eps: ``|w| < eps`` is replaced by ``eps`` with the sign of ``w`` (``+`` for 0) in
            the division, so points on the camera plane give large finite pixels, never
            inf / NaN.

    Returns:
        tuple: pixels ``(N, P, 2)`` and the projective depth ``w = p_3 . [X; 1]``
        ``(N, P)`` (``z`` for a 3x3 ``K``). Points with ``w <= 0`` are behind the camera;
        their pixels are the (mirrored) algebraic projection: mask them with ``w``.
    """
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f'project_points: points must be (N, P, 3), got {tuple(points.shape)}')
    proj = cam2img_4x4(cam2img, points.shape[0], dtype=points.dtype, device=points.device,
                       where='project_points')[:, :3]  # (N, 3, 4)
    hom = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)
    img = hom @ proj.transpose(-1, -2)  # (N, P, 3)
    depth = img[..., 2]
    sign = torch.where(depth < 0, -torch.ones_like(depth), torch.ones_like(depth))
    safe = torch.where(depth.abs() < eps, sign * eps, depth)
    return img[..., :2] / safe[..., None], depth


def _batch_of(cam2img: Cam2Img) -> Optional[int]:
    """``B`` of a batched ``(B, r, c)`` ``cam2img``, ``None`` for one matrix."""
    shape = cam2img.shape if isinstance(cam2img, Tensor) else np.shape(cam2img)
    return shape[0] if len(shape) == 3 else None


def points_to_pixels(points: Tensor, cam2img: Cam2Img, eps: float = 1e-6
                     ) -> Tuple[Tensor, Tensor]:
    """Project camera-frame points of any batch shape to pixels (module docstring).

    Args:
        points: ``(..., 3)``.
        cam2img: one ``(3, 3)`` / ``(3, 4)`` / ``(4, 4)`` matrix for all points, or a batch
            ``(B, r, c)`` paired with the leading dimension ``B`` of ``points``
            (``(B, ..., 3)``).
        eps: the guard of :func:`project_points` for ``|w| < eps``.

    Returns:
        tuple: pixels ``(..., 2)`` and projective depths ``w`` ``(...)``.
    """
    if points.shape[-1] != 3:
        raise ValueError(f'points_to_pixels: points must be (..., 3), got {tuple(points.shape)}')
    batch = _batch_of(cam2img)
    if batch is None or batch == 1:
        flat = points.reshape(1, -1, 3)
    else:
        if points.ndim < 2 or points.shape[0] != batch:
            raise ValueError(f'points_to_pixels: {batch} cam2img matrices for points of shape '
                             f'{tuple(points.shape)} (the leading dimension must be {batch})')
        flat = points.reshape(batch, -1, 3)
    uv, depth = project_points(flat, cam2img, eps)
    return uv.reshape(*points.shape[:-1], 2), depth.reshape(points.shape[:-1])


def pixels_to_points(pixels: Tensor, depth: Tensor, cam2img: Cam2Img) -> Tensor:
    """Back-project pixels with their projective depth ``w`` (inverse of :func:`points_to_pixels`).

    Args:
        pixels: ``(..., 2)`` ``(u, v)`` in the pixel convention of the module docstring.
        depth: ``(...)`` projective depth ``w`` (camera ``z`` for a 3x3 ``K``).
        cam2img: one matrix, or ``(B, r, c)`` paired with the leading dimension of
            ``depth``.

    Returns:
        Tensor: ``(..., 3)`` camera-frame points ``X = P_3^-1 ((u w, v w, w) - p_4)``.
    """
    if pixels.shape[-1] != 2 or tuple(pixels.shape[:-1]) != tuple(depth.shape):
        raise ValueError(f'pixels_to_points: pixels (..., 2) and depth (...) must match, got '
                         f'{tuple(pixels.shape)} and {tuple(depth.shape)}')
    p = camera_entries(cam2img, depth, 'pixels_to_points')  # (4, 4) or (B, 1.., 4, 4)
    scaled = torch.stack([pixels[..., 0] * depth, pixels[..., 1] * depth, depth], dim=-1)
    rhs = scaled - p[..., :3, 3]
    return (torch.linalg.inv(p[..., :3, :3]) @ rhs[..., None])[..., 0]


def pixel_centers(height: int, width: int, *, dtype: torch.dtype = torch.float32,
                  device: Optional[torch.device] = None) -> Tensor:
    """``(H, W, 2)`` centres ``(u, v) = (i + 0.5, j + 0.5)`` of the pixels ``[j, i]``."""
    cols = torch.arange(width, dtype=dtype, device=device) + 0.5
    rows = torch.arange(height, dtype=dtype, device=device) + 0.5
    v, u = torch.meshgrid(rows, cols, indexing='ij')
    return torch.stack([u, v], dim=-1)


def depth_to_points(depth: Tensor, cam2img: Cam2Img) -> Tuple[Tensor, Tensor]:
    """Back-project depth maps at their pixel centres to camera-frame points (pseudo-LiDAR).

    PRT (Jing et al., Eq. 3) for a 3x3 ``K``: ``z = d(u, v)``, ``x = (u - c_x) z / f_x``,
    ``y = (v - c_y) z / f_y``, at ``(u, v) = (i + 0.5, j + 0.5)``; a 3x4 / 4x4 ``P`` is
    inverted exactly (:func:`pixels_to_points`, ``d`` = the projective depth ``w``).

    Args:
        depth: ``(B, H, W)`` (or ``(H, W)``) depth ``w`` per pixel (camera ``z`` for a 3x3
            ``K``), metres; non-finite or ``<= 0`` values are invalid.
        cam2img: one matrix for every map, or ``(B, r, c)`` one per map.

    Returns:
        tuple: points ``(B, H, W, 3)`` (``(H, W, 3)`` for a 2-D ``depth``), zero where
        invalid (finite everywhere, so gradients stay finite), and the validity mask
        ``(B, H, W)``. ``points_to_pixels`` of a valid point returns its pixel centre
        ``(i + 0.5, j + 0.5)`` and its depth.
    """
    if depth.ndim not in (2, 3):
        raise ValueError(f'depth_to_points: depth must be (B, H, W) or (H, W), got '
                         f'{tuple(depth.shape)}')
    if not depth.is_floating_point():
        depth = depth.float()
    valid = torch.isfinite(depth) & (depth > 0)
    safe = torch.where(valid, depth, torch.ones_like(depth))
    grid = pixel_centers(depth.shape[-2], depth.shape[-1], dtype=depth.dtype,
                         device=depth.device).expand(*depth.shape, 2)
    points = pixels_to_points(grid, safe, cam2img)
    return torch.where(valid[..., None], points, torch.zeros_like(points)), valid
