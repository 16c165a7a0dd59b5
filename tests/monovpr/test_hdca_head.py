"""HDCAHead (Eqs. 1-3) against written-out references: the GGP gate by hand, the GDA paths,
and the masking of both attentions across the images of a batch."""
import pytest
import torch
import torch.nn.functional as F

from mono3d_plugins.monovpr.hdca_head import GatedDualPathAttention, HDCAHead


def pyramid(num_imgs=2, channels=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(num_imgs, channels, 16 // 2**i, 24 // 2**i, generator=g)
            for i in range(4)]


def head(**kwargs):
    kwargs.setdefault('layer_scale_init', 1.0)  # make both attentions' effect visible
    return HDCAHead(in_channels=16, feat_channels=8, context_channels=8, num_heads=2,
                    **kwargs).eval()


def test_ggp_gate_by_hand():
    """Eq. 1 with the global summary: G = GELU(W (alpha max_hw x + beta var_hw x) + b)."""
    gda = GatedDualPathAttention(4, 'ggp')
    with torch.no_grad():
        gda.alpha.fill_(0.5)
        gda.beta.fill_(2.0)
    x = torch.randn(2, 4, 5, 7)
    x_s = x.amax(dim=(2, 3))
    mean = x.mean(dim=(2, 3), keepdim=True)
    x_v = ((x - mean) ** 2).mean(dim=(2, 3))
    weight = gda.gate_conv.weight[:, :, 0, 0]
    gate = F.gelu((0.5 * x_s + 2.0 * x_v) @ weight.T + gda.gate_conv.bias)
    torch.testing.assert_close(gda.gate(x), gate[:, :, None, None].expand(2, 4, 5, 7))
    # Eq. 2 and X_F* for the GGP-only path: out_conv(X_F2 * G)
    stream = gda.split_ggp(x)
    torch.testing.assert_close(gda(x), gda.out_conv(stream * gda.gate(stream)))


def test_gda_paths_sum():
    """X_F* = Conv1x1(X_LDP + X_GGP); 'ldp' / 'ggp' keep one path, 'none' is the identity."""
    torch.manual_seed(0)
    full = GatedDualPathAttention(8, 'full')
    x = torch.randn(1, 8, 6, 6)
    ldp = full.ldp(full.split_ldp(x))
    stream = full.split_ggp(x)
    torch.testing.assert_close(full(x), full.out_conv(ldp + stream * full.gate(stream)))
    assert GatedDualPathAttention(8, 'none')(x) is x
    assert not hasattr(GatedDualPathAttention(8, 'ldp'), 'gate_conv')
    with pytest.raises(ValueError, match='GDA mode'):
        GatedDualPathAttention(8, 'both')


def test_hierarchical_context_resizes_to_the_coarsest_level():
    h = head()
    feats = pyramid()
    context = h.scene_context(feats)
    assert context.shape == (2, 8, 2, 3)
    resized = [F.interpolate(f, size=(2, 3), mode='bilinear', align_corners=False)
               if f.shape[-1] != 3 else f for f in feats]
    torch.testing.assert_close(context, h.gda(h.level_fusion(torch.cat(resized, 1))))
    assert head(context_pool=(1, 2)).scene_context(feats).shape == (2, 8, 1, 2)


def test_other_images_do_not_leak():
    """Changing image 1's objects or feature maps leaves image 0's outputs unchanged, while
    changing image 0's other object does change them (both attentions are live)."""
    h = head()
    feats = pyramid()
    objs = torch.randn(5, 16)
    img_inds = torch.tensor([0, 0, 1, 1, 1])
    out = h(objs, img_inds, feats)['translation']
    other_objs = objs.clone()
    other_objs[2:] = torch.randn(3, 16)
    other_feats = [f.clone() for f in feats]
    for f in other_feats:
        f[1] = torch.randn_like(f[1])
    changed = h(other_objs, img_inds, other_feats)['translation']
    torch.testing.assert_close(changed[:2], out[:2])
    assert (changed[2:] - out[2:]).abs().max() > 1e-3
    same_image = objs.clone()
    same_image[1] = torch.randn(16)
    assert (h(same_image, img_inds, feats)['translation'][0] - out[0]).abs().max() > 1e-4
    context_changed = [f.clone() for f in feats]
    context_changed[3][0] += 1.0
    assert (h(objs, img_inds, context_changed)['translation'][0] - out[0]).abs().max() > 1e-4


def test_eq3_residual_with_switches():
    """Without both attentions X~_t = X_o; with lambda = 0 the attentions add nothing."""
    objs, inds, feats = torch.randn(3, 16), torch.tensor([0, 1, 1]), pyramid()
    plain = head(with_relation=False, with_context=False)
    torch.testing.assert_close(plain(objs, inds, feats)['enhanced'], objs)
    zero = head(layer_scale_init=0.0)
    torch.testing.assert_close(zero(objs, inds, feats)['enhanced'], objs)
    assert head(layer_scale_init=1e-6).lambda_ctx.detach().eq(1e-6).all()


def test_no_objects():
    h = head().train()
    objs = torch.zeros(0, 16, requires_grad=True)
    out = h(objs, torch.zeros(0, dtype=torch.long), pyramid())
    assert out['translation'].shape == (0, 3) and out['log_var'].shape == (0, )
    (out['translation'].sum() + out['log_var'].sum()).backward()
    assert torch.isfinite(objs.grad).all()
