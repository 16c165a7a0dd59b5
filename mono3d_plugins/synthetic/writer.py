"""Write synthetic frames as mmdet3d v2 info files (``info_version`` 1.1).

Layout of ``out_dir`` after :func:`generate` (``<f>`` is the frame number
``%06d``; train frames are ``0 .. frames-1``, val frames follow them)::

    images/<camera>/<f>.png         rendered image (8-bit BGR PNG)
    depth/<camera>/<f>.png          depth, uint16 = round(z * 256), 0 = none (KITTI style)
    <camera>_infos_{train,val}.pkl  KITTI-style: that camera keyed 'CAM2'
    mv_infos_{train,val}.pkl        nuScenes-style multi-camera file (see below)
    synth_meta.json                 manifest: seed, taxonomy, cameras, frames, files

Paths inside the infos are bare file names, resolved like upstream through
``data_root`` + ``data_prefix`` (use :func:`dataset_cfg`):

- KITTI-style ``<camera>_infos_*.pkl`` with ``KittiDataset``:
  ``data_root=out_dir, data_prefix=dict(img='images/<camera>')``.
- ``mv_infos_*.pkl`` with ``NuScenesDataset``: one prefix per camera key,
  ``data_prefix=dict(CAM_FRONT='images/nus_front', CAM_BACK='images/nus_rear', ...)``.
- ``depth_map`` (in every ``images[...]`` entry) has the image's bare file
  name; its folder is ``depth/<camera>`` (upstream has no depth loader, so a
  loading transform must be given that folder).

KITTI-style files (written for every camera) follow
``tools/dataset_converters/update_infos_to_v2.py`` for KITTI:

- ``images['CAM2']``: ``img_path``, ``depth_map``, ``height``, ``width``,
  ``cam2img`` (4x4), ``lidar2cam`` (4x4), ``lidar2img`` (4x4); ``images['R0_rect']``
  (identity: the synthetic cameras are already rectified).
- ``lidar_points``: ``lidar2ego``, ``Tr_velo_to_cam`` (= ``lidar2cam``). There is
  no point cloud; use ``modality=dict(use_lidar=False, use_camera=True)``. For a
  camera turned away from lidar +x (``nus_rear``, side cameras), converting
  boxes with ``lidar2cam`` needs ``convert_to(..., correct_yaw=True)``: mmdet3d's
  default yaw formula assumes a forward-looking camera.
- ``cam_instances['CAM2']`` and the frame's ``instances`` list the objects this
  camera sees (see :func:`~.render.render`): ``bbox_3d`` ``[x, y, z, l, h, w, ry]``
  in camera coordinates with ``(x, y, z)`` the bottom centre, ``bbox``,
  ``bbox_label`` (= ``bbox_label_3d``), ``center_2d`` (projected gravity
  centre), ``depth``, ``attr_label``, ``truncated``, ``occluded``, ``alpha``,
  ``difficulty`` (KITTI's rule) and ``index`` (the object's index in the scene,
  shared by all cameras); ``instances`` also carries ``score`` 0.0, which
  ``KittiMetric`` reads from ground truth.
- ``sample_idx`` is the frame's position in the file's ``data_list``, which is
  how ``KittiMetric`` looks ground truth up; ``token`` is the frame number.

The multi-view file (written when several cameras are given, or for the
``nuscenes`` taxonomy) follows the nuScenes converter:

- ``images[<info_key>]`` per camera (``CAM_FRONT``, ``CAM_BACK``, ...):
  ``img_path``, ``depth_map``, ``height``, ``width``, ``cam2img`` (3x3),
  ``cam2ego``, ``lidar2cam``, ``lidar2img``; frame-level ``ego2global``
  (identity), ``token``, ``timestamp``, ``lidar_points['lidar2ego']``.
- ``cam_instances[<info_key>]``: as above but ``bbox_3d`` holds the *gravity*
  centre (nuScenes convention, ``NuScenesDataset`` loads it with origin
  ``(0.5, 0.5, 0.5)``), plus ``velocity`` ``[0, 0]`` and ``bbox_3d_isvalid``
  (load with ``use_valid_flag=True`` as the upstream nus-mono3d config does).
- ``instances``: objects seen by at least one camera, as LiDAR boxes
  ``[x, y, z, l, w, h, yaw]`` (gravity centre) with ``velocity`` and
  ``bbox_3d_isvalid``.
- ``NuScenesDataset`` numbers its per-camera samples ``sample_idx * 6 + k``:
  keep at most six cameras in one multi-view file.

A camera may see no object in a frame; upstream training skips such samples
(``filter_empty_gt=True``, the default) and its packing fails on them without it.
"""
import json
import os
import os.path as osp
import pickle
from typing import Dict, List, Optional, Sequence, Union

import cv2
import numpy as np
from tqdm import tqdm

from ..checks import check_choice
from .cameras import CameraSpec, get_camera, lidar2ego
from .render import ObjectView, render
from .scene import Object3D, Taxonomy, get_taxonomy, sample_scene

#: Version tag of the generated world, recorded in the manifest.
WORLD_VERSION = 'synthetic-world-v1'
MANIFEST = 'synth_meta.json'
SPLITS = ('train', 'val')

_KITTI_MIN_HEIGHT = (40, 25, 25)
_KITTI_MAX_OCCLUSION = (0, 1, 2)
_KITTI_MAX_TRUNCATION = (0.15, 0.3, 0.5)


def kitti_difficulty(bbox: Sequence[float], occluded: int, truncated: float) -> int:
    """KITTI difficulty (0 easy, 1 moderate, 2 hard, -1 none) as mmdet3d's converter computes it.

    A level holds when the 2D box is taller than ``_KITTI_MIN_HEIGHT`` px and
    occlusion / truncation do not exceed that level's maxima.
    """
    height = bbox[3] - bbox[1]
    for level in range(3):
        if (height > _KITTI_MIN_HEIGHT[level] and occluded <= _KITTI_MAX_OCCLUSION[level]
                and truncated <= _KITTI_MAX_TRUNCATION[level]):
            return level
    return -1


def _floats(values) -> List[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


def _matrix(mat: np.ndarray) -> List[List[float]]:
    return [_floats(row) for row in mat]


def camera_instance(view: ObjectView, obj: Object3D, taxonomy: Taxonomy) -> dict:
    """KITTI-style ``cam_instances`` entry (bottom-centre ``bbox_3d``) of one view."""
    bbox = _floats(view.bbox)
    return dict(
        bbox=bbox, bbox_label=obj.label, bbox_3d=_floats(view.bbox_3d),
        bbox_label_3d=obj.label, center_2d=_floats(view.center_2d), depth=float(view.depth),
        attr_label=_class(taxonomy, obj).attr_label, truncated=float(view.truncated),
        occluded=int(view.occluded), alpha=float(view.alpha),
        difficulty=kitti_difficulty(bbox, view.occluded, view.truncated), index=view.index)


def nuscenes_camera_instance(view: ObjectView, obj: Object3D, taxonomy: Taxonomy) -> dict:
    """nuScenes-style ``cam_instances`` entry: gravity-centre ``bbox_3d``, ``velocity``."""
    inst = camera_instance(view, obj, taxonomy)
    inst['bbox_3d'] = _floats(np.concatenate([view.center_3d, view.bbox_3d[3:]]))
    inst['bbox_3d_isvalid'] = True
    inst['velocity'] = [0.0, 0.0]
    return inst


def lidar_instance(obj: Object3D, index: int) -> dict:
    """nuScenes-style frame ``instances`` entry: LiDAR box ``[x, y, z, l, w, h, yaw]``.

    ``(x, y, z)`` is the gravity centre in the lidar frame (origin
    :data:`~.cameras.LIDAR_HEIGHT` above the ground), ``yaw`` the heading.
    """
    centre = lidar2ego()[:3, 3]
    return dict(
        bbox_3d=[obj.x - centre[0], obj.y - centre[1], obj.h / 2 - centre[2], obj.l, obj.w,
                 obj.h, float(obj.yaw)],
        bbox_label=obj.label, bbox_label_3d=obj.label, velocity=[0.0, 0.0],
        bbox_3d_isvalid=True, index=index)


def _class(taxonomy: Taxonomy, obj: Object3D):
    return taxonomy.classes[[c.label for c in taxonomy.classes].index(obj.label)]


def _metainfo(taxonomy: Taxonomy) -> dict:
    meta = dict(categories=taxonomy.categories, dataset=taxonomy.dataset, info_version='1.1',
                world_version=WORLD_VERSION)
    if taxonomy.dataset == 'nuscenes':
        meta['version'] = 'v1.0-trainval'
    return meta


def _write_depth(path: str, depth: np.ndarray) -> None:
    scaled = np.round(depth.astype(np.float64) * 256.0)
    scaled[(scaled > np.iinfo(np.uint16).max) | ~np.isfinite(scaled)] = 0
    _imwrite(path, scaled.astype(np.uint16))


def _imwrite(path: str, image: np.ndarray) -> None:
    if not cv2.imwrite(path, image, [cv2.IMWRITE_PNG_COMPRESSION, 1]):
        raise OSError(f'cv2.imwrite could not write {path}')


def _resolve_cameras(cameras: Union[str, CameraSpec, Sequence[Union[str, CameraSpec]]]
                     ) -> List[CameraSpec]:
    if isinstance(cameras, (str, CameraSpec)):
        cameras = [cameras]
    specs = [get_camera(c) for c in cameras]
    if not specs:
        raise ValueError('cameras must name at least one camera')
    for attr in ('name', 'info_key'):
        values = [getattr(s, attr) for s in specs]
        dupes = sorted({v for v in values if values.count(v) > 1})
        if dupes:
            raise ValueError(f'cameras must have distinct {attr}s; repeated: {dupes}')
    return specs


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f'{name} must be an integer >= {minimum}, got {value!r}')
    return int(value)


def generate(out_dir: str,
             frames: int,
             cameras: Union[str, CameraSpec, Sequence[Union[str, CameraSpec]]] = ('kitti',),
             seed: int = 0,
             val_frames: Optional[int] = None,
             taxonomy: str = 'kitti',
             progress: bool = True,
             scene_options: Optional[dict] = None) -> Dict[str, str]:
    """Render ``frames`` train and ``val_frames`` val frames and write their infos.

    Frame ``f`` is the scene ``sample_scene(seed, f, taxonomy)`` seen by every
    camera; output is byte-identical for the same arguments.

    Args:
        out_dir: Output folder (created; existing files are overwritten).
        frames: Number of train frames (> 0).
        cameras: Preset names (see :data:`~.cameras.PRESETS`) and/or
            :class:`~.cameras.CameraSpec` objects with distinct names.
        seed: Non-negative world seed.
        val_frames: Number of val frames (>= 0); default ``max(1, frames // 4)``.
        taxonomy: ``'kitti'`` (Car, Pedestrian, Cyclist) or ``'nuscenes'``.
        progress: Show a tqdm progress bar.
        scene_options: Keyword arguments of :func:`~.scene.sample_scene` (e.g.
            ``num_objects``, ``distance``) changing how scenes are drawn; default
            (``None``) its defaults. Recorded in the manifest when given.

    Returns:
        ``{file stem: absolute path}`` of the info files written
        (``'<camera>_infos_train'``, ..., ``'mv_infos_val'``) and ``'manifest'``.

    Raises:
        ValueError: Non-positive ``frames``, negative ``val_frames`` or
            ``seed``, an unknown camera preset or taxonomy, repeated camera names.
    """
    frames = _count(frames, 'frames', 1)
    val_frames = max(1, frames // 4) if val_frames is None else _count(val_frames, 'val_frames', 0)
    seed = _count(seed, 'seed', 0)
    specs = _resolve_cameras(cameras)
    tax = get_taxonomy(taxonomy)
    write_mv = len(specs) > 1 or tax.dataset == 'nuscenes'
    out_dir = osp.abspath(out_dir)
    for spec in specs:
        os.makedirs(osp.join(out_dir, 'images', spec.name), exist_ok=True)
        os.makedirs(osp.join(out_dir, 'depth', spec.name), exist_ok=True)

    lists = {(name, split): [] for name in [s.name for s in specs] + ['mv'] for split in SPLITS}
    total = frames + val_frames
    for frame in tqdm(range(total), total=total, desc='mono3d-synth', unit='frame',
                      disable=not progress):
        split = 'train' if frame < frames else 'val'
        scene = sample_scene(seed, frame, tax.name, **(scene_options or {}))
        name = f'{frame:06d}.png'
        mv_images, mv_instances, seen = {}, {}, set()
        for spec in specs:
            result = render(scene, spec)
            _imwrite(osp.join(out_dir, 'images', spec.name, name), result.image)
            _write_depth(osp.join(out_dir, 'depth', spec.name, name), result.depth)
            views = [v for v in result.views if v.visible]
            seen.update(v.index for v in views)
            cam_inst = [camera_instance(v, scene.objects[v.index], tax) for v in views]
            idx = len(lists[(spec.name, split)])
            lists[(spec.name, split)].append(dict(
                sample_idx=idx, token=f'{frame:06d}',
                images=dict(
                    CAM2=dict(img_path=name, depth_map=name, height=spec.height,
                              width=spec.width, cam2img=_matrix(spec.cam2img),
                              lidar2cam=_matrix(spec.lidar2cam),
                              lidar2img=_matrix(spec.lidar2img)),
                    R0_rect=_matrix(np.eye(4))),
                lidar_points=dict(lidar2ego=_matrix(lidar2ego()),
                                  Tr_velo_to_cam=_matrix(spec.lidar2cam)),
                instances=[dict(inst, score=0.0) for inst in cam_inst],
                cam_instances=dict(CAM2=cam_inst)))
            if write_mv:
                mv_images[spec.info_key] = dict(
                    img_path=name, depth_map=name, height=spec.height, width=spec.width,
                    cam2img=_matrix(spec.intrinsics), cam2ego=_matrix(spec.cam2ego),
                    lidar2cam=_matrix(spec.lidar2cam), lidar2img=_matrix(spec.lidar2img))
                mv_instances[spec.info_key] = [
                    nuscenes_camera_instance(v, scene.objects[v.index], tax) for v in views]
        if write_mv:
            lists[('mv', split)].append(dict(
                sample_idx=len(lists[('mv', split)]), token=f'{frame:06d}',
                timestamp=float(frame), ego2global=_matrix(np.eye(4)),
                lidar_points=dict(lidar2ego=_matrix(lidar2ego())),
                images=mv_images,
                instances=[lidar_instance(scene.objects[i], i) for i in sorted(seen)],
                cam_instances=mv_instances))

    meta = _metainfo(tax)
    paths = {}
    for (name, split), data_list in lists.items():
        if name == 'mv' and not write_mv:
            continue
        stem = f'{name}_infos_{split}'
        paths[stem] = osp.join(out_dir, stem + '.pkl')
        with open(paths[stem], 'wb') as f:
            pickle.dump(dict(metainfo=meta, data_list=data_list), f, protocol=4)
    paths['manifest'] = osp.join(out_dir, MANIFEST)
    manifest = dict(world_version=WORLD_VERSION, seed=seed, taxonomy=tax.name, frames=frames,
                    val_frames=val_frames, cameras=[s.to_dict() for s in specs],
                    files={k: osp.basename(v) for k, v in paths.items() if k != 'manifest'})
    if scene_options:
        manifest['scene_options'] = {k: list(v) if isinstance(v, tuple) else v
                                     for k, v in scene_options.items()}
    with open(paths['manifest'], 'w') as f:
        json.dump(manifest, f, indent=2, sort_keys=True)
        f.write('\n')
    return paths


def load_manifest(out_dir: str) -> dict:
    """The manifest :func:`generate` wrote into ``out_dir``."""
    path = osp.join(out_dir, MANIFEST)
    if not osp.isfile(path):
        raise FileNotFoundError(f'{path} not found: {out_dir!r} holds no synthetic world '
                                '(run mono3d_plugins.synthetic.generate or mono3d-synth)')
    with open(path) as f:
        return json.load(f)


def dataset_cfg(out_dir: str, camera: str, split: str, pipeline: Sequence[dict] = (),
                **overrides) -> dict:
    """Dataset config dict for a generated world.

    Args:
        out_dir: Folder written by :func:`generate`; becomes ``data_root``.
        camera: A camera name of the world -> ``KittiDataset``
            (``load_type='fov_image_based'``) on ``<camera>_infos_<split>.pkl``
            (``kitti`` taxonomy); or ``'mv'`` -> ``NuScenesDataset``
            (``load_type='mv_image_based'``) on ``mv_infos_<split>.pkl``
            (``nuscenes`` taxonomy).
        split: ``'train'`` or ``'val'``; ``val`` sets ``test_mode=True``.
        pipeline: The dataset's pipeline.
        **overrides: Keys that replace or extend the returned dict.

    Returns:
        A dict for ``DATASETS.build`` / a config's ``dataset=``, with
        ``box_type_3d='Camera'`` and ``modality=dict(use_lidar=False, use_camera=True)``.

    Raises:
        ValueError: Unknown split or camera, or a taxonomy the upstream class
            cannot name (``KittiDataset`` knows no nuScenes classes and
            ``NuScenesDataset`` no KITTI ones).
    """
    check_choice('split', split, SPLITS)
    manifest = load_manifest(out_dir)
    tax = get_taxonomy(manifest['taxonomy'])
    cams = manifest['cameras']
    names = [c['name'] for c in cams]
    stem = f'{camera}_infos_{split}'
    if stem not in manifest['files']:
        raise ValueError(f'camera {camera!r} has no info file in {out_dir!r}; available: '
                         + ', '.join(sorted({k.rsplit("_infos_", 1)[0]
                                             for k in manifest['files']})))
    common = dict(data_root=str(out_dir), ann_file=stem + '.pkl', pipeline=list(pipeline),
                  modality=dict(use_lidar=False, use_camera=True), box_type_3d='Camera',
                  metainfo=dict(classes=list(tax.class_names)), test_mode=split == 'val')
    if camera == 'mv':
        if tax.dataset != 'nuscenes':
            raise ValueError(f'{stem}.pkl uses the {tax.name!r} taxonomy, which '
                             "NuScenesDataset cannot name; generate with taxonomy='nuscenes' "
                             f'or load a single camera ({", ".join(names)}) with KittiDataset')
        cfg = dict(type='NuScenesDataset', load_type='mv_image_based', use_valid_flag=True,
                   data_prefix={c['info_key']: f'images/{c["name"]}' for c in cams}, **common)
    else:
        if tax.dataset != 'kitti':
            raise ValueError(f'{stem}.pkl uses the {tax.name!r} taxonomy, which KittiDataset '
                             "cannot name; load camera='mv' with NuScenesDataset")
        cfg = dict(type='KittiDataset', load_type='fov_image_based',
                   data_prefix=dict(img=f'images/{camera}'), **common)
    cfg.update(overrides)
    return cfg

