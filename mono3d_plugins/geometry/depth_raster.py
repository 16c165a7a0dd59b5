"""Depth maps as rasters: LiDAR points -> a sparse map, nearest-wins splatting, affine warps.

numpy, ``(H, W)`` float32 maps in metres with 0 = no depth. Pixel indices here are
OpenCV's (integer coordinates are pixel centres, as in ``cv2.warpAffine``), because the maps
must stay aligned with images that upstream warps with OpenCV; in the package's continuous
convention (:mod:`mono3d_plugins.geometry.projection`, centres at ``i + 0.5``) the index of a
point ``p`` is ``floor(p + 0.5)``, i.e. these functions read every coordinate half a pixel
to the right of / below the package's (see "Where the pixel convention is not (yet)
followed" there).

- :func:`points_to_depth_map`: ``uvw = lidar2img[:3] @ (x, y, z, 1)``, the pixel
  ``(round(v / w), round(u / w))``, the depth ``w``.
- :func:`splat_depth`: ``(row, col, depth)`` triples into a map, the smallest depth wins a
  pixel, nothing is interpolated or duplicated.
- :func:`warp_depth`: a map through an image affine: dense maps by OpenCV nearest neighbour
  (the image's own sampling positions, never averaging depths across an object boundary),
  sparse maps *forward*: every valid pixel ``p`` moves to ``round(M p)``.
"""
from typing import Optional, Tuple

import cv2
import numpy as np

__all__ = ['points_to_depth_map', 'splat_depth', 'warp_depth']


def points_to_depth_map(points: np.ndarray, lidar2img: np.ndarray, height: int, width: int,
                        min_depth: float = 0.1, max_depth: Optional[float] = None
                        ) -> Tuple[np.ndarray, np.ndarray]:
    """Project LiDAR points into a sparse depth map (nearest point wins a pixel).

    ``uvw = lidar2img[:3] @ (x, y, z, 1)``; the depth is ``w`` (the camera z for a KITTI
    ``P2`` or any ``K [R | t]``), the pixel ``(round(v/w), round(u/w))`` (OpenCV indices,
    module docstring). Points with depth ``<= min_depth`` (behind or on the camera), above
    ``max_depth`` or outside the image are dropped.

    Args:
        points: ``(N, >= 3)`` LiDAR-frame points (extra columns ignored).
        lidar2img: ``(3, 4)`` or ``(4, 4)``.
        height, width: of the map.

    Returns:
        ``(depth_map, pixels)``: float32 (H, W) map (0 = no point) and the
        (N, 3) float64 ``(row, col, depth)`` of the kept points before the
        nearest-wins reduction.
    """
    pts = np.asarray(points, dtype=np.float64)[:, :3]
    mat = np.asarray(lidar2img, dtype=np.float64)
    if mat.shape not in ((3, 4), (4, 4)):
        raise ValueError(f'lidar2img must be (3, 4) or (4, 4), got {mat.shape}')
    uvw = pts @ mat[:3, :3].T + mat[:3, 3]
    depth = uvw[:, 2]
    keep = np.isfinite(uvw).all(1) & (depth > min_depth)
    if max_depth is not None:
        keep &= depth <= max_depth
    uvw, depth = uvw[keep], depth[keep]
    cols = np.round(uvw[:, 0] / depth)
    rows = np.round(uvw[:, 1] / depth)
    inside = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    pixels = np.stack([rows[inside], cols[inside], depth[inside]], 1)
    return splat_depth(pixels, height, width), pixels


def splat_depth(pixels: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) float32 map from (N, 3) ``(row, col, depth)``; the smallest depth wins a pixel."""
    out = np.zeros((height, width), np.float32)
    if len(pixels) == 0:
        return out
    flat = pixels[:, 0].astype(np.int64) * width + pixels[:, 1].astype(np.int64)
    order = np.lexsort((pixels[:, 2], flat))
    flat, depth = flat[order], pixels[order, 2]
    first = np.ones(len(flat), bool)
    first[1:] = flat[1:] != flat[:-1]
    out.reshape(-1)[flat[first]] = depth[first]
    return out


def warp_depth(depth: np.ndarray, matrix: np.ndarray, size: Tuple[int, int],
               sparse: bool) -> np.ndarray:
    """Warp a depth map by the (2|3, 3) OpenCV image affine ``matrix`` into ``size = (W, H)``.

    Dense: ``cv2.warpAffine`` nearest neighbour (the image's sampling positions,
    rounded). Sparse: every valid pixel ``p`` goes to ``round(matrix @ p)``,
    nearest depth wins (see :func:`splat_depth`).
    """
    width, height = int(size[0]), int(size[1])
    matrix = np.asarray(matrix, dtype=np.float64)[:2]
    if not sparse:
        return cv2.warpAffine(depth, matrix, (width, height), flags=cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    rows, cols = np.nonzero(depth > 0)
    dst = np.stack([cols, rows, np.ones_like(cols)], 1).astype(np.float64) @ matrix.T
    new_cols, new_rows = np.round(dst[:, 0]), np.round(dst[:, 1])
    inside = (new_cols >= 0) & (new_cols < width) & (new_rows >= 0) & (new_rows < height)
    pixels = np.stack([new_rows[inside], new_cols[inside],
                       depth[rows[inside], cols[inside]].astype(np.float64)], 1)
    return splat_depth(pixels, height, width)
