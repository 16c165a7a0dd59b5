"""IPD3DHead: upstream-SMOKE equivalence, ORC branch, enlarged positives, class groups.

Tiny feature maps (B x 64 x 24 x 80, stride 4 of a 96 x 320 image) and hand-built
Det3DDataSample ground truth; the last test runs the upstream SMOKE pipeline on
the real KITTI frames.
"""

import numpy as np
import pytest
import torch
from mmdet.models.utils.gaussian_target import (
    get_local_maximum,
    get_topk_from_heatmap,
    transpose_and_gather_feat,
)
from mmdet3d.registry import MODELS
from torch import nn

from mono3d_plugins.ipd3d import IPD3DHead
from tests.support.ipd3d_heads import (
    FEAT_H,
    FEAT_W,
    IMG_H,
    IMG_W,
    K3,
    NUS_CLASSES,
    NUS_CODER,
    NUS_DIMS,
    STRIDE,
    build_pair,
    features,
    gts,
    kitti_batch,
    make_sample,
    metas,
    perturb,
    random_boxes,
)


def test_defaults_reproduce_upstream_smoke(smoke_cfg):
    """class_groups=None, no ORC, default radius = SMOKE (Table II baseline)."""
    smoke, ipd = build_pair(smoke_cfg)
    assert isinstance(ipd, IPD3DHead)
    samples = kitti_batch()
    x = (features(3), )
    out_s, out_i = smoke(x), ipd(x)
    torch.testing.assert_close(out_i, out_s, rtol=0, atol=0)
    loss_s, loss_i = smoke.loss(x, samples), ipd.loss(x, samples)
    assert loss_i.keys() == loss_s.keys() == {'loss_cls', 'loss_bbox'}
    for key in loss_s:
        torch.testing.assert_close(loss_i[key], loss_s[key])
        assert loss_s[key] > 0
    with torch.no_grad():
        pred_s, pred_i = smoke.predict(x, samples), ipd.predict(x, samples)
    assert sum(len(p.scores_3d) for p in pred_s) > 10
    for ps, pi in zip(pred_s, pred_i):
        torch.testing.assert_close(pi.bboxes_3d.tensor, ps.bboxes_3d.tensor)
        torch.testing.assert_close(pi.scores_3d, ps.scores_3d)
        assert torch.equal(pi.labels_3d, ps.labels_3d)


def test_default_targets_equal_upstream_get_targets(smoke_cfg):
    smoke, ipd = build_pair(smoke_cfg)
    samples = kitti_batch()
    args = (*gts(samples), (3, 3, FEAT_H, FEAT_W), metas(samples))
    heat_s, avg_s, tgt_s = smoke.get_targets(*args)
    heat_i, avg_i, tgt_i = ipd.get_targets(*args)
    assert torch.equal(heat_i, heat_s) and int(avg_i) == int(avg_s) == 5
    assert tgt_i.keys() == tgt_s.keys()
    for key in tgt_s:
        assert torch.equal(tgt_i[key], tgt_s[key]), key


def test_enlarged_radius_widens_the_heatmap(smoke_cfg):
    smoke, _ = build_pair(smoke_cfg)
    samples = kitti_batch()
    args = (*gts(samples), (3, 3, FEAT_H, FEAT_W), metas(samples))
    heat0, avg0, tgt0 = smoke.get_targets(*args)
    big = MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None,
                            gaussian_radius_scale=2.0))
    heat1, avg1, tgt1 = big.get_targets(*args)
    assert (heat1 > 0).sum() > 1.5 * (heat0 > 0).sum()
    assert (heat1 >= heat0).all()  # wider kernel, same peaks
    assert torch.equal(heat1.eq(1), heat0.eq(1)) and int(avg1) == int(avg0)
    assert torch.equal(tgt1['gt_cors'], tgt0['gt_cors'])
    # min_radius: a far pedestrian of ~1 feature pixel gets a 7 x 7 kernel instead of 1
    far = [make_sample([[0.0, 1.6, 60.0, 0.8, 1.7, 0.6, 0.0]], [0])]
    args = (*gts(far), (1, 3, FEAT_H, FEAT_W), metas(far))
    assert int((smoke.get_targets(*args)[0] > 0).sum()) == 1
    wide = MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None, min_radius=3))
    assert int((wide.get_targets(*args)[0] > 0).sum()) == 49


def test_orc_scores_are_cls_times_sigmoid_o(smoke_cfg):
    head = perturb(MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None)))
    assert head.use_orc and head.orc_score and head.conv_regs[0].out_channels == 9
    samples = kitti_batch()
    x = (features(3), )
    with torch.no_grad():
        heat, reg = (out[0] for out in head(x))
        preds = head.predict(x, samples)
        head.orc_score = False
        preds_cls = head.predict(x, samples)
    scores, inds, *_ = get_topk_from_heatmap(get_local_maximum(heat, kernel=3), k=100)
    m = transpose_and_gather_feat(reg, inds)[..., 8].sigmoid()
    assert sum(len(p.scores_3d) for p in preds) > 10
    for i, (p, pc) in enumerate(zip(preds, preds_cls)):
        keep = scores[i] > 0.25  # the threshold is on the classification score
        torch.testing.assert_close(p.scores_3d, scores[i][keep] * m[i][keep])
        torch.testing.assert_close(pc.scores_3d, scores[i][keep])
        torch.testing.assert_close(p.bboxes_3d.tensor, pc.bboxes_3d.tensor)


class _ResidualSum(nn.Module):
    """Stands in for ORCLoss: returns sum_i r_i (what upstream's loss_bbox sums)."""

    def forward(self, conf, residual, batch_idx):
        self.batch_idx = batch_idx
        return residual.sum()


def test_orc_residual_is_upstream_corner_l1_per_object(smoke_cfg):
    smoke, _ = build_pair(smoke_cfg)
    orc = MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None))
    state = smoke.state_dict()
    for key in ('conv_regs.0.weight', 'conv_regs.0.bias'):
        state[key] = torch.cat([state[key], orc.state_dict()[key][8:]])
    orc.load_state_dict(state)
    orc.loss_orc = _ResidualSum()
    samples = kitti_batch()
    x = (features(3), )
    torch.testing.assert_close(orc.loss(x, samples)['loss_bbox'],
                               smoke.loss(x, samples)['loss_bbox'])
    assert orc.loss_orc.batch_idx.tolist() == [0, 0, 0, 2, 2]


def test_affine_augmented_images_are_left_out_of_orc(smoke_cfg):
    head = perturb(MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None)))
    x = (features(3), )
    with_aug = head.loss(x, kitti_batch(affine_aug=(False, False, True)))['loss_bbox']
    only_first = kitti_batch()[:2] + [make_sample(torch.zeros(0, 7), [])]
    torch.testing.assert_close(with_aug, head.loss(x, only_first)['loss_bbox'])


def test_orc_training_on_a_fixed_batch_lowers_the_orc_loss(smoke_cfg):
    torch.manual_seed(0)
    head = MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None))
    head.init_weights()
    samples = kitti_batch()[:1]  # 3 objects
    x = (features(1), )
    optim = torch.optim.Adam(head.parameters(), lr=1e-3)
    history = []
    for _ in range(10):
        losses = head.loss(x, samples)
        optim.zero_grad()
        (losses['loss_cls'] + losses['loss_bbox']).backward()
        optim.step()
        history.append(losses['loss_bbox'].item())
    # eq. (5) is >= (1/N) sum w^2 >= 1: compare what is above that floor
    assert history[-1] - 1 < 0.5 * (history[0] - 1)


@pytest.mark.parametrize('use_orc', [True, False])
def test_losses_finite_with_empty_images(smoke_cfg, use_orc):
    head = perturb(MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None,
                                     use_orc=use_orc)))
    x = (features(3), )
    losses = head.loss(x, kitti_batch())  # image 1 has no objects
    total = losses['loss_cls'] + losses['loss_bbox']
    assert torch.isfinite(total) and losses['loss_bbox'] > 0
    total.backward()
    head.zero_grad()
    empty = [make_sample(torch.zeros(0, 7), []) for _ in range(2)]  # upstream raises here
    losses = head.loss((features(2), ), empty)
    assert torch.isfinite(losses['loss_cls']) and losses['loss_cls'] > 0
    assert losses['loss_bbox'].item() == 0 and losses['loss_bbox'].grad_fn is not None
    (losses['loss_cls'] + losses['loss_bbox']).backward()


def nus_head(smoke_cfg, **kwargs):
    cfg = dict(smoke_cfg, type='IPD3DHead', num_classes=10, class_names=NUS_CLASSES,
               bbox_coder=NUS_CODER, **kwargs)
    return perturb(MODELS.build(cfg), cls_bias=3.0)


def nus_sample(labels, seed=0):
    """nuScenes-like: 3x3 cam2img and 9-D boxes (+ velocity) as NuScenesDataset gives."""
    boxes = random_boxes(labels, NUS_DIMS, seed)
    return make_sample(torch.cat([boxes, torch.ones(len(labels), 2)], 1), labels, cam2img=K3)


def test_default_class_groups_are_the_six_nuscenes_groups(smoke_cfg):
    head = nus_head(smoke_cfg)
    assert head.class_groups == [[0], [1, 4], [3, 2], [9], [6, 5], [7, 8]]
    heat, reg = (out[0] for out in head((features(2), )))
    assert heat.shape == (2, 10, FEAT_H, FEAT_W) and reg.shape == (2, 6 * 9, FEAT_H, FEAT_W)
    losses = head.loss((features(2), ), [nus_sample([0, 3, 7, 9]), nus_sample([], 1)])
    assert all(torch.isfinite(v) for v in losses.values())


@pytest.mark.parametrize('use_orc', [True, False])
def test_an_object_is_regressed_by_its_groups_conv(smoke_cfg, use_orc):
    head = nus_head(smoke_cfg, use_orc=use_orc)
    c = head.reg_channels
    losses = head.loss((features(2), ), [nus_sample([3, 2, 3]), nus_sample([2], 1)])
    losses['loss_bbox'].backward()  # bus + trailer only: group 2
    grad = head.conv_regs[0].weight.grad.flatten(1).abs().sum(1)
    assert (grad[2 * c:3 * c] > 0).any()
    assert grad[:2 * c].sum() == 0 and grad[3 * c:].sum() == 0


def test_zeroed_group_convs_drive_exactly_their_classes(smoke_cfg):
    head = nus_head(smoke_cfg)
    c = head.reg_channels
    with torch.no_grad():  # group 2 (bus, trailer): zero regression -> the coder's priors
        head.conv_regs[0].weight[2 * c:3 * c] = 0
        head.conv_regs[0].bias[2 * c:3 * c] = 0
        head.conv_cls.weight[0] = 0  # group 0 (car): zero classification -> sigmoid(0)
        head.conv_cls.bias[0] = 0
    samples = [nus_sample([0]), nus_sample([1], 1)]
    x = (features(2), )
    with torch.no_grad():
        heat = head(x)[0][0]
        preds = head.predict(x, samples)
    torch.testing.assert_close(heat[:, 0], torch.full_like(heat[:, 0], 0.5))
    assert heat[:, 1:].std() > 0.01
    base = torch.tensor(NUS_DIMS)
    seen = set()
    for p in preds:
        for box, label in zip(p.bboxes_3d.tensor, p.labels_3d.tolist()):
            in_group = label in (2, 3)
            seen.add(in_group)
            assert torch.allclose(box[3:6], base[label]) == in_group
            assert torch.isclose(box[2], torch.tensor(28.01)) == in_group
    assert seen == {True, False}


def test_configuration_errors(smoke_cfg):
    with pytest.raises(ValueError, match='class_names'):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead'))  # nuScenes groups, no names
    with pytest.raises(ValueError, match="not in class_names.*'car'"):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_names=['Pedestrian', 'Cyclist',
                                                                    'Car']))
    with pytest.raises(ValueError, match=r"in none: \['Cyclist'\]"):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_names=['Pedestrian', 'Cyclist',
                                                                    'Car'],
                          class_groups=[['Car'], ['Pedestrian']]))
    with pytest.raises(ValueError, match=r"in several: \['Car'\]"):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_names=['Pedestrian', 'Cyclist',
                                                                    'Car'],
                          class_groups=[['Car'], ['Pedestrian', 'Cyclist', 'Car']]))
    with pytest.raises(ValueError, match='group_reg_dims'):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None,
                          group_reg_dims=(2, 1, 3, 2), reg_branch=((), (), (), ())))
    with pytest.raises(ValueError, match='gaussian_radius_scale'):
        MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None,
                          gaussian_radius_scale=0))


def _real_samples(dataset_cfg):
    """Samples through the upstream SMOKE pipeline (at 320 x 96) and Det3DDataPreprocessor."""
    from mmdet3d.registry import DATASETS
    from mmengine.dataset import pseudo_collate
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                     with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
                dict(type='AffineResize', img_scale=(IMG_W, IMG_H), down_ratio=STRIDE),
                dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes', 'gt_bboxes_labels',
                                                   'gt_bboxes_3d', 'gt_labels_3d',
                                                   'centers_2d', 'depths'])]
    dataset = DATASETS.build(dict(dataset_cfg, pipeline=pipeline, test_mode=False,
                                  modality=dict(use_lidar=False, use_camera=True),
                                  box_type_3d='Camera'))
    preprocessor = MODELS.build(dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                                     std=[58.395, 57.12, 57.375], bgr_to_rgb=True,
                                     pad_size_divisor=32))
    batch = pseudo_collate([dataset[i] for i in range(len(dataset))])
    return preprocessor(batch, True)['data_samples']


def test_upstream_pipeline_on_real_kitti_frames(upstream_testdata, tmp_path, smoke_cfg):
    """Metas exactly as upstream's pipeline + Det3DDataPreprocessor write them."""
    from tests.support.upstream_samples import write_kitti_mono3d_infos
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    samples = _real_samples(dict(
        type='KittiDataset', data_root=spec['data_root'], ann_file=spec['ann_file'],
        data_prefix=spec['data_prefix'], load_type='fov_image_based',
        metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car'])))
    assert [len(s.gt_instances_3d) for s in samples] == [1, 4]
    x = (features(2), )
    smoke, ipd = build_pair(smoke_cfg)
    loss_s, loss_i = smoke.loss(x, samples), ipd.loss(x, samples)
    assert loss_i.keys() == loss_s.keys()
    for key in loss_s:
        torch.testing.assert_close(loss_i[key], loss_s[key])
    with torch.no_grad():
        for ps, pi in zip(smoke.predict(x, samples), ipd.predict(x, samples)):
            torch.testing.assert_close(pi.bboxes_3d.tensor, ps.bboxes_3d.tensor)
            torch.testing.assert_close(pi.scores_3d, ps.scores_3d)
    full = perturb(MODELS.build(dict(
        smoke_cfg, type='IPD3DHead', class_names=['Pedestrian', 'Cyclist', 'Car'],
        class_groups=[['Car'], ['Pedestrian', 'Cyclist']], gaussian_radius_scale=1.5)))
    losses = full.loss(x, samples)
    total = losses['loss_cls'] + losses['loss_bbox']
    assert torch.isfinite(total)
    total.backward()


def test_upstream_pipeline_on_real_nuscenes_camera(upstream_testdata, tmp_path, smoke_cfg):
    """The default head (six groups, ORC) on the real CAM_BACK_LEFT sample (9-D boxes, 3x3 K)."""
    from tests.support.upstream_samples import write_nuscenes_mono3d_infos
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    samples = _real_samples(dict(
        type='NuScenesDataset', data_root=spec['data_root'], ann_file=spec['ann_file'],
        data_prefix=spec['data_prefix'], load_type='mv_image_based', use_valid_flag=True,
        metainfo=dict(classes=list(NUS_CLASSES))))
    assert samples[0].gt_instances_3d.bboxes_3d.tensor.shape == (5, 9)
    assert np.asarray(samples[0].metainfo['cam2img']).shape == (3, 3)
    head = nus_head(smoke_cfg, gaussian_radius_scale=2.0)
    x = (features(1), )
    losses = head.loss(x, samples)
    total = losses['loss_cls'] + losses['loss_bbox']
    assert torch.isfinite(total) and losses['loss_bbox'] > 0
    total.backward()
    with torch.no_grad():
        pred = head.predict(x, samples)[0]
    assert len(pred.scores_3d) > 0 and (pred.scores_3d <= 1).all()


def test_topk_is_the_option_name_and_topK_a_deprecated_alias(smoke_cfg):
    cfg = dict(smoke_cfg, type='IPD3DHead', class_groups=None)
    head = perturb(MODELS.build(dict(cfg, test_cfg=dict(topk=3, score_thr=0.0))))
    with pytest.warns(DeprecationWarning, match="'topK' is deprecated, use 'topk'"):
        old = MODELS.build(dict(cfg, test_cfg=dict(topK=3, score_thr=0.0)))
    assert old.test_cfg == dict(topk=3, score_thr=0.0)
    old.load_state_dict(head.state_dict())
    samples = kitti_batch()
    x = (features(3), )
    with torch.no_grad():
        preds, preds_old = head.predict(x, samples), old.predict(x, samples)
    assert [len(p.scores_3d) for p in preds] == [3, 3, 3]  # score_thr 0: exactly topk peaks
    for p, q in zip(preds, preds_old):
        torch.testing.assert_close(p.bboxes_3d.tensor, q.bboxes_3d.tensor)
        torch.testing.assert_close(p.scores_3d, q.scores_3d)
