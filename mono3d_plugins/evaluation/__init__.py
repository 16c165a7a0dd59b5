"""Shared metrics and the CPU KITTI evaluation path.

Importing this package calls :func:`install_cpu_rotated_iou`, so that mmdet3d's
``KittiMetric`` / ``kitti_eval`` compute BEV and 3D AP on machines without CUDA (see
:mod:`mono3d_plugins.evaluation.kitti_cpu`).
"""
from .camera_group_metric import CameraGroupMetric
from .kitti_cpu import install_cpu_rotated_iou
from .rotated_iou import rotate_iou_cpu_eval

install_cpu_rotated_iou()

__all__ = ['CameraGroupMetric', 'install_cpu_rotated_iou', 'rotate_iou_cpu_eval']
