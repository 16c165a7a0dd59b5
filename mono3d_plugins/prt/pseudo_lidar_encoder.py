r"""``PseudoLidarPatchEncoder``: the pseudo-LiDAR branch ``F_p`` of PRT (Jing et al., Eq. 3-4).

Per object ``b`` at frame ``t``:

1. the dense depth ``d`` (Eq. 2) of its frame is lifted to pseudo-LiDAR by Eq. 3,
   ``z = d(u, v), x = (u - c_x) z / f_x, y = (v - c_y) z / f_y``
   (:func:`mono3d_plugins.geometry.depth_to_points`, ``(B, H, W) -> (B, H, W, 3)``; non-finite
   or ``<= 0`` depth is invalid);
2. the patch ``P_t`` = the points inside the 2D box ``b_t`` is resampled to a fixed
   ``G_h x G_w`` grid (default 32 x 32, as PatchNet) with a validity mask
   (:func:`sample_box_patches`): grid cell ``(i, j)`` reads the point map at the cell centre
   ``(x1 + (j + 1/2) w / G_w, y1 + (i + 1/2) h / G_h)`` (pixel ``k`` spans ``[k, k + 1)``);
3. a foreground mask keeps the valid points with ``z < mean(z) + foreground_margin``
   (PatchNet's background removal; ``mean`` over the patch's valid points);
4. the patch is centred on a reference point (default its own foreground centroid; the tracklet
   fusion centres every frame of a tracklet on the current frame's centroid, so that the
   ego-motion compensated patches keep their offsets, Eq. 6);
5. ``PL = F_p(P_t)`` (Eq. 4): shared 1x1 convolutions over the ``(3, G_h, G_w)`` patch and a
   masked global max pooling over the foreground cells (``'patch'``), or, as an option, a
   two-stage point-set encoder on the foreground points (``'point_set'``: per-point MLP, max
   pool, the pooled feature concatenated back to every point, a second MLP, max pool).

Bad input never gives NaN: invalid depth is masked by step 1; a box with a non-finite corner,
or narrower / lower than ``min_box_size`` pixels, gives an all-invalid patch; cells outside the
image are invalid (zero padding of the validity mask). A patch without foreground is *empty*:
its feature is zero and its centroid is zero; callers read :attr:`PatchBatch.empty`.

Choices where the paper is silent (each an option): bilinear resampling with invalid
neighbours excluded (weights renormalised; a cell is valid when the valid neighbours carry more
than ``min_valid_weight`` of the bilinear weight) or ``'nearest'`` (a cell is exactly the
back-projection of one pixel); PatchNet's 0.5 m foreground margin; channels (64, 128, 256).
"""
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from mmcv.cnn import ConvModule
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from mono3d_plugins.geometry import depth_to_points, transform_points

from ..checks import check_choice

__all__ = ['PatchBatch', 'PseudoLidarPatchEncoder', 'masked_max_pool', 'sample_box_patches']

SAMPLING_MODES = ('bilinear', 'nearest')
ENCODER_TYPES = ('patch', 'point_set')
DEFAULT_NORM = dict(type='BN2d')


@dataclass
class PatchBatch:
    """Pseudo-LiDAR patches of ``K`` objects on a ``G_h x G_w`` grid.

    Attributes:
        points: ``(K, 3, G_h, G_w)`` camera-frame points (zero where invalid).
        valid: ``(K, G_h, G_w)`` bool, a finite, positive depth was read there.
        foreground: ``(K, G_h, G_w)`` bool, valid and kept by the foreground mask.
    """
    points: Tensor
    valid: Tensor
    foreground: Tensor

    @property
    def empty(self) -> Tensor:
        """``(K,)`` bool: the patch has no foreground point."""
        return ~self.foreground.flatten(1).any(1)

    def centroid(self) -> Tensor:
        """``(K, 3)`` mean of the foreground points (zero for an empty patch)."""
        weight = self.foreground.flatten(1).to(self.points.dtype)
        total = (self.points.flatten(2) * weight[:, None]).sum(-1)
        return total / weight.sum(-1, keepdim=True).clamp(min=1)

    def transformed(self, poses: Tensor) -> 'PatchBatch':
        """The patches moved by per-object ``(K, 4, 4)`` rigid transforms (masks kept)."""
        k, _, gh, gw = self.points.shape
        flat = self.points.flatten(2).transpose(1, 2)               # (K, G, 3)
        moved = transform_points(poses.to(flat.dtype), flat).transpose(1, 2)
        moved = torch.where(self.valid.flatten(1)[:, None], moved, torch.zeros_like(moved))
        return PatchBatch(moved.reshape(k, 3, gh, gw), self.valid, self.foreground)


def _check_boxes(boxes: Tensor, batch_idx: Tensor, num_images: int) -> None:
    if boxes.ndim != 2 or boxes.shape[-1] != 4:
        raise ValueError(f'sample_box_patches: boxes must be (K, 4) (x1, y1, x2, y2), got '
                         f'{tuple(boxes.shape)}')
    if batch_idx.shape != boxes.shape[:1]:
        raise ValueError(f'sample_box_patches: batch_idx must be ({len(boxes)},), got '
                         f'{tuple(batch_idx.shape)}')
    if len(batch_idx) and (int(batch_idx.min()) < 0 or int(batch_idx.max()) >= num_images):
        raise ValueError(f'sample_box_patches: batch_idx must lie in [0, {num_images}), got '
                         f'[{int(batch_idx.min())}, {int(batch_idx.max())}]')


def sample_box_patches(points: Tensor, valid: Tensor, boxes: Tensor, batch_idx: Tensor,
                       grid_size: Tuple[int, int] = (32, 32), mode: str = 'bilinear',
                       min_valid_weight: float = 0.5,
                       min_box_size: float = 1.0) -> Tuple[Tensor, Tensor]:
    """Resample point maps inside 2D boxes to a fixed grid (step 2 of the module docstring).

    Args:
        points: ``(B, H, W, 3)`` point maps (:func:`~mono3d_plugins.geometry.depth_to_points`).
        valid: ``(B, H, W)`` bool validity of ``points``.
        boxes: ``(K, 4)`` boxes ``(x1, y1, x2, y2)`` in pixels of the maps.
        batch_idx: ``(K,)`` the map of each box.
        grid_size: ``(G_h, G_w)``.
        mode: ``'bilinear'`` (renormalised over valid neighbours) or ``'nearest'``.
        min_valid_weight: a bilinear cell is valid when its valid neighbours' weight exceeds it.
        min_box_size: boxes narrower or lower than this (pixels), or with a non-finite corner,
            give all-invalid patches.

    Returns:
        tuple: points ``(K, 3, G_h, G_w)`` (zero where invalid) and validity ``(K, G_h, G_w)``.
    """
    check_choice('mode', mode, SAMPLING_MODES, 'sample_box_patches')
    num_images, height, width = valid.shape
    _check_boxes(boxes, batch_idx, num_images)
    gh, gw = grid_size
    k = len(boxes)
    out_points = points.new_zeros(k, 3, gh, gw)
    out_valid = torch.zeros(k, gh, gw, dtype=torch.bool, device=valid.device)
    finite = torch.isfinite(boxes).all(-1)
    safe = torch.where(finite[:, None], boxes, torch.zeros_like(boxes)).to(points.dtype)
    usable = (finite & (safe[:, 2] - safe[:, 0] >= min_box_size)
              & (safe[:, 3] - safe[:, 1] >= min_box_size))
    steps_x = (torch.arange(gw, dtype=points.dtype, device=points.device) + 0.5) / gw
    steps_y = (torch.arange(gh, dtype=points.dtype, device=points.device) + 0.5) / gh
    u = safe[:, 0:1] + steps_x[None] * (safe[:, 2:3] - safe[:, 0:1])       # (K, G_w)
    v = safe[:, 1:2] + steps_y[None] * (safe[:, 3:4] - safe[:, 1:2])       # (K, G_h)
    # grid_sample, align_corners=False: -1 / +1 are the outer edges of the border pixels
    grid = torch.stack([(2 * u / width - 1)[:, None, :].expand(k, gh, gw),
                        (2 * v / height - 1)[:, :, None].expand(k, gh, gw)], -1)
    maps = torch.cat([points.permute(0, 3, 1, 2) * valid[:, None].to(points.dtype),
                      valid[:, None].to(points.dtype)], 1)                   # (B, 4, H, W)
    for image in torch.unique(batch_idx[usable]).tolist():
        sel = torch.nonzero(usable & (batch_idx == image)).flatten()
        sampled = F.grid_sample(maps[image:image + 1], grid[sel].reshape(1, -1, gw, 2),
                                mode=mode, padding_mode='zeros', align_corners=False)
        sampled = sampled.reshape(4, len(sel), gh, gw).transpose(0, 1)      # (k_b, 4, G_h, G_w)
        weight = sampled[:, 3]
        cell_valid = weight > (min_valid_weight if mode == 'bilinear' else 0.5)
        cell_points = sampled[:, :3] / weight.clamp(min=1e-6)[:, None]
        out_points[sel] = torch.where(cell_valid[:, None], cell_points,
                                      torch.zeros_like(cell_points))
        out_valid[sel] = cell_valid
    return out_points, out_valid


def masked_max_pool(features: Tensor, mask: Tensor) -> Tensor:
    """Global max over the masked cells: ``(K, C, ...)`` x ``(K, ...)`` -> ``(K, C)``.

    Cells where ``mask`` is False never reach the output (nor get a gradient); a row with no
    masked-in cell gives zeros.
    """
    flat, keep = features.flatten(2), mask.flatten(1)[:, None]
    pooled = flat.masked_fill(~keep, float('-inf')).amax(-1)
    return torch.where(keep.any(-1), pooled, torch.zeros_like(pooled))


def _point_mlp(in_channels: int, channels: Sequence[int], norm_cfg: Optional[dict]) -> nn.Module:
    layers, last = [], in_channels
    for out in channels:
        layers.append(ConvModule(last, out, 1, norm_cfg=norm_cfg, act_cfg=dict(type='ReLU'),
                                 bias=norm_cfg is None))
        last = out
    return nn.Sequential(*layers)


@MODELS.register_module()
class PseudoLidarPatchEncoder(BaseModule):
    """``F_p`` of Eq. 4: pseudo-LiDAR patch of each 2D box -> feature ``(K, C)``.

    Args:
        grid_size: patch grid ``(G_h, G_w)`` (PatchNet: 32 x 32).
        channels: widths of the shared 1x1 convolutions; ``out_channels = channels[-1]``.
        encoder_type: ``'patch'`` (1x1 convs + masked max pool) or ``'point_set'``.
        sampling: ``'bilinear'`` or ``'nearest'`` (:func:`sample_box_patches`).
        foreground_margin: metres beyond the patch's mean depth still foreground (PatchNet
            0.5); ``None`` keeps every valid point.
        min_valid_weight, min_box_size: see :func:`sample_box_patches`.
        norm_cfg: normalisation of the 1x1 convolutions (``None``: none, with biases).
        init_cfg: as :class:`mmengine.model.BaseModule`.

    Shapes: :meth:`forward` takes depth ``(B, H, W)``, ``cam2img`` ``(3|4, 3|4)`` or
    ``(B, 3|4, 3|4)``, boxes ``(K, 4)`` and ``batch_idx`` ``(K,)``; it returns the features
    ``(K, C)`` and the :class:`PatchBatch`.
    """

    def __init__(self, grid_size: Sequence[int] = (32, 32),
                 channels: Sequence[int] = (64, 128, 256), encoder_type: str = 'patch',
                 sampling: str = 'bilinear', foreground_margin: Optional[float] = 0.5,
                 min_valid_weight: float = 0.5, min_box_size: float = 1.0,
                 norm_cfg: Optional[dict] = DEFAULT_NORM,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        check_choice('encoder_type', encoder_type, ENCODER_TYPES, 'PseudoLidarPatchEncoder')
        check_choice('sampling', sampling, SAMPLING_MODES, 'PseudoLidarPatchEncoder')
        if len(grid_size) != 2 or min(grid_size) < 1 or not channels:
            raise ValueError(f'PseudoLidarPatchEncoder: grid_size must be (G_h, G_w) >= 1 and '
                             f'channels non-empty, got {grid_size}, {channels}')
        self.grid_size = (int(grid_size[0]), int(grid_size[1]))
        self.encoder_type, self.sampling = encoder_type, sampling
        self.foreground_margin = foreground_margin
        self.min_valid_weight, self.min_box_size = min_valid_weight, min_box_size
        self.out_channels = int(channels[-1])
        self.mlp = _point_mlp(3, channels, norm_cfg)
        self.global_mlp = (_point_mlp(2 * self.out_channels, channels, norm_cfg)
                           if encoder_type == 'point_set' else None)

    def patches(self, depth: Tensor, cam2img, boxes: Tensor, batch_idx: Tensor) -> PatchBatch:
        """Steps 1-3: lift ``depth`` (B, H, W) by Eq. 3, resample in ``boxes``, mask."""
        points, valid = depth_to_points(depth, cam2img)
        patch_points, patch_valid = sample_box_patches(
            points, valid, boxes, batch_idx, self.grid_size, self.sampling,
            self.min_valid_weight, self.min_box_size)
        return PatchBatch(patch_points, patch_valid, self.foreground(patch_points, patch_valid))

    def foreground(self, points: Tensor, valid: Tensor) -> Tensor:
        """Step 3: ``valid & (z < mean_valid(z) + foreground_margin)``, ``(K, G_h, G_w)``."""
        if self.foreground_margin is None:
            return valid
        z, weight = points[:, 2], valid.to(points.dtype)
        mean = (z * weight).flatten(1).sum(-1) / weight.flatten(1).sum(-1).clamp(min=1)
        return valid & (z < mean[:, None, None] + self.foreground_margin)

    def encode(self, patch: PatchBatch, reference: Optional[Tensor] = None) -> Tensor:
        """Steps 4-5: centre on ``reference`` (K, 3) (default the own centroid), encode.

        Returns ``(K, C)``; zero for an empty patch.
        """
        if reference is None:
            reference = patch.centroid()
        mask = patch.foreground
        centred = torch.where(mask[:, None], patch.points - reference[:, :, None, None],
                              torch.zeros_like(patch.points))
        feats = self.mlp(centred)
        pooled = masked_max_pool(feats, mask)
        if self.global_mlp is not None:
            spread = pooled[:, :, None, None].expand_as(feats)
            pooled = masked_max_pool(self.global_mlp(torch.cat([feats, spread], 1)), mask)
        return pooled

    def forward(self, depth: Tensor, cam2img, boxes: Tensor,
                batch_idx: Tensor) -> Tuple[Tensor, PatchBatch]:
        """Eq. 3-4 for one frame: features ``(K, C)`` and the patches."""
        patch = self.patches(depth, cam2img, boxes, batch_idx)
        return self.encode(patch), patch
