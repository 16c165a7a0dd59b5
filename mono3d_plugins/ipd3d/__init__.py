"""IPD3D: intrinsic-parameter decoupling for camera-agnostic monocular 3D detection.

Registered modules (``mmdet3d.registry``): ``IPD3D`` (the detector), ``IPD3DHead``,
``ORCLoss``, ``IPDNeck`` (MODELS), ``VirtualCameraTransform`` (TRANSFORMS).
"""
from .ipd3d_detector import IPD3D
from .ipd3d_head import NUSCENES_CLASS_GROUPS, IPD3DHead, resolve_class_groups
from .ipd_neck import IPDNeck, IPDNeckOutput
from .orc_loss import ORCLoss, orc_loss, orc_weights
from .priors import compute_smoke_priors, smoke_coder_config
from .transforms import IPD_META_KEYS, VirtualCameraTransform

__all__ = ['IPD3D', 'IPD3DHead', 'IPDNeck', 'IPDNeckOutput', 'IPD_META_KEYS',
           'NUSCENES_CLASS_GROUPS', 'ORCLoss', 'VirtualCameraTransform', 'compute_smoke_priors',
           'orc_loss', 'orc_weights', 'resolve_class_groups', 'smoke_coder_config']
