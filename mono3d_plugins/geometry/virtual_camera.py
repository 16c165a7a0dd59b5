"""The IPD3D virtual camera: the image-plane affine that sets the focal length to ``Phi``.

IPD3D (paper Sec. III-B) normalises every camera to a *virtual camera* of focal
length ``Phi`` (1000 on nuScenes, Sec. IV-B c) by scaling the image plane by

    s_x = Phi / f_x,   s_y = Phi / f_y                                     (Sec. III-B 2)

about a centre ``c = (c_x, c_y)``. As a 3x3 affine acting on homogeneous pixel
coordinates ``p = (u, v, 1)`` (original pixel -> virtual pixel)::

        | s_x  0    (1 - s_x) c_x |
    A = | 0    s_y  (1 - s_y) c_y |,        K_virtual = A K.
        | 0    0    1             |

Because the last row of ``A`` is ``(0, 0, 1)``, the pinhole model (Eq. 1)
``z p = K P`` gives ``z (A p) = (A K) P``: a 3D point projects with ``K_virtual``
exactly where ``A`` moves its projection with ``K``, for any centre. With
``c`` the principal point, ``K_virtual`` keeps the principal point and has focal
lengths ``(Phi, Phi)``; with the paper's image centre it also moves the
principal point, ``c' = c + s (c_pp - c)``. Depths are unchanged (the third
row of the projection is untouched), so 3D boxes are the same in both cameras.

Pixel convention: the package's one, stated in :mod:`mono3d_plugins.geometry.projection`
(pixel centres at ``i + 0.5``; an image of width ``W`` spans ``[0, W]``).

``cam2img`` may be mmdet3d's 3x3 intrinsics or its 3x4 / 4x4 projection
``P = K [R | t]`` (KITTI's ``P2``): ``A`` acts on its first three rows and the
fourth row of a 4x4 matrix is kept. The focal lengths are ``P[0, 0]`` and
``P[1, 1]``, the principal point ``(P[0, 2], P[1, 2])``.
"""
from typing import Optional, Sequence, Tuple, Union

import numpy as np
import torch

from .intrinsics import CameraInputError, check_cam2img_batch, sample_name

Array = Union[np.ndarray, torch.Tensor]


def _check_scales(scales: np.ndarray, scale_limits: Optional[Sequence[float]],
                  virtual_focal: np.ndarray, where: str) -> None:
    """Raise naming the first sample whose ``s_x`` or ``s_y`` lies outside ``scale_limits``."""
    if scale_limits is None:
        return
    low, high = scale_limits
    batch_shape = scales.shape[:-1]
    flat = scales.reshape(-1, 2)
    bad = np.flatnonzero(~((flat >= low) & (flat <= high)).all(axis=1))
    if bad.size:
        i = int(bad[0])
        phi = float(np.broadcast_to(virtual_focal, batch_shape).reshape(-1)[i])
        sx, sy = flat[i]
        raise CameraInputError(
            f'{sample_name(where, np.unravel_index(i, batch_shape) if batch_shape else None)}: '
            'the virtual-camera scale '
            f'(s_x, s_y) = ({sx:.4g}, {sy:.4g}) = virtual_focal / (f_x, f_y) with '
            f'virtual_focal = {phi:g}, (f_x, f_y) = ({phi / sx:.6g}, {phi / sy:.6g}) lies '
            f'outside scale_limits [{low}, {high}]; widen scale_limits or change '
            'virtual_focal')


def _check_virtual_focal(virtual_focal: np.ndarray) -> None:
    if not (np.isfinite(virtual_focal).all() and (virtual_focal > 0).all()):
        raise ValueError(f'virtual_focal must be finite and positive, got {virtual_focal}')


def _check_center(center: np.ndarray, where: str) -> None:
    if center.shape[-1:] != (2,):
        raise ValueError(f'{where}: center must have shape (..., 2), got {center.shape}')
    if not np.isfinite(center).all():
        raise CameraInputError(f'{where}: center has non-finite entries: {center.tolist()}')


def _virtual_camera_numpy(cam2img, virtual_focal, center, scale_limits, where):
    mat = np.asarray(cam2img, dtype=np.float64)
    check_cam2img_batch(mat, where=where)
    phi = np.asarray(virtual_focal, dtype=np.float64)
    _check_virtual_focal(phi)
    scales = np.stack(np.broadcast_arrays(phi / mat[..., 0, 0], phi / mat[..., 1, 1]), axis=-1)
    _check_scales(scales, scale_limits, phi, where)
    if center is None:
        ctr = mat[..., :2, 2]
    else:
        ctr = np.asarray(center, dtype=np.float64)
        _check_center(ctr, where)
    scales, ctr = np.broadcast_arrays(scales, ctr)
    affine = np.zeros(scales.shape[:-1] + (3, 3))
    affine[..., 0, 0] = scales[..., 0]
    affine[..., 1, 1] = scales[..., 1]
    affine[..., :2, 2] = (1.0 - scales) * ctr
    affine[..., 2, 2] = 1.0
    virtual = np.array(np.broadcast_to(mat, affine.shape[:-2] + mat.shape[-2:]))
    virtual[..., :3, :] = affine @ mat[..., :3, :]
    return affine, virtual


def _virtual_camera_torch(cam2img, virtual_focal, center, scale_limits, where):
    mat = cam2img if cam2img.is_floating_point() else cam2img.to(torch.get_default_dtype())
    check_cam2img_batch(mat, where=where)
    phi = torch.as_tensor(virtual_focal, dtype=mat.dtype, device=mat.device)
    _check_virtual_focal(phi.detach().cpu().numpy())
    sx = phi / mat[..., 0, 0]
    sy = phi / mat[..., 1, 1]
    sx, sy = torch.broadcast_tensors(sx, sy)
    _check_scales(torch.stack([sx, sy], dim=-1).detach().cpu().numpy(), scale_limits,
                  phi.detach().cpu().numpy(), where)
    if center is None:
        cx, cy = mat[..., 0, 2], mat[..., 1, 2]
    else:
        ctr = torch.as_tensor(center, dtype=mat.dtype, device=mat.device)
        _check_center(ctr.detach().cpu().numpy(), where)
        cx, cy = ctr[..., 0], ctr[..., 1]
    sx, sy, cx, cy = torch.broadcast_tensors(sx, sy, cx, cy)
    zero, one = torch.zeros_like(sx), torch.ones_like(sx)
    affine = torch.stack([
        torch.stack([sx, zero, (1.0 - sx) * cx], dim=-1),
        torch.stack([zero, sy, (1.0 - sy) * cy], dim=-1),
        torch.stack([zero, zero, one], dim=-1)], dim=-2)
    mat = mat.expand(affine.shape[:-2] + mat.shape[-2:])
    virtual = torch.cat([affine @ mat[..., :3, :], mat[..., 3:, :]], dim=-2)
    return affine, virtual


def virtual_camera(cam2img: Union[Array, list], virtual_focal: Union[float, Array] = 1000.0,
                   center: Optional[Union[Array, Sequence[float]]] = None, *,
                   scale_limits: Optional[Sequence[float]] = None,
                   where: str = 'cam2img') -> Tuple[Array, Array]:
    """The IPD3D image-plane affine and the virtual camera (paper Sec. III-B, Eq. 1 and 3).

    Args:
        cam2img: intrinsics / projection of shape ``(..., 3, 3)``, ``(..., 3, 4)``
            or ``(..., 4, 4)``; numpy (or nested lists) or torch.
        virtual_focal: ``Phi``, the virtual focal length in pixels of the
            ``cam2img`` frame; a scalar or an array broadcastable to ``(...)``.
        center: ``(..., 2)`` centre ``(c_x, c_y)`` of the scaling in pixels of the
            ``cam2img`` frame; ``None`` (default) scales about the principal point.
            The paper's image centre is ``(W / 2, H / 2)`` for an image of size
            ``W x H`` (see the module docstring for the pixel convention).
        scale_limits: optional ``(low, high)``; a sample with ``s_x`` or ``s_y``
            outside ``[low, high]`` raises :class:`CameraInputError`.
        where: names the input in error messages (batched inputs add the index).

    Returns:
        tuple: ``A`` of shape ``(..., 3, 3)`` mapping original pixels to virtual
        pixels, and ``K_virtual = A @ cam2img`` (first three rows; of
        ``cam2img``'s shape). numpy in -> float64 numpy out; torch in -> torch
        out, differentiable with respect to ``cam2img`` and ``center``.

    Raises:
        CameraInputError: naming the sample, for a wrong shape, non-finite
            entries, a non-positive focal length or a scale outside the limits.
    """
    if isinstance(cam2img, torch.Tensor):
        return _virtual_camera_torch(cam2img, virtual_focal, center, scale_limits, where)
    return _virtual_camera_numpy(cam2img, virtual_focal, center, scale_limits, where)


def apply_affine(affine: Array, points: Array) -> Array:
    """Apply ``(..., 3, 3)`` affines to ``(..., N, 2)`` pixel coordinates (numpy or torch)."""
    if isinstance(points, torch.Tensor):
        linear = affine[..., :2, :2].transpose(-1, -2)
    else:
        linear = np.swapaxes(affine[..., :2, :2], -1, -2)
    return points @ linear + affine[..., None, :2, 2]


def warp_instances_2d(affine: Array, img_shape: Sequence[int], bboxes: Optional[Array] = None,
                      centers: Optional[Array] = None):
    """Move 2D boxes and projected centres by an image-plane affine and decide which to keep.

    Boxes ``(N, 4)`` as ``(x1, y1, x2, y2)`` become the bounding box of their
    four moved corners, clipped to ``[0, W] x [0, H]`` (mmdet's clip). An
    instance is dropped when its clipped box is empty, or when its centre was
    inside the image (``0 < u < W``, ``0 < v < H``, the test ``AffineResize``
    applies) and the affine moves it outside: centre-based heads (SMOKE, FCOS3D)
    would otherwise put its target on the wrong cell; instances whose centre
    was outside already (truncated objects) are kept as upstream keeps them.

    Args:
        affine: ``(3, 3)`` affine (numpy or torch, matching the inputs).
        img_shape: ``(H, W, ...)`` of the image after the affine.
        bboxes: optional ``(N, 4)`` boxes.
        centers: optional ``(N, 2)`` projected 3D centres.

    Returns:
        tuple: ``(bboxes, centers, keep)``: the moved boxes / centres (``None``
        where not given; all ``N`` instances, not yet filtered) and the boolean
        ``(N,)`` keep mask.
    """
    height, width = float(img_shape[0]), float(img_shape[1])
    ref = bboxes if bboxes is not None else centers
    if isinstance(ref, torch.Tensor):
        lib = torch
        affine = torch.as_tensor(affine, dtype=ref.dtype, device=ref.device)
        keep = torch.ones(len(ref), dtype=torch.bool, device=ref.device)
    else:
        lib = np
        keep = np.ones(len(ref), dtype=bool)

    def inside(points):
        return ((points[:, 0] > 0) & (points[:, 0] < width) &
                (points[:, 1] > 0) & (points[:, 1] < height))

    new_bboxes = new_centers = None
    if bboxes is not None:
        x1, y1, x2, y2 = (bboxes[:, i] for i in range(4))
        corners = lib.stack([lib.stack([x1, y1], -1), lib.stack([x2, y1], -1),
                             lib.stack([x1, y2], -1), lib.stack([x2, y2], -1)], 1)
        moved = apply_affine(affine, corners)
        low, high = moved.min(1), moved.max(1)
        if lib is torch:
            low, high = low.values, high.values
        xs = lib.stack([low[:, 0], high[:, 0]], -1).clip(0, width)
        ys = lib.stack([low[:, 1], high[:, 1]], -1).clip(0, height)
        new_bboxes = lib.stack([xs[:, 0], ys[:, 0], xs[:, 1], ys[:, 1]], -1)
        keep &= (new_bboxes[:, 2] > new_bboxes[:, 0]) & (new_bboxes[:, 3] > new_bboxes[:, 1])
    if centers is not None:
        new_centers = apply_affine(affine, centers)
        keep &= ~(inside(centers) & ~inside(new_centers))
    return new_bboxes, new_centers, keep


def input_frame(trans_mat: Optional[Array], input_shape: Sequence[int],
                feat_size: Sequence[int]) -> np.ndarray:
    """``T_in``: the ``cam2img`` frame -> network-input pixels, ``T_in = D_0^-1 T_0``.

    In SMOKE-style pipelines ``cam2img`` stays in original-image pixels and
    ``AffineResize`` stores ``trans_mat = T_0``, the affine original image ->
    level-0 feature map; ``D_0 = diag(W_0 / W_in, H_0 / H_in, 1)`` is the
    network input -> level-0 map scaling (exact in the pixel convention of this
    module). IPD3D moves 2D quantities of the network input (ground-truth boxes
    and centres, predicted 2D boxes) with ``A_in = T_in A T_in^-1``.

    Args:
        trans_mat: ``T_0`` of shape (3, 3), a per-level ``(L, 3, 3)`` stack (its
            first level is used) or None (``cam2img`` already in input pixels, as
            after ``Resize3D``).
        input_shape: ``(H_in, W_in, ...)`` of the network input
            (``batch_input_shape`` or ``pad_shape``).
        feat_size: ``(H_0, W_0)`` of the level-0 feature map.

    Returns:
        np.ndarray: float64 (3, 3) ``T_in``; the identity without ``trans_mat``.
    """
    if trans_mat is None:
        return np.eye(3)
    trans_mat = np.asarray(trans_mat, dtype=np.float64)
    if trans_mat.ndim == 3:
        trans_mat = trans_mat[0]
    in_h, in_w = input_shape[:2]
    feat_h, feat_w = feat_size
    return np.diag([in_w / feat_w, in_h / feat_h, 1.0]) @ trans_mat


__all__ = ['apply_affine', 'input_frame', 'virtual_camera', 'warp_instances_2d']
