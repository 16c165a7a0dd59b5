r"""3D box keypoints, their projection, and the KM3D / RTM3D least-squares position.

Conventions (mmdet3d camera frame: x right, y down, z forward). A box is
``(x, y, z, l, h, w, yaw)`` as in :class:`~mmdet3d.structures.CameraInstance3DBoxes`:
``(x, y, z)`` the *bottom* centre (origin ``(0.5, 1.0, 0.5)``), ``l`` along the box's x,
``h`` along y, ``w`` along z, and ``yaw`` (KITTI ``rotation_y``) a rotation about the
camera's y axis,

    R_y(yaw) = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]],   X_cam = R_y X_box + t.

The gravity centre is ``C = (x, y - h/2, z)``.

**Keypoints** (:func:`box3d_keypoints`, ``(N, 10, 3)``, the GAC3D / KM3D order): the 8
corners in :attr:`CameraInstance3DBoxes.corners` order, the gravity centre, and the
pseudo-contact point (the ground point under the centre). Relative to ``C`` the corners
are ``o_k = R_y (s_x l/2, s_y h/2, s_z w/2)`` with

    k    :   0   1   2   3   4   5   6   7
    s_x  :  -1  -1  -1  -1  +1  +1  +1  +1
    s_y  :  -1  -1  +1  +1  -1  -1  +1  +1      (-1: top face, y0; +1: bottom, y1)
    s_z  :  -1  +1  +1  -1  -1  +1  +1  -1

**Projection.** ``cam2img`` is mmdet3d's 3x3 ``K`` or 3x4 / 4x4 ``P`` (KITTI ``P2`` has
the translation column ``(f_x t_x, f_y t_y, t_z)``); every function pads it to 4x4 and
uses its first three rows ``p_1, p_2, p_3``: ``(u, v) = (p_1 . X~, p_2 . X~) / w`` with
``X~ = [X; 1]`` and the projective depth ``w = p_3 . X~`` (``= z`` for a 3x3 ``K``,
``z + t_z`` with KITTI's ``P2``).

**Position from keypoints** (:func:`solve_center_from_keypoints`; RTM3D Eq. 5, KM3D). With
dims and yaw known, keypoint ``j`` (8 corners and the centre, ``o_8 = 0``) is
``X_j = C + o_j`` and its pixel ``(u_j, v_j)`` gives two equations linear in ``C``:

    u_j (p_3 . [C + o_j; 1]) = p_1 . [C + o_j; 1]
    =>  (u_j p_3[:3] - p_1[:3]) . C = p_1 . [o_j; 1] - u_j p_3 . [o_j; 1]

and the same with ``(v_j, p_2)``. Each ``u`` row is divided by ``f_x = P[0, 0]`` and each
``v`` row by ``f_y = P[1, 1]``, so that ``A`` is in *normalised image coordinates*: for a
``K [I | t]`` camera the rows are

    A_u,j = [-1, 0, (u_j - c_x) / f_x],    A_v,j = [0, -1, (v_j - c_y) / f_y],

entries ``O(1)``, and a residual is ``w_j (u_j - u^_j) / f_x``, i.e. metres at the
keypoint's depth. ``A (N, 18, 3)``, ``b (N, 18)`` (rows ``u_0, v_0, u_1, v_1, ...``), and

    C = (A^T W A + Lambda)^-1 (A^T W b + theta)

with ``W`` the optional per-keypoint weights (on both rows of the keypoint) and the
optional ridge ``(Lambda, theta)`` — a prior ``Lambda (C - mu) = 0`` with
``theta = Lambda mu``. The ridge is defined in this normalisation (the GAC3D ground guide,
:class:`~mono3d_plugins.gac3d.ground_guide.GroundGuide`, relies on it). The solve is
``torch.linalg.solve``: differentiable in the keypoints, dims, yaw, weights and ridge.

Degenerate systems (rank-deficient ``A^T W A + Lambda``: all keypoints at one pixel, all
weights zero, non-finite input) are detected from the reciprocal condition number of the
Jacobi-equilibrated normal matrix; ``on_degenerate='raise'`` (default) raises
:class:`DegenerateKeypointsError` naming the objects, ``'nan'`` returns NaN rows for them
(for callers that filter with ``isfinite``). Objects behind the camera are *not* an error:
the equations hold for ``w < 0`` too, so the exact keypoints of a box behind the camera
return that box (with ``z < 0``); filter on the returned depth if that matters.

**Rotation.** :func:`alpha_to_yaw` / :func:`yaw_to_alpha`: ``yaw = alpha + theta_ray`` with
the ray angle ``theta_ray = atan2(x, z)`` of the object centre, estimated from the pixel
column ``u`` of the projected centre as ``atan2(u - c_x, f_x)``.
"""
import math
from typing import Optional, Sequence, Tuple, Union

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .intrinsics import CameraInputError, check_cam2img

__all__ = [
    'CENTER_INDEX', 'CONTACT_INDEX', 'DegenerateKeypointsError', 'NUM_BOX_KEYPOINTS',
    'alpha_to_yaw', 'box3d_keypoints', 'cam2img_4x4', 'keypoint_offsets', 'keypoint_system',
    'project_points', 'rotation_y_matrix', 'solve_center_from_keypoints', 'wrap_to_pi',
    'yaw_to_alpha'
]

#: keypoints of :func:`box3d_keypoints`: 8 corners, gravity centre, pseudo-contact point.
NUM_BOX_KEYPOINTS = 10
#: index of the gravity centre and of the pseudo-contact point in the keypoint order.
CENTER_INDEX, CONTACT_INDEX = 8, 9

# (s_x, s_y, s_z) of the 8 corners relative to the gravity centre (module docstring table):
# CameraInstance3DBoxes.corners order.
_CORNER_SIGNS = ((-1, -1, -1), (-1, -1, 1), (-1, 1, 1), (-1, 1, -1),
                 (1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1))

Cam2Img = Union[Tensor, np.ndarray, Sequence]


class DegenerateKeypointsError(ValueError):
    """The keypoint system of some objects is rank-deficient or non-finite (named)."""


# ---------------------------------------------------------------------------- helpers
def wrap_to_pi(angle: Tensor) -> Tensor:
    """Wrap angles to ``[-pi, pi)`` (differentiable, gradient 1)."""
    out = torch.remainder(angle + math.pi, 2 * math.pi) - math.pi
    # float rounding of remainder can land exactly on +pi
    return torch.where(out >= math.pi, out - 2 * math.pi, out)


def cam2img_4x4(cam2img: Cam2Img, num: Optional[int] = None, *,
                dtype: Optional[torch.dtype] = None,
                device: Optional[torch.device] = None,
                where: str = 'cam2img') -> Tensor:
    """``cam2img`` as a ``(B, 4, 4)`` tensor (3x3 / 3x4 padded as mmdet3d does).

    Args:
        cam2img: one matrix ``(3, 3)``, ``(3, 4)`` or ``(4, 4)``, or a batch ``(B, r, c)``
            of them; tensor (kept on its device, differentiable) or array / nested list.
        num: when given, the number of objects: ``B`` must be 1 (expanded) or ``num``.
        dtype, device: of the result (default: the tensor's own, or float32 / CPU).
        where: names the caller in error messages.

    Raises:
        CameraInputError: wrong shape, non-finite entries or ``f_x, f_y <= 0``.
        ValueError: ``B`` does not match ``num``.
    """
    if isinstance(cam2img, Tensor):
        mat = cam2img.to(dtype=dtype or (cam2img.dtype if cam2img.is_floating_point()
                                         else torch.float32),
                         device=device or cam2img.device)
        if mat.ndim == 2:
            mat = mat[None]
        if mat.ndim != 3 or tuple(mat.shape[-2:]) not in ((3, 3), (3, 4), (4, 4)):
            raise CameraInputError(
                f'{where}: cam2img must be (3, 3), (3, 4) or (4, 4), or a batch of them; '
                f'got shape {tuple(cam2img.shape)}')
        ok = torch.isfinite(mat).flatten(1).all(1) & (mat[:, 0, 0] > 0) & (mat[:, 1, 1] > 0)
        if mat.shape[0] and not bool(ok.all()):
            bad = torch.nonzero(~ok).flatten().tolist()
            raise CameraInputError(
                f'{where}: cam2img of objects/images {bad[:10]} has non-finite entries or a '
                f'non-positive focal length: {mat[bad[0]].tolist()}')
    else:
        arr = np.asarray(cam2img, dtype=np.float64)
        arrs = arr[None] if arr.ndim == 2 else arr
        if arrs.ndim != 3:
            raise CameraInputError(f'{where}: cam2img must be 2-D or 3-D, got shape {arr.shape}')
        arrs = np.stack([check_cam2img(m, where=f'{where}[{i}]') for i, m in enumerate(arrs)]) \
            if len(arrs) else arrs
        mat = torch.as_tensor(arrs, dtype=dtype or torch.float32, device=device)
    rows, cols = mat.shape[-2:]
    out = F.pad(mat, (0, 4 - cols, 0, 4 - rows))
    if rows == 3:
        corner = torch.zeros(4, 4, dtype=out.dtype, device=out.device)
        corner[3, 3] = 1
        out = out + corner
    if num is not None and out.shape[0] != num:
        if out.shape[0] != 1:
            raise ValueError(f'{where}: {out.shape[0]} cam2img matrices for {num} objects '
                             '(give 1 or one per object)')
        out = out.expand(num, 4, 4)
    return out


def _per_leading(value: Tensor, ref: Tensor) -> Tensor:
    """Reshape a per-image ``(B,)`` value to broadcast against the leading dim of ``ref``."""
    if value.ndim == 1 and ref.ndim > 1:
        return value.reshape(-1, *([1] * (ref.ndim - 1)))
    return value


def _camera_entries(cam2img: Cam2Img, ref: Tensor, where: str) -> Tensor:
    """``P (4, 4)`` entries broadcastable against ``ref``: shape ``(*lead, 4, 4)``.

    An unbatched matrix gives a plain ``(4, 4)``; a batch ``(B, r, c)`` pairs with the
    leading dimension of ``ref``.
    """
    batched = (cam2img.ndim if isinstance(cam2img, Tensor) else np.ndim(cam2img)) == 3
    mat = cam2img_4x4(cam2img, dtype=ref.dtype, device=ref.device, where=where)
    if not batched or (ref.ndim == 0 and mat.shape[0] == 1):
        return mat[0]
    if ref.ndim == 0 or (mat.shape[0] != 1 and ref.shape[0] not in (1, mat.shape[0])):
        raise ValueError(f'{where}: {mat.shape[0]} cam2img matrices do not match the leading '
                         f'dimension of an input of shape {tuple(ref.shape)}')
    return mat.reshape(mat.shape[0], *([1] * (ref.ndim - 1)), 4, 4)


def rotation_y_matrix(yaw: Tensor) -> Tensor:
    """``R_y(yaw)`` ``(..., 3, 3)``: rotation about the camera y axis (mmdet3d's yaw)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([torch.stack([c, zero, s], -1),
                        torch.stack([zero, one, zero], -1),
                        torch.stack([-s, zero, c], -1)], -2)


def keypoint_offsets(dims: Tensor, yaw: Tensor) -> Tensor:
    """Offsets ``o_j`` ``(N, 9, 3)`` of the 8 corners and the centre from the gravity centre.

    Args:
        dims: ``(N, 3)`` as ``(l, h, w)``.
        yaw: ``(N,)``.
    """
    signs = dims.new_tensor(_CORNER_SIGNS)  # (8, 3)
    local = 0.5 * dims[:, None, :] * signs[None]  # (N, 8, 3)
    corners = local @ rotation_y_matrix(yaw).transpose(-1, -2)
    return torch.cat([corners, torch.zeros_like(corners[:, :1])], dim=1)


# ---------------------------------------------------------------------------- keypoints
def box3d_keypoints(boxes: Tensor,
                    camera_height: Optional[Union[float, Tensor]] = None) -> Tensor:
    """The 10 GAC3D keypoints of 3D boxes in the camera frame.

    Args:
        boxes: ``(N, >= 7)`` ``(x, y, z, l, h, w, yaw, ...)`` with ``(x, y, z)`` the bottom
            centre (extra columns, e.g. velocity, are ignored), or a
            ``CameraInstance3DBoxes``.
        camera_height: ``None``, a float or an ``(N,)`` tensor. The pseudo-contact point is
            ``(x, camera_height, z)`` (the ground plane ``y = h_cam``: a flat ground
            ``h_cam`` below a level camera) when given, else the bottom centre
            ``(x, y, z)``.

    Returns:
        Tensor: ``(N, 10, 3)``: 8 corners (``CameraInstance3DBoxes.corners`` order), the
        gravity centre ``(x, y - h/2, z)``, the pseudo-contact point.
    """
    if hasattr(boxes, 'tensor'):
        boxes = boxes.tensor
    if boxes.ndim != 2 or boxes.shape[1] < 7:
        raise ValueError(f'box3d_keypoints: boxes must be (N, >=7), got {tuple(boxes.shape)}')
    bottom, dims, yaw = boxes[:, :3], boxes[:, 3:6], boxes[:, 6]
    center = bottom - torch.stack([torch.zeros_like(dims[:, 1]), 0.5 * dims[:, 1],
                                   torch.zeros_like(dims[:, 1])], dim=-1)
    points = center[:, None] + keypoint_offsets(dims, yaw)  # corners + centre
    if camera_height is None:
        contact = bottom
    else:
        ground_y = torch.as_tensor(camera_height, dtype=boxes.dtype, device=boxes.device)
        ground_y = torch.broadcast_to(ground_y, bottom[:, 1].shape)
        contact = torch.stack([bottom[:, 0], ground_y, bottom[:, 2]], dim=-1)
    return torch.cat([points, contact[:, None]], dim=1)


def project_points(points: Tensor, cam2img: Cam2Img, eps: float = 1e-6
                   ) -> Tuple[Tensor, Tensor]:
    """Project camera-frame points to pixels.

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


# ---------------------------------------------------------------------------- solver
def _ridge_terms(ridge, n: int, like: Tensor) -> Tuple[Tensor, Tensor]:
    lam, theta = ridge
    lam = torch.as_tensor(lam, dtype=like.dtype, device=like.device)
    # by ndim, not by shape: an (N, 3) diagonal with N = 3 is not a 3x3 matrix
    if lam.ndim == 3 and lam.shape[-2:] == (3, 3):
        pass
    elif lam.ndim in (1, 2) and lam.shape[-1] == 3:
        lam = torch.diag_embed(lam)
    else:
        raise ValueError(f'ridge Lambda must be (N, 3, 3) or the diagonals (N, 3), got '
                         f'{tuple(lam.shape)}')
    lam = torch.broadcast_to(lam, (n, 3, 3))
    if theta is None:
        theta = like.new_zeros(n, 3)
    theta = torch.broadcast_to(torch.as_tensor(theta, dtype=like.dtype, device=like.device),
                               (n, 3))
    return lam, theta


def keypoint_system(keypoints_2d: Tensor, dims: Tensor, yaw: Tensor, cam2img: Cam2Img
                    ) -> Tuple[Tensor, Tensor]:
    """The normalised linear system ``A C = b`` of :func:`solve_center_from_keypoints`.

    Returns:
        tuple: ``A (N, 18, 3)`` and ``b (N, 18)``, rows ``u_0, v_0, ..., u_8, v_8``, u rows
        divided by ``f_x``, v rows by ``f_y`` (module docstring).
    """
    n = keypoints_2d.shape[0]
    proj = cam2img_4x4(cam2img, n, dtype=keypoints_2d.dtype, device=keypoints_2d.device,
                       where='solve_center_from_keypoints')[:, :3]  # (N, 3, 4)
    offsets = keypoint_offsets(dims.to(keypoints_2d), yaw.to(keypoints_2d))  # (N, 9, 3)
    hom = torch.cat([offsets, torch.ones_like(offsets[..., :1])], dim=-1)  # (N, 9, 4)
    q = hom @ proj.transpose(-1, -2)  # (N, 9, 3): p_i . [o_j; 1]
    p3 = proj[:, None, 2, :3]  # (N, 1, 3)
    rows_a, rows_b = [], []
    for axis in (0, 1):  # u rows use p_1 and f_x, v rows p_2 and f_y
        coord = keypoints_2d[..., axis]  # (N, 9)
        focal = proj[:, axis, axis][:, None]  # (N, 1)
        rows_a.append((coord[..., None] * p3 - proj[:, None, axis, :3]) / focal[..., None])
        rows_b.append((q[..., axis] - coord * q[..., 2]) / focal)
    a = torch.stack(rows_a, dim=2).reshape(n, 18, 3)
    b = torch.stack(rows_b, dim=2).reshape(n, 18)
    return a, b


def solve_center_from_keypoints(keypoints_2d: Tensor, dims: Tensor, yaw: Tensor,
                                cam2img: Cam2Img, weights: Optional[Tensor] = None,
                                ridge: Optional[Tuple[Tensor, Optional[Tensor]]] = None,
                                *, rcond: Optional[float] = None,
                                on_degenerate: str = 'raise') -> Tensor:
    r"""Gravity centres from 9 projected keypoints, dims and yaw (linear least squares).

    ``C = (A^T W A + Lambda)^-1 (A^T W b + theta)`` with ``A``, ``b`` in normalised image
    coordinates (rows divided by ``f_x`` / ``f_y``; see the module docstring).

    Args:
        keypoints_2d: ``(N, 9, 2)`` pixels of the 8 corners (``CameraInstance3DBoxes``
            order) and the projected gravity centre, in the image ``cam2img`` maps to (the
            original image). A ``(N, 10, 2)`` input with the contact point is accepted; the
            10th point is ignored.
        dims: ``(N, 3)`` as ``(l, h, w)``.
        yaw: ``(N,)`` rotation about the camera y axis.
        cam2img: ``(3, 3)``, ``(3, 4)``, ``(4, 4)`` or ``(N or 1, r, c)``.
        weights: ``(N, 9)`` non-negative per-keypoint weights (both rows of a keypoint),
            default all 1.
        ridge: ``(Lambda, theta)``: ``Lambda`` ``(N, 3, 3)`` matrices or their diagonals
            ``(N, 3)`` (told apart by ndim: one matrix for all objects is ``(1, 3, 3)``, one
            diagonal ``(3,)``), ``theta`` ``(N, 3)`` (``None``: zero); broadcast over
            ``N``.
        rcond: a system is degenerate when the smallest / largest singular value of the
            Jacobi-equilibrated ``A^T W A + Lambda`` is below ``rcond`` (default
            ``10 * eps`` of the dtype: 1.2e-6 float32, 2.2e-15 float64: numerically
            singular; an exactly rank-deficient system computes to ~eps), when a diagonal
            entry is not positive, or when it is non-finite. Equilibration makes the test
            independent of the column scales (real boxes score 1e-3 .. 1e-1 at any
            depth).
        on_degenerate: ``'raise'`` (:class:`DegenerateKeypointsError` naming the objects)
            or ``'nan'`` (their rows are NaN, no gradient; the others are unaffected).

    Returns:
        Tensor: ``(N, 3)`` gravity centres, the dtype / device of ``keypoints_2d``.
    """
    if on_degenerate not in ('raise', 'nan'):
        raise ValueError(f"on_degenerate must be 'raise' or 'nan', got {on_degenerate!r}")
    if keypoints_2d.ndim != 3 or keypoints_2d.shape[1] not in (9, 10) \
            or keypoints_2d.shape[2] != 2:
        raise ValueError('solve_center_from_keypoints: keypoints_2d must be (N, 9, 2), got '
                         f'{tuple(keypoints_2d.shape)}')
    keypoints_2d = keypoints_2d[:, :9]
    n = keypoints_2d.shape[0]
    if tuple(dims.shape) != (n, 3) or tuple(yaw.shape) != (n, ):
        raise ValueError(f'solve_center_from_keypoints: {n} objects of keypoints but dims '
                         f'{tuple(dims.shape)} (want ({n}, 3)) and yaw {tuple(yaw.shape)} '
                         f'(want ({n},))')
    if weights is not None and tuple(weights.shape) != (n, 9):
        raise ValueError(f'solve_center_from_keypoints: weights must be ({n}, 9), got '
                         f'{tuple(weights.shape)}')
    dims, yaw = dims.to(keypoints_2d), yaw.to(keypoints_2d)
    # Non-finite inputs are zeroed (and the object flagged) before the differentiable
    # pass, so a NaN object gives no NaN gradient to anything (0 * NaN = NaN in backward).
    finite_in = (torch.isfinite(keypoints_2d).flatten(1).all(1) & torch.isfinite(dims).all(1)
                 & torch.isfinite(yaw))
    if weights is not None:
        weights = weights.to(keypoints_2d)
        finite_in = finite_in & torch.isfinite(weights).all(1)
    if n and not bool(finite_in.all()):
        keypoints_2d = torch.where(finite_in[:, None, None], keypoints_2d,
                                   torch.zeros_like(keypoints_2d))
        dims = torch.where(finite_in[:, None], dims, torch.ones_like(dims))
        yaw = torch.where(finite_in, yaw, torch.zeros_like(yaw))
        if weights is not None:
            weights = torch.where(finite_in[:, None], weights, torch.ones_like(weights))
    a, b = keypoint_system(keypoints_2d, dims, yaw, cam2img)
    if weights is None:
        wa, wb = a, b
    else:
        w = weights.repeat_interleave(2, dim=1)  # (N, 18)
        wa, wb = a * w[..., None], b * w
    normal = a.transpose(-1, -2) @ wa  # (N, 3, 3)
    rhs = (a.transpose(-1, -2) @ wb[..., None])[..., 0]  # (N, 3)
    if ridge is not None:
        lam, theta = _ridge_terms(ridge, n, a)
        normal = normal + lam
        rhs = rhs + theta
    if n == 0:
        return rhs
    with torch.no_grad():
        tol = rcond if rcond is not None else 10 * torch.finfo(a.dtype).eps
        finite = (finite_in & torch.isfinite(normal).flatten(1).all(1)
                  & torch.isfinite(rhs).all(1))
        diag = torch.diagonal(normal, dim1=-2, dim2=-1)
        positive = (diag > 0).all(1)
        scale = torch.where(finite[:, None] & (diag > 0), diag,
                            torch.ones_like(diag)).rsqrt()
        eye = torch.eye(3, dtype=normal.dtype, device=normal.device)
        equil = torch.where(finite[:, None, None], normal, eye)
        equil = equil * scale[:, :, None] * scale[:, None, :]
        sv = torch.linalg.svdvals(equil)
        degenerate = ~(finite & positive & (sv[:, -1] > tol * sv[:, 0]))
    if on_degenerate == 'raise':
        if bool(degenerate.any()):
            bad = torch.nonzero(degenerate).flatten().tolist()
            nonfinite = torch.nonzero(~finite).flatten().tolist()
            raise DegenerateKeypointsError(
                f'solve_center_from_keypoints: {len(bad)} of {n} objects have a rank-deficient '
                f'or non-finite keypoint system, indices {bad[:20]}'
                + (f' (non-finite input: {nonfinite[:20]})' if nonfinite else '')
                + '; the keypoints must spread over the image (not all at one pixel) with '
                'positive weights on them. Pass on_degenerate="nan" to get NaN rows instead.')
        return torch.linalg.solve(normal, rhs)
    normal = torch.where(degenerate[:, None, None], eye, normal)
    rhs = torch.where(degenerate[:, None], torch.zeros_like(rhs), rhs)
    center = torch.linalg.solve(normal, rhs)
    return torch.where(degenerate[:, None], torch.full_like(center, float('nan')), center)


# ---------------------------------------------------------------------------- rotation
def _ray_angle(u_center: Tensor, cam2img: Cam2Img, depth: Optional[Tensor],
               where: str) -> Tensor:
    p = _camera_entries(cam2img, u_center, where)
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
