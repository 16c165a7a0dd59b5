"""Dataset classes shared by the plugins and the real upstream samples."""
from .mono3d import KittiMono3DDataset, NuScenesMono3DDataset, check_camera_sample
from .upstream_samples import (
                               find_upstream_testdata,
                               write_kitti_mono3d_infos,
                               write_nuscenes_mono3d_infos,
)

__all__ = ['KittiMono3DDataset', 'NuScenesMono3DDataset', 'check_camera_sample',
           'find_upstream_testdata', 'write_kitti_mono3d_infos', 'write_nuscenes_mono3d_infos']
