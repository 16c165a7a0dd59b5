"""compat.nms3d_cpu: mmcv's nms3d / nms3d_normal on the CPU = greedy NMS over shapely IoUs."""
import numpy as np
import torch
from mmcv.ops import nms3d, nms3d_normal
from shapely.geometry import Polygon

from mono3d_plugins.compat import nms3d_cpu


def bev_polygon(box, rotated):
    x, y, _, dx, dy, _, heading = box
    heading = heading if rotated else 0.0
    c, s = np.cos(heading), np.sin(heading)
    return Polygon([(x + c * u - s * v, y + s * u + c * v)
                    for u, v in ((dx / 2, dy / 2), (-dx / 2, dy / 2), (-dx / 2, -dy / 2),
                                 (dx / 2, -dy / 2))])


def reference_nms(boxes, scores, threshold, rotated):
    order = np.argsort(-scores, kind='stable')
    polys = [bev_polygon(b, rotated) for b in boxes]
    keep, removed = [], set()
    for i in order:
        if i in removed:
            continue
        keep.append(i)
        for j in order:
            inter = polys[i].intersection(polys[j]).area
            if inter / (polys[i].area + polys[j].area - inter) > threshold:
                removed.add(j)
    return keep


def test_cpu_nms3d_matches_a_shapely_reference():
    rng = np.random.default_rng(0)
    boxes = np.column_stack([rng.uniform(0, 4, (60, 3)), rng.uniform(0.5, 1.5, (60, 3)),
                             rng.uniform(-np.pi, np.pi, 60)]).astype(np.float32)
    scores = rng.permutation(60).astype(np.float32)  # distinct
    for fn, rotated in ((nms3d, True), (nms3d_normal, False)):
        got = fn(torch.tensor(boxes), torch.tensor(scores), 0.25).tolist()
        expected = reference_nms(boxes.astype(np.float64), scores, 0.25, rotated)
        assert 5 < len(got) < 60 and got == expected


def test_apply_is_idempotent():
    import mmcv._ext as ext
    kernels = [getattr(ext, name) for name in nms3d_cpu.KERNELS]
    assert nms3d_cpu.apply()
    assert [getattr(ext, name) for name in nms3d_cpu.KERNELS] == kernels
    assert nms3d_cpu.state()[0]
