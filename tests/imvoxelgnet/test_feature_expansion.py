"""FeatureExpansion: each mode is the written-out 3x3 neighbourhood average; learnable8 learns."""
import pytest
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS

from mono3d_plugins.imvoxelgnet import FeatureExpansion

# the paper's kernels (Table 2 group a), written out: (dy, dx) -> weight
FOUR = {(0, 0): 1 / 2, (-1, 0): 1 / 8, (1, 0): 1 / 8, (0, -1): 1 / 8, (0, 1): 1 / 8}
EIGHT = {(dy, dx): (1 / 2 if (dy, dx) == (0, 0) else 1 / 16)
         for dy in (-1, 0, 1) for dx in (-1, 0, 1)}


def written_out(features, weights, padding='zeros'):
    """sum over (dy, dx) of weight * F[y + dy, x + dx], by explicit shifts of the padded map;
    ``weights`` maps (dy, dx) to a scalar or a per-channel (C,) tensor."""
    pad = F.pad(features, (1, 1, 1, 1), mode='constant' if padding == 'zeros' else 'replicate')
    height, width = features.shape[-2:]
    out = torch.zeros_like(features)
    for (dy, dx), weight in weights.items():
        weight = torch.as_tensor(weight, dtype=features.dtype).reshape(1, -1, 1, 1)
        out = out + weight * pad[:, :, 1 + dy:1 + dy + height, 1 + dx:1 + dx + width]
    return out


@pytest.mark.parametrize('padding', ['zeros', 'replicate'])
@pytest.mark.parametrize('mode,weights', [('fixed4', FOUR), ('fixed8', EIGHT)])
def test_fixed_kernels_equal_the_written_out_average(mode, weights, padding):
    features = torch.randn(2, 5, 7, 9)
    module = FeatureExpansion(5, mode, padding_mode=padding)
    assert list(module.parameters()) == []  # fixed: nothing to train
    torch.testing.assert_close(module(features), written_out(features, weights, padding),
                               rtol=1e-6, atol=1e-6)


def test_replicate_padding_keeps_a_constant_map_constant():
    constant = torch.full((1, 3, 4, 5), 2.5)
    torch.testing.assert_close(FeatureExpansion(3, 'fixed8', padding_mode='replicate')(constant),
                               constant)
    # zero padding loses the border taps' weight: a corner keeps 1/2 + 3/16 of it
    corner = FeatureExpansion(3, 'fixed8')(constant)[0, 0, 0, 0]
    torch.testing.assert_close(corner, torch.tensor(2.5 * (1 / 2 + 3 / 16)))


def test_none_is_the_identity():
    features = torch.randn(1, 4, 3, 3)
    module = FeatureExpansion(4, 'none')
    assert module(features) is features and list(module.parameters()) == []


@pytest.mark.parametrize('init,weights', [('fixed8', EIGHT), ('fixed4', FOUR)])
@pytest.mark.parametrize('shared', [False, True])
def test_learnable8_starts_from_its_fixed_kernel(init, weights, shared):
    features = torch.randn(2, 6, 5, 5)
    module = FeatureExpansion(6, 'learnable8', init=init, shared=shared)
    assert sum(p.numel() for p in module.parameters()) == (9 if shared else 9 * 6)
    torch.testing.assert_close(module(features), written_out(features, weights),
                               rtol=1e-6, atol=1e-6)


def test_learnable8_depthwise_is_the_written_out_per_channel_kernel():
    features = torch.randn(2, 3, 6, 4)
    module = FeatureExpansion(3, 'learnable8')
    with torch.no_grad():
        module.kernel.copy_(torch.randn(3, 1, 3, 3))
    weights = {(dy, dx): module.kernel[:, 0, dy + 1, dx + 1].detach()
               for dy in (-1, 0, 1) for dx in (-1, 0, 1)}
    torch.testing.assert_close(module(features), written_out(features, weights),
                               rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize('shared', [False, True])
def test_learnable8_is_trained(shared):
    """Its kernel receives gradients and learns a target kernel (a shifted copy: weight 1 on
    the right neighbour) from 0.5 / 1/16 start."""
    generator = torch.Generator().manual_seed(0)
    features = torch.randn(4, 3, 8, 8, generator=generator)
    target = written_out(features, {(0, 1): 1.0})
    module = MODELS.build(dict(type='FeatureExpansion', channels=3, mode='learnable8',
                               shared=shared))
    optimizer = torch.optim.Adam(module.parameters(), lr=0.05)
    losses = []
    for _ in range(150):
        optimizer.zero_grad()
        loss = F.mse_loss(module(features), target)
        loss.backward()
        assert module.kernel.grad is not None and module.kernel.grad.abs().sum() > 0
        optimizer.step()
        losses.append(float(loss))
    assert losses[-1] < 1e-3 * losses[0]
    learnt = module.kernel.detach()[0, 0]
    expected = torch.zeros(3, 3)
    expected[1, 2] = 1.0
    torch.testing.assert_close(learnt, expected, atol=0.02, rtol=0)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match='mode must be one of'):
        FeatureExpansion(4, 'fixed16')
    with pytest.raises(ValueError, match='init must be one of'):
        FeatureExpansion(4, 'learnable8', init='gauss')
    with pytest.raises(ValueError, match=r'expected \(N, 4, H, W\)'):
        FeatureExpansion(4, 'fixed8')(torch.randn(1, 3, 5, 5))
