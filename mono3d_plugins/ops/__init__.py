"""Shared tensor operators used by the paper rooms.

Registered modules (``mmdet3d.registry.MODELS``): ``PacConv2d``.

- :mod:`.pac_conv`: pixel-adaptive convolution (functional + module).
- :mod:`.multiview_backprojection`: voxel centres -> every view's feature map -> the mean
  over the views that see each voxel (:func:`backproject_views`), with the checks of a
  sample's per-view projections and image sizes.
"""
from .multiview_backprojection import (
    backproject_views,
    check_projections,
    check_view_shapes,
    per_view,
    views_grid,
)
from .pac_conv import PacConv2d, pac_conv2d

__all__ = ['PacConv2d', 'backproject_views', 'check_projections', 'check_view_shapes',
           'pac_conv2d', 'per_view', 'views_grid']
