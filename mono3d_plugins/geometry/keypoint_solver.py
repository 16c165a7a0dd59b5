r"""The KM3D / RTM3D least-squares position of a box from its projected keypoints.

Keypoints, dims and yaw as in :mod:`~mono3d_plugins.geometry.keypoints`; ``cam2img`` is
mmdet3d's 3x3 ``K`` or 3x4 / 4x4 ``P``, padded to 4x4, with first three rows ``p_1, p_2,
p_3`` (:mod:`~mono3d_plugins.geometry.projection`).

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
"""
from typing import Optional, Tuple

import torch
from torch import Tensor

from .intrinsics import Cam2Img, cam2img_4x4
from .keypoints import NUM_BOX_KEYPOINTS, NUM_SOLVER_KEYPOINTS, keypoint_offsets

__all__ = ['DegenerateKeypointsError', 'keypoint_system', 'solve_center_from_keypoints']


class DegenerateKeypointsError(ValueError):
    """The keypoint system of some objects is rank-deficient or non-finite (named)."""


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
    a = torch.stack(rows_a, dim=2).reshape(n, 2 * NUM_SOLVER_KEYPOINTS, 3)
    b = torch.stack(rows_b, dim=2).reshape(n, 2 * NUM_SOLVER_KEYPOINTS)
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
    if keypoints_2d.ndim != 3 or keypoints_2d.shape[1] not in (NUM_SOLVER_KEYPOINTS,
                                                                NUM_BOX_KEYPOINTS) \
            or keypoints_2d.shape[2] != 2:
        raise ValueError('solve_center_from_keypoints: keypoints_2d must be (N, 9, 2), got '
                         f'{tuple(keypoints_2d.shape)}')
    keypoints_2d = keypoints_2d[:, :NUM_SOLVER_KEYPOINTS]
    n = keypoints_2d.shape[0]
    if tuple(dims.shape) != (n, 3) or tuple(yaw.shape) != (n, ):
        raise ValueError(f'solve_center_from_keypoints: {n} objects of keypoints but dims '
                         f'{tuple(dims.shape)} (want ({n}, 3)) and yaw {tuple(yaw.shape)} '
                         f'(want ({n},))')
    if weights is not None and tuple(weights.shape) != (n, NUM_SOLVER_KEYPOINTS):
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
