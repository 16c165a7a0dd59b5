"""Shared tensor operators used by the paper rooms.

Registered modules (``mmdet3d.registry.MODELS``): ``PacConv2d``.
"""
from .pac_conv import PacConv2d, pac_conv2d

__all__ = ['PacConv2d', 'pac_conv2d']
