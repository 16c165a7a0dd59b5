"""CPU path of mmcv's ``nms3d`` / ``nms3d_normal`` (BEV NMS of ``(N, 7)`` 3D boxes).

Why
    mmdet3d's ``ImVoxelHead`` (ImVoxelNet, indoor; also ``FCAF3DHead``) suppresses its
    per-class predictions with ``mmcv.ops.nms3d`` (boxes with a yaw) or ``nms3d_normal``
    (yaw-free). Both call compiled kernels that exist only for CUDA
    (``RuntimeError: iou3d_nms3d_forward_impl: implementation for device cpu not found``):
    upstream ImVoxelNet cannot predict (test) on a CPU once any score passes ``score_thr``.

What
    :func:`apply` wraps both functions, in ``mmcv.ops.iou3d`` and where the heads bound them
    at import (``mmdet3d.models.dense_heads.imvoxel_head`` / ``fcaf3d_head``): CUDA tensors
    go to the original; CPU tensors to :func:`nms3d_cpu`, the kernels' contract: greedy NMS
    in descending score order over the bird's-eye-view IoU of the boxes
    ``[x, y, dx, dy, yaw]`` (``nms3d_normal`` with the yaw set to 0), a box suppressed when
    its IoU with a kept, higher-scoring box exceeds ``iou_threshold``; the kept indices in
    descending score order. The IoU is mmcv's ``nms_rotated`` (which has a CPU kernel) in
    its default angle convention (``clockwise=True``), under which its rotated rectangles are
    exactly the footprints of mmdet3d's ``corners`` (``tests/compat/test_nms3d_cpu.py``
    checks the kept indices against a greedy NMS over shapely polygons of those corners).

When
    Always (idempotent): CUDA inputs are untouched.
"""
import functools
import importlib

import torch
from torch import Tensor

__all__ = ['PATCHES', 'apply', 'nms3d_cpu', 'state']

PATCHES = ('mmcv.ops.nms3d / nms3d_normal (and the names bound in mmdet3d '
           'imvoxel_head / fcaf3d_head) on the CPU')
_PATCHED = '_mono3d_nms3d_cpu'
_MODULES = ('mmcv.ops', 'mmcv.ops.iou3d', 'mmdet3d.models.dense_heads.imvoxel_head',
            'mmdet3d.models.dense_heads.fcaf3d_head')


def nms3d_cpu(boxes: Tensor, scores: Tensor, iou_threshold: float,
              normal: bool = False) -> Tensor:
    """Indices kept by BEV NMS of ``(N, 7)`` boxes ``[x, y, z, dx, dy, dz, yaw]`` (module
    docstring); ``normal=True`` ignores the yaw (``nms3d_normal``)."""
    from mmcv.ops import nms_rotated

    if boxes.ndim != 2 or boxes.shape[1] != 7:
        raise ValueError(f'nms3d: boxes must be (N, 7), got {tuple(boxes.shape)}')
    if boxes.shape[0] == 0:
        return boxes.new_zeros(0, dtype=torch.long)
    bev = boxes[:, [0, 1, 3, 4, 6]].clone()
    if normal:
        bev[:, 4] = 0
    _, keep = nms_rotated(bev, scores.to(bev.dtype), float(iou_threshold))
    return keep.long()


def _wrap(original, normal: bool):
    @functools.wraps(original)
    def nms(boxes: Tensor, scores: Tensor, iou_threshold: float) -> Tensor:
        if boxes.is_cuda:
            return original(boxes, scores, iou_threshold)
        return nms3d_cpu(boxes, scores, iou_threshold, normal=normal)

    setattr(nms, _PATCHED, True)
    return nms


def apply() -> bool:
    """Install the wrappers (module docstring). Idempotent; returns True."""
    from mmcv.ops import iou3d

    if getattr(iou3d.nms3d, _PATCHED, False):
        return True
    wrapped = {'nms3d': _wrap(iou3d.nms3d, normal=False),
               'nms3d_normal': _wrap(iou3d.nms3d_normal, normal=True)}
    for name in _MODULES:
        module = importlib.import_module(name)
        for attr, function in wrapped.items():
            if hasattr(module, attr):
                setattr(module, attr, function)
    return True


def state():
    """``(active, reason)``."""
    from mmcv.ops import iou3d

    if getattr(iou3d.nms3d, _PATCHED, False):
        return True, ('CPU boxes are suppressed with nms_rotated on their BEV boxes (the '
                      'compiled 3D NMS is CUDA-only); CUDA boxes use the original')
    return False, 'not installed'
