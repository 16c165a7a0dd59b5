r"""Pipeline transforms for N posed views per sample (ImVoxelGNet's multi-view ScanNet input).

The paper's input (Sec. "Inputs and goals" / "Back-projection"): a set of posed images
``I_t`` with intrinsics ``K_t`` and extrinsics ``R_t``, 15 per scene in training, 50 in
testing, resized to 640 x 480 (ImVoxelNet's setting). What these transforms hand to the
detector (the multi-view input contract of :class:`~.ImVoxelGNet`):

- ``img``: a list of ``N`` ``(H, W, 3)`` arrays, all of one size, so that upstream
  ``Pack3DDetInputs`` stacks them into ``(N, 3, H, W)`` and ``Det3DDataPreprocessor`` into
  ``inputs['imgs']`` of shape ``(B, N, 3, H, W)``;
- ``depth2img``: a list of ``N`` ``(4, 4)`` float32 projections from the axis-aligned depth
  frame to the pixels of the *final* (resized) view, ``depth2img_t = S_t K_t [R_t | t_t]``
  with ``S_t = diag(s_x, s_y, 1, 1)`` the view's resize (the package's pixel convention
  makes a resize exactly ``u -> s u``); ``cam2img`` (``S_t K_t``) and ``lidar2cam``
  (depth -> camera) beside it;
- ``scale_factor = (1.0, 1.0)``: the resize is already in ``depth2img``, so upstream
  ``point_sample`` (which divides nothing and multiplies by ``scale_factor``) must not
  scale a second time; ``img_shape`` / ``pad_shape`` the common ``(H, W)``.

:func:`select_views` picks the views (random without replacement for training, evenly
spaced for testing) and decides what happens when more views are requested than the scene
has (``short_views``):

- ``'repeat'`` (default, as ImVoxelNet and NeRF-Det sample with replacement then): every
  view once, the rest drawn again (``'random'``) or each view repeated evenly
  (``'even'``: ``floor(k * n / N)``), so the sample still has ``N`` views and batches
  stack; a repeated view weighs more in the mean over views (Eq. of ``V``);
- ``'all'``: the ``n < N`` views there are (a variable ``N``; only for batch size 1);
- ``'error'``: :class:`~mono3d_plugins.geometry.CameraInputError` naming the sample.

:class:`RandomShiftOrigin` is ImVoxelNet's origin augmentation written as a change of the
scene frame, so that it works with upstream's fixed ``prior_generator`` volume.
"""
from typing import Optional, Sequence

import numpy as np
from mmcv.transforms import BaseTransform, Compose
from mmdet3d.registry import TRANSFORMS

from mono3d_plugins.geometry.intrinsics import CameraInputError, sample_name

from ..checks import check_choice

__all__ = ['MultiViewImages', 'RandomShiftOrigin', 'SAMPLINGS', 'SHORT_VIEWS',
           'check_projection', 'select_views']

SAMPLINGS = ('random', 'even')
SHORT_VIEWS = ('repeat', 'all', 'error')


def select_views(n_available: int, n_views: int, sampling: str = 'random',
                 short_views: str = 'repeat', rng: Optional[np.random.Generator] = None,
                 where: str = 'sample') -> np.ndarray:
    """Indices of the views to use, ``(N,)`` int64 (``(n,)`` for ``short_views='all'``).

    Args:
        n_available: Views the sample has (``n``).
        n_views: Views requested (``N``).
        sampling: ``'random'`` (without replacement, training) or ``'even'`` (``floor(k n /
            N)``, ``k = 0 .. N-1``: evenly spaced from the first view, deterministic, testing).
        short_views: What ``n < N`` gives (see the module docstring).
        rng: Random generator for ``'random'``; ``None`` uses ``np.random`` (seeded per
            worker by mmengine).
        where: Names the sample in errors.

    Raises:
        CameraInputError: no view at all, or ``n < N`` with ``short_views='error'``.
        ValueError: unknown ``sampling`` / ``short_views`` or ``n_views < 1``.
    """
    check_choice('sampling', sampling, SAMPLINGS)
    check_choice('short_views', short_views, SHORT_VIEWS)
    if int(n_views) != n_views or n_views < 1:
        raise ValueError(f'n_views must be a positive integer, got {n_views!r}')
    if n_available < 1:
        raise CameraInputError(f'{where}: has no view with a valid pose')
    rand = np.random if rng is None else rng
    if n_available < n_views:
        if short_views == 'error':
            raise CameraInputError(f'{where}: {n_views} views requested but only '
                                   f'{n_available} exist (short_views=\'error\')')
        if short_views == 'all':
            return np.arange(n_available, dtype=np.int64)
        if sampling == 'random':
            extra = rand.choice(n_available, n_views - n_available, replace=True)
            return rand.permutation(np.concatenate([np.arange(n_available), extra]))
    if sampling == 'random':
        return np.asarray(rand.choice(n_available, n_views, replace=False), np.int64)
    return (np.arange(n_views, dtype=np.int64) * n_available) // n_views


def check_projection(mat, where: str, key: str) -> np.ndarray:
    """A ``(4, 4)`` (``(3, 4)`` is padded) finite, invertible projection as float64.

    Raises:
        CameraInputError: missing, wrong shape, non-finite or singular (naming ``where``
            and ``key``).
    """
    if mat is None:
        raise CameraInputError(f'{where}: key {key} is missing')
    arr = np.asarray(mat, dtype=np.float64)
    if arr.shape == (3, 4):
        arr = np.concatenate([arr, [[0.0, 0.0, 0.0, 1.0]]])
    if arr.shape != (4, 4):
        raise CameraInputError(f'{where}: {key} must be (4, 4) or (3, 4), got {arr.shape}')
    if not np.isfinite(arr).all():
        raise CameraInputError(f'{where}: {key} has non-finite entries: {arr.tolist()}')
    if abs(np.linalg.det(arr)) < 1e-12 * max(1.0, np.abs(arr).max()) ** 4:
        raise CameraInputError(f'{where}: {key} is singular (not invertible): {arr.tolist()}')
    return arr


def _scale_matrix(scale_factor) -> np.ndarray:
    sx, sy = (float(scale_factor), ) * 2 if np.isscalar(scale_factor) else scale_factor[:2]
    return np.diag([sx, sy, 1.0, 1.0])


@TRANSFORMS.register_module()
class MultiViewImages(BaseTransform):
    """Select ``n_views`` posed views of a sample, run a per-view image pipeline on each and
    fold its resize into the view's projection.

    Required keys: ``images`` (``{view id: {'img_path', 'depth2img', 'cam2img',
    'lidar2cam'}}``, as :class:`~.ScanNetMultiViewDataset` gives it; ``depth2img`` is
    required, the other two optional). Added keys: ``img``, ``img_path``, ``depth2img``,
    ``cam2img``, ``lidar2cam`` (lists of ``N``), ``view_ids``, ``num_views``,
    ``img_shape``, ``ori_shape``, ``pad_shape``, ``scale_factor`` (see the module
    docstring).

    Args:
        n_views: ``N`` (the paper: 15 for training, 50 for testing).
        sampling: ``'random'`` or ``'even'`` (:func:`select_views`).
        short_views: ``'repeat'``, ``'all'`` or ``'error'`` (:func:`select_views`).
        transforms: Per-view pipeline run on ``dict(img_path=...)``: loading (default
            ``LoadImageFromFile``), ``Resize`` (its ``scale_factor`` is folded into the
            projection), right / bottom ``Pad`` and photometric transforms. Transforms
            that move pixels otherwise (flips, crops) are refused.

    Raises (at transform time, naming the sample and the view):
        CameraInputError: a view without ``img_path`` / ``depth2img``, a non-finite or
            singular ``depth2img``, too few views with ``short_views='error'``, or views
            of different sizes after the per-view pipeline.
    """

    def __init__(self, n_views: int, sampling: str = 'random', short_views: str = 'repeat',
                 transforms: Optional[Sequence[dict]] = None) -> None:
        select_views(max(1, n_views), n_views, sampling, short_views)  # validates options
        self.n_views = n_views
        self.sampling = sampling
        self.short_views = short_views
        self.transforms = Compose(list(transforms) if transforms is not None
                                  else [dict(type='LoadImageFromFile')])

    def transform(self, results: dict) -> dict:
        where = sample_name(results)
        images = results.get('images')
        if not isinstance(images, dict) or not images:
            raise CameraInputError(f'{where}: key images is missing or empty')
        view_ids = list(images)
        chosen = select_views(len(view_ids), self.n_views, self.sampling, self.short_views,
                              where=where)
        out = dict(img=[], img_path=[], depth2img=[], cam2img=[], lidar2cam=[], view_ids=[])
        shapes, ori_shape, pad_shape = [], None, None
        for index in chosen:
            view_id = view_ids[index]
            view = images[view_id]
            name = f'{where}, view {view_id!r}'
            if not view.get('img_path'):
                raise CameraInputError(f'{name}: key img_path is missing')
            depth2img = check_projection(view.get('depth2img'), name, 'depth2img')
            single = self.transforms(dict(img_path=view['img_path']))
            if single is None:
                raise CameraInputError(f'{name}: the per-view pipeline dropped the view')
            for key in ('flip', 'img_crop_offset', 'crop_bbox'):
                if single.get(key) not in (None, False):
                    raise CameraInputError(f'{name}: per-view transform set {key!r}; only '
                                           'loading, resizing, padding and photometric '
                                           'transforms keep the projection exact')
            scale = _scale_matrix(single.get('scale_factor', 1.0))
            out['img'].append(single['img'])
            out['img_path'].append(view['img_path'])
            out['depth2img'].append((scale @ depth2img).astype(np.float32))
            if view.get('cam2img') is not None:
                cam2img = np.eye(4)
                cam2img[:3, :3] = np.asarray(view['cam2img'], np.float64)[:3, :3]
                out['cam2img'].append((scale @ cam2img).astype(np.float32))
            if view.get('lidar2cam') is not None:
                out['lidar2cam'].append(np.asarray(view['lidar2cam'], np.float32))
            out['view_ids'].append(view_id)
            shapes.append(tuple(single['img'].shape[:2]))
            ori_shape = ori_shape or tuple(single.get('ori_shape', shapes[-1]))
            pad_shape = pad_shape or tuple(single.get('pad_shape', shapes[-1]))
        if len(set(shapes)) > 1:
            sizes = ', '.join(f'{v}: {s}' for v, s in zip(out['view_ids'], shapes))
            raise CameraInputError(f'{where}: views have different sizes after the per-view '
                                   f'pipeline ({sizes}); resize them to one size')
        for key in ('cam2img', 'lidar2cam'):
            if len(out[key]) not in (0, len(chosen)):
                raise CameraInputError(f'{where}: key {key} is given for some views only')
            if not out[key]:
                del out[key]
        results.update(out)
        results.update(num_views=len(chosen), img_shape=shapes[0], ori_shape=ori_shape,
                       pad_shape=pad_shape, scale_factor=(1.0, 1.0))
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(n_views={self.n_views}, sampling='
                f'{self.sampling!r}, short_views={self.short_views!r}, '
                f'transforms={self.transforms})')


def _translation(shift: np.ndarray) -> np.ndarray:
    mat = np.eye(4)
    mat[:3, 3] = shift
    return mat


@TRANSFORMS.register_module()
class RandomShiftOrigin(BaseTransform):
    r"""ImVoxelNet's training augmentation: move the voxel volume by ``s ~ N(0, diag(std^2))``.

    ImVoxelNet shifts the volume's origin by ``s``; with upstream's fixed
    ``prior_generator`` volume the same is a change of the scene frame ``X' = X - s``: the
    GT boxes move by ``-s`` and every view's projection becomes
    ``depth2img' = depth2img T(s)`` (``lidar2cam`` likewise), so each scene point projects
    to the same pixel as before and the volume covers ``[lo + s, hi + s]`` of the old
    frame. ``results['origin_shift']`` accumulates ``s``.

    Training only: test-time annotations (``eval_ann_info``) are not moved.

    Args:
        std: ``(3,)`` standard deviations in metres (ImVoxelNet ScanNet: ``(0.7, 0.7, 0.0)``).
    """

    def __init__(self, std: Sequence[float] = (0.7, 0.7, 0.0)) -> None:
        std = np.asarray(std, dtype=np.float64)
        if std.shape != (3, ) or not np.isfinite(std).all() or (std < 0).any():
            raise ValueError(f'std must be 3 finite non-negative numbers, got {std.tolist()}')
        self.std = std

    def transform(self, results: dict) -> dict:
        # the legacy global state: mmengine seeds it per worker, as upstream transforms use it
        shift = np.random.normal(0.0, 1.0, 3) * self.std  # noqa: NPY002
        move = _translation(shift)
        for key in ('depth2img', 'lidar2cam', 'lidar2img'):
            if key not in results:
                continue
            value = results[key]
            if isinstance(value, (list, tuple)):
                results[key] = [(np.asarray(m, np.float64) @ move).astype(np.float32)
                                for m in value]
            else:
                results[key] = (np.asarray(value, np.float64) @ move).astype(np.float32)
        if 'gt_bboxes_3d' in results:
            results['gt_bboxes_3d'].translate(-shift)
        results['origin_shift'] = results.get('origin_shift', np.zeros(3)) + shift
        return results

    def __repr__(self) -> str:
        return f'{self.__class__.__name__}(std={self.std.tolist()})'

