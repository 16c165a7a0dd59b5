"""Dataset classes shared by the plugins: upstream KITTI / nuScenes with input checks."""
from .mono3d import KittiMono3DDataset, NuScenesMono3DDataset, check_camera_sample

__all__ = ['KittiMono3DDataset', 'NuScenesMono3DDataset', 'check_camera_sample']
