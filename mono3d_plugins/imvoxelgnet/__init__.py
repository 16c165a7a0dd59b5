"""ImVoxelGNet (Xu, Leng, Xiong 2025): feature expansion and geometric implicit perception on
top of upstream ImVoxelNet, over N posed views.

Modules (registered on import, ``mmdet3d.registry.MODELS``): :class:`ImVoxelGNet` detector
(multi-view back-projection; its docstring is the data pipeline's input contract),
:class:`FeatureExpansion` (the 3x3 neighbourhood kernel before back-projection),
:class:`GIPNeck` (the occupancy gate before the 3D neck). The back-projection itself is
shared maths: :mod:`mono3d_plugins.ops.multiview_backprojection`.
"""
from .feature_expansion import FeatureExpansion
from .gip_neck import GIPNeck, occupied_voxels
from .imvoxelgnet_detector import ImVoxelGNet

__all__ = ['FeatureExpansion', 'GIPNeck', 'ImVoxelGNet', 'occupied_voxels']
