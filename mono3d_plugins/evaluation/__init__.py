from .camera_group_metric import CameraGroupMetric

__all__ = ['CameraGroupMetric']
