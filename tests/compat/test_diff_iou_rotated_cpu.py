"""compat.diff_iou_rotated_cpu: mmcv's differentiable rotated IoU runs on the CPU and is right."""
import numpy as np
import torch
from mmcv.ops import diff_iou_rotated_2d
from mmdet3d.models.losses import RotatedIoU3DLoss
from shapely.geometry import Polygon

from mono3d_plugins.compat import diff_iou_rotated_cpu


def polygon(box):
    x, y, w, h, a = box
    c, s = np.cos(a), np.sin(a)
    corners = [(x + c * dx - s * dy, y + s * dx + c * dy)
               for dx, dy in ((w / 2, h / 2), (-w / 2, h / 2), (-w / 2, -h / 2), (w / 2, -h / 2))]
    return Polygon(corners)


def test_rotated_iou_2d_matches_shapely_on_random_boxes():
    rng = np.random.default_rng(0)
    boxes1 = np.column_stack([rng.uniform(-1, 1, (200, 2)), rng.uniform(0.5, 2.0, (200, 2)),
                              rng.uniform(-np.pi, np.pi, 200)])
    boxes2 = boxes1 + np.column_stack([rng.uniform(-1, 1, (200, 2)),
                                       rng.uniform(-0.3, 0.3, (200, 2)),
                                       rng.uniform(-1, 1, 200)])
    got = diff_iou_rotated_2d(torch.tensor(boxes1[None], dtype=torch.float32),
                              torch.tensor(boxes2[None], dtype=torch.float32))[0].numpy()
    ref = []
    for b1, b2 in zip(boxes1, boxes2):
        p1, p2 = polygon(b1), polygon(b2)
        inter = p1.intersection(p2).area
        ref.append(inter / (p1.area + p2.area - inter))
    ref = np.asarray(ref)
    assert (ref == 0).any() and (ref > 0.5).any()  # disjoint and overlapping pairs both met
    np.testing.assert_allclose(got, ref, atol=1e-4)


def test_rotated_iou_3d_loss_trains_on_the_cpu():
    target = torch.tensor([[0.0, 0.0, 0.0, 2.0, 1.0, 1.0, 0.3]])
    pred = torch.tensor([[0.2, -0.1, 0.1, 1.5, 1.2, 0.8, 0.0]], requires_grad=True)
    loss_fn = RotatedIoU3DLoss(loss_weight=1.0)
    assert float(loss_fn(target.clone(), target)) < 1e-4  # identical boxes: IoU 1
    optimizer = torch.optim.Adam([pred], lr=0.05)
    losses = []
    for _ in range(60):
        optimizer.zero_grad()
        loss = loss_fn(pred, target)
        loss.backward()
        assert torch.isfinite(pred.grad).all()
        optimizer.step()
        losses.append(float(loss))
    assert losses[-1] < 0.1 * losses[0]
    torch.testing.assert_close(pred.detach(), target, atol=0.05, rtol=0)  # recovers the box


def test_apply_is_idempotent():
    from mmcv.ops import diff_iou_rotated
    wrapper = diff_iou_rotated.sort_indices
    assert diff_iou_rotated_cpu.apply() and diff_iou_rotated.sort_indices is wrapper
    assert diff_iou_rotated_cpu.state()[0]
