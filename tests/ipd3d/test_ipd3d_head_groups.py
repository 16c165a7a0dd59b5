"""IPD3DHead's multi-group losses against values computed here, independently of the head.

A hand-built KITTI batch with two class groups, ``[Car]`` and ``[Pedestrian, Cyclist]``:
image 0 holds a Car, a Pedestrian and a Cyclist, image 1 nothing, image 2 two Cars. So the
groups have 3 and 2 heatmap peaks and the ORC normalisation sets of eq. (4) are, per group,
the images: ``{car of image 0}``, ``{2 cars of image 2}`` and ``{pedestrian, cyclist of
image 0}`` (a one-object set has ``w = 1``). The expected losses are computed here from
upstream ``SMOKEMono3DHead`` (its targets; its corner-L1 ``loss_bbox`` of one object at a
time, which is that object's residual ``r_i``) and eq. (4)-(5) / the focal loss written out.
"""
import torch
from mmdet3d.registry import MODELS

from tests.support.ipd3d_heads import (
    FEAT_H,
    FEAT_W,
    KITTI_DIMS,
    STRIDE,
    gts,
    make_sample,
    metas,
    random_boxes,
)

KITTI_CLASSES = ('Pedestrian', 'Cyclist', 'Car')
GROUPS = [['Car'], ['Pedestrian', 'Cyclist']]
GROUP_LABELS = [[2], [0, 1]]
IMAGE_LABELS = ([2, 0, 1], [], [2, 2])
ORC_EPS = 1e-6  # ORCLoss' default eps


def _batch():
    boxes = [random_boxes(labels, KITTI_DIMS, 10 + i) for i, labels in enumerate(IMAGE_LABELS)]
    return boxes, [make_sample(b, lab) for b, lab in zip(boxes, IMAGE_LABELS)]


def _maps(seed=0):
    """Heatmap (3, 3, H, W) in (0, 1) and regression (3, 2 * 9, H, W), both random."""
    gen = torch.Generator().manual_seed(seed)
    heat = torch.rand(3, 3, FEAT_H, FEAT_W, generator=gen) * 0.9 + 0.05
    reg = torch.randn(3, 2 * 9, FEAT_H, FEAT_W, generator=gen) * 0.5
    return heat, reg


def _grouped_head(smoke_cfg):
    return MODELS.build(dict(smoke_cfg, type='IPD3DHead', class_names=KITTI_CLASSES,
                             class_groups=GROUPS))


def focal_sum(pred, target):
    """CenterNet's penalty-reduced focal loss (alpha 2, beta 4), summed."""
    pos = target.eq(1)
    pos_loss = -(1 - pred).pow(2) * pred.log()
    neg_loss = -(1 - target).pow(4) * pred.pow(2) * (1 - pred).log()
    return torch.where(pos, pos_loss, neg_loss).sum()


def test_heatmap_loss_is_normalised_by_each_groups_peaks(smoke_cfg):
    head, upstream = _grouped_head(smoke_cfg), MODELS.build(smoke_cfg)
    _, samples = _batch()
    heat, reg = _maps()
    target = upstream.get_targets(*gts(samples), heat.shape, metas(samples))[0]
    per_group = [(focal_sum(heat[:, g], target[:, g]), int(target[:, g].eq(1).sum()))
                 for g in GROUP_LABELS]
    assert [n for _, n in per_group] == [3, 2]
    expected = sum(loss / n for loss, n in per_group)
    got = head.loss_by_feat([heat], [reg], *gts(samples), metas(samples))['loss_cls']
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=0)
    # one group (upstream: one normalisation over all 5 peaks) gives a clearly different value
    assert abs(sum(loss for loss, _ in per_group) / 5 - expected) > 0.2 * expected


def _orc_set_loss(logits, residuals):
    """Eq. (5) of one normalisation set, eq. (4)'s weights written out."""
    m = torch.sigmoid(logits)
    w = len(m) * m / (m.sum() + ORC_EPS)
    return (w * residuals + w * w).mean()


def test_orc_sets_are_each_groups_objects_of_one_image(smoke_cfg):
    head, upstream = _grouped_head(smoke_cfg), MODELS.build(smoke_cfg)
    boxes, samples = _batch()
    heat, reg = _maps(1)
    c = head.reg_channels
    sets = {}  # (group, image) -> [(o_i, r_i)]
    for image, labels in enumerate(IMAGE_LABELS):
        for obj, label in enumerate(labels):
            group = next(g for g, members in enumerate(GROUP_LABELS) if label in members)
            alone = make_sample(boxes[image][obj:obj + 1], [label])
            cx, cy = (alone.gt_instances_3d.centers_2d[0] / STRIDE).int().tolist()
            group_reg = reg[image:image + 1, group * c:group * c + 8]
            residual = upstream.loss_by_feat([heat[image:image + 1]], [group_reg],
                                             *gts([alone]), metas([alone]))['loss_bbox']
            logit = reg[image, group * c + 8, cy, cx]
            sets.setdefault((group, image), []).append((logit, residual))
    assert sorted((key, len(v)) for key, v in sets.items()) == [((0, 0), 1), ((0, 2), 2),
                                                               ((1, 0), 2)]
    set_losses = {key: _orc_set_loss(*map(torch.stack, zip(*v))) for key, v in sets.items()}
    expected = sum(torch.stack([loss for (g, _), loss in set_losses.items() if g == group]).mean()
                   for group in range(len(GROUPS)))
    got = head.loss_by_feat([heat], [reg], *gts(samples), metas(samples))['loss_bbox']
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=0)
    # one group (sets = whole images, classes mixed) gives a clearly different value
    by_image = {}
    for (_, image), v in sets.items():
        by_image.setdefault(image, []).extend(v)
    one_group = torch.stack([_orc_set_loss(*map(torch.stack, zip(*v)))
                             for v in by_image.values()]).mean()
    assert abs(one_group - expected) > 0.2 * expected
