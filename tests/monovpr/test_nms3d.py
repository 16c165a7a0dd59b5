"""The distance-based 3D NMS on hand-made cases (nms3d.py)."""
import torch

from mono3d_plugins.monovpr.nms3d import distance_nms


def test_suppresses_only_close_in_both_x_and_z():
    t = torch.tensor([[0.0, 1, 20],    # kept (best)
                      [1.5, 1, 21.0],  # |dx| 1.5 < 2, |dz| 1.0 < 1.5: suppressed by 0
                      [2.5, 1, 20.0],  # |dx| 2.5: kept
                      [0.5, 1, 22.0],  # |dz| 2.0: kept
                      [2.6, 1, 20.5]])  # close to 2 (kept, higher score): suppressed
    scores = torch.tensor([0.9, 0.8, 0.7, 0.6, 0.5])
    assert distance_nms(t, scores).tolist() == [0, 2, 3]


def test_order_follows_scores_and_empty():
    t = torch.tensor([[0.0, 0, 10], [10.0, 0, 10]])
    assert distance_nms(t, torch.tensor([0.2, 0.7])).tolist() == [1, 0]
    assert distance_nms(torch.zeros(0, 3), torch.zeros(0)).tolist() == []
    # the thresholds are options
    assert distance_nms(t, torch.tensor([0.2, 0.7]), max_dx=20.0).tolist() == [1]
