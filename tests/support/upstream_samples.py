"""The real KITTI / nuScenes samples of mmdet3d's test data, made loadable for mono 3D.

The samples live in ``shared/upstream_testdata`` beside the checkout or one of its
parents (override with the environment variable ``MONO3D_UPSTREAM_TESTDATA``) and are
read in place, never copied; without them the tests that need them skip (the
``upstream_testdata`` fixture of ``tests/conftest.py``). Their infos are not directly
usable by monocular pipelines:

- KITTI ``kitti_infos_train.pkl`` (frame 000000) has no ``cam_instances``; frame
  000007 exists only in the old COCO-style ``kitti_infos_mono3d.coco.json``.
- nuScenes ``nus_info.pkl`` names camera images that are absent; the one image
  present (CAM_BACK_LEFT) is described only by ``nus_infos_mono3d.coco.json``.

:func:`write_kitti_mono3d_infos` and :func:`write_nuscenes_mono3d_infos` write v2
infos for them into a folder of the caller's (usually a temporary one).
"""
import json
import os
import os.path as osp
import pickle
from pathlib import Path
from typing import Optional

import numpy as np
from mmdet3d.registry import DATASETS

ENV_VAR = 'MONO3D_UPSTREAM_TESTDATA'
#: Loading steps of upstream's mono 3D pipelines, and the keys they pack.
LOAD = [dict(type='LoadImageFromFileMono3D'),
        dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_bbox_3d=True,
             with_label_3d=True, with_bbox_depth=True)]
PACK_KEYS = ['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
             'centers_2d', 'depths']

KITTI_CLASSES = ('Pedestrian', 'Cyclist', 'Car')
NUSCENES_CLASSES = ('car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
                    'motorcycle', 'pedestrian', 'traffic_cone', 'barrier')
NUSCENES_BACK_LEFT = ('samples/CAM_BACK_LEFT/'
                      'n015-2018-07-18-11-07-57+0800__CAM_BACK_LEFT__1531883530447423.jpg')


def find_shared_folder(name: str, env_var: str) -> Optional[Path]:
    """Locate ``shared/<name>``, or return None.

    Order: ``$<env_var>``; then ``shared/<name>`` beside the checkout or beside any of its
    parents (the working directory plays no part).
    """
    env = os.environ.get(env_var)
    if env:
        return Path(env) if Path(env).is_dir() else None
    checkout = Path(__file__).resolve().parents[2]
    for parent in checkout.parents:
        candidate = parent / 'shared' / name
        if candidate.is_dir():
            return candidate
    return None


def find_upstream_testdata() -> Optional[Path]:
    """Locate the upstream test data folder (:func:`find_shared_folder`), or return None."""
    return find_shared_folder('upstream_testdata', ENV_VAR)


def _require_testdata(root: Optional[os.PathLike]) -> Path:
    root = Path(root) if root is not None else find_upstream_testdata()
    if root is None or not root.is_dir():
        raise FileNotFoundError(
            f'upstream test data not found; set {ENV_VAR} to the folder that holds '
            'kitti/ and nuscenes/ (mmdetection3d tests/data)')
    return root


def _coco_instance(ann: dict, dataset: str, cam2img=None) -> dict:
    """Convert one old (mmdet3d 0.x) COCO-style mono3d annotation into a v2 camera instance.

    ``bbox_cam3d`` there is ``[x, y, z, d0, d1, d2, ry]`` about the gravity centre and
    ``center2d`` is ``[u, v, depth]``. v2 differs per dataset:

    - KITTI: dims are already (l, h, w); the centre is in the coordinates of camera 2
      (``K^-1 P2[:, 3]`` added to the rectified camera-0 frame that v2 uses with
      ``cam2img = P2``) and v2 boxes use the bottom centre (``y + h / 2``).
    - nuScenes: dims are (w, l, h) and the yaw has the opposite sign; v2 camera
      instances use (l, h, w), ``-yaw`` and keep the gravity centre (mmdet3d 1.x's
      ``nuscenes_converter``).
    """
    x1, y1, w, h = ann['bbox']
    box3d = np.asarray(ann['bbox_cam3d'], dtype=np.float64)
    if dataset == 'kitti':
        P = np.asarray(cam2img, dtype=np.float64)
        box3d[:3] -= np.linalg.solve(P[:3, :3], P[:3, 3])
        box3d[1] += box3d[4] / 2.0
    else:
        box3d[3:6] = box3d[[4, 5, 3]]
        box3d[6] = -box3d[6]
    return dict(bbox=[x1, y1, x1 + w, y1 + h], bbox_label=ann['category_id'],
                bbox_3d=box3d.tolist(), bbox_label_3d=ann['category_id'],
                center_2d=list(ann['center2d'][:2]), depth=float(ann['center2d'][2]))


def write_kitti_mono3d_infos(out_dir: os.PathLike, root: Optional[os.PathLike] = None) -> dict:
    """Write a KITTI v2 info file with ``cam_instances`` for frames 000000 and 000007.

    Frame 000000 comes from ``kitti_infos_train.pkl`` (its ``instances`` are
    already camera-frame boxes with ``center_2d`` / ``depth``, copied into
    ``cam_instances['CAM2']``); frame 000007 from ``kitti_infos_mono3d.coco.json``
    (``cam2img = P2``, ``lidar2cam = R0_rect @ Tr_velo_to_cam``).

    Returns:
        dict: ``ann_file``, ``data_root`` and ``data_prefix`` for ``KittiDataset``.
    """
    root = _require_testdata(root) / 'kitti'
    with open(root / 'kitti_infos_train.pkl', 'rb') as f:
        upstream = pickle.load(f)
    categories = {name: i for i, name in enumerate(KITTI_CLASSES)}
    upstream_names = {v: k for k, v in upstream['metainfo']['categories'].items()}
    frame0 = upstream['data_list'][0]
    instances = []
    for inst in frame0['instances']:
        inst = dict(inst)
        name = upstream_names[inst['bbox_label_3d']]
        inst['bbox_label'] = inst['bbox_label_3d'] = categories.get(name, -1)
        instances.append(inst)
    frame0 = dict(frame0, instances=instances, cam_instances={'CAM2': instances})

    with open(root / 'kitti_infos_mono3d.coco.json') as f:
        coco = json.load(f)
    image = coco['images'][0]
    lidar2cam = np.asarray(image['rect']) @ np.asarray(image['Trv2c'])
    cam2img = np.asarray(image['cam_intrinsic'])
    cam_instances = []
    for ann in coco['annotations']:
        inst = _coco_instance(ann, 'kitti', cam2img)
        inst.update(truncated=0.0, occluded=0, difficulty=0, score=0.0,
                    alpha=_observation_angle(inst['bbox_3d']))
        cam_instances.append(inst)
    # KittiMetric looks ground truth up as data_list[sample_idx]: positional indices
    frame7 = dict(
        sample_idx=1,
        images=dict(CAM2=dict(img_path=osp.basename(image['file_name']),
                              height=image['height'], width=image['width'],
                              cam2img=cam2img.tolist(), lidar2cam=lidar2cam.tolist(),
                              lidar2img=(cam2img @ lidar2cam).tolist())),
        lidar_points=dict(num_pts_feats=4, lidar_path=f'{image["id"]:06d}.bin'),
        instances=cam_instances, cam_instances={'CAM2': cam_instances})
    infos = dict(metainfo=dict(categories=categories, dataset='kitti', info_version='1.1'),
                 data_list=[frame0, frame7])
    ann_file = Path(out_dir) / 'kitti_mono3d_infos.pkl'
    with open(ann_file, 'wb') as f:
        pickle.dump(infos, f)
    return dict(ann_file=str(ann_file), data_root=str(root),
                data_prefix=dict(img='training/image_2'))


def _observation_angle(bbox_3d) -> float:
    """KITTI alpha = ry - arctan2(x, z), wrapped to (-pi, pi]."""
    x, _, z, *_, ry = bbox_3d
    alpha = ry - np.arctan2(x, z)
    return float((alpha + np.pi) % (2 * np.pi) - np.pi)


def write_nuscenes_mono3d_infos(out_dir: os.PathLike,
                                root: Optional[os.PathLike] = None) -> dict:
    """Write a nuScenes v2 info file for the one real camera image (CAM_BACK_LEFT).

    Built from ``nus_infos_mono3d.coco.json``: ``cam2img`` (3x3), ``cam2ego`` and
    ``ego2global`` from the stored quaternions, camera instances with the
    gravity-centre boxes nuScenes v2 uses, ``velocity`` and ``bbox_3d_isvalid``.

    Returns:
        dict: ``ann_file``, ``data_root`` and ``data_prefix`` for ``NuScenesDataset``.
    """
    from scipy.spatial.transform import Rotation

    root = _require_testdata(root) / 'nuscenes'
    with open(root / 'nus_infos_mono3d.coco.json') as f:
        coco = json.load(f)
    image = next(i for i in coco['images'] if i['file_name'] == NUSCENES_BACK_LEFT)

    def pose(quat_wxyz, translation):
        mat = np.eye(4)
        w, x, y, z = quat_wxyz
        mat[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        mat[:3, 3] = translation
        return mat

    cam_instances = []
    for ann in coco['annotations']:
        if ann['image_id'] != image['id']:
            continue
        inst = _coco_instance(ann, 'nuscenes')
        velocity = ann['velo_cam3d'] if isinstance(ann['velo_cam3d'], list) else [0.0, 0.0]
        inst.update(velocity=list(velocity), attr_label=max(ann['attribute_id'], 0),
                    bbox_3d_isvalid=True)
        cam_instances.append(inst)
    cam = 'CAM_BACK_LEFT'
    info = dict(
        sample_idx=0, token=image['token'],
        ego2global=pose(image['ego2global_rotation'], image['ego2global_translation']).tolist(),
        images={cam: dict(img_path=osp.basename(image['file_name']),
                          height=image['height'], width=image['width'],
                          cam2img=image['cam_intrinsic'],
                          cam2ego=pose(image['cam2ego_rotation'],
                                       image['cam2ego_translation']).tolist(),
                          sample_data_token=image['id'])},
        cam_instances={cam: cam_instances}, instances=[])
    categories = {name: i for i, name in enumerate(NUSCENES_CLASSES)}
    infos = dict(metainfo=dict(categories=categories, dataset='nuscenes',
                               version='v1.0-mini', info_version='1.1'),
                 data_list=[info])
    ann_file = Path(out_dir) / 'nuscenes_mono3d_infos.pkl'
    with open(ann_file, 'wb') as f:
        pickle.dump(infos, f)
    return dict(ann_file=str(ann_file), data_root=str(root),
                data_prefix=dict(CAM_BACK_LEFT='samples/CAM_BACK_LEFT'))


def kitti_dataset(upstream_testdata, tmp_path, pipeline, dataset_type='KittiDataset',
                  use_lidar=False):
    """The two real KITTI frames as ``KittiDataset(load_type='fov_image_based')`` samples
    (``dataset_type`` a subclass; ``use_lidar`` also loads frame 000000's Velodyne scan)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    data_prefix = spec['data_prefix']
    if use_lidar:
        data_prefix = dict(data_prefix, pts='training/velodyne')
    return DATASETS.build(dict(
        type=dataset_type, data_root=spec['data_root'], ann_file=spec['ann_file'],
        data_prefix=data_prefix, pipeline=pipeline, load_type='fov_image_based',
        modality=dict(use_lidar=use_lidar, use_camera=True), box_type_3d='Camera',
        metainfo=dict(classes=list(KITTI_CLASSES)), test_mode=False, filter_empty_gt=False))
