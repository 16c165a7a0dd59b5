"""Shared metrics and the CPU rotated IoU of the KITTI evaluation.

- :mod:`.camera_group_metric`: ``CameraGroupMetric`` (METRICS), nuScenes-style metrics per
  camera group; its maths in :mod:`.nuscenes_matching`, its log tables in
  :mod:`.metric_tables`.
- :mod:`.rotated_iou`: :func:`rotate_iou_cpu_eval` is the maths;
  :mod:`mono3d_plugins.compat.kitti_rotated_iou` routes mmdet3d's ``KittiMetric`` /
  ``kitti_eval`` to it on machines without CUDA.
"""
from .camera_group_metric import DEFAULT_CAMERA_GROUPS, NUSCENES_CLASS_RANGE, CameraGroupMetric
from .rotated_iou import rotate_iou_cpu_eval

__all__ = ['DEFAULT_CAMERA_GROUPS', 'NUSCENES_CLASS_RANGE', 'CameraGroupMetric',
           'rotate_iou_cpu_eval']
