"""The 3D losses of MonoVPR (paper Eq. 11, as BAAM) and the inference score.

``N`` objects, ``V`` mesh vertices. Every loss is a mean over the ``N`` objects written as
``sum / max(N, 1)``, so a batch without objects gives an exact 0 that still carries a
gradient (never the NaN of an empty mean).

* :func:`translation_loss`, ``L_t``: L1 on x and y, the uncertainty-aware (Laplace) L1 on z,
  ``sqrt(2) exp(-s / 2) |dz| + s / 2`` with ``s = log sigma^2``; the three coordinates
  averaged: ``L_t = (|dx| + |dy| + sqrt(2) exp(-s/2) |dz| + s/2) / 3``.
* :func:`cyclic_angle_loss`, ``L_r`` (Euler mode): per angle ``d = |a - a*| mod 2 pi``,
  ``min(d, 2 pi - d)``, averaged over the three angles;
  :func:`quaternion_loss` (quaternion mode): ``min(|q - q*|_1, |q + q*|_1)`` of the unit
  quaternions (``q`` and ``-q`` are the same rotation).
* :func:`mesh_loss`, ``L_shape``: mean over vertices of ``|v - v*|_2``.
* :func:`spatial_loss`, ``L_3D``: :func:`mesh_loss` in the rotation-only (``R v``),
  translation-only (``v + t``) and world (``R v + t``) spaces, summed. ``R`` is built from
  the *predicted* rotation by a differentiable map (``geometry.rotations``), so this loss
  trains the rotation too (BAAM built ``R`` without gradient).
* :func:`score_3d`: the inference score ``cls * exp(-sigma)``, ``sigma = exp(s / 2)``.

Weights of Eq. 11 (the paper's): lambda_t 0.5, lambda_r 1.0, lambda_shape 3.0,
lambda_3D 0.01 (:data:`PAPER_LOSS_WEIGHTS`); lambda_d = 1 keeps mmdet's 2D losses as they are.
"""
import math

import torch
from torch import Tensor

PAPER_LOSS_WEIGHTS = dict(translation=0.5, rotation=1.0, shape=3.0, spatial=0.01)


def _object_mean(per_object: Tensor) -> Tensor:
    """Mean over objects (dim 0) that is an exact, differentiable 0 for no objects."""
    return per_object.sum() / max(per_object.shape[0], 1)


def translation_loss(pred: Tensor, log_var: Tensor, target: Tensor) -> Tensor:
    """``L_t`` of (N, 3) predicted / target translations and (N,) ``s = log sigma^2``."""
    diff = (pred - target).abs()
    depth = math.sqrt(2.0) * torch.exp(-0.5 * log_var) * diff[:, 2] + 0.5 * log_var
    return _object_mean((diff[:, 0] + diff[:, 1] + depth) / 3)


def cyclic_angle_loss(pred: Tensor, target: Tensor) -> Tensor:
    """``L_r`` of (N, 3) Euler angles (radians): the cyclic L1, in [0, pi] per angle."""
    diff = torch.remainder(pred - target, 2 * math.pi)
    return _object_mean(torch.minimum(diff, 2 * math.pi - diff).mean(dim=1))


def quaternion_loss(pred: Tensor, target: Tensor) -> Tensor:
    """``L_r`` of (N, 4) quaternions: sign-invariant L1 of the normalised quaternions."""
    pred = pred / pred.norm(dim=1, keepdim=True).clamp_min(1e-8)
    dist = torch.minimum((pred - target).abs().sum(1), (pred + target).abs().sum(1))
    return _object_mean(dist)


def mesh_loss(pred: Tensor, target: Tensor) -> Tensor:
    """``L_shape`` of (N, V, 3) vertex sets: mean vertex L2 distance."""
    return _object_mean((pred - target).norm(dim=2).mean(dim=1))


def spatial_loss(vertices: Tensor, rotation: Tensor, translation: Tensor,
                 gt_vertices: Tensor, gt_rotation: Tensor, gt_translation: Tensor) -> Tensor:
    """``L_3D``: vertices (N, V, 3) object frame, rotation matrices (N, 3, 3), translations
    (N, 3), predicted and ground truth; the sum of the three spaces' mean vertex errors."""
    rotated = vertices @ rotation.transpose(1, 2)
    gt_rotated = gt_vertices @ gt_rotation.transpose(1, 2)
    shifted = translation[:, None]
    gt_shifted = gt_translation[:, None]
    return (mesh_loss(rotated, gt_rotated) + mesh_loss(vertices + shifted, gt_vertices + gt_shifted)
            + mesh_loss(rotated + shifted, gt_rotated + gt_shifted))


def score_3d(cls_score: Tensor, log_var: Tensor) -> Tensor:
    """The inference score ``cls * exp(-sigma)`` with ``sigma = exp(log_var / 2)``."""
    return cls_score * torch.exp(-torch.exp(0.5 * log_var))
