"""Upstream datasets and the upstream SMOKE pipeline / model on the real KITTI and nuScenes
samples of mmdet3d's test data (read in place; see tests/support/upstream_samples.py)."""
import os.path as osp

import numpy as np
import pytest
import torch
from mmengine.config import Config

from tests.support.upstream_samples import kitti_dataset, write_nuscenes_mono3d_infos

SMOKE_CFG = 'smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py'


def _project(points, cam2img):
    cam2img = np.asarray(cam2img, dtype=np.float64)
    P = np.eye(4)
    P[:cam2img.shape[0], :cam2img.shape[1]] = cam2img
    hom = np.concatenate([points, np.ones((len(points), 1))], axis=1) @ P.T
    return hom[:, :2] / hom[:, 2:3]


def _raw_sample(dataset, i):
    """The pipeline's output without Pack3DDetInputs (train-mode __getitem__ needs it)."""
    return dataset.pipeline(dataset.get_data_info(i))


def _assert_corner_hull_matches_2d_boxes(boxes, cam2img, bboxes_2d, img_shape, tol):
    """The 2D hull of the projected 3D corners matches the annotated 2D box: checks the
    dimension order and the yaw sign of the converted boxes, not only their centres."""
    corners = boxes.corners.numpy().reshape(-1, 3)
    uv = _project(corners, cam2img).reshape(len(boxes), 8, 2)
    hull = np.concatenate([uv.min(1), uv.max(1)], axis=1)
    hull[:, [0, 2]] = hull[:, [0, 2]].clip(0, img_shape[1])
    hull[:, [1, 3]] = hull[:, [1, 3]].clip(0, img_shape[0])
    np.testing.assert_allclose(hull, bboxes_2d, atol=tol)


@pytest.fixture(scope='module')
def smoke_cfg():
    import mmdet3d
    return Config.fromfile(osp.join(osp.dirname(mmdet3d.__file__), '.mim', 'configs', SMOKE_CFG))


@pytest.mark.parametrize('dataset_type', ['KittiDataset', 'KittiMono3DDataset'])
def test_real_kitti_frames_load_and_centres_project(upstream_testdata, tmp_path, dataset_type):
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                     with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True)]
    dataset = kitti_dataset(upstream_testdata, tmp_path, pipeline, dataset_type)
    assert len(dataset) == 2
    labels = []
    for i in range(len(dataset)):
        res = _raw_sample(dataset, i)
        boxes = res['gt_bboxes_3d']
        assert res['img'].shape[:2] == (res['images']['CAM2']['height'],
                                        res['images']['CAM2']['width'])
        # the stored centre_2d is the projection of the gravity centre of the
        # camera box: checks the bottom/gravity conventions of the conversion.
        proj = _project(boxes.gravity_center.numpy(), res['cam2img'])
        np.testing.assert_allclose(proj, res['centers_2d'], atol=1.0)
        np.testing.assert_allclose(boxes.gravity_center[:, 2].numpy(), res['depths'], atol=0.05)
        _assert_corner_hull_matches_2d_boxes(boxes, res['cam2img'], res['gt_bboxes'],
                                             res['img'].shape, tol=12.0)
        # the 2D boxes contain the projected centres
        b = res['gt_bboxes']
        assert ((proj[:, 0] >= b[:, 0]) & (proj[:, 0] <= b[:, 2]) & (proj[:, 1] >= b[:, 1])
                & (proj[:, 1] <= b[:, 3])).all()
        labels.append(res['gt_labels_3d'].tolist())
    assert labels == [[0], [2, 2, 2, 1]]  # 000000: a pedestrian; 000007: 3 cars, a cyclist


def test_upstream_smoke_pipeline_and_model_on_real_kitti(upstream_testdata, tmp_path,
                                                          smoke_cfg):
    from mmdet3d.registry import MODELS
    from mmengine.dataset import pseudo_collate
    dataset = kitti_dataset(upstream_testdata, tmp_path, smoke_cfg.train_pipeline)
    torch.manual_seed(0)
    samples = [dataset[i] for i in range(len(dataset))]
    for s in samples:  # AffineResize to 1280x384, trans_mat to the stride-4 feature map
        assert tuple(s['inputs']['img'].shape) == (3, 384, 1280)
        assert s['data_samples'].metainfo['trans_mat'].shape == (3, 3)
    model_cfg = smoke_cfg.model.copy()
    model_cfg.backbone.init_cfg = None
    model_cfg.neck.use_dcn = False  # mmcv's CPU DCN is ~7x slower; identical otherwise
    model = MODELS.build(model_cfg)
    batch = model.data_preprocessor(pseudo_collate(samples), training=True)
    losses = model.loss(batch['inputs'], batch['data_samples'])
    total = sum(v for k, v in losses.items() if 'loss' in k)
    assert torch.isfinite(total) and total > 0
    total.backward()
    model.eval()
    with torch.no_grad():
        preds = model.predict(batch['inputs'], batch['data_samples'])
    assert len(preds) == 2 and preds[0].pred_instances_3d.bboxes_3d.tensor.shape[-1] == 7


def test_real_nuscenes_back_left_loads(upstream_testdata, tmp_path):
    from mmdet3d.registry import DATASETS
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                     with_attr_label=True, with_bbox_3d=True, with_label_3d=True,
                     with_bbox_depth=True)]
    classes = ['car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
               'motorcycle', 'pedestrian', 'traffic_cone', 'barrier']
    for dataset_type in ('NuScenesDataset', 'NuScenesMono3DDataset'):
        dataset = DATASETS.build(dict(
            type=dataset_type, data_root=spec['data_root'], ann_file=spec['ann_file'],
            data_prefix=spec['data_prefix'], pipeline=pipeline, load_type='mv_image_based',
            modality=dict(use_lidar=False, use_camera=True), box_type_3d='Camera',
            use_valid_flag=True, metainfo=dict(classes=classes), test_mode=False))
        assert len(dataset) == 1
        res = _raw_sample(dataset, 0)
        assert res['img'].shape == (900, 1600, 3)
        boxes = res['gt_bboxes_3d']
        assert len(boxes) == 5 and boxes.tensor.shape[1] == 9  # + velocity
        proj = _project(boxes.gravity_center.numpy(), res['cam2img'])
        np.testing.assert_allclose(proj, res['centers_2d'], atol=1.0)
        _assert_corner_hull_matches_2d_boxes(boxes, res['cam2img'], res['gt_bboxes'],
                                             res['img'].shape, tol=8.0)
        assert sorted(res['gt_labels_3d'].tolist()) == [7, 7, 8, 8, 8]


def test_kitti_infos_without_cam_instances_are_rejected(upstream_testdata, tmp_path):
    """Upstream raises a bare KeyError; ours names the file, the sample and the key."""
    from mmdet3d.registry import DATASETS

    from mono3d_plugins.geometry import CameraInputError
    cfg = dict(type='KittiMono3DDataset', data_root=str(upstream_testdata / 'kitti'),
               ann_file='kitti_infos_train.pkl', data_prefix=dict(img='training/image_2'),
               pipeline=[], modality=dict(use_lidar=False, use_camera=True),
               box_type_3d='Camera', metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car']))
    with pytest.raises(CameraInputError, match=r"kitti_infos_train.pkl sample 0: key "
                                               r"cam_instances\['CAM2'\] is missing"):
        DATASETS.build(cfg)
    with pytest.raises(KeyError):
        DATASETS.build(dict(cfg, type='KittiDataset', load_type='fov_image_based'))
