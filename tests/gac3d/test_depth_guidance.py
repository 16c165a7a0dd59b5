"""DepthGuidance: GAC3D's depth guidance (external / raw / end-to-end, variant guidance)."""
import pytest
import torch
from mmdet3d.structures import Det3DDataSample

from mono3d_plugins.gac3d.depth_guidance import (
    DEPTH_MEAN,
    DEPTH_STD,
    DepthGuidance,
    downsample_depth,
    infer_stride,
    stack_depth_maps,
)

NAN = float('nan')
# stride-2 cells: {1} | {3, 5, 7} / {} | {2, 2, 4}
HAND_MAP = torch.tensor([[1.0, 0.0, 3.0, 5.0],
                         [0.0, 0.0, 7.0, 0.0],
                         [0.0, 0.0, 2.0, 2.0],
                         [0.0, 0.0, 4.0, 0.0]])
HAND_MEAN = torch.tensor([[1.0, 5.0], [0.0, 8.0 / 3.0]])
HAND_MIN = torch.tensor([[1.0, 3.0], [0.0, 2.0]])
HAND_VALID = torch.tensor([[True, True], [False, True]])


def sample(name='a.png', img_shape=(4, 4), batch_input_shape=None, **maps):
    meta = dict(img_path=name, img_shape=img_shape)
    if batch_input_shape is not None:
        meta['batch_input_shape'] = batch_input_shape
    ds = Det3DDataSample(metainfo=meta)
    for key, value in maps.items():
        ds.set_field(value if value.dim() == 3 else value[None], key)
    return ds


def test_downsample_mean_and_min_of_valid_pixels():
    depth, valid = downsample_depth(HAND_MAP[None, None], 2, 'mean')
    torch.testing.assert_close(depth[0, 0], HAND_MEAN)
    assert torch.equal(valid[0, 0], HAND_VALID)
    depth, valid = downsample_depth(HAND_MAP[None, None], 2, 'min')
    torch.testing.assert_close(depth[0, 0], HAND_MIN)
    assert torch.equal(valid[0, 0], HAND_VALID)
    with pytest.raises(ValueError, match='not a multiple of the stride 3'):
        downsample_depth(HAND_MAP[None, None], 3)


@pytest.mark.parametrize('fill, fill_norm', [(None, 0.0), (0.0, -DEPTH_MEAN / DEPTH_STD)])
def test_raw_guidance_is_the_normalised_downsampled_map(fill, fill_norm):
    module = DepthGuidance(mode='raw', fill_invalid=fill)
    assert not list(module.parameters())
    out = module(torch.zeros(1, 8, 2, 2), [sample(depth_map=HAND_MAP)])
    expected = (HAND_MEAN - 30.837) / 19.993
    expected[~HAND_VALID] = fill_norm
    torch.testing.assert_close(out['guidance'][0, 0], expected)
    torch.testing.assert_close(out['depth'][0, 0], HAND_MEAN)
    assert torch.equal(out['valid'][0, 0], HAND_VALID)
    assert module.loss(out, [sample(depth_map=HAND_MAP)]) == {}


def test_external_guidance_goes_through_the_thesis_depth_net():
    module = DepthGuidance(mode='external', depth_mean=10.0, depth_std=2.0)
    convs = [m for m in module.depth_net if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in convs] == [
        (1, 16, (3, 3)), (16, 32, (3, 3)), (32, 64, (3, 3)), (64, 1, (1, 1))]
    assert [sum(p.numel() for p in c.parameters()) for c in convs] == [160, 4640, 18496, 65]
    assert sum(isinstance(m, torch.nn.ReLU) for m in module.depth_net) == 3
    out = module(torch.zeros(1, 8, 2, 2), [sample(depth_map=HAND_MAP)])
    norm = torch.where(HAND_VALID, (HAND_MEAN - 10.0) / 2.0, torch.tensor(0.0))
    torch.testing.assert_close(out['guidance'], module.depth_net(norm[None, None]))
    assert out['guidance'].shape == (1, 1, 2, 2)


def test_stride_inferred_from_batch_input_and_maps_padded_like_the_image():
    # a 6 x 8 image padded to a 8 x 12 batch input; stride 12 / 3 = 8 / 2 = 4
    depth = torch.full((6, 8), 20.0)
    samples = [sample(img_shape=(6, 8), batch_input_shape=(8, 12), depth_map=depth),
               sample('b.png', img_shape=(8, 12), batch_input_shape=(8, 12),
                      depth_map=torch.full((8, 12), 40.0))]
    maps, present = stack_depth_maps(samples)
    assert maps.shape == (2, 1, 8, 12) and present.all()
    assert (maps[0, 0, :6, :8] == 20).all() and (maps[0, 0, 6:] == 0).all()
    assert (maps[0, 0, :, 8:] == 0).all()
    assert infer_stride(samples, (2, 3)) == 4
    out = DepthGuidance(mode='raw')(torch.zeros(2, 4, 2, 3), samples)
    # cells over the padding (column 2, from image column 8 on) are invalid
    assert torch.equal(out['valid'][0, 0], torch.tensor([[True, True, False]] * 2))
    torch.testing.assert_close(out['depth'][1, 0], torch.full((2, 3), 40.0))
    with pytest.raises(ValueError, match='not one integer ratio; pass stride'):
        infer_stride(samples, (3, 3))
    # an explicit stride crops / pads to (h * s, w * s)
    out = DepthGuidance(mode='raw', stride=2)(torch.zeros(2, 4, 3, 3), samples)
    assert out['depth'].shape == (2, 1, 3, 3) and (out['depth'][0, 0] == 20).all()


def test_e2e_depth_head_range_and_shapes():
    module = DepthGuidance(mode='e2e', in_channels=128)
    convs = [m for m in module.depth_head if isinstance(m, torch.nn.Conv2d)]
    assert [sum(p.numel() for p in c.parameters()) for c in convs] == [73792, 65]
    assert isinstance(module.depth_head[1], torch.nn.ReLU)
    torch.manual_seed(0)
    out = module(torch.randn(2, 128, 6, 10) * 5)             # no data samples needed
    assert out['depth'].shape == out['guidance'].shape == (2, 1, 6, 10)
    assert (out['depth'] > 0).all() and (out['depth'] < 80).all()
    assert out['depth'].std() > 1.0
    # the last bias starts the depth at depth_mean
    with torch.no_grad():
        module.depth_head[0].weight.zero_()
        module.depth_head[0].bias.zero_()
    torch.testing.assert_close(module(torch.randn(1, 128, 2, 2))['depth'],
                               torch.full((1, 1, 2, 2), DEPTH_MEAN))
    raw = DepthGuidance(mode='e2e', in_channels=8, use_depth_net=False)
    out = raw(torch.randn(1, 8, 3, 3))
    torch.testing.assert_close(out['guidance'], (out['depth'] - DEPTH_MEAN) / DEPTH_STD)
    assert DepthGuidance(mode='e2e', in_channels=8).loss(out, [sample()]) == {}


def e2e_batch():
    """Three samples at a 16 x 24 input (stride 4 -> 4 x 6 cells)."""
    gt = torch.zeros(16, 24)
    gt[0, 0], gt[1, 2], gt[3, 3] = 10.0, 20.0, 30.0           # cell (0, 0): mean 20
    gt[5, 9] = 42.0                                          # cell (1, 2)
    gt[15, 23] = 7.0                                         # cell (3, 5)
    shape = dict(img_shape=(16, 24), batch_input_shape=(16, 24))
    return gt, [sample('lidar.png', gt_depth_map=gt, **shape),
                sample('no_lidar.png', **shape),
                sample('empty.png', gt_depth_map=torch.zeros(16, 24), **shape)]


def test_masked_l1_against_hand_computation():
    module = DepthGuidance(mode='e2e', in_channels=8,
                           loss_depth=dict(type='mmdet.L1Loss', loss_weight=0.5))
    gt, samples = e2e_batch()
    torch.manual_seed(1)
    outputs = module(torch.randn(3, 8, 4, 6), samples)
    pred = outputs['depth'][0, 0].detach()
    hand = (abs(pred[0, 0] - 20.0) + abs(pred[1, 2] - 42.0) + abs(pred[3, 5] - 7.0)) / 3 * 0.5
    losses = module.loss(outputs, samples)
    assert set(losses) == {'loss_depth'}
    torch.testing.assert_close(losses['loss_depth'], hand)
    losses['loss_depth'].backward()
    assert module.depth_head[0].weight.grad.abs().sum() > 0
    # no sample with LiDAR depth: a finite zero that keeps the graph
    outputs = module(torch.randn(2, 8, 4, 6), samples[1:])
    none = module.loss(outputs, samples[1:])['loss_depth']
    assert none.item() == 0.0 and none.requires_grad


def test_training_the_e2e_branch_reduces_the_depth_loss():
    torch.manual_seed(0)
    module = DepthGuidance(mode='e2e', in_channels=8,
                           loss_depth=dict(type='mmdet.L1Loss', loss_weight=1.0))
    feats = torch.randn(1, 8, 8, 8)
    gt = torch.zeros(32, 32)
    idx = torch.randperm(32 * 32)[:150]
    gt.view(-1)[idx] = torch.rand(150) * 55 + 5
    samples = [sample(img_shape=(32, 32), batch_input_shape=(32, 32), gt_depth_map=gt)]
    optim = torch.optim.Adam(module.parameters(), lr=1e-2)
    history = []
    for _ in range(40):
        loss = module.loss(module(feats, samples), samples)['loss_depth']
        optim.zero_grad()
        loss.backward()
        optim.step()
        history.append(loss.item())
    assert history[-1] < 0.5 * history[0]


def test_variant_guidance_separate_tensors_from_separate_parameters():
    module = DepthGuidance(mode='external', head_names=['hm', 'wh', 'hps'])
    assert not hasattr(module, 'depth_net') and set(module.depth_nets) == {'hm', 'wh', 'hps'}
    ids = [{id(p) for p in net.parameters()} for net in module.depth_nets.values()]
    assert not (ids[0] & ids[1] or ids[0] & ids[2] or ids[1] & ids[2])
    out = module(torch.zeros(1, 8, 2, 2), [sample(depth_map=HAND_MAP)])
    guidance = out['guidance']
    assert set(guidance) == {'hm', 'wh', 'hps'}
    assert all(g.shape == (1, 1, 2, 2) for g in guidance.values())
    assert not torch.allclose(guidance['hm'], guidance['wh'])
    guidance['hm'].sum().backward()
    assert all(p.grad is not None for p in module.depth_nets['hm'].parameters())
    assert all(p.grad is None for p in module.depth_nets['wh'].parameters())
    e2e = DepthGuidance(mode='e2e', in_channels=8, head_names=['hm', 'wh'])
    assert set(e2e(torch.randn(1, 8, 3, 3))['guidance']) == {'hm', 'wh'}


def test_errors_name_the_sample():
    module = DepthGuidance(mode='external')
    with pytest.raises(KeyError, match=r"img_path='b\.png'.*no 'depth_map'"):
        module(torch.zeros(2, 8, 2, 2), [sample(depth_map=HAND_MAP), sample('b.png')])
    with pytest.raises(ValueError, match=r"img_path='c\.png'.*\(4, 4\) but img_shape is "
                                         r'\(4, 6\)'):
        module(torch.zeros(1, 8, 2, 2), [sample('c.png', img_shape=(4, 6), depth_map=HAND_MAP)])
    with pytest.raises(ValueError, match=r"img_path='d\.png'.*larger than the batch input"):
        module(torch.zeros(1, 8, 1, 1),
               [sample('d.png', batch_input_shape=(2, 2), depth_map=HAND_MAP)])
    with pytest.raises(ValueError, match='2 data samples for a batch of 1'):
        module(torch.zeros(1, 8, 2, 2), [sample(depth_map=HAND_MAP)] * 2)
    with pytest.raises(ValueError, match='reads .depth_map. from the data samples'):
        module(torch.zeros(1, 8, 2, 2))
    bad = HAND_MAP.clone()
    bad[0, 0], bad[1, 1], bad[0, 2] = NAN, float('inf'), -1.0
    with pytest.warns(UserWarning, match=r"img_path='e\.png': 3 non-finite or negative"):
        out = module(torch.zeros(1, 8, 2, 2), [sample('e.png', depth_map=bad)])
    assert torch.isfinite(out['guidance']).all()
    torch.testing.assert_close(out['depth'][0, 0], torch.tensor([[0.0, 6.0], [0.0, 8 / 3]]))


@pytest.mark.parametrize('kwargs, match', [
    (dict(mode='lidar'), 'mode must be one of'),
    (dict(mode='raw', use_depth_net=True), "use_depth_net must be False"),
    (dict(mode='raw', head_names=['hm']), 'needs use_depth_net=True'),
    (dict(mode='external', head_names=['hm', 'hm']), 'distinct'),
    (dict(mode='external', loss_depth=dict(type='mmdet.L1Loss')), "needs mode='e2e'"),
    (dict(mode='external', reduce='median'), 'reduce must be one of'),
    (dict(mode='external', stride=0), 'stride must be a positive int'),
])
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DepthGuidance(**kwargs)
