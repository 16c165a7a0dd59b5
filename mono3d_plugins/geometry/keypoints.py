r"""3D box keypoints (GAC3D / KM3D order) and the gravity centre <-> bottom centre shift.

Conventions (mmdet3d camera frame: x right, y down, z forward). A box is
``(x, y, z, l, h, w, yaw)`` as in :class:`~mmdet3d.structures.CameraInstance3DBoxes`:
``(x, y, z)`` the *bottom* centre (origin ``(0.5, 1.0, 0.5)``), ``l`` along the box's x,
``h`` along y, ``w`` along z, and ``yaw`` (KITTI ``rotation_y``) a rotation about the
camera's y axis,

    R_y(yaw) = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]],   X_cam = R_y X_box + t.

The gravity centre is ``C = (x, y - h/2, z)`` (:func:`bottom_to_gravity_center`, and back
:func:`gravity_to_bottom_center`: the package's one definition of the shift).

**Keypoints** (:func:`box3d_keypoints`, ``(N, 10, 3)``, the GAC3D / KM3D order): the 8
corners in :attr:`CameraInstance3DBoxes.corners` order, the gravity centre
(:data:`CENTER_INDEX`), and the pseudo-contact point (the ground point under the centre,
:data:`CONTACT_INDEX`). Relative to ``C`` the corners are
``o_k = R_y (s_x l/2, s_y h/2, s_z w/2)`` with

    k    :   0   1   2   3   4   5   6   7
    s_x  :  -1  -1  -1  -1  +1  +1  +1  +1
    s_y  :  -1  -1  +1  +1  -1  -1  +1  +1      (-1: top face, y0; +1: bottom, y1)
    s_z  :  -1  +1  +1  -1  -1  +1  +1  -1

Their pixels: :func:`~mono3d_plugins.geometry.projection.project_points`; the position
from them: :mod:`~mono3d_plugins.geometry.keypoint_solver`.
"""
from typing import Optional, Union

import torch
from torch import Tensor

__all__ = ['CENTER_INDEX', 'CONTACT_INDEX', 'NUM_BOX_KEYPOINTS', 'NUM_SOLVER_KEYPOINTS',
           'bottom_to_gravity_center', 'box3d_keypoints', 'gravity_to_bottom_center',
           'keypoint_offsets', 'rotation_y_matrix']

#: keypoints of :func:`box3d_keypoints`: 8 corners, gravity centre, pseudo-contact point.
NUM_BOX_KEYPOINTS = 10
#: index of the gravity centre and of the pseudo-contact point in the keypoint order.
CENTER_INDEX, CONTACT_INDEX = 8, 9
#: the keypoints the least-squares position uses: the 8 corners and the centre.
NUM_SOLVER_KEYPOINTS = CENTER_INDEX + 1

# (s_x, s_y, s_z) of the 8 corners relative to the gravity centre (module docstring table):
# CameraInstance3DBoxes.corners order.
_CORNER_SIGNS = ((-1, -1, -1), (-1, -1, 1), (-1, 1, 1), (-1, 1, -1),
                 (1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1))


def _half_height_shift(dims: Tensor) -> Tensor:
    """``(N, 3)`` ``(0, h / 2, 0)`` of ``dims (N, 3)`` ``(l, h, w)``."""
    return torch.stack([torch.zeros_like(dims[:, 1]), 0.5 * dims[:, 1],
                        torch.zeros_like(dims[:, 1])], dim=-1)


def gravity_to_bottom_center(centers: Tensor, dims: Tensor) -> Tensor:
    """Gravity centres ``(N, 3)`` -> mmdet3d bottom centres: ``y + h / 2`` (``dims (l, h, w)``)."""
    return centers + _half_height_shift(dims)


def bottom_to_gravity_center(bottom: Tensor, dims: Tensor) -> Tensor:
    """mmdet3d bottom centres ``(N, 3)`` -> gravity centres: ``y - h / 2`` (``dims (l, h, w)``)."""
    return bottom - _half_height_shift(dims)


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
    center = bottom_to_gravity_center(bottom, dims)
    points = center[:, None] + keypoint_offsets(dims, yaw)  # corners + centre
    if camera_height is None:
        contact = bottom
    else:
        ground_y = torch.as_tensor(camera_height, dtype=boxes.dtype, device=boxes.device)
        ground_y = torch.broadcast_to(ground_y, bottom[:, 1].shape)
        contact = torch.stack([bottom[:, 0], ground_y, bottom[:, 2]], dim=-1)
    return torch.cat([points, contact[:, None]], dim=1)
