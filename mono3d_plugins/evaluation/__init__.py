"""Shared metrics and the CPU KITTI evaluation path.

- :mod:`.camera_group_metric`: ``CameraGroupMetric`` (METRICS), nuScenes-style metrics per
  camera group; its maths in :mod:`.nuscenes_matching`, its log tables in
  :mod:`.metric_tables`.
- :mod:`.kitti_cpu` and :mod:`.rotated_iou`: importing this package calls
  :func:`install_cpu_rotated_iou`, so that mmdet3d's ``KittiMetric`` / ``kitti_eval``
  compute BEV and 3D AP on machines without CUDA.
"""
from .camera_group_metric import DEFAULT_CAMERA_GROUPS, NUSCENES_CLASS_RANGE, CameraGroupMetric
from .kitti_cpu import install_cpu_rotated_iou
from .rotated_iou import rotate_iou_cpu_eval

install_cpu_rotated_iou()

__all__ = ['DEFAULT_CAMERA_GROUPS', 'NUSCENES_CLASS_RANGE', 'CameraGroupMetric',
           'install_cpu_rotated_iou', 'rotate_iou_cpu_eval']
