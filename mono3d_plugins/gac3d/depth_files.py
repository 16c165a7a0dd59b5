"""GAC3D depth-map files: where a sample's map lives, reading it, and cleaning it.

The pipeline transforms that use these are in :mod:`mono3d_plugins.gac3d.depth_maps`
(:class:`~mono3d_plugins.gac3d.depth_maps.LoadDepthMap` documents the file layout).
"""
import io
import os.path as osp
import warnings
from typing import Dict, Optional, Union

import cv2
import numpy as np
from mmengine.fileio import get

from mono3d_plugins.geometry.intrinsics import sample_name

__all__ = ['camera_key', 'depth_map_path', 'read_depth_file', 'sanitize_depth']


def camera_key(results: dict, cam_key: Optional[str] = None) -> str:
    """The camera whose image ``LoadImageFromFileMono3D`` loads (``'CAM2'``, or the only one)."""
    images = results.get('images')
    if not isinstance(images, dict) or not images:
        raise KeyError(f'{sample_name(results)}: results has no images dict (use an mmdet3d '
                       'v2 info file through KittiDataset / NuScenesDataset)')
    if cam_key is not None:
        if cam_key not in images:
            raise KeyError(f'{sample_name(results)}: camera {cam_key!r} not in images '
                           f'(available: {sorted(images)})')
        return cam_key
    if 'CAM2' in images:
        return 'CAM2'
    cams = [k for k, v in images.items() if isinstance(v, dict) and 'img_path' in v]
    if len(cams) != 1:
        raise KeyError(f'{sample_name(results)}: cannot tell the camera among {sorted(images)}; '
                       'pass cam_key')
    return cams[0]


def depth_map_path(results: dict, depth_prefix: Union[str, Dict[str, str], None] = None,
                   data_root: Optional[str] = None, cam_key: Optional[str] = None) -> str:
    """Path of the sample's depth map (the rules of :class:`~mono3d_plugins.gac3d.LoadDepthMap`)."""
    cam = camera_key(results, cam_key)
    img_info = results['images'][cam]
    img_path = img_info.get('img_path') or results.get('img_path')
    if not img_path:
        raise KeyError(f'{sample_name(results)}: images[{cam!r}] has no img_path')
    name = img_info.get('depth_map')
    if not name:
        name = osp.splitext(osp.basename(img_path))[0] + '.png'
    if osp.isabs(name):
        return name
    img_dir = osp.dirname(img_path)
    prefix = depth_prefix
    if isinstance(prefix, dict):
        if cam not in prefix:
            raise KeyError(f'{sample_name(results)}: depth_prefix has no folder for '
                           f'camera {cam!r} (has {sorted(prefix)})')
        prefix = prefix[cam]
    if prefix is None:
        folder = osp.join(osp.dirname(osp.dirname(img_dir)), 'depth', osp.basename(img_dir))
    else:
        folder = prefix.replace('{camera}', osp.basename(img_dir)).replace('{cam_key}', cam)
        if data_root is not None and not osp.isabs(folder):
            folder = osp.join(data_root, folder)
    return osp.join(folder, name)


def sanitize_depth(depth: np.ndarray, where: str) -> np.ndarray:
    """float32 copy of ``depth`` with non-finite and negative values set to 0 (with a warning)."""
    depth = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(depth) | (depth < 0)
    if bad.any():
        warnings.warn(f'{where}: {int(bad.sum())} non-finite or negative depth values set '
                      'to 0 (invalid)', stacklevel=2)
        depth = np.where(bad, np.float32(0), depth)
    return depth


def read_depth_file(path: str, scale: float = 256.0,
                    backend_args: Optional[dict] = None) -> np.ndarray:
    """Read one depth map in metres (float32 (H, W), not yet sanitised).

    ``.npy``: a float array in metres (``scale`` is not applied); anything else
    is decoded by OpenCV unchanged and must have one channel (KITTI-style
    16-bit PNG), then divided by ``scale``.
    """
    data = get(path, backend_args=backend_args)
    if path.endswith('.npy'):
        depth = np.load(io.BytesIO(data), allow_pickle=False)
        if depth.ndim == 3 and depth.shape[0] == 1:
            depth = depth[0]
        if depth.ndim != 2:
            raise ValueError(f'{path}: depth array must be (H, W), got {depth.shape}')
        return depth.astype(np.float32)
    depth = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise ValueError(f'{path}: not a decodable image')
    if depth.ndim != 2:
        raise ValueError(f'{path}: depth map must have one channel (16-bit PNG, '
                         f'value = depth * {scale}), got shape {depth.shape}')
    return (depth.astype(np.float64) / scale).astype(np.float32)
