"""The distance-based 3D NMS of MonoVPR's inference (as BAAM).

Detections of one image are visited in decreasing 3D score; a detection is dropped when a
kept one lies closer than ``max_dx`` laterally and ``max_dz`` in depth (BAAM: 2 m and 1.5 m,
camera frame), i.e. when ``|x_i - x_j| < max_dx`` and ``|z_i - z_j| < max_dz``.
"""
import torch
from torch import Tensor


def distance_nms(translations: Tensor, scores: Tensor, max_dx: float = 2.0,
                 max_dz: float = 1.5) -> Tensor:
    """Indices (kept detections, highest score first) of (N, 3) translations, (N,) scores."""
    order = torch.argsort(scores, descending=True)
    if order.numel() == 0:
        return order
    t = translations[order]
    close = (((t[:, None, 0] - t[None, :, 0]).abs() < max_dx)
             & ((t[:, None, 2] - t[None, :, 2]).abs() < max_dz))
    suppressed = torch.zeros(len(order), dtype=torch.bool, device=order.device)
    keep = []
    for i in range(len(order)):
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= close[i]
    return order[torch.as_tensor(keep, dtype=torch.long, device=order.device)]
