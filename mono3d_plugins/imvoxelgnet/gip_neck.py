r"""Geometric implicit perception (GIP, ImVoxelGNet section "Geometric implicit perception").

Three sequential 3D convolution modules map the voxel volume ``V`` ``(B, C, X, Y, Z)``
(``C = 256``) to one occupancy channel, a sigmoid turns it into an occupancy probability and
the volume is gated by it element-wise:

    o = g_3(g_2(g_1(V))),     V' = V * sigmoid(o)          o: (B, 1, X, Y, Z)

The paper gives neither the kernels nor the widths; it calls the module "multi-layer
perceptrons" over the voxel features and counts ~51 K parameters for expansion + GIP. The
defaults here are that reading: ``1x1x1`` convolutions ``256 -> 128 -> 128 -> 1`` (BN3d + ReLU
after the first two, a plain biased convolution last): ``256*128 + 128*128 + 128 + 1`` weights
and 512 BN parameters, 49 793 in all (``benchmarks/imvoxelgnet_speed.py`` counts them);
``kernel_size`` and ``mid_channels`` change it.

Supervision (off by default, as in the paper, where the occupancy is learnt only through the
detection loss): with ``loss_occupancy`` set (an mmdet loss: ``mmdet.CrossEntropyLoss`` with
``use_sigmoid=True`` for BCE, ``mmdet.FocalLoss`` for focal; ``loss_weight`` as usual), voxels
whose centre lies inside a ground-truth box are the positives and :meth:`GIPNeck.loss`
averages the loss over the voxels some view sees (unseen voxels hold no features to judge).
"""
from types import MappingProxyType
from typing import Optional, Sequence

import torch
from mmcv.cnn import ConvModule
from mmcv.ops import points_in_boxes_cpu
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

#: defaults of the first two modules (read-only: ConvModule copies them)
NORM_CFG = MappingProxyType(dict(type='BN3d'))
ACT_CFG = MappingProxyType(dict(type='ReLU'))


@MODELS.register_module()
class GIPNeck(BaseModule):
    """Occupancy gate of the voxel volume (module docstring).

    Args:
        in_channels: ``C`` of the volume (FPN ``out_channels``).
        mid_channels: widths of the first two modules.
        kernel_size: of all three 3D convolutions (odd; ``'same'`` padding).
        norm_cfg, act_cfg: of the first two modules (mmcv ``ConvModule``; None: none).
        loss_occupancy: optional mmdet loss config (None: no occupancy loss).
        init_cfg: mmengine's.
    """

    def __init__(self, in_channels: int = 256, mid_channels: Sequence[int] = (128, 128),
                 kernel_size: int = 1, norm_cfg: Optional[dict] = NORM_CFG,
                 act_cfg: Optional[dict] = ACT_CFG, loss_occupancy: Optional[dict] = None,
                 init_cfg: Optional[dict] = None):
        super().__init__(init_cfg=init_cfg)
        if len(mid_channels) != 2:
            raise ValueError(f'GIPNeck: mid_channels must give the widths of the first two of '
                             f'the three modules, got {mid_channels}')
        if kernel_size < 1 or kernel_size % 2 == 0:
            raise ValueError(f'GIPNeck: kernel_size must be odd and positive, got {kernel_size}')
        widths = [in_channels, *mid_channels]
        conv = dict(type='Conv3d')
        layers = [ConvModule(c_in, c_out, kernel_size, padding=kernel_size // 2, conv_cfg=conv,
                             norm_cfg=None if norm_cfg is None else dict(norm_cfg),
                             act_cfg=None if act_cfg is None else dict(act_cfg))
                  for c_in, c_out in zip(widths[:-1], widths[1:])]
        layers.append(ConvModule(widths[-1], 1, kernel_size, padding=kernel_size // 2,
                                 conv_cfg=conv, norm_cfg=None, act_cfg=None))
        self.layers = nn.Sequential(*layers)
        self.in_channels = in_channels
        self.loss_occupancy = MODELS.build(loss_occupancy) if loss_occupancy else None

    def forward(self, volume: Tensor):
        """``(B, C, X, Y, Z)`` -> (gated ``(B, C, X, Y, Z)``, logits ``o`` ``(B, 1, X, Y, Z)``)."""
        if volume.ndim != 5 or volume.shape[1] != self.in_channels:
            raise ValueError(f'GIPNeck: expected a (B, {self.in_channels}, X, Y, Z) volume, got '
                             f'{tuple(volume.shape)}')
        logits = self.layers(volume)
        return volume * logits.sigmoid(), logits

    def loss(self, logits: Tensor, occupied: Tensor, seen: Tensor) -> dict:
        """Occupancy loss over the seen voxels.

        Args:
            logits: ``(B, 1, X, Y, Z)`` from :meth:`forward`.
            occupied: ``(B, X, Y, Z)`` bool, voxel centres inside a ground-truth box.
            seen: ``(B, X, Y, Z)`` bool, voxels some view sees.

        Returns:
            dict: ``{'loss_occupancy': ...}`` (0 with gradient when no voxel is seen), or
            ``{}`` without ``loss_occupancy``.
        """
        if self.loss_occupancy is None:
            return {}
        if not bool(seen.any()):
            return dict(loss_occupancy=logits.sum() * 0)
        pred = logits[:, 0][seen][:, None]  # (M, 1)
        # mmdet's sigmoid losses: label 0 = the one class (occupied), label 1 = background
        labels = (~occupied[seen]).long()
        return dict(loss_occupancy=self.loss_occupancy(pred, labels))


def occupied_voxels(points: Tensor, boxes) -> Tensor:
    """``(P,)`` bool: voxel centres ``points (P, 3)`` inside any of ``boxes`` (mmdet3d LiDAR /
    Depth boxes, bottom centres, yaw about z; mmcv's ``points_in_boxes`` op, CPU or CUDA)."""
    if len(boxes) == 0:
        return torch.zeros(points.shape[0], dtype=torch.bool, device=points.device)
    if points.is_cuda:
        inside = boxes.points_in_boxes_all(points)
    else:
        inside = points_in_boxes_cpu(points[None, :, :3],
                                     boxes.tensor[None, :, :7].to(points))[0]
    return inside.any(-1)
