"""KITTI BEV / 3D AP through upstream mmdet3d on the CPU path of mono3d_plugins.compat."""
import importlib
import os
import sys
import types

import mmengine
import numba.cuda
import numpy as np
import pytest
import torch
from mmdet3d.evaluation import KittiMetric
from mmdet3d.evaluation.functional import kitti_eval, kitti_utils
from mmdet3d.evaluation.functional.kitti_utils.eval import bev_box_overlap, d3_box_overlap
from mmdet3d.structures import CameraInstance3DBoxes

from mono3d_plugins.compat import kitti_rotated_iou
from tests.support.kitti_scene import (
    CAM2IMG,
    IMG_HEIGHT,
    IMG_WIDTH,
    LIDAR2CAM,
    NUM_FRAMES,
    kitti_annos,
    make_scene,
)

EVAL_TYPES = ('bbox', 'bev', '3d')
CAR_AP_PREFIX = 'KITTI/Car_'


@pytest.fixture(scope='module')
def kitti_scene():
    """``(frames, scores)`` of :func:`tests.support.kitti_scene.make_scene`."""
    return make_scene()


@pytest.fixture(scope='module')
def gt_annos(kitti_scene):
    """KITTI ground-truth annotations of the scene (48 Cars over 16 frames)."""
    frames, _ = kitti_scene
    return [kitti_annos(boxes, np.zeros(len(boxes))) for boxes in frames]


def _car_aps(ap_dict, kind):
    """The 12 Car APs of one kind ('2D', 'BEV' or '3D'): AP11 / AP40 x 3 difficulties x 2."""
    aps = {k: v for k, v in ap_dict.items() if k.startswith(f'{CAR_AP_PREFIX}{kind}_')}
    assert len(aps) == 12, sorted(ap_dict)
    return aps


def _evaluate(gt_annos, dt_annos):
    # A fresh list: kitti_eval appends 'aos' to the eval_types it is given.
    return kitti_eval(gt_annos, dt_annos, ['Car'], eval_types=list(EVAL_TYPES))[1]


def test_cpu_function_is_installed_and_install_is_idempotent():
    cpu_expected = (os.environ.get(kitti_rotated_iou.FORCE_CPU_ENV) == '1'
                    or not numba.cuda.is_available())
    module = importlib.import_module(kitti_rotated_iou.ROTATE_IOU_MODULE)
    shim = kitti_rotated_iou._rotate_iou_gpu_eval_on_cpu
    assert (module.rotate_iou_gpu_eval is shim) == cpu_expected
    assert kitti_rotated_iou.apply() == cpu_expected
    assert kitti_rotated_iou.apply() == cpu_expected
    assert importlib.import_module(kitti_rotated_iou.ROTATE_IOU_MODULE) is module


def test_cuda_kernel_kept_when_cuda_is_available_unless_forced(monkeypatch):
    def cuda_kernel(boxes, query_boxes, criterion=-1, device_id=0):
        raise AssertionError('stands in for the CUDA kernel; never called here')

    upstream = types.ModuleType(kitti_rotated_iou.ROTATE_IOU_MODULE)
    upstream.rotate_iou_gpu_eval = cuda_kernel
    monkeypatch.setitem(sys.modules, kitti_rotated_iou.ROTATE_IOU_MODULE, upstream)
    monkeypatch.setattr(numba.cuda, 'is_available', lambda: True)
    monkeypatch.delenv(kitti_rotated_iou.FORCE_CPU_ENV, raising=False)
    assert kitti_rotated_iou.apply() is False
    assert upstream.rotate_iou_gpu_eval is cuda_kernel

    monkeypatch.setenv(kitti_rotated_iou.FORCE_CPU_ENV, '1')
    assert kitti_rotated_iou.apply() is True
    assert sys.modules[kitti_rotated_iou.ROTATE_IOU_MODULE] is upstream
    assert upstream.rotate_iou_gpu_eval is kitti_rotated_iou._rotate_iou_gpu_eval_on_cpu


def test_stand_in_module_replaces_the_unimportable_upstream_one(monkeypatch):
    # Without CUDA, importing upstream's rotate_iou raises (its kernel compiles at import):
    # the install registers a stand-in instead, which eval.py's call-time import resolves to.
    monkeypatch.delitem(sys.modules, kitti_rotated_iou.ROTATE_IOU_MODULE, raising=False)
    monkeypatch.setattr(kitti_utils, 'rotate_iou', None, raising=False)
    monkeypatch.setattr(numba.cuda, 'is_available', lambda: False)
    assert kitti_rotated_iou.apply() is True
    stand_in = sys.modules[kitti_rotated_iou.ROTATE_IOU_MODULE]
    assert kitti_utils.rotate_iou is stand_in
    assert stand_in.rotate_iou_gpu_eval is kitti_rotated_iou._rotate_iou_gpu_eval_on_cpu
    bev = np.array([[1.0, 10.0, 4.0, 2.0, 0.4]])
    np.testing.assert_allclose(bev_box_overlap(bev, bev), [[1.0]], atol=1e-6)


def test_upstream_bev_and_3d_overlaps_run_on_the_cpu_path():
    # BEV boxes (x, z, l, w, ry); 3D boxes (x, y, z, l, h, w, ry) with y the bottom (y down).
    bev = np.array([[1.0, 10.0, 4.0, 2.0, 0.4]])
    c, s = np.cos(0.4), np.sin(0.4)
    half_length_on = bev + [[2.0 * c, -2.0 * s, 0.0, 0.0, 0.0]]  # shifted l/2 along its axis
    np.testing.assert_allclose(bev_box_overlap(bev, np.concatenate([bev, half_length_on])),
                               [[1.0, 1 / 3]], atol=1e-6)

    box = np.array([[1.0, 1.6, 10.0, 4.0, 1.5, 2.0, 0.4]])
    half_height_up = box - [[0.0, 0.75, 0.0, 0.0, 0.0, 0.0, 0.0]]
    # d3_box_overlap asks the rotated IoU for raw BEV intersections (criterion 2) and turns
    # them into volumes: half the height in common gives (V / 2) / (2 V - V / 2) = 1 / 3.
    np.testing.assert_allclose(d3_box_overlap(box, np.concatenate([box, half_height_up])),
                               [[1.0, 1 / 3]], atol=1e-6)


def test_kitti_eval_perfect_detections_give_100_ap(gt_annos, kitti_scene):
    frames, scores = kitti_scene
    boxes_2d = np.concatenate([a['bbox'] for a in gt_annos])
    assert len(boxes_2d) == 3 * NUM_FRAMES
    # All inside the image and taller than 40 px: every car counts for easy, moderate and hard.
    assert (boxes_2d[:, :2] > 0).all() and (boxes_2d[:, 2] < IMG_WIDTH).all()
    assert (boxes_2d[:, 3] < IMG_HEIGHT).all() and (boxes_2d[:, 3] - boxes_2d[:, 1] > 40).all()
    ap = _evaluate(gt_annos, [kitti_annos(b, s, np.float32) for b, s in zip(frames, scores)])
    for kind in ('2D', 'BEV', '3D'):
        for name, value in _car_aps(ap, kind).items():
            assert value == pytest.approx(100.0, abs=1e-6), name


def test_kitti_eval_detections_off_in_depth_or_height_lose_3d_ap(gt_annos, kitti_scene):
    frames, scores = kitti_scene
    # 3 m deeper, same 2D boxes: 2D AP stays 100, no BEV / 3D match at IoU >= 0.5.
    deeper = []
    for boxes, frame_scores, gt in zip(frames, scores, gt_annos):
        moved = boxes + [[0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0]]
        deeper.append(dict(kitti_annos(moved, frame_scores, np.float32),
                           bbox=gt['bbox'].astype(np.float32)))
    ap = _evaluate(gt_annos, deeper)
    assert all(v == pytest.approx(100.0, abs=1e-6) for v in _car_aps(ap, '2D').values())
    assert all(v < 1.0 for v in _car_aps(ap, 'BEV').values())
    assert all(v < 1.0 for v in _car_aps(ap, '3D').values())

    # Lifted by half their height: BEV AP stays 100, 3D IoU is 1/3 < 0.5, so 3D AP drops to 0.
    lifted = []
    for boxes, frame_scores, gt in zip(frames, scores, gt_annos):
        moved = boxes.copy()
        moved[:, 1] -= 0.5 * boxes[:, 4]
        lifted.append(dict(kitti_annos(moved, frame_scores, np.float32),
                           bbox=gt['bbox'].astype(np.float32)))
    ap = _evaluate(gt_annos, lifted)
    assert all(v == pytest.approx(100.0, abs=1e-6) for v in _car_aps(ap, 'BEV').values())
    assert all(v < 1.0 for v in _car_aps(ap, '3D').values())


def _write_v2_infos(path, frames, gt_annos):
    """mmdet3d v2 info file: ``metainfo.categories`` and per-frame camera-frame ``instances``."""
    categories = {'Pedestrian': 0, 'Cyclist': 1, 'Car': 2}
    data_list = []
    for idx, (boxes, gt) in enumerate(zip(frames, gt_annos)):
        instances = [dict(bbox=gt['bbox'][i].tolist(), bbox_label=categories['Car'],
                          bbox_3d=boxes[i].tolist(), bbox_label_3d=categories['Car'],
                          truncated=0.0, occluded=0, alpha=float(gt['alpha'][i]), score=0.0,
                          difficulty=0)
                     for i in range(len(boxes))]
        data_list.append(dict(
            sample_idx=idx,
            images=dict(CAM2=dict(img_path=f'{idx:06d}.png', height=IMG_HEIGHT, width=IMG_WIDTH,
                                  cam2img=CAM2IMG.tolist(), lidar2cam=LIDAR2CAM.tolist(),
                                  lidar2img=(CAM2IMG @ LIDAR2CAM).tolist())),
            instances=instances))
    mmengine.dump(dict(metainfo=dict(categories=categories, dataset='kitti', info_version='1.1'),
                       data_list=data_list), str(path))


def test_kitti_metric_perfect_camera_box_predictions_give_100_ap(tmp_path, kitti_scene,
                                                                 gt_annos):
    frames, scores = kitti_scene
    ann_file = tmp_path / 'kitti_infos_val.pkl'
    _write_v2_infos(ann_file, frames, gt_annos)
    metric = KittiMetric(ann_file=str(ann_file), metric='bbox')
    metric.dataset_meta = dict(classes=['Pedestrian', 'Cyclist', 'Car'])
    for idx, (boxes, frame_scores) in enumerate(zip(frames, scores)):
        pred_3d = dict(bboxes_3d=CameraInstance3DBoxes(torch.as_tensor(boxes, dtype=torch.float32)),
                       scores_3d=torch.as_tensor(frame_scores, dtype=torch.float32),
                       labels_3d=torch.full((len(boxes),), 2, dtype=torch.long))
        metric.process({}, [dict(pred_instances_3d=pred_3d, pred_instances=dict(),
                                 sample_idx=idx)])
    results = metric.evaluate(NUM_FRAMES)
    prefix = 'Kitti metric/pred_instances_3d/'
    ap = {k[len(prefix):]: v for k, v in results.items() if k.startswith(prefix)}
    for kind in ('2D', 'BEV', '3D'):
        for name, value in _car_aps(ap, kind).items():
            assert value == pytest.approx(100.0, abs=1e-3), name
