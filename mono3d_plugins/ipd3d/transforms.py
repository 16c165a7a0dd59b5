"""``VirtualCameraTransform``: image-level intrinsic-parameter decoupling (IPD3D Sec. III-B).

The image-level form of IPD ("can be inserted either at the image level or the
feature level", Sec. III-B 2), as a data-pipeline transform: the image is
warped into the virtual camera of focal length ``Phi``
(:func:`mono3d_plugins.geometry.virtual_camera`, Eq. 1 and 3; zoom-in crops,
zoom-out pads zeros, output size = input size) and the annotations follow.
Any detector gets IPD this way, including heads that never read metas (FCOS3D,
PGD): place it after ``LoadImageFromFileMono3D`` / ``LoadAnnotations3D`` and
before the resizing transforms (``AffineResize``, ``Resize3D``). Followed by
``AffineResize`` it gives the same ``cam2img`` / ``trans_mat`` as
:class:`~mono3d_plugins.ipd3d.IPDNeck` does at the feature level.

``Pack3DDetInputs`` carries ``cam2img`` and ``ori_cam2img`` by default, but not
``ipd_affine``: add it to its ``meta_keys`` (:data:`IPD_META_KEYS` is the
upstream default plus ``'ipd_affine'``)::

    dict(type='Pack3DDetInputs', keys=[...],
         meta_keys=('img_path', 'ori_shape', 'img_shape', 'lidar2img', 'cam2img',
                    'pad_shape', 'scale_factor', 'flip', 'box_type_3d', 'sample_idx',
                    'trans_mat', 'affine_aug', 'ori_cam2img', 'ipd_affine'))
"""
import copy
import inspect
from typing import Optional, Sequence

import cv2
import numpy as np
import torch
from mmcv.transforms import BaseTransform
from mmdet3d.datasets.transforms import Pack3DDetInputs
from mmdet3d.registry import TRANSFORMS

from mono3d_plugins.geometry.intrinsics import CameraInputError, sample_name
from mono3d_plugins.geometry.projection import OPENCV_TO_CONTINUOUS
from mono3d_plugins.geometry.virtual_camera import virtual_camera, warp_instances_2d

from ..checks import check_choice

CENTERS = ('principal_point', 'image_center')

#: ``Pack3DDetInputs``' default ``meta_keys`` plus ``'ipd_affine'``.
IPD_META_KEYS = tuple(inspect.signature(Pack3DDetInputs.__init__)
                      .parameters['meta_keys'].default) + ('ipd_affine',)

#: per-instance keys of the mono 3D pipelines, filtered together.
INSTANCE_KEYS = ('gt_bboxes', 'gt_bboxes_labels', 'gt_ignore_flags', 'centers_2d', 'depths',
                 'gt_bboxes_3d', 'gt_labels_3d', 'attr_labels')


def like(template, value: np.ndarray):
    """``value`` in the container type of ``template`` (nested list or array of its dtype)."""
    if isinstance(template, np.ndarray):
        dtype = template.dtype if np.issubdtype(template.dtype, np.floating) else np.float64
        return value.astype(dtype)
    if isinstance(template, torch.Tensor):
        return torch.as_tensor(value, dtype=template.dtype, device=template.device)
    return value.tolist()


def check_ipd_options(virtual_focal: float, center: str,
                      scale_limits: Optional[Sequence[float]]) -> None:
    """Validate the options shared by ``IPDNeck`` and ``VirtualCameraTransform``."""
    check_choice('center', center, CENTERS)
    if not (np.isfinite(virtual_focal) and virtual_focal > 0):
        raise ValueError(f'virtual_focal must be finite and positive, got {virtual_focal}')
    if scale_limits is not None and not 0 < scale_limits[0] <= scale_limits[1]:
        raise ValueError(f'scale_limits must be (low, high) with 0 < low <= high, '
                         f'got {scale_limits}')


def warp_image(img: np.ndarray, affine: np.ndarray) -> np.ndarray:
    """Bilinear warp ``img`` by ``affine`` (package pixel convention: centres at ``i + 0.5``).

    OpenCV indexes pixel centres at integers, so the matrix it gets is
    ``S^-1 A S`` with ``S`` the shift by ``+0.5``
    (:data:`~mono3d_plugins.geometry.projection.OPENCV_TO_CONTINUOUS`); outside pixels are
    zero, the output has the input's size.
    """
    shift = OPENCV_TO_CONTINUOUS
    cv_affine = np.linalg.inv(shift) @ affine @ shift
    height, width = img.shape[:2]
    return cv2.warpAffine(img, cv_affine[:2], (width, height), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


@TRANSFORMS.register_module()
class VirtualCameraTransform(BaseTransform):
    """Warp the image into the virtual camera ``K_virtual = A K`` and move the 2D labels.

    ``A`` scales the image plane by ``s = Phi / f`` (``s_x``, ``s_y`` from
    ``f_x``, ``f_y``) about the principal point or the image centre ``(W/2, H/2)``
    (see :mod:`mono3d_plugins.geometry.virtual_camera` for ``A`` and the pixel
    convention). 3D boxes and depths are unchanged: the virtual camera has the
    real camera's pose, so a box projects with ``K_virtual`` exactly where
    ``A`` moves its projection with ``K``.

    Required keys: ``img`` ((H, W[, C]) array), ``cam2img`` ((3|4, 3|4)).

    Modified keys: ``img`` (warped, same size), ``cam2img`` (``A K``, in the
    input's container type), ``lidar2img`` (``A`` on its first three rows),
    ``gt_bboxes`` (moved corners, clipped to ``[0, W] x [0, H]``),
    ``centers_2d`` (``A c``), ``homography_matrix`` (composed with ``A``,
    mmdet's record of image-plane transforms); instances whose centre leaves
    the image or whose box vanishes are dropped from every per-instance key
    (:data:`INSTANCE_KEYS`; rule of
    :func:`~mono3d_plugins.geometry.virtual_camera.warp_instances_2d`, matching
    ``AffineResize``'s centre test). ``depths`` and ``gt_bboxes_3d`` keep
    their values.

    Added keys: ``ori_cam2img`` (``cam2img`` before IPD) and ``ipd_affine``
    (``A``, float64 (3, 3)); if ``ipd_affine`` is present already (IPD applied
    before) ``ori_cam2img`` is kept and ``ipd_affine`` becomes ``A @ ipd_affine``.
    They describe the state at this transform: later flips / resizes change
    ``cam2img`` only.

    Args:
        virtual_focal (float): ``Phi`` in pixels of this image; 1000 in the
            paper (nuScenes, Sec. IV-B c).
        center (str): ``'principal_point'`` (default, exact pinhole variant) or
            ``'image_center'`` (the paper's, Sec. III-B 2).
        scale_limits (tuple[float] | None): allowed range of ``s``; outside it
            the transform raises :class:`CameraInputError` naming the image.
    """

    def __init__(self, virtual_focal: float = 1000.0, center: str = 'principal_point',
                 scale_limits: Optional[Sequence[float]] = (0.25, 4.0)) -> None:
        check_ipd_options(virtual_focal, center, scale_limits)
        self.virtual_focal = float(virtual_focal)
        self.center = center
        self.scale_limits = None if scale_limits is None else tuple(scale_limits)

    def transform(self, results: dict) -> dict:
        """Apply IPD to one sample's ``results`` (see the class docstring for the keys)."""
        where = sample_name(results)
        img = results.get('img')
        if not isinstance(img, np.ndarray):
            raise TypeError(f'{where}: VirtualCameraTransform needs results["img"] as one '
                            f'(H, W[, C]) array (monocular), got {type(img).__name__}')
        if results.get('cam2img') is None:
            raise CameraInputError(f'{where}: results has no cam2img (load it with '
                                   'LoadImageFromFileMono3D)')
        height, width = img.shape[:2]
        center = (width / 2.0, height / 2.0) if self.center == 'image_center' else None
        affine, cam2img = virtual_camera(results['cam2img'], self.virtual_focal, center,
                                         scale_limits=self.scale_limits, where=where)

        results['img'] = warp_image(img, affine)
        if results.get('ipd_affine') is None:
            results['ori_cam2img'] = copy.deepcopy(results['cam2img'])
            results['ipd_affine'] = affine
        else:
            results['ipd_affine'] = affine @ np.asarray(results['ipd_affine'], np.float64)
        results['cam2img'] = like(results['cam2img'], cam2img)
        if results.get('lidar2img') is not None:
            lidar2img = np.asarray(results['lidar2img'], dtype=np.float64).copy()
            lidar2img[:3] = affine @ lidar2img[:3]
            results['lidar2img'] = like(results['lidar2img'], lidar2img)
        homography = results.get('homography_matrix')
        results['homography_matrix'] = (affine if homography is None else
                                        affine @ homography).astype(np.float32)
        self._move_instances(results, affine, where)
        return results

    @staticmethod
    def _move_instances(results: dict, affine: np.ndarray, where: str) -> None:
        bboxes, centers = results.get('gt_bboxes'), results.get('centers_2d')
        if bboxes is None and centers is None:
            return
        if bboxes is not None and not isinstance(bboxes, np.ndarray):
            raise TypeError(f'{where}: gt_bboxes must be an (N, 4) array (as '
                            f'LoadAnnotations3D loads it), got {type(bboxes).__name__}')
        if bboxes is not None and centers is not None and len(bboxes) != len(centers):
            raise ValueError(f'{where}: {len(bboxes)} gt_bboxes but {len(centers)} centers_2d')
        bboxes_v, centers_v, keep = warp_instances_2d(affine, results['img'].shape,
                                                      bboxes, centers)
        if bboxes is not None:
            results['gt_bboxes'] = bboxes_v.astype(bboxes.dtype)
        if centers is not None:
            results['centers_2d'] = centers_v.astype(centers.dtype)
        if keep.all():
            return
        for key in INSTANCE_KEYS:
            shape = getattr(results.get(key), 'shape', ())
            if len(shape) and shape[0] == len(keep):
                value = results[key]
                # 3D box structures index with torch masks
                results[key] = value[torch.from_numpy(keep) if hasattr(value, 'tensor')
                                     else keep]

    def __repr__(self) -> str:
        return (f'{self.__class__.__name__}(virtual_focal={self.virtual_focal}, '
                f'center={self.center!r}, scale_limits={self.scale_limits})')
