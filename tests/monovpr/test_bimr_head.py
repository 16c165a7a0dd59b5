"""BIMRHead (Eqs. 4-10) against written-out references; its size at the paper's setting."""
import pytest
import torch

from mono3d_plugins.monovpr.bimr_head import BIMRHead, count_parameters
from tests.support.monovpr_model import make_shape_basis


def small_head(**kwargs):
    basis = make_shape_basis(num_vertices=10, num_basis=3)
    return BIMRHead(16, basis['template'], basis['basis'], num_heads=2, num_concepts=5,
                    offset_hidden=8, **kwargs), basis


def test_template_branch_and_fusion_written_out():
    """Eqs. 5, 6, 10: M_base = M_s + sum_k softmax(Linear(X*))_k V_k, M = w1 M_base + w2 O(T)."""
    head, basis = small_head()
    with torch.no_grad():
        head.fusion.copy_(torch.tensor([0.7, 1.3]))
    feats = torch.randn(4, 16)
    out = head(feats)
    enhanced = head.enhance(feats)
    weights = torch.softmax(enhanced @ head.basis_weights.weight.T + head.basis_weights.bias, 1)
    base = torch.as_tensor(basis['template']) + sum(
        weights[:, k, None, None] * torch.as_tensor(basis['basis'][k]) for k in range(3))
    torch.testing.assert_close(out['basis_weights'], weights)
    torch.testing.assert_close(out['base'], base)
    torch.testing.assert_close(out['vertices'], 0.7 * base + 1.3 * out['offsets'][-1])
    assert len(out['offsets']) == 4  # O(0) .. O(3): T = 3 by default


def test_linear_basis_weighting():
    """basis_weighting='linear': W_V = Linear(X*), any sign (for a PCA basis)."""
    head, basis = small_head(basis_weighting='linear', with_offsets=False)
    feats = torch.randn(4, 16)
    out = head(feats)
    weights = head.basis_weights(head.enhance(feats))
    torch.testing.assert_close(out['basis_weights'], weights)
    assert (weights < 0).any()
    torch.testing.assert_close(out['base'], torch.as_tensor(basis['template']) + torch.einsum(
        'nk,kvc->nvc', weights, torch.as_tensor(basis['basis'])))
    with pytest.raises(ValueError, match='basis_weighting'):
        small_head(basis_weighting='sigmoid')


def test_offset_loop_written_out_and_bounded():
    """Eqs. 7-9 by hand, and |O(t) - O(t-1)| <= 0.5 even with a saturating update MLP."""
    head, _ = small_head(num_iters=4)
    with torch.no_grad():
        for p in head.offset_update.parameters():
            p.mul_(50.0)  # drive tanh into saturation
    feats = torch.randn(6, 16)
    enhanced = head.enhance(feats)
    offsets = head(feats)['offsets']
    reference = head.initial_offset(enhanced)
    torch.testing.assert_close(offsets[0].flatten(1), reference)
    for t in range(1, 5):
        reference = reference + 0.5 * torch.tanh(
            head.offset_update(torch.cat([enhanced, reference], 1)))
        torch.testing.assert_close(offsets[t].flatten(1), reference)
        step = (offsets[t] - offsets[t - 1]).abs()
        assert step.max() <= 0.5 + 1e-5  # float rounding of the subtraction only
    assert step.max() > 0.49  # saturated: the bound is what holds it


def test_concept_attention_with_identical_concepts():
    """Eq. 4: with all concepts equal, MHA returns out_proj(W_v e) whatever the query, so one
    layer is exactly LayerNorm(x + out_proj(W_v e + b_v))."""
    head, _ = small_head(num_mha_layers=1)
    with torch.no_grad():
        head.concepts.copy_(torch.randn(1, 16).expand(5, 16))
    feats = torch.randn(3, 16)
    attn = head.attentions[0]
    w_v, b_v = attn.in_proj_weight[32:], attn.in_proj_bias[32:]
    value = attn.out_proj(head.concepts[0] @ w_v.T + b_v)
    torch.testing.assert_close(head.enhance(feats), head.norms[0](feats + value))


def test_fixed_weights_and_baseline():
    head, _ = small_head(learnable_fusion=False)
    assert head.fusion is None and head.fusion_weights.tolist() == [1.0, 1.0]
    assert 'fusion' not in dict(head.named_parameters())
    baseline, _ = small_head(with_offsets=False)
    out = baseline(torch.randn(2, 16))
    torch.testing.assert_close(out['vertices'], out['base'])
    assert out['offsets'] == [] and not hasattr(baseline, 'initial_offset')


def test_no_objects_gives_empty_mesh_and_finite_gradient():
    head, _ = small_head()
    feats = torch.zeros(0, 16, requires_grad=True)
    out = head(feats)
    assert out['vertices'].shape == (0, 10, 3)
    out['vertices'].sum().backward()
    assert torch.isfinite(feats.grad).all()


def test_bad_basis_is_a_clear_error():
    with pytest.raises(ValueError, match='basis must be'):
        BIMRHead(16, torch.zeros(10, 3), torch.zeros(3, 9, 3))


def test_parameter_count_at_the_paper_size():
    """BAAM's 1352-vertex mesh, 79 CAD models, D = 128 (our defaults): the paper reports
    ~0.93 M parameters for BIMR."""
    head = BIMRHead(128, torch.zeros(1352, 3), torch.zeros(79, 1352, 3))
    count = count_parameters(head)
    print(f'BIMRHead parameters at the paper size: {count}')
    assert 0.8e6 < count < 1.1e6
