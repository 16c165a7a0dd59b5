"""IPD3DHead's optional direct orientation loss (``loss_ori``): its target is what upstream's
SMOKECoder decodes to the true yaw, and the loss is the per-object L1 to that target."""
import math

import pytest
import torch
from mmdet3d.registry import MODELS

from mono3d_plugins.ipd3d.ipd3d_head import orientation_target
from tests.support.ipd3d_heads import (
    FEAT_H,
    FEAT_W,
    check_optional_loss,
    gts,
    kitti_batch,
    metas,
    train_on_fixed_batch,
)

L1 = dict(type='mmdet.L1Loss', loss_weight=1.0)


def _head(smoke_cfg, **kwargs):
    return MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None, **kwargs))


def test_the_target_decodes_to_the_true_yaw(smoke_cfg):
    gen = torch.Generator().manual_seed(0)
    yaws = (torch.rand(200, generator=gen) * 2 - 1) * math.pi
    locs = torch.stack([torch.rand(200, generator=gen) * 30 - 15, torch.rand(200) * 2,
                        torch.rand(200, generator=gen) * 40 + 2], dim=1)
    target = orientation_target(yaws[:, None], locs)
    torch.testing.assert_close(target.norm(dim=1), torch.ones(200))
    decoded = _head(smoke_cfg).bbox_coder._decode_orientation(target, locs).view(-1)
    wrapped = torch.remainder(decoded - yaws + math.pi, 2 * math.pi) - math.pi
    assert wrapped.abs().max() < 1e-4


def _maps_with_orientation(head, samples, turn=0.0):
    """Heat map and regression map whose (s, c) at every object's centre is the target turned
    by ``turn`` rad; returns them, the targets and the objects' (s, c) targets."""
    gt3d, gt2d = gts(samples)
    heat = torch.full((len(samples), 3, FEAT_H, FEAT_W), 0.1)
    _, _, t = head.get_targets(gt3d, gt2d, heat.shape, metas(samples))
    target = orientation_target(t['gt_yaws'], t['gt_locs'][t['indices']])
    c, s = math.cos(turn), math.sin(turn)
    turned = target @ torch.tensor([[c, s], [-s, c]])
    reg = torch.zeros(len(samples), head.reg_channels, FEAT_H, FEAT_W)
    reg[:, 6:8] = torch.tensor([0.0, 1.0])[:, None, None]
    k = t['gt_labels_3d'].shape[1]
    real = torch.nonzero(t['indices']).view(-1)
    for n, flat in enumerate(real.tolist()):
        x, y = t['gt_centers_2d'][flat].long().tolist()
        reg[flat // k, 6:8, y, x] = turned[n]
    return heat, reg, t, target, turned


def test_the_loss_is_zero_at_the_target_and_the_mean_l1_off_it(smoke_cfg):
    head = _head(smoke_cfg, use_orc=False, loss_ori=L1)
    samples = kitti_batch()
    gt3d, gt2d = gts(samples)
    heat, reg, t, target, _ = _maps_with_orientation(head, samples)
    losses = head.loss_by_feat([heat], [reg], gt3d, gt2d, metas(samples))
    assert losses['loss_ori'].item() == pytest.approx(0.0, abs=1e-6)
    # the orientation box of the disentangled loss then has the true corners exactly
    preds = head.get_predictions(
        labels_3d=t['gt_labels_3d'], centers_2d=t['gt_centers_2d'], gt_locations=t['gt_locs'],
        gt_dimensions=t['gt_dims'], gt_orientations=t['gt_yaws'], indices=t['indices'],
        batch_img_metas=metas(samples), pred_reg=reg)
    torch.testing.assert_close(preds['ori'].corners, t['gt_cors'], atol=1e-4, rtol=0)
    heat, reg, _, target, turned = _maps_with_orientation(head, samples, turn=0.4)
    losses = head.loss_by_feat([heat], [reg], gt3d, gt2d, metas(samples))
    expected = (turned - target).abs().sum(1).mean()
    torch.testing.assert_close(losses['loss_ori'], expected)
    assert expected > 0.4


def test_it_is_off_by_default_and_zero_without_objects(smoke_cfg):
    check_optional_loss(_head(smoke_cfg), _head(smoke_cfg, loss_ori=L1), 'loss_ori')


def test_training_the_orientation_channels_on_a_fixed_batch_learns_the_yaw(smoke_cfg):
    history = train_on_fixed_batch(_head(smoke_cfg, loss_ori=L1), 'loss_ori')
    assert history[-1] < 0.2 * history[0]


@pytest.mark.parametrize('use_orc', [False, True])
def test_symmetric_orientation_scores_a_box_turned_by_pi_as_the_box(smoke_cfg, use_orc):
    samples = kitti_batch()
    gt3d, gt2d = gts(samples)
    plain = _head(smoke_cfg, use_orc=use_orc, loss_ori=L1)
    symmetric = _head(smoke_cfg, use_orc=use_orc, loss_ori=L1, symmetric_orientation=True)
    losses = {}
    for turn in (0.0, math.pi, 0.4, math.pi + 0.4):
        heat, reg, *_ = _maps_with_orientation(plain, samples, turn=turn)
        for name, head in (('plain', plain), ('symmetric', symmetric)):
            losses[name, turn] = head.loss_by_feat([heat], [reg], gt3d, gt2d, metas(samples))
    for key in ('loss_bbox', 'loss_ori'):
        # a turn by pi is free for the symmetric head, and the largest error for the plain one
        torch.testing.assert_close(losses['symmetric', math.pi][key],
                                   losses['symmetric', 0.0][key])
        torch.testing.assert_close(losses['symmetric', math.pi + 0.4][key],
                                   losses['symmetric', 0.4][key])
        assert losses['plain', math.pi][key] > losses['plain', 0.0][key] + 0.1
        # within a quarter turn of the truth the nearer of the two is the truth itself
        torch.testing.assert_close(losses['symmetric', 0.4][key], losses['plain', 0.4][key])
    assert losses['symmetric', math.pi]['loss_ori'].item() == pytest.approx(0.0, abs=1e-6)
