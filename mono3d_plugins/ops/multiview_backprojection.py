r"""Multi-view back-projection of 2D feature maps into a voxel volume (ImVoxelNet / ImVoxelGNet).

ImVoxelGNet (Xu et al. 2025), section "Back-projection" (after Murez et al. and ImVoxelNet):
for views ``t = 1..T`` with feature maps ``F_t`` ``(C, h, w)`` and projections
``P_t = K_t R_t`` (``depth2img`` / ``lidar2img``, 4x4), every voxel centre ``X`` is projected,

    (u, v) = Pi(P_t X) = (p_1 . X~, p_2 . X~) / d,     d = p_3 . X~,

sampled from ``F_t`` (``V_t(X) = F_t(u, v)``), masked by the view's frustum mask
``M_t(X) = [d > 0] [(u, v) inside F_t]``, and the volume is the mean over the views that see
the voxel:

    M(X) = sum_t M_t(X),    V(X) = sum_t M_t(X) V_t(X) / max(M(X), 1).

Voxels no view sees get ``V = 0`` and ``M = 0`` (the documented fallback: a sample whose views
all miss the volume gives a zero volume and an all-false mask, never NaN).

**Anchor: upstream's single-view path.** Per view, the pixel -> sampling-grid arithmetic is
mmdet3d's ``point_sample`` as ``ImVoxelNet.extract_feat`` calls it, operation for operation:
``pts_2d = points_cam2img(points, P)``, ``* scale_factor``, ``- img_crop_offset``,
``x -> img_w - x`` when flipped, normalised by the *padded input* size ``(H, W)``
(``x / W * 2 - 1``; the input, not the feature map: a feature column ``j`` of a stride-``s``
map is at image ``x = j W / (w - 1)``, upstream's convention), sampled by
``grid_sample(align_corners=True, padding_mode='zeros')`` in ``'nearest'`` mode (ImVoxelNet's
``aligned=False``; ``'bilinear'`` is the option). ``inside F_t`` is exactly "the sample touches
the map" (a one-channel map of ones sampled on the same grid), so for one view with
``mask_behind_camera=False`` the volume equals upstream's bit for bit. Upstream does not test
``d > 0``: points behind the camera whose mirrored projection lands in the image take
features there; ``mask_behind_camera=True`` (default, the frustum mask above and the original
multi-view ImVoxelNet) masks them. Non-finite projections (a voxel on a camera's plane) are
always masked.

**Memory.** The views are sampled in chunks of at most ``max_chunk_numel`` sampled values
(``views x C x P``, default ``2**25``, 128 MiB in float32) and accumulated into the running
sum ``(C, P)`` and count ``(P,)``, so 50 views of a 256-channel 40x40x16 volume
(``6.6e6`` values per view) never hold more than a few views' samples at once; autograd keeps
only the grids and masks of each chunk. A per-view ``transform`` of the feature maps (the
feature expansion) runs chunk by chunk inside the same loop, so at inference 50 expanded
maps never coexist either.
"""
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.structures.bbox_3d import points_cam2img
from torch import Tensor

from ..checks import check_choice
from ..geometry import CameraInputError

__all__ = ['MODES', 'backproject_views', 'check_projections', 'check_view_shapes',
           'per_view', 'views_grid']

MODES = ('nearest', 'bilinear')
#: grid value of masked samples: outside [-1, 1] by far, so ``grid_sample`` reads zero padding.
_OUTSIDE = -2.0
#: the smallest ``sigma_min / sigma_max`` of a projection's 3x3 block that counts as invertible.
_RCOND = 1e-9


def _numpy(value) -> np.ndarray:
    if isinstance(value, Tensor):
        value = value.detach().cpu().double().numpy()
    return np.asarray(value, dtype=np.float64)


def check_projections(projections, num_views: int, where: str = 'sample',
                      key: str = 'depth2img') -> np.ndarray:
    """Check a sample's per-view projection matrices and return them ``(V, 4, 4)`` float64.

    Args:
        projections: one matrix (a single view) or a sequence of ``V`` matrices, each
            3x3 / 3x4 / 4x4 (padded as mmdet3d's ``points_cam2img`` does); numpy, lists or
            tensors.
        num_views: the number of images of the sample.
        where, key: name the sample and the metainfo key in error messages.

    Raises:
        CameraInputError: missing (a view without a pose), a count other than ``num_views``,
            a wrong shape, non-finite entries, or a singular 3x3 block (a projection
            ``K R`` with non-invertible extrinsics: it cannot be a camera).
    """
    if projections is None:
        raise CameraInputError(f'{where}: key {key} is missing (views without poses)')
    if isinstance(projections, (list, tuple)):
        missing = [i for i, item in enumerate(projections) if item is None]
        if missing:
            raise CameraInputError(f'{where}: {key} is missing for views {missing} '
                                   '(views without poses)')
        items = [_numpy(item) for item in projections]
        shapes = sorted({item.shape for item in items})
        if len(shapes) > 1:
            raise CameraInputError(f'{where}: {key} matrices of different shapes {shapes}')
        mats = np.stack(items) if items else np.zeros((0, 4, 4))
    else:
        mats = _numpy(projections)
    if mats.ndim == 2:
        mats = mats[None]
    if mats.ndim != 3 or mats.shape[-2:] not in ((3, 3), (3, 4), (4, 4)):
        raise CameraInputError(f'{where}: {key} must be one 3x3 / 3x4 / 4x4 matrix per view, '
                               f'got shape {mats.shape}')
    if len(mats) != num_views:
        raise CameraInputError(f'{where}: {key} has {len(mats)} matrices for {num_views} views '
                               '(one per view needed)')
    padded = np.broadcast_to(np.eye(4), (len(mats), 4, 4)).copy()
    padded[:, :mats.shape[1], :mats.shape[2]] = mats
    for view, mat in enumerate(padded):
        if not np.isfinite(mat).all():
            raise CameraInputError(f'{where}: {key}[{view}] has non-finite entries: '
                                   f'{mat.tolist()}')
        sv = np.linalg.svd(mat[:3, :3], compute_uv=False)
        if sv[0] == 0 or sv[-1] / sv[0] < _RCOND:
            raise CameraInputError(f'{where}: {key}[{view}] has a singular 3x3 block (singular '
                                   f'values {sv.tolist()}): non-invertible extrinsics')
    return padded


def check_view_shapes(shapes: Sequence[Sequence[int]], where: str = 'sample',
                      key: str = 'img_shape') -> Tuple[int, int]:
    """Return the common ``(h, w)`` of a sample's views; views of different sizes raise.

    Raises:
        CameraInputError: the views' shapes differ (all views of a sample must be resized to
            one size before they are stacked).
    """
    sizes = [tuple(int(v) for v in shape[:2]) for shape in shapes]
    if not sizes:
        raise CameraInputError(f'{where}: {key} is empty (a sample without views)')
    if len(set(sizes)) > 1:
        raise CameraInputError(f'{where}: the views have images of different sizes ({key} '
                               f'{sizes}); resize all views of a sample to one size')
    return sizes[0]


def per_view(value, num_views: int, width: int, where: str, key: str) -> Optional[np.ndarray]:
    """Read a per-sample or per-view metainfo value as ``(V, width)`` (None stays None).

    A value of ``width`` numbers (or a scalar / bool for ``width=1``) applies to every view; a
    sequence of ``V`` such values (``V`` scalars for ``width=1``) is one per view (the first
    ``width`` numbers of each are used, as upstream reads ``scale_factor[:2]``).

    Raises:
        CameraInputError: a per-view sequence whose length is not ``num_views``.
    """
    if value is None:
        return None
    arr = np.asarray(value, dtype=np.float64)
    if width == 1 and arr.ndim == 1 and len(arr) == num_views:  # one flag per view
        arr = arr[:, None]
    if arr.ndim <= 1:
        arr = np.broadcast_to(arr.reshape(-1)[:width], (num_views, width))
    elif arr.ndim == 2:
        if len(arr) != num_views:
            raise CameraInputError(f'{where}: {key} has {len(arr)} entries for {num_views} views')
        arr = arr[:, :width]
    else:
        raise CameraInputError(f'{where}: {key} must be one value or one per view, got shape '
                               f'{arr.shape}')
    return np.array(arr)


def views_grid(points: Tensor, projections: Tensor, pad_shape: Sequence[int], *,
               img_shape: Optional[Sequence[int]] = None,
               scale_factors: Optional[Tensor] = None,
               crop_offsets: Optional[Tensor] = None,
               flips: Optional[Tensor] = None) -> Tuple[Tensor, Tensor]:
    """Voxel centres -> normalised sampling grids of every view (upstream's arithmetic).

    Args:
        points: ``(P, 3)`` voxel centres in the frame of ``projections``.
        projections: ``(V, 4, 4)``.
        pad_shape: ``(H, W)`` of the (padded) input images.
        img_shape: ``(h, w)`` before padding (needed when a view is flipped).
        scale_factors, crop_offsets: ``(V, 2)`` ``(x, y)`` each, or None.
        flips: ``(V,)`` bool, or None.

    Returns:
        tuple: grids ``(V, P, 2)`` in ``[-1, 1]`` for ``grid_sample(align_corners=True)``
        (non-finite entries possible for points on a camera plane) and the projective
        depths ``d`` ``(V, P)``.
    """
    grids, depths = [], []
    height, width = pad_shape[:2]
    for view, proj in enumerate(projections):
        # points_cam2img per view: upstream's own matmul, so each view's pixels are bit-equal
        pixels = points_cam2img(points, proj, with_depth=True)
        coords, depth = pixels[:, 0:2], pixels[:, 2]
        if scale_factors is not None:
            coords = coords * scale_factors[view]
        if crop_offsets is not None:
            coords = coords - crop_offsets[view]
        coor_x, coor_y = torch.split(coords, 1, dim=1)
        if flips is not None and bool(flips[view]):
            if img_shape is None:
                raise ValueError('views_grid: img_shape is needed to flip a view')
            coor_x = img_shape[1] - coor_x
        grids.append(torch.cat([coor_x / width * 2 - 1, coor_y / height * 2 - 1], dim=1))
        depths.append(depth)
    return torch.stack(grids), torch.stack(depths)


def backproject_views(features: Tensor, points: Tensor, projections: Tensor,
                      pad_shape: Sequence[int], *, img_shape: Optional[Sequence[int]] = None,
                      scale_factors: Optional[Tensor] = None,
                      crop_offsets: Optional[Tensor] = None, flips: Optional[Tensor] = None,
                      mode: str = 'nearest', mask_behind_camera: bool = True,
                      max_chunk_numel: int = 2**25,
                      transform: Optional[Callable[[Tensor], Tensor]] = None
                      ) -> Tuple[Tensor, Tensor]:
    """Mean of the views' features at the voxel centres, over the views that see each voxel.

    Args:
        features: ``(V, C, h, w)`` one feature map per view.
        points: ``(P, 3)`` voxel centres (the frame of ``projections``).
        projections: ``(V, 4, 4)`` per-view ``depth2img`` / ``lidar2img``.
        pad_shape, img_shape, scale_factors, crop_offsets, flips: see :func:`views_grid`.
        mode: ``'nearest'`` (ImVoxelNet) or ``'bilinear'``.
        mask_behind_camera: mask ``d <= 0`` (the frustum mask; upstream's single view path
            does not).
        max_chunk_numel: the most sampled values (views x C x P) held at once.
        transform: a per-view map ``(v, C, h, w) -> (v, C, h, w)`` applied to each chunk's
            feature maps just before they are sampled (ImVoxelGNet's feature expansion), so
            only one chunk of transformed maps exists at a time (without autograd).

    Returns:
        tuple: the volume ``(C, P)`` (module docstring: ``V(X)``) and the number of views that
        see each voxel ``(P,)`` (``M(X)``, float; ``> 0`` is the valid mask).
    """
    check_choice('mode', mode, MODES, 'backproject_views')
    if features.ndim != 4 or projections.shape != (features.shape[0], 4, 4):
        raise ValueError(f'backproject_views: features (V, C, h, w) and projections (V, 4, 4) '
                         f'needed, got {tuple(features.shape)} and {tuple(projections.shape)}')
    num_views, channels = features.shape[:2]
    grids, depths = views_grid(points, projections, pad_shape, img_shape=img_shape,
                               scale_factors=scale_factors, crop_offsets=crop_offsets,
                               flips=flips)
    usable = torch.isfinite(grids).all(-1)
    if mask_behind_camera:
        usable &= depths > 0
    # masked samples read the zero padding far outside the map (no inf / NaN reaches grid_sample)
    grids = torch.where(usable[..., None], grids, grids.new_tensor(_OUTSIDE)).clamp(-2, 2)
    ones = features.new_ones(1, 1, *features.shape[2:])
    per_chunk = max(1, int(max_chunk_numel) // max(1, channels * points.shape[0]))
    total, count = None, None
    for start in range(0, num_views, per_chunk):
        grid = grids[start:start + per_chunk, None]  # (v, 1, P, 2)
        chunk = features[start:start + per_chunk]
        if transform is not None:
            chunk = transform(chunk)
        sampled = F.grid_sample(chunk, grid, mode=mode,
                                padding_mode='zeros', align_corners=True)[:, :, 0]
        touched = F.grid_sample(ones.expand(len(grid), -1, -1, -1), grid, mode=mode,
                                padding_mode='zeros', align_corners=True)[:, 0, 0] > 0
        seen = touched & usable[start:start + per_chunk]  # (v, P): M_t
        chunk_sum = sampled.masked_fill_(~seen[:, None], 0).sum(0)
        chunk_count = seen.sum(0, dtype=features.dtype)
        total = chunk_sum if total is None else total + chunk_sum
        count = chunk_count if count is None else count + chunk_count
    return total / count.clamp(min=1), count
