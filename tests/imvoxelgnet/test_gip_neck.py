"""GIPNeck: three 3D conv modules -> one occupancy channel -> sigmoid gate; occupancy loss."""
import math

import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmdet3d.structures import DepthInstance3DBoxes

from mono3d_plugins.imvoxelgnet import FeatureExpansion, GIPNeck, occupied_voxels


def test_paper_defaults_add_about_51k_parameters():
    """1x1x1 modules 256 -> 128 -> 128 -> 1 (+ BN): 49 793; with the depthwise learnable8
    kernel (2 304) 52 097, the paper's ~51 K."""
    gip = GIPNeck()
    expansion = FeatureExpansion(256, 'learnable8')
    gip_params = sum(p.numel() for p in gip.parameters())
    assert gip_params == 256 * 128 + 128 * 128 + 128 + 1 + 2 * (2 * 128)
    assert gip_params + sum(p.numel() for p in expansion.parameters()) == 52097


def test_forward_is_the_written_out_gate():
    gip = GIPNeck(in_channels=6, mid_channels=(4, 3), kernel_size=3).eval()
    volume = torch.randn(2, 6, 5, 4, 3)
    gated, logits = gip(volume)
    x = volume
    for module in gip.layers[:2]:  # conv (no bias) -> BN (eval: running stats) -> ReLU
        bn = module.bn
        x = F.conv3d(x, module.conv.weight, padding=1)
        x = (x - bn.running_mean.view(1, -1, 1, 1, 1)) / torch.sqrt(
            bn.running_var.view(1, -1, 1, 1, 1) + bn.eps)
        x = F.relu(x * bn.weight.view(1, -1, 1, 1, 1) + bn.bias.view(1, -1, 1, 1, 1))
    last = gip.layers[2].conv
    o = F.conv3d(x, last.weight, last.bias, padding=1)
    torch.testing.assert_close(logits, o, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(gated, volume * torch.sigmoid(o), rtol=1e-5, atol=1e-6)
    assert logits.shape == (2, 1, 5, 4, 3)


def test_no_loss_by_default_and_bce_over_seen_voxels():
    logits = torch.randn(2, 1, 3, 3, 2, requires_grad=True)
    occupied = torch.rand(2, 3, 3, 2) > 0.5
    seen = torch.rand(2, 3, 3, 2) > 0.3
    assert GIPNeck(in_channels=4).loss(logits, occupied, seen) == {}
    gip = GIPNeck(in_channels=4, loss_occupancy=dict(type='mmdet.CrossEntropyLoss',
                                                     use_sigmoid=True, loss_weight=2.0))
    got = gip.loss(logits, occupied, seen)['loss_occupancy']
    expected = 2.0 * F.binary_cross_entropy_with_logits(logits[:, 0][seen],
                                                        occupied[seen].float())
    torch.testing.assert_close(got, expected)
    got.backward()
    assert (logits.grad[:, 0][~seen] == 0).all() and logits.grad.abs().sum() > 0
    nothing_seen = gip.loss(logits, occupied, torch.zeros_like(seen))['loss_occupancy']
    assert float(nothing_seen) == 0.0 and nothing_seen.requires_grad


def test_focal_occupancy_loss():
    logits = torch.randn(1, 1, 4, 4, 2)
    occupied = torch.rand(1, 4, 4, 2) > 0.7
    seen = torch.ones(1, 4, 4, 2, dtype=torch.bool)
    gip = GIPNeck(in_channels=4, loss_occupancy=dict(type='mmdet.FocalLoss', use_sigmoid=True,
                                                     gamma=2.0, alpha=0.25, loss_weight=1.0))
    got = gip.loss(logits, occupied, seen)['loss_occupancy']
    p, t = logits.flatten().sigmoid(), occupied.flatten().float()
    p_t = p * t + (1 - p) * (1 - t)
    alpha_t = 0.25 * t + 0.75 * (1 - t)
    bce = F.binary_cross_entropy_with_logits(logits.flatten(), t, reduction='none')
    torch.testing.assert_close(got, (alpha_t * (1 - p_t) ** 2 * bce).mean())


def test_occupancy_supervision_learns_a_box():
    """With BCE supervision the gate learns which voxels lie in a box (features that carry it)."""
    generator = torch.Generator().manual_seed(0)
    occupied = torch.zeros(1, 6, 6, 4, dtype=torch.bool)
    occupied[:, 1:4, 2:5, :2] = True
    volume = torch.randn(1, 8, 6, 6, 4, generator=generator) + 2.0 * occupied[:, None].float()
    gip = MODELS.build(dict(type='GIPNeck', in_channels=8, mid_channels=(8, 8),
                            loss_occupancy=dict(type='mmdet.CrossEntropyLoss', use_sigmoid=True)))
    optimizer = torch.optim.Adam(gip.parameters(), lr=0.02)
    seen = torch.ones_like(occupied)
    for _ in range(80):
        optimizer.zero_grad()
        loss = gip.loss(gip(volume)[1], occupied, seen)['loss_occupancy']
        loss.backward()
        optimizer.step()
    gip.eval()
    probability = gip(volume)[1].sigmoid()[:, 0]
    assert probability[occupied].min() > 0.8 and probability[~occupied].max() < 0.2


def test_occupied_voxels_follow_the_rotated_box():
    box = [1.0, 2.0, -0.5, 2.0, 1.0, 1.0, math.pi / 6]  # bottom centre, dims, yaw about z
    boxes = DepthInstance3DBoxes(torch.tensor([box]))
    generator = torch.Generator().manual_seed(0)
    points = torch.rand(4000, 3, generator=generator) * torch.tensor([4.0, 4.0, 2.0]) \
        + torch.tensor([-1.0, 0.0, -1.0])
    local = points - torch.tensor(box[:3])
    c, s = math.cos(box[6]), math.sin(box[6])
    along = local[:, 0] * c + local[:, 1] * s
    across = -local[:, 0] * s + local[:, 1] * c
    inside = (along.abs() < 1.0) & (across.abs() < 0.5) & (local[:, 2] > 0) & (local[:, 2] < 1.0)
    margin = torch.minimum(torch.minimum(1.0 - along.abs(), 0.5 - across.abs()),
                           torch.minimum(local[:, 2], 1.0 - local[:, 2])).abs() > 1e-3
    got = occupied_voxels(points, boxes)
    assert inside.sum() > 100
    assert torch.equal(got[margin], inside[margin])
    assert not occupied_voxels(points, DepthInstance3DBoxes(torch.zeros(0, 7))).any()


def test_bad_arguments():
    with pytest.raises(ValueError, match='mid_channels'):
        GIPNeck(mid_channels=(64, ))
    with pytest.raises(ValueError, match='odd'):
        GIPNeck(kernel_size=2)
    with pytest.raises(ValueError, match=r'expected a \(B, 256, X, Y, Z\)'):
        GIPNeck()(torch.randn(1, 64, 2, 2, 2))
