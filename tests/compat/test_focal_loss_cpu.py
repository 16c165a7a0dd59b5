"""compat.focal_loss_cpu: negative labels mean "no class" on the CPU, as in mmcv's CUDA kernel."""
import torch
from mmdet.models.losses import FocalLoss

from mono3d_plugins.compat import focal_loss_cpu


def reference_sigmoid_focal(pred, labels, gamma=2.0, alpha=0.25):
    """The sigmoid focal loss written out, label outside [0, C) = every class negative."""
    num_classes = pred.shape[1]
    target = torch.zeros_like(pred)
    inside = (labels >= 0) & (labels < num_classes)
    target[inside.nonzero()[:, 0], labels[inside]] = 1
    prob = pred.sigmoid()
    p_t = prob * target + (1 - prob) * (1 - target)
    alpha_t = alpha * target + (1 - alpha) * (1 - target)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(pred, target, reduction='none')
    return (alpha_t * (1 - p_t) ** gamma * bce).mean()


def test_negative_labels_are_background_on_the_cpu():
    pred = torch.randn(6, 3)
    labels = torch.tensor([0, -1, 2, -1, 1, 3])
    loss = FocalLoss(use_sigmoid=True, gamma=2.0, alpha=0.25)
    got = loss(pred, labels)
    torch.testing.assert_close(got, reference_sigmoid_focal(pred, labels))
    # same as the explicit background label C, which the original accepts
    assert torch.equal(got, loss(pred, torch.where(labels < 0, 3, labels)))


def test_valid_labels_reach_the_original_unchanged():
    pred = torch.randn(5, 2, requires_grad=True)
    labels = torch.tensor([0, 1, 2, 1, 0])
    loss = FocalLoss(use_sigmoid=True)
    original = FocalLoss.forward.__wrapped__
    assert torch.equal(loss(pred, labels, avg_factor=2.0),
                       original(loss, pred, labels, avg_factor=2.0))


def test_apply_is_idempotent():
    wrapper = FocalLoss.forward
    assert focal_loss_cpu.apply() and FocalLoss.forward is wrapper
    assert focal_loss_cpu.state()[0]
