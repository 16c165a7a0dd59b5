"""ImVoxelGNet against upstream ImVoxelNet: the identity anchor (expansion 'none', no GIP, one
view) bit for bit, on synthetic inputs and on the real SUN RGB-D sample through upstream's own
config and pipeline; N views; the KITTI path; bad input."""
import copy

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmengine.config import Config
from mmengine.dataset import pseudo_collate

from mono3d_plugins.geometry import CameraInputError
from tests.support.imvoxelgnet_models import (
    SUNRGBD_CONFIG,
    depth_camera,
    indoor_model_cfg,
    indoor_sample,
    kitti_model_cfg,
    kitti_sample,
    lidar_camera,
    random_images,
)

LEARNABLE = dict(type='FeatureExpansion', channels=16, mode='learnable8')
GIP = dict(type='GIPNeck', in_channels=16, mid_channels=(8, 8))


def build_pair(cfg_fn, **gnet_options):
    """Upstream ImVoxelNet (initialised) and ImVoxelGNet with the same weights."""
    upstream = MODELS.build(cfg_fn())
    upstream.init_weights()
    gnet = MODELS.build(cfg_fn(**gnet_options))
    missing, unexpected = gnet.load_state_dict(upstream.state_dict(), strict=False)
    assert not unexpected and all(k.startswith(('feature_expansion', 'gip_neck'))
                                  for k in missing)
    return upstream, gnet


def assert_same_predictions(a_samples, b_samples):
    for a, b in zip(a_samples, b_samples):
        a, b = a.pred_instances_3d, b.pred_instances_3d
        assert torch.equal(a.scores_3d, b.scores_3d) and torch.equal(a.labels_3d, b.labels_3d)
        assert torch.equal(a.bboxes_3d.tensor, b.bboxes_3d.tensor)


def assert_identity(upstream, gnet, inputs, samples):
    """extract_feat, losses (train mode) and predictions (eval) equal bit for bit."""
    upstream.eval()
    gnet.eval()
    with torch.no_grad():
        feats_a, valid_a = upstream.extract_feat(inputs, samples)
        feats_b, valid_b = gnet.extract_feat(inputs, samples)
        assert all(torch.equal(a, b) for a, b in zip(feats_a, feats_b))
        assert torch.equal(valid_a, valid_b) and 0 < valid_a.mean() < 1
        pred_a = upstream.predict(inputs, copy.deepcopy(samples))
        pred_b = gnet.predict(inputs, copy.deepcopy(samples))
    assert sum(len(p.pred_instances_3d.scores_3d) for p in pred_a) > 0
    assert_same_predictions(pred_a, pred_b)
    upstream.train()
    gnet.train()
    losses_a = upstream.loss(inputs, copy.deepcopy(samples))
    losses_b = gnet.loss(inputs, copy.deepcopy(samples))
    assert losses_a.keys() == losses_b.keys()
    for key in losses_a:
        assert torch.equal(torch.as_tensor(losses_a[key]), torch.as_tensor(losses_b[key])), key


def indoor_inputs():
    imgs = random_images(2, 3, 96, 128)
    samples = [indoor_sample(depth_camera()),
               indoor_sample(depth_camera(yaw=0.3), scale_factor=(0.9, 1.1), flip=True)]
    return dict(imgs=imgs), samples


def low_threshold(cfg_fn):
    """The shrunk model, untrained, predicts nothing above 0.01: keep every score."""
    def build(**options):
        cfg = cfg_fn(**options)
        cfg.test_cfg.update(score_thr=0.0, nms_pre=40)
        return cfg
    return build


@pytest.mark.parametrize('mask_behind_camera', [False, True])
def test_identity_with_upstream_on_a_synthetic_indoor_input(mask_behind_camera):
    inputs, samples = indoor_inputs()
    if mask_behind_camera:  # a camera behind the whole volume: the mask changes nothing
        samples = [indoor_sample(depth_camera(position=(0.0, -0.6, 0.0)))]
        inputs = dict(imgs=inputs['imgs'][:1])
    upstream, gnet = build_pair(low_threshold(indoor_model_cfg),
                                mask_behind_camera=mask_behind_camera)
    assert_identity(upstream, gnet, inputs, samples)


def test_identity_on_the_real_sunrgbd_sample_through_upstream_pipeline(upstream_testdata):
    """Upstream's SUN RGB-D ImVoxelNet config (train pipeline for the losses, test pipeline for
    the predictions), its data preprocessor, the model shrunk for the CPU."""
    cfg = Config.fromfile(SUNRGBD_CONFIG)
    root = upstream_testdata / 'sunrgbd'

    def batch(pipeline, training):
        dataset = DATASETS.build(dict(
            type='SUNRGBDDataset', data_root=str(root), ann_file='sunrgbd_infos.pkl',
            data_prefix=dict(pts='points', img='sunrgbd_trainval/image'), pipeline=pipeline,
            test_mode=not training, box_type_3d='Depth', metainfo=cfg.metainfo,
            modality=dict(use_camera=True, use_lidar=False)))
        data = pseudo_collate([dataset[0]])
        return upstream.data_preprocessor(data, training)

    upstream, gnet = build_pair(low_threshold(indoor_model_cfg), mask_behind_camera=False)
    train = batch(cfg.train_pipeline, True)
    test = batch(cfg.test_pipeline, False)
    assert train['data_samples'][0].gt_instances_3d.bboxes_3d.tensor.shape[0] == 3
    upstream.eval()
    gnet.eval()
    with torch.no_grad():
        feats = [m.extract_feat(test['inputs'], test['data_samples']) for m in (upstream, gnet)]
        assert all(torch.equal(a, b) for a, b in zip(feats[0][0], feats[1][0]))
        assert torch.equal(feats[0][1], feats[1][1])
        preds = [m.predict(test['inputs'], copy.deepcopy(test['data_samples']))
                 for m in (upstream, gnet)]
    assert len(preds[0][0].pred_instances_3d.scores_3d) > 0
    assert_same_predictions(*preds)
    upstream.train()
    gnet.train()
    losses = [m.loss(train['inputs'], copy.deepcopy(train['data_samples']))
              for m in (upstream, gnet)]
    assert all(torch.equal(losses[0][k], losses[1][k]) for k in losses[0])
    assert all(torch.isfinite(v) for v in losses[1].values())


def test_identity_on_the_kitti_path():
    imgs = random_images(1, 3, 96, 320)
    samples = [kitti_sample(lidar_camera())]
    upstream, gnet = build_pair(kitti_model_cfg, mask_behind_camera=False)
    upstream.eval()
    gnet.eval()
    with torch.no_grad():
        a = upstream.extract_feat(dict(imgs=imgs), samples)
        b = gnet.extract_feat(dict(imgs=imgs), samples)
    assert torch.equal(a[0][0], b[0][0]) and torch.equal(a[1], b[1])
    upstream.train()
    gnet.train()
    la = upstream.loss(dict(imgs=imgs), copy.deepcopy(samples))
    lb = gnet.loss(dict(imgs=imgs), copy.deepcopy(samples))
    for key in la:
        assert all(torch.equal(x, y) for x, y in zip(la[key], lb[key])), key


def test_copies_of_one_view_give_the_single_view_volume():
    torch.manual_seed(0)
    gnet = MODELS.build(indoor_model_cfg(feature_expansion=LEARNABLE)).eval()
    imgs = random_images(1, 3, 96, 128)
    proj = depth_camera(yaw=0.2)
    with torch.no_grad():
        single, seen, _ = gnet.extract_volume(dict(imgs=imgs), [indoor_sample(proj)])
        two, seen_two, _ = gnet.extract_volume(dict(imgs=imgs[:, None].expand(1, 2, 3, 96, 128)),
                                               [indoor_sample([proj, proj])])
        three, _, _ = gnet.extract_volume(dict(imgs=imgs[:, None].expand(1, 3, 3, 96, 128)),
                                          [indoor_sample([proj] * 3, img_shape=[(96, 128)] * 3)])
    # (the 2D backbone on a batch of 2 or 3 may round differently from a batch of 1)
    assert torch.equal(seen_two, seen)
    torch.testing.assert_close(two, single, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(three, single, rtol=1e-5, atol=1e-6)


def test_views_are_averaged_where_they_see_the_voxel():
    """Two different views: the volume is the per-voxel mean over the views that see it."""
    torch.manual_seed(0)
    gnet = MODELS.build(indoor_model_cfg(sampling='nearest')).eval()
    imgs = random_images(1, 2, 3, 96, 128)
    projs = [depth_camera(yaw=-0.4), depth_camera(yaw=0.5, position=(0.5, -0.2, 0.0))]
    with torch.no_grad():
        both, seen, _ = gnet.extract_volume(dict(imgs=imgs), [indoor_sample(projs)])
        each = [gnet.extract_volume(dict(imgs=imgs[:, t]), [indoor_sample(projs[t])])
                for t in range(2)]
    seen_by = [e[1][0, 0] > 0 for e in each]
    assert (seen_by[0] & seen_by[1]).any() and (seen_by[0] ^ seen_by[1]).any()
    mean = (each[0][0] + each[1][0]) / torch.clamp(
        seen_by[0].float() + seen_by[1].float(), min=1)
    torch.testing.assert_close(both, mean, rtol=1e-5, atol=1e-5)
    assert torch.equal(seen[0, 0] > 0, seen_by[0] | seen_by[1])


@pytest.mark.parametrize('cfg_fn,sample_fn,proj,shape', [
    (indoor_model_cfg, indoor_sample, depth_camera(), (96, 128)),
    (kitti_model_cfg, kitti_sample, lidar_camera(), (96, 320))])
def test_expansion_and_gip_train_with_occupancy_supervision(cfg_fn, sample_fn, proj, shape):
    """Both new modules receive gradients from the detection (+ occupancy) loss, on the
    indoor (ImVoxelHead) and KITTI (Anchor3DHead) paths, with two views."""
    gip = dict(GIP, loss_occupancy=dict(type='mmdet.CrossEntropyLoss', use_sigmoid=True,
                                        loss_weight=1.0))
    gnet = MODELS.build(cfg_fn(feature_expansion=LEARNABLE, gip_neck=gip))
    gnet.init_weights()
    gnet.train()
    imgs = random_images(1, 2, 3, *shape)
    losses = gnet.loss(dict(imgs=imgs), [sample_fn([proj, proj])])
    assert 'loss_occupancy' in losses and float(losses['loss_occupancy']) > 0
    total = sum(v if torch.is_tensor(v) else sum(v) for v in losses.values())
    assert torch.isfinite(total)
    total.backward()
    assert gnet.feature_expansion.kernel.grad.abs().sum() > 0
    assert all(p.grad is not None and torch.isfinite(p.grad).all()
               for p in gnet.gip_neck.parameters())
    gnet.eval()
    with torch.no_grad():
        preds = gnet.predict(dict(imgs=imgs), [sample_fn([proj, proj])])
    assert torch.isfinite(preds[0].pred_instances_3d.bboxes_3d.tensor).all()


def test_views_that_all_miss_the_volume_train_without_nan():
    gnet = MODELS.build(indoor_model_cfg(feature_expansion=LEARNABLE, gip_neck=GIP))
    gnet.init_weights()
    away = depth_camera(yaw=np.pi, position=(0.0, -1.0, 0.0))  # looks away from the room
    imgs = random_images(1, 2, 3, 96, 128)
    volume, seen, _ = gnet.extract_volume(dict(imgs=imgs), [indoor_sample([away, away])])
    assert (seen == 0).all() and (volume == 0).all()
    losses = gnet.loss(dict(imgs=imgs), [indoor_sample([away, away])])
    assert all(torch.isfinite(v) for v in losses.values())


def test_bad_views_are_named():
    gnet = MODELS.build(indoor_model_cfg(sampling='nearest'))
    imgs = random_images(1, 2, 3, 96, 128)
    good = depth_camera()
    singular = good.copy()
    singular[:3, 1] = 0
    cases = [
        (indoor_sample(None), r'batch sample 0 \(sample_idx=0\): key depth2img is missing'),
        (indoor_sample([good, None]), r'depth2img is missing for views \[1\]'),
        (indoor_sample([good]), 'depth2img has 1 matrices for 2 views'),
        (indoor_sample([good, singular]), r'depth2img\[1\] has a singular 3x3 block'),
        (indoor_sample([good, good], img_shape=[(96, 128), (48, 64)]),
         'views have images of different sizes'),
        (indoor_sample([good, good], scale_factor=[(1, 1)] * 3),
         'scale_factor has 3 entries for 2 views'),
    ]
    for sample, message in cases:
        with pytest.raises(CameraInputError, match=message):
            gnet.extract_volume(dict(imgs=imgs), [sample])
    with pytest.raises(ValueError, match=r"inputs\['imgs'\] must be"):
        gnet.extract_volume(dict(imgs=imgs[0, 0]), [indoor_sample(good)])
