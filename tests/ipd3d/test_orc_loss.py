"""ORC loss (IPD3D eq. (4)-(5)) against a plain reference, its weights and its training effect."""
import math

import pytest
import torch

from mono3d_plugins.ipd3d import ORCLoss, orc_loss, orc_weights


def reference_orc_loss(o, r, image_ids, eps, normalize):
    """Eq. (4)-(5) written out with Python floats; mean over the non-empty sets."""
    o, r = o.tolist(), r.tolist()
    keys = [0] * len(o) if normalize == 'batch' else image_ids.tolist()
    sets = {}
    for i, key in enumerate(keys):
        sets.setdefault(key, []).append(i)
    losses = []
    for members in sets.values():
        n = len(members)
        m = {i: 1.0 / (1.0 + math.exp(-o[i])) for i in members}
        total = sum(m.values())
        w = {i: n * m[i] / (total + eps) for i in members}
        losses.append(sum(w[i] * r[i] + w[i] ** 2 for i in members) / n)
    return sum(losses) / len(losses)


@pytest.mark.parametrize('normalize', ['image', 'batch'])
@pytest.mark.parametrize('seed', range(5))
def test_orc_loss_matches_reference(normalize, seed):
    gen = torch.Generator().manual_seed(seed)
    n = int(torch.randint(1, 40, (1,), generator=gen))
    o = torch.randn(n, generator=gen, dtype=torch.float64) * 3
    r = torch.rand(n, generator=gen, dtype=torch.float64) * 5
    # image ids neither sorted nor contiguous; some images hold one object
    image_ids = torch.randint(0, 6, (n,), generator=gen) * 3 + 1
    for eps in (1e-6, 0.3):
        got = orc_loss(o, r, image_ids, eps=eps, normalize=normalize)
        assert got.dtype == torch.float64
        expected = reference_orc_loss(o, r, image_ids, eps, normalize)
        assert got.item() == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_single_image_equals_batch_mode_and_eq5():
    o = torch.tensor([0.3, -1.0, 2.0], dtype=torch.float64)
    r = torch.tensor([1.0, 0.5, 3.0], dtype=torch.float64)
    m = torch.sigmoid(o)
    w = 3 * m / (m.sum() + 1e-6)
    eq5 = ((w * r + w ** 2).sum() / 3).item()
    assert orc_loss(o, r, torch.zeros(3, dtype=torch.long)).item() == pytest.approx(eq5)
    assert orc_loss(o, r, normalize='batch').item() == pytest.approx(eq5)


@pytest.mark.parametrize('normalize', ['image', 'batch'])
def test_empty_gives_finite_zero_with_graph(normalize):
    o = torch.zeros(0, requires_grad=True)
    r = torch.zeros(0, requires_grad=True)
    loss = orc_loss(o, r, torch.zeros(0, dtype=torch.long), normalize=normalize)
    assert loss.item() == 0.0 and torch.isfinite(loss) and loss.grad_fn is not None
    loss.backward()
    assert o.grad.shape == (0, ) and r.grad.shape == (0, )
    module_loss = ORCLoss(normalize=normalize, loss_weight=2.0)(
        o, r, torch.zeros(0, dtype=torch.long))
    assert module_loss.item() == 0.0 and module_loss.grad_fn is not None


def test_weights_sum_to_n_per_image():
    gen = torch.Generator().manual_seed(0)
    o = torch.randn(30, generator=gen, dtype=torch.float64) * 4
    image_ids = torch.randint(0, 5, (30, ), generator=gen)
    w = orc_weights(o, image_ids)
    for img in image_ids.unique():
        sel = image_ids == img
        assert w[sel].sum().item() == pytest.approx(int(sel.sum()), rel=1e-5)
    w_batch = orc_weights(o, normalize='batch')
    assert w_batch.sum().item() == pytest.approx(30, rel=1e-5)
    # the level of m does not matter, only the ratios (eq. (4))
    m = torch.sigmoid(o[image_ids == 0])
    ratio = w[image_ids == 0] / m
    assert torch.allclose(ratio, ratio[0].expand_as(ratio))


def test_gradient_lowers_confidence_of_high_residual_object():
    o = torch.zeros(3, requires_grad=True)
    r = torch.tensor([0.1, 0.1, 2.0])
    orc_loss(o, r, torch.zeros(3, dtype=torch.long)).backward()
    assert o.grad[2] > 0  # gradient descent lowers o_2 (the bad object) ...
    assert (o.grad[:2] < 0).all()  # ... and raises the others'
    # one object alone: its weight is N m / (m + eps) = 1 whatever o is
    single = torch.zeros(1, requires_grad=True)
    orc_loss(single, torch.tensor([5.0]), torch.zeros(1, dtype=torch.long)).backward()
    assert abs(single.grad.item()) < 1e-5


def test_training_down_weights_an_unlearnable_object_and_loss_decreases():
    """4 objects in one image regress fixed targets except object 3, whose target is noise."""
    gen = torch.Generator().manual_seed(0)
    pred = torch.zeros(4, 3, requires_grad=True)
    conf = torch.zeros(4, requires_grad=True)
    target = torch.randn(4, 3, generator=gen)
    optim = torch.optim.Adam([pred, conf], lr=0.05)
    image_ids = torch.zeros(4, dtype=torch.long)
    losses = []
    for _ in range(200):
        noisy = target.clone()
        noisy[3] = torch.randn(3, generator=gen) * 3
        loss = orc_loss(conf, (pred - noisy).abs().sum(1), image_ids)
        optim.zero_grad()
        loss.backward()
        optim.step()
        losses.append(loss.item())
    first, last = sum(losses[:20]) / 20, sum(losses[-20:]) / 20
    assert last < 0.7 * first
    m = torch.sigmoid(conf.detach())
    assert m[3] < 0.5 * m[:3].min()


def test_orc_loss_module_registry_and_errors():
    from mmdet3d.registry import MODELS
    loss_module = MODELS.build(dict(type='ORCLoss', normalize='batch', loss_weight=3.0))
    assert isinstance(loss_module, ORCLoss)
    o, r = torch.randn(5), torch.rand(5)
    assert loss_module(o, r).item() == pytest.approx(3 * orc_loss(o, r, normalize='batch').item())
    with pytest.raises(ValueError, match='normalize'):
        ORCLoss(normalize='frame')
    with pytest.raises(ValueError, match='batch_idx'):
        orc_loss(o, r)  # 'image' needs to know the images
    with pytest.raises(ValueError, match='shape'):
        orc_loss(o, r[:4], torch.zeros(5, dtype=torch.long))
    with pytest.raises(ValueError, match='1-D'):
        orc_loss(o.view(5, 1), r.view(5, 1), torch.zeros(5, 1, dtype=torch.long))
