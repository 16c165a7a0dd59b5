"""IPD3D: intrinsic-parameter decoupling for camera-agnostic monocular 3D detection.

Registered modules (``mmdet3d.registry``): ``IPD3DHead``, ``ORCLoss`` (MODELS).
"""
from .ipd3d_head import NUSCENES_CLASS_GROUPS, IPD3DHead, resolve_class_groups
from .orc_loss import ORCLoss, orc_loss, orc_weights
from .priors import compute_smoke_priors, smoke_coder_config

__all__ = ['IPD3DHead', 'NUSCENES_CLASS_GROUPS', 'ORCLoss', 'compute_smoke_priors', 'orc_loss',
           'orc_weights', 'resolve_class_groups', 'smoke_coder_config']
