"""IPD3DHead's optional direct depth loss (``loss_depth``): the mean absolute relative depth
error ``|z_pred - z_gt| / z_gt`` of the objects' ``B_i^loc`` (SMOKE's depth ``z = mu + sigma
delta`` read at each object's centre)."""
import pytest
import torch
from mmdet3d.registry import MODELS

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
BASE_DEPTH = (28.01, 16.32)  # SMOKE's (mu, sigma), mmdet3d::_base_/models/smoke.py


def _head(smoke_cfg, **kwargs):
    return MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_groups=None, **kwargs))


def _maps_with_depth(head, samples, scale=1.0):
    """Heat map and regression map whose depth offset at every object's centre decodes to
    ``scale`` times the object's true depth; returns them and the true depths (N,)."""
    gt3d, gt2d = gts(samples)
    heat = torch.full((len(samples), 3, FEAT_H, FEAT_W), 0.1)
    _, _, t = head.get_targets(gt3d, gt2d, heat.shape, metas(samples))
    depths = t['gt_locs'][t['indices']][:, 2]
    reg = torch.zeros(len(samples), 8, FEAT_H, FEAT_W)
    k = t['gt_labels_3d'].shape[1]
    real = torch.nonzero(t['indices']).view(-1)
    for n, flat in enumerate(real.tolist()):
        x, y = t['gt_centers_2d'][flat].long().tolist()
        reg[flat // k, 0, y, x] = (scale * depths[n] - BASE_DEPTH[0]) / BASE_DEPTH[1]
    return heat, reg, depths


@pytest.mark.parametrize('scale', [1.0, 1.25, 0.8])
def test_the_loss_is_the_mean_absolute_relative_depth_error(smoke_cfg, scale):
    head = _head(smoke_cfg, use_orc=False, loss_depth=L1)
    samples = kitti_batch()
    gt3d, gt2d = gts(samples)
    heat, reg, depths = _maps_with_depth(head, samples, scale)
    assert len(depths) > 2 and depths.min() > 1
    losses = head.loss_by_feat([heat], [reg], gt3d, gt2d, metas(samples))
    assert losses['loss_depth'].item() == pytest.approx(abs(scale - 1), abs=1e-5)


def test_it_is_off_by_default_and_zero_without_objects(smoke_cfg):
    check_optional_loss(_head(smoke_cfg), _head(smoke_cfg, loss_depth=L1), 'loss_depth')


def test_training_on_a_fixed_batch_brings_the_depth_error_down(smoke_cfg):
    history = train_on_fixed_batch(_head(smoke_cfg, loss_depth=L1), 'loss_depth')
    assert history[-1] < 0.2 * history[0]
