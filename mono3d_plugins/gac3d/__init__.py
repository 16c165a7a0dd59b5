"""GAC3D (Bui, 2021): depth-adaptive (PAC) detection heads and the geometric ground guide.

Modules (registered on import): :class:`GAC3D` detector, :class:`GAC3DHead`,
:class:`DepthGuidance` (MODELS); :class:`GroundGuide` and the alpha codecs
:class:`MultiBinAlphaCoder`, :class:`AxisHeadingAlphaCoder` (TASK_UTILS);
:class:`GAC3DLossRampHook` (HOOKS); the depth-map pipeline transforms :class:`LoadDepthMap`,
:class:`ProjectLidarDepth`, :class:`RandomFlip3DWithDepth`, :class:`AffineResizeWithDepth`,
:class:`PackGAC3DInputs` (TRANSFORMS). The pixel-adaptive convolution itself is shared maths:
:mod:`mono3d_plugins.ops.pac_conv`.
"""
from .depth_guidance import DepthGuidance
from .depth_maps import (
    AffineResizeWithDepth,
    LoadDepthMap,
    PackGAC3DInputs,
    ProjectLidarDepth,
    RandomFlip3DWithDepth,
)
from .gac3d_detector import GAC3D
from .gac3d_head import GAC3DHead
from .ground_guide import GroundGuide
from .hooks import GAC3DLossRampHook
from .rotation import AxisHeadingAlphaCoder, MultiBinAlphaCoder

__all__ = ['GAC3D', 'AffineResizeWithDepth', 'AxisHeadingAlphaCoder', 'DepthGuidance',
           'GAC3DHead', 'GAC3DLossRampHook', 'GroundGuide', 'LoadDepthMap', 'MultiBinAlphaCoder',
           'PackGAC3DInputs', 'ProjectLidarDepth', 'RandomFlip3DWithDepth']
