"""ImVoxelGNet: image-to-voxel geometry-aware projection for multi-view RGB 3D detection.

Registered modules (``mmdet3d.registry``): ``ScanNetMultiViewDataset`` (DATASETS),
``MultiViewImages``, ``RandomShiftOrigin``, ``GaussianImageNoise`` (TRANSFORMS).
"""
from .multiview_transforms import MultiViewImages, RandomShiftOrigin, select_views
from .noise import GaussianImageNoise
from .scannet_converter import convert_scannet_multiview
from .scannet_multiview_dataset import ScanNetMultiViewDataset

__all__ = ['GaussianImageNoise', 'MultiViewImages', 'RandomShiftOrigin',
           'ScanNetMultiViewDataset', 'convert_scannet_multiview', 'select_views']
