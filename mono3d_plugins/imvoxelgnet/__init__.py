"""ImVoxelGNet (Xu, Leng, Xiong 2025): feature expansion and geometric implicit perception on
top of upstream ImVoxelNet, over N posed views.

Modules (registered on import, ``mmdet3d.registry.MODELS``): :class:`ImVoxelGNet` detector
(multi-view back-projection; its docstring is the data pipeline's input contract),
:class:`FeatureExpansion` (the 3x3 neighbourhood kernel before back-projection),
:class:`GIPNeck` (the occupancy gate before the 3D neck). The back-projection itself is
shared maths: :mod:`mono3d_plugins.ops.multiview_backprojection`.

Data (``DATASETS``): :class:`ScanNetMultiViewDataset` (multi-view ScanNet infos written by
``mono3d-convert scannet-multiview``, :mod:`.scannet_converter`). Transforms
(``TRANSFORMS``): :class:`MultiViewImages` (view sampling, per-view loading / resizing with
exact projections), :class:`RandomShiftOrigin` (ImVoxelNet's volume-origin augmentation),
:class:`GaussianImageNoise` (the noise-robustness test, Table 4).
"""
from .feature_expansion import FeatureExpansion
from .gip_neck import GIPNeck, occupied_voxels
from .imvoxelgnet_detector import ImVoxelGNet
from .multiview_transforms import MultiViewImages, RandomShiftOrigin, select_views
from .noise import GaussianImageNoise
from .scannet_converter import convert_scannet_multiview
from .scannet_multiview_dataset import ScanNetMultiViewDataset

__all__ = ['FeatureExpansion', 'GIPNeck', 'GaussianImageNoise', 'ImVoxelGNet',
           'MultiViewImages', 'RandomShiftOrigin', 'ScanNetMultiViewDataset',
           'convert_scannet_multiview', 'occupied_voxels', 'select_views']
