"""Depth maps in the mono 3D data pipeline: load, project LiDAR, keep aligned, pack (GAC3D).

GAC3D's depth-adaptive heads are guided by a depth map of the input image
(Sec. 5.2: an external dense map; Sec. 5.3: an internal depth branch, which we
optionally supervise with LiDAR depth). This module brings both maps through
the SMOKE-style pipeline:

- :class:`LoadDepthMap`: dense map of the sample's camera into
  ``results['depth_map']`` (float32 metres, 0 = invalid).
- :class:`ProjectLidarDepth`: LiDAR points (from upstream ``LoadPointsFromFile``)
  projected with ``lidar2img`` into a sparse ``results['gt_depth_map']``.
- :class:`RandomFlip3DWithDepth`, :class:`AffineResizeWithDepth`: upstream
  ``RandomFlip3D`` / ``AffineResize`` that apply their own geometric operation to
  the depth maps too. ``RandomShiftScale`` only records ``center`` / ``size``
  for ``AffineResize`` and needs no depth-aware variant.
- :class:`PackGAC3DInputs`: ``Pack3DDetInputs`` that puts the maps on the data
  sample as ``data_sample.depth_map`` / ``data_sample.gt_depth_map`` (float32
  tensors (1, H, W), 0 = invalid).

Why subclasses and not one transform after the pipeline that re-applies the
recorded operations: ``AffineResize`` records only the *feature-level*
``trans_mat`` (its image matrix is lost) and the order of flip and affine
matters; the subclasses call ``super()`` and reuse the upstream code path and
the very matrix it warps the image with, so the maps stay pixel-aligned by
construction, and the pipeline reads like the upstream one::

    train_pipeline = [
        # e2e supervision only (dataset: modality use_lidar=True, data_prefix pts=...)
        dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4),
        dict(type='LoadImageFromFileMono3D'),
        dict(type='LoadDepthMap', depth_prefix=None),            # external / raw guidance
        dict(type='ProjectLidarDepth'),                          # e2e supervision only
        dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_bbox_3d=True,
             with_label_3d=True, with_bbox_depth=True),
        dict(type='RandomFlip3DWithDepth', flip_ratio_bev_horizontal=0.5),
        dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=0.3),
        dict(type='AffineResizeWithDepth', img_scale=(1280, 384), down_ratio=4),
        dict(type='PackGAC3DInputs', keys=['img', 'gt_bboxes', 'gt_bboxes_labels',
                                           'gt_bboxes_3d', 'gt_labels_3d', 'centers_2d',
                                           'depths']),
    ]
    test_pipeline = [
        dict(type='LoadImageFromFileMono3D'),
        dict(type='LoadDepthMap', depth_prefix=None),
        dict(type='AffineResizeWithDepth', img_scale=(1280, 384), down_ratio=4),
        dict(type='PackGAC3DInputs', keys=['img']),
    ]

Pixel convention: the maps are raster operations of
:mod:`mono3d_plugins.geometry.depth_raster`, which index pixels as OpenCV does (integer
centres, ``cv2.warpAffine``, which ``AffineResize`` warps the image with) so that the maps
stay aligned with the image; that module and :mod:`mono3d_plugins.geometry.projection`
(the package's convention, centres at ``i + 0.5``) say how the two relate. Dense maps are
warped with the image's matrix by nearest neighbour (never averaging depths across an
object boundary); sparse maps are *forward*-mapped: every valid pixel moves to the rounded
image of its centre, the nearest depth wins a collision, nothing is interpolated or
duplicated, empty pixels stay 0.
Other geometric transforms (``Resize3D``, ``RandomCrop3D``, ...) do not know
the maps: :class:`PackGAC3DInputs` raises when a map's size no longer matches
the image's (a size-preserving warp such as IPD3D's ``VirtualCameraTransform``
cannot be detected that way: do not combine it with depth maps).
"""
from typing import Dict, Optional, Sequence, Tuple, Union

import mmcv
import numpy as np
import torch
from mmcv.transforms import BaseTransform
from mmdet3d.datasets.transforms import AffineResize, Pack3DDetInputs, RandomFlip3D
from mmdet3d.registry import TRANSFORMS

from mono3d_plugins.geometry.depth_raster import points_to_depth_map, warp_depth
from mono3d_plugins.geometry.intrinsics import sample_name, to_4x4
from mono3d_plugins.geometry.poses import compose_poses

from .depth_files import camera_key, depth_map_path, read_depth_file, sanitize_depth

#: results keys of the depth maps this module produces and moves.
DEPTH_KEYS = ('depth_map', 'gt_depth_map')
#: the keys whose maps are sparse (forward-mapped, see the module docstring).
SPARSE_KEYS = ('gt_depth_map',)
#: keys written by the upstream transforms that move image pixels without
#: updating ``lidar2img`` (flip, affine, resize, crop).
GEOMETRIC_KEYS = ('pcd_horizontal_flip', 'trans_mat', 'scale_factor', 'crop_offset',
                  'img_crop_offset')


def check_map_shapes(results: dict, keys: Sequence[str], where: str) -> None:
    """Raise if a depth map in ``results`` is not (H, W) of ``results['img']``."""
    img = results.get('img')
    if not isinstance(img, np.ndarray):
        return
    for key in keys:
        value = results.get(key)
        if value is not None and tuple(value.shape) != tuple(img.shape[:2]):
            raise ValueError(
                f'{sample_name(results)}: results[{key!r}] is {tuple(value.shape)} but the '
                f'image is {tuple(img.shape[:2])} at {where}; a geometric transform that '
                'does not move depth maps ran before it (use RandomFlip3DWithDepth / '
                'AffineResizeWithDepth)')


@TRANSFORMS.register_module()
class LoadDepthMap(BaseTransform):
    """Load the dense depth map of the sample's camera (GAC3D external guidance).

    Place after ``LoadImageFromFileMono3D`` (its size is checked against the
    image's) and before any geometric transform.

    File: folder / name, where

    - the name is the info's ``images[<cam>]['depth_map']`` (a bare file name, as
      the synthetic world writes it; an absolute path is used as is); when it
      is absent or ``None`` (upstream-converted infos carry ``depth_map=None``)
      it is the image's stem + ``.png`` (KITTI depth-completion style).
    - the folder is ``depth_prefix``: ``None`` (default) derives the synthetic
      layout from the image path, ``<root>/images/<camera>/<f>`` ->
      ``<root>/depth/<camera>/``; a string is one folder for every camera in
      which ``{camera}`` is replaced by the name of the image's folder and
      ``{cam_key}`` by the info camera key (``'depth/{camera}'`` is the
      synthetic layout again); a dict maps info camera keys to folders. A
      relative folder is joined to ``data_root`` when given (pass the
      dataset's: upstream does not hand ``data_root`` to the pipeline) and is
      otherwise relative to the working directory.

    The camera is ``'CAM2'`` when the sample has it, else the only image
    (``LoadImageFromFileMono3D``'s rule: KittiDataset ``fov_image_based``,
    NuScenesDataset ``mv_image_based``), or ``cam_key``.

    Added keys: ``results[key]`` (float32 (H, W) metres, 0 = invalid;
    non-finite and negative values become 0 with a warning naming the file)
    and ``results[key + '_path']``.

    Args:
        depth_prefix (str | dict | None): Folder of the depth maps, see above.
        scale (float): Stored value per metre (KITTI / synthetic: 256).
        data_root (str | None): Joined to relative folders.
        key (str): Output key; ``'gt_depth_map'`` loads a dense map as
            supervision instead of guidance (then set ``sparse_keys=()`` in
            :class:`AffineResizeWithDepth`).
        cam_key (str | None): Info camera key, default as described.
        backend_args (dict | None): mmengine file backend arguments.

    Raises:
        FileNotFoundError: the file is missing (names the sample and the path).
        ValueError: the map is not (H, W) of the image, or not one channel.
    """

    def __init__(self, depth_prefix: Union[str, Dict[str, str], None] = None,
                 scale: float = 256.0, data_root: Optional[str] = None, key: str = 'depth_map',
                 cam_key: Optional[str] = None, backend_args: Optional[dict] = None) -> None:
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f'scale must be finite and positive, got {scale}')
        if depth_prefix is not None and not isinstance(depth_prefix, (str, dict)):
            raise TypeError(f'depth_prefix must be None, a str or a dict, got '
                            f'{type(depth_prefix).__name__}')
        self.depth_prefix = depth_prefix
        self.scale = float(scale)
        self.data_root = data_root
        self.key = key
        self.cam_key = cam_key
        self.backend_args = backend_args

    def depth_path(self, results: dict) -> str:
        """Path of the sample's depth map (rules in the class docstring)."""
        return depth_map_path(results, self.depth_prefix, self.data_root, self.cam_key)

    def transform(self, results: dict) -> dict:
        """Load ``results[self.key]`` (see the class docstring)."""
        path = self.depth_path(results)
        where = sample_name(results)
        img = results.get('img')
        if not isinstance(img, np.ndarray):
            raise KeyError(f'{where}: LoadDepthMap needs the image loaded first (place it '
                           'after LoadImageFromFileMono3D)')
        try:
            depth = read_depth_file(path, self.scale, self.backend_args)
        except (FileNotFoundError, IsADirectoryError) as exc:
            how = ('the default synthetic layout <root>/depth/<camera>/ was assumed; set '
                   'depth_prefix' if self.depth_prefix is None else
                   f'depth_prefix={self.depth_prefix!r}, data_root={self.data_root!r}')
            raise FileNotFoundError(f'{where}: depth map {path} not found ({how})') from exc
        if depth.shape != img.shape[:2]:
            raise ValueError(f'{where}: depth map {path} is {depth.shape[0]}x{depth.shape[1]} '
                             f'(HxW) but the image is {img.shape[0]}x{img.shape[1]}')
        results[self.key] = sanitize_depth(depth, f'depth map {path}')
        results[self.key + '_path'] = path
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(depth_prefix={self.depth_prefix!r}, '
                f'scale={self.scale}, data_root={self.data_root!r}, key={self.key!r}, '
                f'cam_key={self.cam_key!r})')


@TRANSFORMS.register_module()
class ProjectLidarDepth(BaseTransform):
    """Project the LiDAR points into the image: sparse depth for supervising the e2e branch.

    Place after ``LoadPointsFromFile`` and ``LoadImageFromFileMono3D`` and before
    any geometric transform (flip, affine, resize and crop do not update
    ``lidar2img``; the transform raises if one ran). The projection matrix is
    ``results['lidar2img']`` (Det3DDataset sets it for the default camera),
    else ``images[<cam>]['lidar2img']``, else ``cam2img @ lidar2cam``. For a
    KITTI info ``lidar2img = P2 @ R0_rect @ Tr_velo_to_cam``. The map has the
    image's size (or the info's ``height`` / ``width`` when no image is
    loaded); see :func:`~mono3d_plugins.geometry.depth_raster.points_to_depth_map` for
    rounding and filtering.

    Added keys: ``results[key]`` (float32 (H, W) metres, 0 = no point).
    Removed keys: ``points``, unless ``keep_points`` (a monocular model does
    not take them, and ``RandomFlip3D`` would flip them for nothing).

    Args:
        key (str): Output key.
        min_depth (float): Points at or below this depth (m) are dropped.
        max_depth (float | None): Points beyond this depth (m) are dropped.
        cam_key (str | None): Info camera key (``LoadDepthMap``'s rule).
        keep_points (bool): Keep ``results['points']``.
    """

    def __init__(self, key: str = 'gt_depth_map', min_depth: float = 0.1,
                 max_depth: Optional[float] = None, cam_key: Optional[str] = None,
                 keep_points: bool = False) -> None:
        self.key = key
        self.min_depth = float(min_depth)
        self.max_depth = None if max_depth is None else float(max_depth)
        self.cam_key = cam_key
        self.keep_points = keep_points

    def lidar2img(self, results: dict) -> np.ndarray:
        """(4, 4) float64 LiDAR-to-image matrix of the sample (see the class docstring)."""
        if results.get('lidar2img') is not None:
            return np.asarray(results['lidar2img'], dtype=np.float64)
        cam = camera_key(results, self.cam_key)
        info = results['images'][cam]
        if info.get('lidar2img') is not None:
            return np.asarray(info['lidar2img'], dtype=np.float64)
        cam2img = results.get('cam2img', info.get('cam2img'))
        lidar2cam = results.get('lidar2cam', info.get('lidar2cam'))
        if cam2img is None or lidar2cam is None:
            raise KeyError(f'{sample_name(results)}: no lidar2img, nor cam2img and lidar2cam, '
                           f'in results or images[{cam!r}]')
        return compose_poses(to_4x4(cam2img), to_4x4(lidar2cam))

    def image_size(self, results: dict) -> Tuple[int, int]:
        img = results.get('img')
        if isinstance(img, np.ndarray):
            return img.shape[:2]
        info = results['images'][camera_key(results, self.cam_key)]
        if info.get('height') and info.get('width'):
            return int(info['height']), int(info['width'])
        raise KeyError(f'{sample_name(results)}: no image loaded and no height / width in '
                       'the info; place ProjectLidarDepth after LoadImageFromFileMono3D')

    def transform(self, results: dict) -> dict:
        """Add ``results[self.key]`` (see the class docstring)."""
        where = sample_name(results)
        moved = [k for k in GEOMETRIC_KEYS if k in results]
        if moved:
            raise RuntimeError(f'{where}: ProjectLidarDepth must run before the geometric '
                               f'transforms (found {moved} in results): lidar2img describes '
                               'the loaded image only')
        points = results.get('points')
        if points is None:
            raise KeyError(f'{where}: results has no points; place ProjectLidarDepth after '
                           'LoadPointsFromFile (and use a modality with use_lidar=True)')
        xyz = points.coord.numpy() if hasattr(points, 'coord') else np.asarray(points)[:, :3]
        height, width = self.image_size(results)
        results[self.key], _ = points_to_depth_map(xyz, self.lidar2img(results), height,
                                                    width, self.min_depth, self.max_depth)
        if not self.keep_points:
            results.pop('points')
        return results

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(key={self.key!r}, min_depth={self.min_depth}, '
                f'max_depth={self.max_depth}, keep_points={self.keep_points})')


@TRANSFORMS.register_module()
class RandomFlip3DWithDepth(RandomFlip3D):
    """``RandomFlip3D`` that flips the depth maps with the image.

    Same arguments as :class:`mmdet3d.datasets.transforms.RandomFlip3D`, plus
    ``depth_keys`` (the maps to flip when present). The maps are flipped by the
    same array operation as the image (``mmcv.imflip``): exact, no resampling.
    """

    def __init__(self, *args, depth_keys: Sequence[str] = DEPTH_KEYS, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.depth_keys = tuple(depth_keys)

    def _flip(self, results: dict) -> None:
        check_map_shapes(results, self.depth_keys, 'RandomFlip3DWithDepth')
        super()._flip(results)
        for key in self.depth_keys:
            if results.get(key) is not None:
                results[key] = np.ascontiguousarray(
                    mmcv.imflip(results[key], direction=results['flip_direction']))

    def __repr__(self) -> str:
        return super().__repr__() + f'(depth_keys={self.depth_keys})'


@TRANSFORMS.register_module()
class AffineResizeWithDepth(AffineResize):
    """``AffineResize`` that warps the depth maps with the image's own matrix.

    Same arguments as :class:`mmdet3d.datasets.transforms.AffineResize`, plus
    ``depth_keys`` (the maps to warp when present) and ``sparse_keys`` (those
    forward-mapped point by point instead of nearest-neighbour warped, see
    the module docstring). Works after ``RandomShiftScale`` like the upstream
    transform. Adds ``results['img_affine']`` (float64 (3, 3) image matrix).
    """

    def __init__(self, img_scale: Tuple, down_ratio: int, bbox_clip_border: bool = True,
                 depth_keys: Sequence[str] = DEPTH_KEYS,
                 sparse_keys: Sequence[str] = SPARSE_KEYS) -> None:
        super().__init__(img_scale, down_ratio, bbox_clip_border)
        self.depth_keys = tuple(depth_keys)
        self.sparse_keys = tuple(sparse_keys)

    def image_matrix(self, results: dict) -> np.ndarray:
        """The (3, 3) float32 matrix ``AffineResize.transform`` warps this sample's image with."""
        if 'center' not in results:
            height, width = results['img'].shape[:2]
            center = np.array([width / 2, height / 2], dtype=np.float32)
            size = np.array([width, height], dtype=np.float32)
        else:
            center, size = results['center'], results['size']
        return self._get_transform_matrix(center, size, self.img_scale)

    def transform(self, results: dict) -> dict:
        """Upstream ``AffineResize`` on the image and labels, the same warp on the maps."""
        check_map_shapes(results, self.depth_keys, 'AffineResizeWithDepth')
        matrix = self.image_matrix(results)
        results = super().transform(results)
        results['img_affine'] = matrix.astype(np.float64)
        for key in self.depth_keys:
            if results.get(key) is not None:
                results[key] = warp_depth(results[key], matrix, self.img_scale,
                                          sparse=key in self.sparse_keys)
        return results

    def __repr__(self) -> str:
        return (super().__repr__() + f'(depth_keys={self.depth_keys}, '
                f'sparse_keys={self.sparse_keys})')


@TRANSFORMS.register_module()
class PackGAC3DInputs(Pack3DDetInputs):
    """``Pack3DDetInputs`` that also packs the depth maps onto the data sample.

    Each present key of ``depth_keys`` becomes a data field of the
    ``Det3DDataSample`` of the same name: ``data_sample.depth_map`` and
    ``data_sample.gt_depth_map``, float32 tensors (1, H, W) in metres, 0 =
    invalid, of the packed image's size (before the data preprocessor's
    padding, which pads bottom / right: see
    :func:`~mono3d_plugins.gac3d.depth_guidance.stack_depth_maps`). Data fields
    travel with the sample through ``pseudo_collate`` and ``Det3DDataPreprocessor``
    (which moves them to the model's device). Depth keys listed in ``keys``
    are accepted and packed the same way.

    Args:
        keys, meta_keys: as ``Pack3DDetInputs``.
        depth_keys (Sequence[str]): Depth maps to pack when present.

    Raises:
        ValueError: a map is not of the image's size (a geometric transform
            that does not move depth maps ran).
    """

    def __init__(self, keys: tuple, depth_keys: Sequence[str] = DEPTH_KEYS, **kwargs) -> None:
        self.depth_keys = tuple(depth_keys)
        super().__init__(keys=tuple(k for k in keys if k not in self.depth_keys), **kwargs)

    def pack_single_results(self, results: dict) -> dict:
        check_map_shapes(results, self.depth_keys, 'PackGAC3DInputs')
        maps = {key: results[key] for key in self.depth_keys if results.get(key) is not None}
        packed = super().pack_single_results(results)
        for key, value in maps.items():
            tensor = torch.from_numpy(np.ascontiguousarray(value, dtype=np.float32))
            packed['data_samples'].set_field(tensor[None], key)
        return packed

    def __repr__(self) -> str:
        return super().__repr__() + f'(depth_keys={self.depth_keys})'
