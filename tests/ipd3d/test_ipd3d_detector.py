"""IPD3D detector: backbone -> neck -> IPDNeck -> head, predictions in the real camera frame."""
import copy

import numpy as np
import pytest
import torch
from mmdet3d.models.detectors import SingleStageMono3DDetector
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.config import Config
from mmengine.dataset import pseudo_collate
from mmengine.structures import InstanceData

from mono3d_plugins import synthetic
from mono3d_plugins.geometry import apply_affine, virtual_camera
from mono3d_plugins.ipd3d import IPD3D
from tests.support.ipd3d_models import (
    CAMS,
    DEPTH,
    IMG_SCALE,
    ORI_SIZE,
    POINTS,
    SMOKE_BASE,
    STRIDE,
    blob_batch,
    blob_detector,
    blob_images,
    fixed_prediction_detector,
    make_sample,
    project,
    to_input,
)


def centre_error_bound(focal):
    """Half a feature cell in each axis, in metres at DEPTH, for a camera of this focal."""
    half_cell_px = 0.5 * STRIDE / (IMG_SCALE[0] / ORI_SIZE[0])  # original-image pixels
    return np.hypot(half_cell_px, half_cell_px) * DEPTH / focal + 1e-3


def test_registered_subclass_of_upstream_mono3d_detector():
    assert MODELS.get('IPD3D') is IPD3D and issubclass(IPD3D, SingleStageMono3DDetector)
    with pytest.raises(ValueError, match='needs a bbox_head'):
        IPD3D(backbone=dict(type='IPD3DTestPool'))
    assert not blob_detector(ipd_neck=None).with_ipd_neck
    assert blob_detector().with_ipd_neck


@pytest.mark.parametrize('center', ['principal_point', 'image_center'])
def test_decoded_boxes_are_in_the_real_camera_frame(center):
    """The virtual-camera identity: warped features + virtual metas decode the real point."""
    model = blob_detector(ipd_neck=dict(type='IPDNeck', virtual_focal=1000.0, center=center))
    samples, imgs = blob_batch()
    with torch.no_grad():
        out = model.predict(dict(imgs=imgs), samples)
        _, virtual = model.head_inputs(dict(imgs=imgs), samples)
    for name, sample, head_sample in zip(('front', 'rear'), out, virtual):
        boxes = sample.pred_instances_3d.bboxes_3d
        assert len(boxes) == 1
        centre = boxes.gravity_center[0].double().numpy()
        scale = 1000.0 / CAMS[name][0][0]
        assert np.abs(centre - POINTS[name]).max() < centre_error_bound(1000.0), (name, centre)
        # the same cell decoded with the REAL camera (what skipping the virtual cam2img would
        # give) is off by |x| |1 - s| laterally: the features really were warped
        wrong_x = POINTS[name][0] * scale
        assert abs(centre[0] - wrong_x) > 0.5
        assert sample.metainfo['cam2img'] == CAMS[name]  # the caller's sample as packed
        assert 'ipd_affine' not in sample.metainfo and 'ori_cam2img' not in sample.metainfo
        # the head decoded in the virtual camera
        meta = head_sample.metainfo
        np.testing.assert_allclose(meta['ori_cam2img'], CAMS[name])
        np.testing.assert_allclose(np.diag(meta['ipd_affine'])[:2], scale)
        np.testing.assert_allclose(np.diag(meta['cam2img'])[:2], 1000.0)


def test_without_ipd_the_same_blobs_decode_in_place():
    model = blob_detector(ipd_neck=None)
    samples, imgs = blob_batch()
    with torch.no_grad():
        out = model.predict(dict(imgs=imgs), samples)
    for name, sample in zip(('front', 'rear'), out):
        centre = sample.pred_instances_3d.bboxes_3d.gravity_center[0].double().numpy()
        assert np.abs(centre - POINTS[name]).max() < centre_error_bound(CAMS[name][0][0])
        assert 'ipd_affine' not in sample.metainfo


def test_predict_twice_and_loss_do_not_apply_the_affine_twice():
    model = blob_detector()
    samples, imgs = blob_batch()
    for sample, name in zip(samples, ('front', 'rear')):
        box = np.concatenate([project(CAMS[name], POINTS[name]) - 40,
                              project(CAMS[name], POINTS[name]) + 40])
        box = apply_affine(to_input(), box.reshape(2, 2)).reshape(4)
        sample.gt_instances = InstanceData(bboxes=torch.tensor(box[None], dtype=torch.float32),
                                           labels=torch.tensor([0]))
        sample.gt_instances_3d = InstanceData(
            bboxes_3d=CameraInstance3DBoxes(torch.tensor([[*POINTS[name], 3.9, 1.6, 1.6, 0.]]),
                                            origin=(0.5, 0.5, 0.5)),
            labels_3d=torch.tensor([0]), depths=torch.tensor([DEPTH]),
            centers_2d=torch.tensor(box[None, :2] / 2 + box[None, 2:] / 2, dtype=torch.float32))
    before = [copy.deepcopy(s) for s in samples]

    # loss: the head sees the neck's virtual samples, the caller's stay as packed
    losses = model.loss(dict(imgs=imgs), samples)
    feats, virtual = model.ipd_neck(model.backbone(imgs), before)
    expected = model.bbox_head.loss(feats, virtual)
    for key in expected:
        torch.testing.assert_close(losses[key], expected[key], rtol=0, atol=0)
    for s, b in zip(samples, before):
        np.testing.assert_array_equal(s.metainfo['cam2img'], b.metainfo['cam2img'])
        assert 'ipd_affine' not in s.metainfo
        torch.testing.assert_close(s.gt_instances.bboxes, b.gt_instances.bboxes)
        torch.testing.assert_close(s.gt_instances_3d.centers_2d, b.gt_instances_3d.centers_2d)
    assert not torch.allclose(virtual[0].gt_instances.bboxes, before[0].gt_instances.bboxes)

    with torch.no_grad():
        first = [s.pred_instances_3d.bboxes_3d.tensor.clone()
                 for s in model.predict(dict(imgs=imgs), samples)]
        second = model.predict(dict(imgs=imgs), samples)
        # a loss after predict starts from the pipeline's state as well
        torch.testing.assert_close(model.loss(dict(imgs=imgs), samples)['loss_cls'],
                                   losses['loss_cls'], rtol=0, atol=0)
    for s, boxes, record in zip(second, first, before):
        torch.testing.assert_close(s.pred_instances_3d.bboxes_3d.tensor, boxes, rtol=0, atol=0)
        # predict adds the predictions and changes nothing else
        assert s.metainfo.keys() == record.metainfo.keys()
        for key in ('cam2img', 'trans_mat'):
            np.testing.assert_array_equal(s.metainfo[key], record.metainfo[key])
        assert 'ipd_affine' not in s.metainfo
        torch.testing.assert_close(s.gt_instances.bboxes, record.gt_instances.bboxes,
                                   rtol=0, atol=0)


def test_tensor_mode_needs_the_samples_and_warps_like_predict():
    model = blob_detector()
    samples, imgs = blob_batch()
    with pytest.raises(ValueError, match='needs the batch data samples'):
        model(dict(imgs=imgs), mode='tensor')
    cls_scores, _ = model(dict(imgs=imgs), samples, mode='tensor')
    expected = model.bbox_head(model.ipd_neck(model.backbone(imgs), samples).feats)[0]
    torch.testing.assert_close(cls_scores[0], expected[0], rtol=0, atol=0)
    assert 'ipd_affine' not in samples[0].metainfo


def test_2d_boxes_come_back_in_real_input_pixels():
    model = blob_detector(head='IPD3DTest2DHead')
    samples, imgs = blob_batch()
    with torch.no_grad():
        out = model.predict(dict(imgs=imgs), samples)
    for name, sample in zip(('front', 'rear'), out):
        box = sample.pred_instances.bboxes[0].double().numpy()
        real = apply_affine(to_input(), project(CAMS[name], POINTS[name])[None])[0]
        scale = 1000.0 / CAMS[name][0][0]
        # centre: the peak cell's centre mapped back (within half a cell, scaled by 1 / s)
        half_cell = 0.5 * STRIDE / min(1.0, scale)
        np.testing.assert_allclose((box[:2] + box[2:]) / 2, real, atol=half_cell + 1e-3)
        # size: 20 virtual pixels are 20 / s real ones
        np.testing.assert_allclose(box[2:] - box[:2], 20.0 / scale, rtol=1e-5)
        assert sample.pred_instances.labels.tolist() == [0]


def test_image_level_ipd_decodes_the_real_point_and_predicts_twice_the_same():
    """Samples as VirtualCameraTransform packs them (image already virtual), no ipd_neck."""
    model = blob_detector(ipd_neck=None)
    samples, pixels = [], []
    for name in ('front', 'rear'):
        affine, virtual = virtual_camera(np.asarray(CAMS[name]), 1000.0)
        samples.append(make_sample(virtual.tolist(), ori_cam2img=CAMS[name], ipd_affine=affine))
        pixels.append(apply_affine(to_input(), project(virtual, POINTS[name])[None])[0])
    imgs = blob_images(pixels)
    with torch.no_grad():
        first = [s.pred_instances_3d.bboxes_3d.gravity_center.clone()
                 for s in model.predict(dict(imgs=imgs), samples)]
        second = model.predict(dict(imgs=imgs), samples)
    for name, sample, centre in zip(('front', 'rear'), second, first):
        assert np.abs(centre[0].double().numpy() - POINTS[name]).max() < \
            centre_error_bound(1000.0)
        torch.testing.assert_close(sample.pred_instances_3d.bboxes_3d.gravity_center, centre,
                                   rtol=0, atol=0)
        # the metainfo stays as packed: virtual cam2img, the real camera in ori_cam2img
        np.testing.assert_allclose(sample.metainfo['cam2img'],
                                   virtual_camera(np.asarray(CAMS[name]), 1000.0)[1])
        assert sample.metainfo['ori_cam2img'] == CAMS[name]


def test_label_mapping_and_velocity_padding():
    # nuScenes car 0, pedestrian 7, bicycle 5 -> KITTI Car 2, Pedestrian 0, Cyclist 1; truck 1
    # dropped
    model, boxes = fixed_prediction_detector(
        label_mapping=[2, -1, -1, -1, -1, 1, -1, 0, -1, -1], pred_box_dim=9)
    samples, imgs = blob_batch()
    with torch.no_grad():
        pred = model.predict(dict(imgs=imgs), samples)[0].pred_instances_3d
    assert pred.labels_3d.tolist() == [2, 0, 1]
    torch.testing.assert_close(pred.scores_3d, torch.tensor([0.9, 0.8, 0.7]))
    assert pred.bboxes_3d.box_dim == 9
    torch.testing.assert_close(pred.bboxes_3d.tensor[:, :7], boxes[:3])
    assert (pred.bboxes_3d.tensor[:, 7:] == 0).all()
    plain, _ = fixed_prediction_detector()
    with torch.no_grad():
        pred = plain.predict(dict(imgs=imgs), samples)[0].pred_instances_3d
    assert pred.labels_3d.tolist() == [0, 7, 5, 1] and pred.bboxes_3d.box_dim == 7
    for bad in ([0] * 9, [0] * 9 + [-2], [0.5] * 10):
        with pytest.raises(ValueError, match='label_mapping'):
            fixed_prediction_detector(label_mapping=bad)
    with pytest.raises(ValueError, match='pred_box_dim'):
        fixed_prediction_detector(pred_box_dim=8.5)


@pytest.fixture(scope='module')
def kitti_like_world(tmp_path_factory):
    root = tmp_path_factory.mktemp('ipd3d_det_world')
    synthetic.generate(root, frames=2, val_frames=0, cameras=(synthetic.PRESETS['kitti'],),
                       seed=4, progress=False)
    return root


def pipeline_batch(root, img_scale=(320, 96)):
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                     with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
                dict(type='AffineResize', img_scale=img_scale, down_ratio=4),
                dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes', 'gt_bboxes_labels',
                                                   'gt_bboxes_3d', 'gt_labels_3d',
                                                   'centers_2d', 'depths'])]
    dataset = DATASETS.build(synthetic.dataset_cfg(root, 'kitti', 'train', pipeline=pipeline))
    return pseudo_collate([dataset[i] for i in range(len(dataset))])


def small_smoke_cfg(**kwargs):
    cfg = Config.fromfile(SMOKE_BASE).model.to_dict()
    cfg.update(backbone=dict(type='mmdet.ResNet', depth=18, num_stages=4, out_indices=(3, ),
                             norm_cfg=dict(type='BN'), norm_eval=False, init_cfg=None),
               neck=dict(type='mmdet.CTResNetNeck', in_channels=512,
                         num_deconv_filters=(64, 32, 32), num_deconv_kernels=(4, 4, 4),
                         use_dcn=False),
               **kwargs)
    cfg['bbox_head'].update(in_channels=32, feat_channels=32, cls_branch=(32, ),
                            reg_branch=((32, ), ))
    return cfg


def test_without_ipd_neck_it_is_upstream_smoke(kitti_like_world):
    """Same weights -> identical losses and predictions as upstream SMOKEMono3D."""
    torch.manual_seed(0)
    smoke = MODELS.build(small_smoke_cfg())
    ipd = MODELS.build(small_smoke_cfg(type='IPD3D', ipd_neck=None))
    assert list(ipd.state_dict()) == list(smoke.state_dict())
    with torch.no_grad():
        smoke.bbox_head.conv_cls.bias.fill_(1.0)  # enough detections above 0.25
    ipd.load_state_dict(smoke.state_dict())
    batch = pipeline_batch(kitti_like_world)
    outs = []
    for model in (smoke, ipd):
        data = model.data_preprocessor(copy.deepcopy(batch), True)
        losses = model(**data, mode='loss')
        model.eval()
        with torch.no_grad():
            preds = model(**model.data_preprocessor(copy.deepcopy(batch), False),
                          mode='predict')
        model.train()
        outs.append((losses, preds))
    (loss_s, pred_s), (loss_i, pred_i) = outs
    assert loss_s.keys() == loss_i.keys()
    for key in loss_s:
        torch.testing.assert_close(loss_i[key], loss_s[key], rtol=0, atol=0)
    assert sum(len(p.pred_instances_3d) for p in pred_s) > 0
    for ps, pi in zip(pred_s, pred_i):
        torch.testing.assert_close(pi.pred_instances_3d.bboxes_3d.tensor,
                                   ps.pred_instances_3d.bboxes_3d.tensor, rtol=0, atol=0)
        torch.testing.assert_close(pi.pred_instances_3d.scores_3d,
                                   ps.pred_instances_3d.scores_3d, rtol=0, atol=0)
        assert pi.metainfo.keys() == ps.metainfo.keys()


def test_ipd3d_head_behind_ipd_neck_trains_on_pipeline_samples(kitti_like_world):
    cfg = small_smoke_cfg(type='IPD3D', ipd_neck=dict(type='IPDNeck', virtual_focal=900.0))
    cfg['bbox_head'].update(type='IPD3DHead', class_names=['Pedestrian', 'Cyclist', 'Car'],
                            class_groups=[['Car'], ['Pedestrian', 'Cyclist']],
                            gaussian_radius_scale=2.0)
    model = MODELS.build(cfg)
    data = model.data_preprocessor(pipeline_batch(kitti_like_world), True)
    losses = model(**data, mode='loss')
    total = losses['loss_cls'] + losses['loss_bbox']
    assert torch.isfinite(total) and losses['loss_bbox'] > 0
    total.backward()
    assert model.backbone.conv1.weight.grad.abs().sum() > 0
