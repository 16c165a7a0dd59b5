r"""The ImVoxelGNet detector (Xu et al. 2025, Fig. 1): upstream ImVoxelNet with N posed views,
feature expansion before back-projection and the GIP occupancy gate before the 3D neck.

Pipeline per sample of ``N`` views (shapes for ``C`` FPN channels, stride-``s`` maps):

    images (N, 3, H, W) -> backbone + FPN level 0 -> F_t (N, C, H/s, W/s)
      -> FeatureExpansion (3x3 neighbourhood kernel)          [section "Feature expansion"]
      -> multi-view back-projection, mean over the views that see each voxel
         (mono3d_plugins.ops.backproject_views)              [section "Back-projection"]
      -> V (C, X, Y, Z), seen mask (1, X, Y, Z)
      -> GIPNeck: V * sigmoid(occupancy(V))    [section "Geometric implicit perception"]
      -> upstream neck_3d -> upstream head (IndoorImVoxelNeck + ImVoxelHead with the seen mask
         for ``coord_type='DEPTH'``; OutdoorImVoxelNeck + Anchor3DHead for ``'LIDAR'``).

**Input contract** (what the data pipeline delivers; ``Det3DDataPreprocessor`` unchanged):

- One view per sample: upstream ImVoxelNet's format exactly: ``inputs['imgs']`` ``(B, 3, H, W)``
  and in each sample's metainfo the 4x4 (or 3x3 / 3x4) projection of the volume's frame,
  ``depth2img`` (``coord_type='DEPTH'``) or ``lidar2img`` (``'LIDAR'``), as upstream's
  ``get_proj_mat_by_coord_type`` reads it; optional ``scale_factor`` ``(w, h)``, ``flip``,
  ``img_crop_offset`` ``(x, y)``, ``img_shape`` and the point-cloud augmentation keys that
  ``apply_3d_transformation`` undoes (``pcd_rotation``, ``pcd_scale_factor``, ``pcd_trans``,
  ``pcd_horizontal_flip``, ``pcd_vertical_flip``, ``transformation_3d_flow``), as upstream.
- ``N`` views per sample: ``inputs['imgs']`` ``(B, N, 3, H, W)``, which is what
  ``Det3DDataPreprocessor`` makes of per-sample ``(N, 3, H, W)`` stacks (``Pack3DDetInputs``
  of a list of ``N`` images); the metainfo projection key holds a list of ``N`` matrices, the
  ``t``-th mapping the volume's frame to view ``t``'s (resized) image. All views of a sample
  have one size (``img_shape`` a tuple, or a list of ``N`` equal tuples; different sizes raise).
  ``scale_factor`` / ``flip`` / ``img_crop_offset`` apply to every view when given once, or
  one per view as a list of ``N``; leave them out when the projections already include the
  resize (then they are the identity, as upstream without the keys). Samples of a batch have
  the same ``N``.

**Bad input**: a missing projection key or ``None`` views (views without poses), a count of
projections other than ``N``, non-finite projections or a singular 3x3 block (non-invertible
extrinsics), views of different sizes: ``CameraInputError`` naming the batch sample and the
key. A sample whose views all miss the volume gets a zero volume and an all-false seen mask
(upstream's heads then see no valid voxel: no positives, a zero classification loss), never
NaN.

**Identity anchor**: with ``feature_expansion=None`` (or mode ``'none'``), ``gip_neck=None``,
one view and ``mask_behind_camera=False`` (upstream's single-view path does not test the
depth), features, losses and predictions equal upstream ``ImVoxelNet``'s bit for bit on the
same weights (``tests/imvoxelgnet/test_imvoxelgnet_detector.py``); with the default
``mask_behind_camera=True`` they differ exactly at voxels behind the camera whose mirrored
projection lands in the image (upstream samples features there).
"""
from typing import List, Optional, Tuple, Union

import numpy as np
import torch
from mmdet3d.models.detectors import ImVoxelNet
from mmdet3d.models.layers.fusion_layers import apply_3d_transformation
from mmdet3d.registry import MODELS
from mmdet3d.structures.bbox_3d import get_proj_mat_by_coord_type
from mmdet3d.structures.det3d_data_sample import SampleList
from mmdet3d.utils import ConfigType, OptConfigType
from torch import Tensor

from ..geometry import sample_name
from ..ops import backproject_views, check_projections, check_view_shapes, per_view
from .gip_neck import occupied_voxels


@MODELS.register_module()
class ImVoxelGNet(ImVoxelNet):
    """ImVoxelNet + FeatureExpansion + GIPNeck over N posed views (module docstring).

    Args:
        backbone, neck, neck_3d, bbox_head, prior_generator, n_voxels, coord_type, train_cfg,
            test_cfg, data_preprocessor, init_cfg: upstream ``ImVoxelNet``'s.
        feature_expansion: a ``FeatureExpansion`` config (None: no expansion, the baseline).
        gip_neck: a ``GIPNeck`` config (None: no occupancy gate).
        sampling: ``'nearest'`` (ImVoxelNet's) or ``'bilinear'`` feature sampling.
        mask_behind_camera: mask voxels behind a view's camera (the frustum mask; upstream's
            single-view path does not).
        max_chunk_numel: most sampled values held at once in the back-projection
            (``ops.backproject_views``).
    """

    def __init__(self,
                 backbone: ConfigType,
                 neck: ConfigType,
                 neck_3d: ConfigType,
                 bbox_head: ConfigType,
                 prior_generator: ConfigType,
                 n_voxels: List,
                 coord_type: str,
                 feature_expansion: OptConfigType = None,
                 gip_neck: OptConfigType = None,
                 sampling: str = 'nearest',
                 mask_behind_camera: bool = True,
                 max_chunk_numel: int = 2**25,
                 train_cfg: OptConfigType = None,
                 test_cfg: OptConfigType = None,
                 data_preprocessor: OptConfigType = None,
                 init_cfg: OptConfigType = None):
        super().__init__(backbone=backbone, neck=neck, neck_3d=neck_3d, bbox_head=bbox_head,
                         prior_generator=prior_generator, n_voxels=n_voxels,
                         coord_type=coord_type, train_cfg=train_cfg, test_cfg=test_cfg,
                         data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        self.feature_expansion = MODELS.build(feature_expansion) if feature_expansion else None
        self.gip_neck = MODELS.build(gip_neck) if gip_neck else None
        self.sampling = sampling
        self.mask_behind_camera = mask_behind_camera
        self.max_chunk_numel = max_chunk_numel

    # ----------------------------------------------------------------------------------- inputs
    @staticmethod
    def split_views(imgs: Tensor) -> Tuple[Tensor, int]:
        """``(B, 3, H, W)`` or ``(B, N, 3, H, W)`` -> (``(B N, 3, H, W)``, ``N``)."""
        if imgs.ndim == 4:
            return imgs, 1
        if imgs.ndim == 5:
            return imgs.flatten(0, 1), imgs.shape[1]
        raise ValueError(f"ImVoxelGNet: inputs['imgs'] must be (B, 3, H, W) or (B, N, 3, H, W), "
                         f'got {tuple(imgs.shape)}')

    def view_geometry(self, meta: dict, num_views: int, where: str, like: Tensor) -> dict:
        """A sample's per-view projections and image-augmentation metas as tensors.

        Returns:
            dict: keyword arguments of :func:`~mono3d_plugins.ops.backproject_views`
            (``projections`` ``(N, 4, 4)``, ``img_shape``, ``scale_factors``,
            ``crop_offsets`` ``(N, 2)``, ``flips`` ``(N,)``; None where the key is absent).
        """
        key = {'LIDAR': 'lidar2img', 'DEPTH': 'depth2img', 'CAMERA': 'cam2img'}.get(
            self.coord_type.upper(), 'the projection')
        try:
            projections = get_proj_mat_by_coord_type(meta, self.coord_type)
        except KeyError:
            projections = None
        projections = check_projections(projections, num_views, where, key)
        img_shape = meta.get('img_shape')
        if img_shape is not None:
            shapes = [img_shape] if np.ndim(img_shape) == 1 else list(img_shape)
            img_shape = check_view_shapes(shapes, where)

        def tensor(value):
            return None if value is None else torch.as_tensor(value, dtype=like.dtype,
                                                              device=like.device)

        flips = per_view(meta.get('flip'), num_views, 1, where, 'flip')
        return dict(
            projections=tensor(projections),
            img_shape=img_shape,
            scale_factors=tensor(per_view(meta.get('scale_factor'), num_views, 2, where,
                                          'scale_factor')),
            crop_offsets=tensor(per_view(meta.get('img_crop_offset'), num_views, 2, where,
                                         'img_crop_offset')),
            flips=None if flips is None else torch.as_tensor(flips[:, 0] > 0.5))

    def voxel_centres(self, device) -> Tensor:
        """``(P, 3)`` voxel centres, ``x`` fastest then ``y``, ``z`` (upstream's order)."""
        return self.prior_generator.grid_anchors([self.n_voxels[::-1]],
                                                 device=device)[0][:, :3]

    def to_grid(self, values: Tensor) -> Tensor:
        """``(..., P)`` in voxel-centre order -> ``(..., X, Y, Z)`` (upstream's reshape)."""
        n_x, n_y, n_z = self.n_voxels
        lead = values.shape[:-1]
        out = values.reshape(*lead, n_z, n_y, n_x)
        return out.permute(*range(len(lead)), -1, -2, -3)

    # --------------------------------------------------------------------------------- features
    def extract_volume(self, batch_inputs_dict: dict, batch_data_samples: SampleList
                       ) -> Tuple[Tensor, Tensor, Optional[Tensor]]:
        """Images -> gated voxel volume.

        Returns:
            tuple: the volume ``(B, C, X, Y, Z)`` (after GIP when configured), the seen mask
            ``(B, 1, X, Y, Z)`` (float, upstream's ``valid_preds``) and the occupancy logits
            ``(B, 1, X, Y, Z)`` (None without GIP).
        """
        imgs = batch_inputs_dict['imgs']
        flat, num_views = self.split_views(imgs)
        feats = self.neck(self.backbone(flat))[0]
        feats = feats.reshape(imgs.shape[0], num_views, *feats.shape[1:])
        points = self.voxel_centres(imgs.device)
        volumes, seen = [], []
        for index, (sample_feats, sample) in enumerate(zip(feats, batch_data_samples)):
            meta = sample.metainfo
            where = sample_name(meta, index)
            geometry = self.view_geometry(meta, num_views, where, points)
            sample_points = apply_3d_transformation(points, self.coord_type, meta, reverse=True)
            volume, count = backproject_views(
                sample_feats, sample_points, pad_shape=imgs.shape[-2:], mode=self.sampling,
                mask_behind_camera=self.mask_behind_camera,
                max_chunk_numel=self.max_chunk_numel,
                transform=self.feature_expansion,  # per view, chunk by chunk (None: none)
                **geometry)
            volumes.append(self.to_grid(volume))
            seen.append(self.to_grid(count > 0)[None])
        volume = torch.stack(volumes)
        logits = None
        if self.gip_neck is not None:
            volume, logits = self.gip_neck(volume)
        return volume, torch.stack(seen).float(), logits

    def extract_feat(self, batch_inputs_dict: dict, batch_data_samples: SampleList):
        """Upstream's contract: (``neck_3d`` outputs, seen mask ``(B, 1, X, Y, Z)``); used by the
        inherited ``predict`` and ``_forward``."""
        volume, seen, _ = self.extract_volume(batch_inputs_dict, batch_data_samples)
        return self.neck_3d(volume), seen

    def loss(self, batch_inputs_dict: dict, batch_data_samples: SampleList,
             **kwargs) -> Union[dict, list]:
        """Upstream's losses, plus ``loss_occupancy`` when the GIP neck is supervised."""
        volume, seen, logits = self.extract_volume(batch_inputs_dict, batch_data_samples)
        occupancy_loss = {}
        if logits is not None and self.gip_neck.loss_occupancy is not None:
            points = self.voxel_centres(volume.device)
            occupied = torch.stack([
                self.to_grid(occupied_voxels(points, sample.gt_instances_3d.bboxes_3d))
                for sample in batch_data_samples])
            occupancy_loss = self.gip_neck.loss(logits, occupied, seen[:, 0] > 0)
        x = self.neck_3d(volume)
        if self.coord_type == 'DEPTH':  # ImVoxelHead takes the seen mask (as upstream)
            x += (seen, )
        losses = self.bbox_head.loss(x, batch_data_samples, **kwargs)
        losses.update(occupancy_loss)
        return losses


__all__ = ['ImVoxelGNet']
