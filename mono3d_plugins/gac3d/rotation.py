r"""Observation-angle (alpha) encodings of the GAC3D orientation head (thesis Sec. 5.1.6).

The head regresses the *allocentric* angle ``alpha`` (KITTI's observation angle), which the
image determines; the egocentric yaw follows from the ray of the object centre
(``yaw = alpha + atan2(u - c_x, f_x)``, :func:`~mono3d_plugins.geometry.angles.alpha_to_yaw`).
Two codecs, chosen in the config through ``GAC3DHead(rotation_coder=dict(type=...))``:

**Multi-bin** (:class:`MultiBinAlphaCoder`, 8 channels, CenterNet / KM3D): two overlapping
bins with centres ``m_1 = -pi/2`` and ``m_2 = +pi/2``; bin 1 covers
``alpha < pi/6 or alpha > 5pi/6`` and bin 2 ``alpha > -pi/6 or alpha < -5pi/6`` (each
240 degrees, so every angle is in one or both). Channels
``[b1 out, b1 in, sin r1, cos r1, b2 out, b2 in, sin r2, cos r2]`` with the residual
``r_k = alpha - m_k``. Loss: cross entropy of each bin's in/out logits, plus smooth-L1 of
``(sin, cos)`` against ``(sin r_k, cos r_k)`` for the bins that contain ``alpha``. Decoding
takes the bin with the larger in-bin probability: ``alpha = atan2(sin, cos) + m_k``.

**Axis + heading + offset** (:class:`AxisHeadingAlphaCoder`, 6 channels, thesis Fig. 5.10):
``alpha`` is decomposed into the axis ``a = 0`` when ``|cos alpha| >= |sin alpha|`` (the
object's long axis is seen along the camera's x axis: alpha near 0 or pi) else ``a = 1``;
the heading ``h`` along that axis (``a = 0``: ``h = 0`` iff ``cos alpha > 0``; ``a = 1``:
``h = 0`` iff ``sin alpha > 0``); and the offset ``delta = alpha - beta(a, h)`` from the base
angle ``beta in {0, pi, pi/2, -pi/2}``, ``|delta| <= pi/4``. Channels
``[axis 0, axis 1, heading 0, heading 1, sin delta, cos delta]``. Loss: cross entropy of the
axis and of the heading, plus smooth-L1 of ``(sin, cos)`` against
``(sin delta, cos delta)``. The reference thesis describes this decomposition without a
trainable implementation; here every part has a target, so it trains like the multi-bin.
Decoding: ``alpha = beta(argmax a, argmax h) + clamp(atan2(sin, cos), -pi/4, pi/4)``.

Both codecs: ``pred`` ``(N, C)`` raw head outputs at the object centres, ``alpha`` ``(N,)``;
``loss`` returns the mean over objects (0 with a graph when ``N = 0``); ``decode`` returns
``(N,)`` angles in ``[-pi, pi)``.
"""
import math

import torch
import torch.nn.functional as F
from mmdet3d.registry import TASK_UTILS
from torch import Tensor

from mono3d_plugins.geometry.angles import wrap_to_pi

__all__ = ['AxisHeadingAlphaCoder', 'MultiBinAlphaCoder']


def _empty_loss(pred: Tensor) -> Tensor:
    return pred.sum() * 0.0


@TASK_UTILS.register_module()
class MultiBinAlphaCoder:
    """Two-bin encoding of alpha (8 channels); see the module docstring."""

    channels = 8
    bin_centers = (-math.pi / 2, math.pi / 2)

    def __init__(self, residual_beta: float = 1.0 / 9.0) -> None:
        self.residual_beta = residual_beta

    @staticmethod
    def bin_membership(alpha: Tensor) -> Tensor:
        """``(N, 2)`` bool: whether ``alpha`` lies in bin 1 / bin 2."""
        in_1 = (alpha < math.pi / 6) | (alpha > 5 * math.pi / 6)
        in_2 = (alpha > -math.pi / 6) | (alpha < -5 * math.pi / 6)
        return torch.stack([in_1, in_2], dim=-1)

    def loss(self, pred: Tensor, alpha: Tensor) -> Tensor:
        if pred.shape[0] == 0:
            return _empty_loss(pred)
        alpha = wrap_to_pi(alpha)
        member = self.bin_membership(alpha)
        loss = pred.new_zeros(())
        for k, center in enumerate(self.bin_centers):
            logits = pred[:, 4 * k:4 * k + 2]
            loss = loss + F.cross_entropy(logits, member[:, k].long())
            inside = member[:, k]
            if inside.any():
                residual = alpha[inside] - center
                target = torch.stack([torch.sin(residual), torch.cos(residual)], dim=-1)
                loss = loss + F.smooth_l1_loss(
                    pred[inside, 4 * k + 2:4 * k + 4], target, beta=self.residual_beta,
                    reduction='sum') / pred.shape[0]
        return loss

    def decode(self, pred: Tensor) -> Tensor:
        p_in = torch.stack([pred[..., 1] - pred[..., 0], pred[..., 5] - pred[..., 4]], dim=-1)
        use_2 = p_in[..., 1] > p_in[..., 0]
        angle_1 = torch.atan2(pred[..., 2], pred[..., 3]) + self.bin_centers[0]
        angle_2 = torch.atan2(pred[..., 6], pred[..., 7]) + self.bin_centers[1]
        return wrap_to_pi(torch.where(use_2, angle_2, angle_1))


@TASK_UTILS.register_module()
class AxisHeadingAlphaCoder:
    """Axis classification + heading classification + offset (6 channels); see the module
    docstring."""

    channels = 6

    def __init__(self, offset_beta: float = 1.0 / 9.0) -> None:
        self.offset_beta = offset_beta

    @staticmethod
    def encode(alpha: Tensor):
        """``alpha (N,)`` -> ``(axis (N,) long, heading (N,) long, offset (N,))``."""
        alpha = wrap_to_pi(alpha)
        cos, sin = torch.cos(alpha), torch.sin(alpha)
        axis = (cos.abs() < sin.abs()).long()
        heading = torch.where(axis == 0, (cos <= 0).long(), (sin <= 0).long())
        offset = wrap_to_pi(alpha - AxisHeadingAlphaCoder.base_angle(axis, heading))
        return axis, heading, offset

    @staticmethod
    def base_angle(axis: Tensor, heading: Tensor) -> Tensor:
        """``beta(a, h)``: 0, pi (axis 0) and pi/2, -pi/2 (axis 1)."""
        table = torch.tensor([[0.0, math.pi], [math.pi / 2, -math.pi / 2]], device=axis.device)
        return table[axis, heading]

    def loss(self, pred: Tensor, alpha: Tensor) -> Tensor:
        if pred.shape[0] == 0:
            return _empty_loss(pred)
        axis, heading, offset = self.encode(alpha)
        target = torch.stack([torch.sin(offset), torch.cos(offset)], dim=-1)
        return (F.cross_entropy(pred[:, 0:2], axis) + F.cross_entropy(pred[:, 2:4], heading)
                + F.smooth_l1_loss(pred[:, 4:6], target.to(pred.dtype), beta=self.offset_beta))

    def decode(self, pred: Tensor) -> Tensor:
        axis = pred[..., 0:2].argmax(-1)
        heading = pred[..., 2:4].argmax(-1)
        offset = torch.atan2(pred[..., 4], pred[..., 5]).clamp(-math.pi / 4, math.pi / 4)
        return wrap_to_pi(self.base_angle(axis, heading).to(pred.dtype) + offset)
