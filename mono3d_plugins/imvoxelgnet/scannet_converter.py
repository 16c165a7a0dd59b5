r"""ScanNet ``posed_images`` + mmdet3d ScanNet infos -> multi-view infos (``mono3d-convert``).

Input, as mmdet3d's ScanNet preparation leaves it:

- ``<data_root>/posed_images/<scene>/`` from mmdet3d's ``data/scannet/extract_posed_images.py``
  (ScanNet's ``SensReader``): ``intrinsic.txt`` (the colour camera's ``(4, 4)`` padded
  ``K``; a ``(3, 3)`` one is accepted), and per frame ``<frame>.jpg`` with ``<frame>.txt``,
  its ``(4, 4)`` camera-to-world pose ``P``;
- mmdet3d's v2 ScanNet infos (``scannet_infos_{train,val}.pkl``): per scene the
  ``instances`` (gravity-centre ``bbox_3d = [x, y, z, dx, dy, dz]`` in the axis-aligned
  frame, ``bbox_label_3d``) and ``axis_align_matrix`` ``A``; the scene is ``sample_idx``
  or the stem of ``lidar_points['lidar_path']``.

Output: the same infos, each sample with ``images = {frame: view}`` where, in ImVoxelNet's
axis-aligned depth frame (the frame of the boxes),

    lidar2cam = (A P)^-1,     cam2img = K,     depth2img = K (A P)^-1,

and ``img_path = posed_images/<scene>/<frame>.jpg`` (relative to ``data_root``).

**Bad views** are dropped and counted by reason (logged, and returned): a ``.jpg`` without
its pose file, a pose with non-finite entries (ScanNet stores ``-inf`` poses for frames its
tracking lost; upstream's converter drops them too), or a pose that is not a rigid
transform (singular / not a rotation; tolerance ``rigid_atol``). A scene left without any
view is dropped and counted; a scene without a ``posed_images`` folder, or with a missing /
bad ``intrinsic.txt``, raises naming the scene.
"""
import os
import os.path as osp
import pickle
from collections import Counter
from typing import Dict, List, Optional, Tuple

import numpy as np
from mmengine.logging import print_log

from mono3d_plugins.geometry.intrinsics import CameraInputError, check_cam2img, to_4x4
from mono3d_plugins.geometry.poses import check_pose

from .multiview_transforms import select_views

__all__ = ['DROP_REASONS', 'convert_scannet_multiview', 'multiview_info', 'read_posed_scene',
           'scene_of']

#: Why a view is dropped (the keys of the returned counts).
DROP_REASONS = ('missing pose file', 'non-finite pose', 'non-rigid pose')

SCANNET_CLASSES = ('cabinet', 'bed', 'chair', 'sofa', 'table', 'door', 'window', 'bookshelf',
                   'picture', 'counter', 'desk', 'curtain', 'refrigerator', 'showercurtrain',
                   'toilet', 'sink', 'bathtub', 'garbagebin')


def scene_of(info: dict, index: int, ann_file: str = 'infos') -> str:
    """The scene id of an info record: ``sample_idx``, else the ``lidar_path`` stem."""
    if info.get('sample_idx') is not None:
        return str(info['sample_idx'])
    lidar = (info.get('lidar_points') or {}).get('lidar_path')
    if lidar:
        return osp.splitext(osp.basename(lidar))[0]
    raise CameraInputError(f'{ann_file} sample {index}: neither sample_idx nor '
                           "lidar_points['lidar_path'] names the scene")


def _read_matrix(path: str) -> np.ndarray:
    return np.loadtxt(path, dtype=np.float64, ndmin=2)


def read_posed_scene(scene_dir: str, rigid_atol: float = 1e-3
                     ) -> Tuple[np.ndarray, List[Tuple[str, np.ndarray]], Counter]:
    """Read one exported scene.

    Returns:
        ``K`` ``(4, 4)``, the valid frames ``[(frame stem, pose (4, 4))]`` sorted by stem,
        and the dropped views counted by :data:`DROP_REASONS`.

    Raises:
        CameraInputError: missing folder or ``intrinsic.txt``, or an unusable ``K``.
    """
    if not osp.isdir(scene_dir):
        raise CameraInputError(f'{scene_dir}: posed_images folder of the scene is missing')
    intrinsic_path = osp.join(scene_dir, 'intrinsic.txt')
    if not osp.isfile(intrinsic_path):
        raise CameraInputError(f'{scene_dir}: intrinsic.txt is missing')
    k4 = to_4x4(check_cam2img(_read_matrix(intrinsic_path), where=intrinsic_path, key='K'))
    frames, dropped = [], Counter()
    for name in sorted(os.listdir(scene_dir)):
        stem, ext = osp.splitext(name)
        if ext.lower() != '.jpg':
            continue
        pose_path = osp.join(scene_dir, stem + '.txt')
        if not osp.isfile(pose_path):
            dropped['missing pose file'] += 1
            continue
        pose = _read_matrix(pose_path)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            dropped['non-finite pose' if pose.shape == (4, 4) else 'non-rigid pose'] += 1
            continue
        try:
            check_pose(pose, where=pose_path, rigid_atol=rigid_atol)
        except CameraInputError:
            dropped['non-rigid pose'] += 1
            continue
        frames.append((stem, pose))
    return k4, frames, dropped


def multiview_info(info: dict, scene: str, data_root: str, posed_dir: str = 'posed_images',
                   max_views: Optional[int] = None, rigid_atol: float = 1e-3
                   ) -> Tuple[Optional[dict], Counter]:
    """One multi-view info record (``None`` when no view is left) and its dropped views.

    ``max_views`` keeps that many evenly spaced valid views (all when ``None``).
    """
    align = np.asarray(info.get('axis_align_matrix', np.eye(4)), dtype=np.float64)
    check_pose(align, where=f'scene {scene}', key='axis_align_matrix', rigid_atol=rigid_atol)
    k4, frames, dropped = read_posed_scene(osp.join(data_root, posed_dir, scene), rigid_atol)
    if not frames:
        return None, dropped
    if max_views is not None and len(frames) > max_views:
        frames = [frames[i] for i in select_views(len(frames), max_views, 'even')]
    images = {}
    for stem, pose in frames:
        lidar2cam = np.linalg.inv(align @ pose)
        images[stem] = dict(img_path=osp.join(posed_dir, scene, stem + '.jpg'),
                            cam2img=k4.tolist(), lidar2cam=lidar2cam.tolist(),
                            depth2img=(k4 @ lidar2cam).tolist())
    out = dict(info)
    out.update(sample_idx=scene, axis_align_matrix=align.tolist(), images=images)
    return out, dropped


def convert_scannet_multiview(ann_file: str, data_root: str, out_file: str,
                              posed_dir: str = 'posed_images', max_views: Optional[int] = None,
                              rigid_atol: float = 1e-3) -> Dict[str, int]:
    """Convert an mmdet3d ScanNet info file (see the module docstring) and write ``out_file``.

    Returns:
        Counts: ``scenes`` written, ``views`` kept, ``scenes without views`` and one entry
        per :data:`DROP_REASONS` (all also logged).
    """
    with open(ann_file, 'rb') as f:
        data = pickle.load(f)
    if not isinstance(data, dict) or 'data_list' not in data:
        raise CameraInputError(f'{ann_file}: not an mmdet3d v2 info file (no data_list)')
    data_list, dropped, skipped, views = [], Counter(), [], 0
    for index, info in enumerate(data['data_list']):
        scene = scene_of(info, index, ann_file)
        record, scene_dropped = multiview_info(info, scene, data_root, posed_dir, max_views,
                                               rigid_atol)
        dropped.update(scene_dropped)
        if record is None:
            skipped.append(scene)
            continue
        views += len(record['images'])
        data_list.append(record)
    metainfo = dict(data.get('metainfo') or {})
    metainfo.setdefault('categories', {c: i for i, c in enumerate(SCANNET_CLASSES)})
    metainfo.setdefault('dataset', 'scannet')
    metainfo['multiview'] = dict(source=posed_dir, views_dropped=dict(dropped),
                                 scenes_without_views=skipped)
    os.makedirs(osp.dirname(osp.abspath(out_file)), exist_ok=True)
    with open(out_file, 'wb') as f:
        pickle.dump(dict(metainfo=metainfo, data_list=data_list), f)
    counts = {'scenes': len(data_list), 'views': views, 'scenes without views': len(skipped)}
    counts.update({reason: dropped.get(reason, 0) for reason in DROP_REASONS})
    print_log(f'{ann_file} -> {out_file}: ' + ', '.join(f'{k}: {v}' for k, v in counts.items())
              + (f' (dropped scenes: {", ".join(skipped)})' if skipped else ''),
              logger='current')
    return counts
