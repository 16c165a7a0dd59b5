"""``IPDNeck``: feature-level intrinsic-parameter decoupling (IPD3D, paper Sec. III-B).

Every feature level of every sample is resampled into the sample's *virtual
camera* of focal length ``Phi`` (:func:`mono3d_plugins.geometry.virtual_camera`),
so that the heads see all cameras at one focal length (paper Sec. III-B 1,
Fig. 2). The paper reports the feature level as the best place for IPD.

Derivation (pixel convention of :mod:`mono3d_plugins.geometry.virtual_camera`:
pixel ``i`` covers ``[i, i+1)``, feature maps included):

* Frames. ``O`` is the frame of the sample's ``cam2img`` (the original image in
  SMOKE pipelines, whose ``AffineResize`` keeps ``cam2img`` of the original and
  stores ``trans_mat``, the affine original image -> stride-``R`` feature map);
  ``V`` is the virtual image on the same canvas, ``x_v = A x`` with
  ``A = [[s_x, 0, (1 - s_x) c_x], [0, s_y, (1 - s_y) c_y], [0, 0, 1]]``,
  ``s = Phi / f`` (Sec. III-B 2). ``T_l`` maps ``O`` to feature level ``l``:
  ``T_0 = trans_mat`` and ``T_l = diag(W_l / W_0, H_l / H_0, 1) T_0`` (exact in
  this convention; a per-level ``trans_mat`` list, as ``AffineResize`` writes for
  a tuple ``down_ratio``, is used as given). Without ``trans_mat``, ``cam2img``
  is taken to be in network-input pixels (as after ``Resize3D``) and
  ``T_l = D_l = diag(W_l / W_in, H_l / H_in, 1)`` with ``(H_in, W_in)`` the
  ``batch_input_shape`` (else ``pad_shape``).
* Features. Image content at ``x`` appears at ``T_l x`` of ``F_l``; in the
  virtual camera it is at ``x_v = A x``, hence at ``T_l A x`` of ``F'_l``:
  ``F'_l(T_l A x) = F_l(T_l x)``, i.e. Eq. (3) with ``T_s = M_l^-1``::

      F'_l(p') = F_l(M_l^-1 p'),    M_l = T_l A T_l^-1.

  Zoom-in (``s > 1``, Case 1) samples the window ``(W'/s, H'/s)`` about the
  centre and enlarges it (crop + resize); zoom-out (``s < 1``, Case 2) shrinks
  the map into a ``(s W', s H')`` window and pads the rest with zeros. The
  output keeps the input size. ``G`` of Eq. (3) is ``F.grid_sample`` (bilinear,
  zero padding, ``align_corners=False``, which is this pixel convention), with
  ``theta = N M_l^-1 N^-1``, ``N = [[2/W_l, 0, -1], [0, 2/H_l, -1], [0, 0, 1]]``
  mapping level-``l`` pixels to ``[-1, 1]``. Samples whose ``M_l`` is the
  identity (``s = 1``) are passed through unchanged.
* Metas. The pair ``(cam2img, trans_mat) = (A K, T_0)`` *is* the virtual
  camera: a 3D point ``P`` lands on the virtual feature map at
  ``T_0 A K P = T_0 K_virtual P``, which SMOKE's decoder inverts
  (``cam2img^-1 (z trans_mat^-1 p')``) unchanged; ``trans_mat`` maps ``V`` to
  ``F'`` as it mapped ``O`` to ``F``, so it is kept (composing it with ``A`` as
  well would apply ``A`` twice: the decoder only sees ``trans_mat @ cam2img``,
  which must equal ``T_0 A K``). This is also what
  :class:`~mono3d_plugins.ipd3d.VirtualCameraTransform` followed by
  ``AffineResize`` produces, so image- and feature-level IPD are
  interchangeable. Each virtual sample's metainfo has ``cam2img = A K``,
  ``ori_cam2img = K`` and ``ipd_affine = A`` (``O`` frame). When the sample
  already carries ``ipd_affine`` (IPD applied before), ``ori_cam2img`` is kept and
  ``ipd_affine`` becomes ``A @ ipd_affine``; as its ``cam2img`` then has focal
  ``Phi``, a second IPD is the identity.
* Targets. 2D ground truth lives in network-input pixels ``I``;
  ``T_in = D_0^-1 T_0`` (:func:`~mono3d_plugins.geometry.virtual_camera.input_frame`)
  maps ``O`` to ``I`` and ``A_in = T_in A T_in^-1`` moves
  ``gt_instances_3d.centers_2d`` and ``gt_instances.bboxes`` (clipped to
  ``img_shape``). Instances whose centre leaves the image, or whose box
  vanishes, are dropped from both (see
  :func:`~mono3d_plugins.geometry.virtual_camera.warp_instances_2d`); depths
  and 3D boxes are unchanged (the virtual camera has the same pose).

The neck is pure: it returns the warped features together with new data samples
holding the virtual metas and targets (:class:`IPDNeckOutput`) and changes
neither the features nor the samples it is given.

Heads therefore need no change: given the virtual samples, heatmap targets,
decoding and losses all run in the virtual camera. Heads that output 2D
quantities in input pixels (2D boxes) map them back with ``A_in^-1``.
"""
import copy
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmdet3d.structures import Det3DDataSample
from mmengine.model import BaseModule
from torch import Tensor

from mono3d_plugins.geometry.intrinsics import CameraInputError, sample_name
from mono3d_plugins.geometry.virtual_camera import (
    input_frame,
    virtual_camera,
    warp_instances_2d,
)

from .transforms import check_ipd_options, like


class IPDNeckOutput(NamedTuple):
    """What :meth:`IPDNeck.forward` returns (the features and samples it is given stay unchanged).

    Attributes:
        feats (tuple[Tensor]): ``L`` levels ``(B, C_l, H_l, W_l)`` in each sample's
            virtual camera, shapes as the input levels.
        batch_data_samples (list[Det3DDataSample]): ``B`` new samples, the virtual
            camera of each input sample (what a head reads): metainfo with
            ``cam2img = A K`` (the input's container type), ``ori_cam2img`` and
            ``ipd_affine`` (float64 (3, 3)); ``gt_instances_3d.centers_2d`` (N', 2) and
            ``gt_instances.bboxes`` (N', 4) moved by ``A_in``, the ``N - N'``
            instances that left the image dropped from both. All other fields are
            the input sample's values (shared, not copied).
    """

    feats: Tuple[Tensor, ...]
    batch_data_samples: List[Det3DDataSample]


class _SamplePlan(NamedTuple):
    """One sample's IPD: ``A`` (cam2img frame), ``K_virtual``, ``A_in`` and ``M_l`` per level."""

    affine: np.ndarray
    cam2img: np.ndarray
    input_affine: np.ndarray
    feature_affines: List[np.ndarray]


def network_input_shape(metainfo: dict, where: str) -> Tuple[int, int]:
    """``(H_in, W_in)`` of the network input: ``batch_input_shape``, else ``pad_shape``."""
    shape = metainfo.get('batch_input_shape', metainfo.get('pad_shape'))
    if shape is None:
        raise KeyError(f'{where}: metainfo has neither batch_input_shape nor pad_shape')
    return tuple(shape[:2])


def _ground_truth(sample: Det3DDataSample):
    """``(gt_instances_3d, gt_instances)`` of a sample, None where absent or empty."""
    gt_3d = sample.gt_instances_3d if 'gt_instances_3d' in sample else None
    gt_2d = sample.gt_instances if 'gt_instances' in sample else None
    return (gt_3d if gt_3d is not None and len(gt_3d.keys()) else None,
            gt_2d if gt_2d is not None and len(gt_2d.keys()) else None)


def _invertible(mat: np.ndarray, where: str, key: str) -> np.ndarray:
    if mat.shape != (3, 3) or not np.isfinite(mat).all() or abs(np.linalg.det(mat)) < 1e-12:
        raise CameraInputError(
            f'{where}: {key!r} must be a finite invertible 3x3 affine, got {mat.tolist()}')
    return mat


@MODELS.register_module()
class IPDNeck(BaseModule):
    """Resample every feature level into each sample's virtual camera (IPD3D Eq. 3).

    Args:
        virtual_focal (float): ``Phi`` in pixels of the ``cam2img`` frame; the
            paper's value on nuScenes is 1000 (Sec. IV-B c).
        center (str): ``'principal_point'`` (default; the exact pinhole variant,
            the virtual principal point is the real one) or ``'image_center'``
            (the paper's choice, Sec. III-B 2: the point seen at the centre of
            the network-input image, ``img_shape``).
        scale_limits (tuple[float] | None): allowed ``s = Phi / f`` range;
            a sample outside it raises :class:`CameraInputError` naming it.
        init_cfg (dict | None): mmengine init config (the neck has no weights).

    Shapes:
        ``feats``: tuple of ``L`` tensors ``(B, C_l, H_l, W_l)``; the output has
        the same shapes. ``batch_data_samples``: ``B`` ``Det3DDataSample`` whose
        metainfo holds ``cam2img`` ((3|4, 3|4)) and, in SMOKE pipelines,
        ``trans_mat`` ((3, 3) or a list of ``L``), plus ``img_shape`` and
        ``batch_input_shape`` / ``pad_shape``. The output is an
        :class:`IPDNeckOutput`; see the module docstring for the derivation and
        the virtual metainfo / ground truth.
    """

    def __init__(self, virtual_focal: float = 1000.0, center: str = 'principal_point',
                 scale_limits: Optional[Sequence[float]] = (0.25, 4.0),
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        check_ipd_options(virtual_focal, center, scale_limits)
        self.virtual_focal = float(virtual_focal)
        self.center = center
        self.scale_limits = None if scale_limits is None else tuple(scale_limits)

    def forward(self, feats: Tuple[Tensor, ...],
                batch_data_samples: List[Det3DDataSample]) -> IPDNeckOutput:
        """Warp ``feats`` per sample; new samples carry the virtual metainfo and 2D targets.

        Args:
            feats: ``L`` feature levels ``(B, C_l, H_l, W_l)``.
            batch_data_samples: the ``B`` samples of the batch (not changed).

        Returns:
            IPDNeckOutput: the virtual-camera features (shapes as ``feats``) and samples.
        """
        feats = tuple(feats)
        self._check_batch(feats, batch_data_samples)
        sizes = [tuple(feat.shape[-2:]) for feat in feats]
        plans = [self._plan(i, sample, sizes) for i, sample in enumerate(batch_data_samples)]
        outs = tuple(self._warp_level(feat, [plan.feature_affines[level] for plan in plans])
                     for level, feat in enumerate(feats))
        return IPDNeckOutput(outs, [self._virtual_sample(sample, plan)
                                    for sample, plan in zip(batch_data_samples, plans)])

    @staticmethod
    def _check_batch(feats: Tuple[Tensor, ...], samples: List[Det3DDataSample]) -> None:
        if not feats:
            raise ValueError('IPDNeck got no feature levels')
        for level, feat in enumerate(feats):
            if not isinstance(feat, Tensor) or feat.dim() != 4:
                raise ValueError(f'IPDNeck: feature level {level} must be a (B, C, H, W) '
                                 f'tensor, got {getattr(feat, "shape", type(feat))}')
        batch = {feat.shape[0] for feat in feats}
        if len(batch) != 1:
            raise ValueError(f'IPDNeck: feature levels disagree on the batch size: '
                             f'{[feat.shape[0] for feat in feats]}')
        if samples is None or len(samples) != feats[0].shape[0]:
            raise ValueError(
                f'IPDNeck: {0 if samples is None else len(samples)} data samples for a batch '
                f'of {feats[0].shape[0]} feature maps; pass the batch_data_samples of '
                'these inputs')

    def _level_maps(self, where: str, meta: dict, sizes: List[Tuple[int, int]]):
        """``T_l`` (cam2img frame -> level ``l``) and ``T_in`` (-> network input)."""
        input_shape = network_input_shape(meta, where)
        in_h, in_w = input_shape
        (h0, w0) = sizes[0]
        trans_mat = meta.get('trans_mat')
        if trans_mat is None:
            levels = [np.diag([w / in_w, h / in_h, 1.0]) for h, w in sizes]
        else:
            trans_mat = np.asarray(trans_mat, dtype=np.float64)
            if trans_mat.ndim == 3:
                if len(trans_mat) != len(sizes):
                    raise ValueError(f'{where}: {len(trans_mat)} trans_mat for '
                                     f'{len(sizes)} feature levels')
                levels = [_invertible(t, where, 'trans_mat') for t in trans_mat]
            else:
                level0 = _invertible(trans_mat, where, 'trans_mat')
                levels = [np.diag([w / w0, h / h0, 1.0]) @ level0 for h, w in sizes]
        return levels, input_frame(trans_mat, input_shape, sizes[0])

    def _plan(self, index: int, sample: Det3DDataSample,
              sizes: List[Tuple[int, int]]) -> _SamplePlan:
        meta = sample.metainfo
        where = sample_name(meta, index)
        if meta.get('cam2img') is None:
            raise CameraInputError(f'{where}: metainfo has no cam2img (IPD needs the '
                                   'intrinsics of every sample)')
        gt_3d, gt_2d = _ground_truth(sample)
        if gt_3d is not None and gt_2d is not None and len(gt_3d) != len(gt_2d):
            raise ValueError(f'{where}: gt_instances ({len(gt_2d)}) and gt_instances_3d '
                             f'({len(gt_3d)}) disagree on the number of instances')
        levels, to_input = self._level_maps(where, meta, sizes)
        center = None
        if self.center == 'image_center':
            if 'img_shape' not in meta:
                raise KeyError(f"{where}: center='image_center' needs img_shape in metainfo")
            img_h, img_w = meta['img_shape'][:2]
            center = (np.linalg.inv(to_input) @ np.array([img_w / 2.0, img_h / 2.0, 1.0]))[:2]
        affine, cam2img = virtual_camera(meta['cam2img'], self.virtual_focal, center,
                                         scale_limits=self.scale_limits, where=where)
        return _SamplePlan(affine=affine, cam2img=cam2img,
                           input_affine=to_input @ affine @ np.linalg.inv(to_input),
                           feature_affines=[t @ affine @ np.linalg.inv(t) for t in levels])

    @staticmethod
    def _warp_level(feat: Tensor, affines: List[np.ndarray]) -> Tensor:
        """``F'(p') = F(M^-1 p')`` per sample via ``affine_grid`` + ``grid_sample``."""
        height, width = feat.shape[-2:]
        affines = np.stack(affines)
        identity = np.abs(affines - np.eye(3)).max(axis=(1, 2)) < 1e-12
        if identity.all():
            return feat
        norm = np.array([[2.0 / width, 0.0, -1.0], [0.0, 2.0 / height, -1.0], [0.0, 0.0, 1.0]])
        theta = norm @ np.linalg.inv(affines) @ np.linalg.inv(norm)
        theta = torch.as_tensor(theta[:, :2], dtype=feat.dtype, device=feat.device)
        grid = F.affine_grid(theta, list(feat.shape), align_corners=False)
        out = F.grid_sample(feat, grid, mode='bilinear', padding_mode='zeros',
                            align_corners=False)
        if identity.any():
            keep = torch.as_tensor(identity, device=feat.device).view(-1, 1, 1, 1)
            out = torch.where(keep, feat, out)
        return out

    @staticmethod
    def _virtual_sample(sample: Det3DDataSample, plan: _SamplePlan) -> Det3DDataSample:
        """A new sample in the virtual camera of ``plan``; ``sample`` itself is not changed."""
        meta = sample.metainfo
        virtual = sample.clone()  # new containers: values are replaced below, never changed
        updates = dict(cam2img=like(meta['cam2img'], plan.cam2img))
        if meta.get('ipd_affine') is None:
            updates.update(ori_cam2img=copy.deepcopy(meta['cam2img']), ipd_affine=plan.affine)
        else:
            updates['ipd_affine'] = plan.affine @ np.asarray(meta['ipd_affine'], np.float64)
        virtual.set_metainfo(updates)

        gt_3d, gt_2d = _ground_truth(sample)
        centers = gt_3d.centers_2d if gt_3d is not None and 'centers_2d' in gt_3d else None
        bboxes = gt_2d.bboxes if gt_2d is not None and 'bboxes' in gt_2d else None
        if centers is None and bboxes is None:
            return virtual
        bboxes_v, centers_v, keep = warp_instances_2d(plan.input_affine, meta['img_shape'],
                                                      bboxes, centers)
        drop = not bool(keep.all())  # both hold the same instances (checked in _plan)
        if gt_3d is not None:
            gt_3d = gt_3d.clone()
            if centers is not None:
                gt_3d.centers_2d = centers_v.to(centers.dtype)
            virtual.gt_instances_3d = gt_3d[keep] if drop else gt_3d
        if gt_2d is not None:
            gt_2d = gt_2d.clone()
            if bboxes is not None:
                gt_2d.bboxes = bboxes_v.to(bboxes.dtype)
            virtual.gt_instances = gt_2d[keep] if drop else gt_2d
        return virtual
