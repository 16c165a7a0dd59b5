"""Shared metrics and the CPU rotated IoU of the KITTI evaluation.

:func:`rotate_iou_cpu_eval` is the maths; :mod:`mono3d_plugins.compat.kitti_rotated_iou`
routes mmdet3d's ``KittiMetric`` / ``kitti_eval`` to it on machines without CUDA.
"""
from .camera_group_metric import CameraGroupMetric
from .rotated_iou import rotate_iou_cpu_eval

__all__ = ['CameraGroupMetric', 'rotate_iou_cpu_eval']
