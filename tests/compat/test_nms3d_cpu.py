"""compat.nms3d_cpu: BEV NMS of 3D boxes on the CPU, against a greedy NMS written out with
shapely polygons of mmdet3d's own box corners."""
import pytest
import torch
from mmdet3d.models.dense_heads import imvoxel_head
from mmdet3d.structures import DepthInstance3DBoxes
from shapely.geometry import Polygon

from mono3d_plugins.compat import nms3d_cpu


def _reference(boxes: torch.Tensor, scores: torch.Tensor, thr: float, normal: bool):
    boxes = boxes.clone()
    if normal:
        boxes[:, 6] = 0
    corners = DepthInstance3DBoxes(boxes).corners[:, [0, 3, 7, 4], :2].numpy()  # bottom face
    polygons = [Polygon(c) for c in corners]
    kept = []
    for i in torch.argsort(scores, descending=True).tolist():
        ious = [polygons[i].intersection(polygons[k]).area
                / polygons[i].union(polygons[k]).area for k in kept]
        if all(iou <= thr for iou in ious):
            kept.append(i)
    return kept


@pytest.mark.parametrize('normal', [False, True])
def test_cpu_nms_equals_greedy_nms_of_the_box_footprints(normal):
    gen = torch.Generator().manual_seed(3)
    n = 60
    boxes = torch.cat([torch.rand(n, 3, generator=gen) * 3, 0.3 + torch.rand(n, 3, generator=gen),
                       (torch.rand(n, 1, generator=gen) - 0.5) * 3], 1)
    scores = torch.rand(n, generator=gen)
    for thr in (0.1, 0.25, 0.5):
        got = nms3d_cpu.nms3d_cpu(boxes, scores, thr, normal=normal).tolist()
        assert got == _reference(boxes, scores, thr, normal)
        assert 1 < len(got) < n


def test_the_heads_call_the_cpu_path():
    boxes = torch.tensor([[0.0, 0, 0, 2, 1, 1, 0.3], [0.1, 0, 0, 2, 1, 1, 0.3],
                          [5.0, 0, 0, 1, 1, 1, 0.0]])
    scores = torch.tensor([0.5, 0.9, 0.1])
    assert imvoxel_head.nms3d(boxes, scores, 0.25).tolist() == [1, 2]
    assert imvoxel_head.nms3d_normal(boxes, scores, 0.25).tolist() == [1, 2]
    assert imvoxel_head.nms3d(boxes[:0], scores[:0], 0.25).numel() == 0
    assert nms3d_cpu.state()[0]
    with pytest.raises(ValueError, match=r'\(N, 7\)'):
        nms3d_cpu.nms3d_cpu(boxes[:, :6], scores, 0.25)
