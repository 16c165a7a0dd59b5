r"""``PRTDepthEstimator``: the trainable per-object depth model of PRT fusion (Jing et al., Fig. 3).

``F_RGB`` (an optional backbone + neck on the current image, RGB modes), the dense depth
(:class:`~mono3d_plugins.prt.DenseDepthSource`, Eq. 2) and the
:class:`~mono3d_plugins.prt.PRTFusionHead` (Eq. 3-8), as an mmdet3d
:class:`~mmdet3d.models.detectors.Base3DDetector` trained and tested by mmdet3d's own
``tools/train.py`` / ``tools/test.py`` on :class:`~mono3d_plugins.prt.TrackletDataset` samples
(their contract: the module docstring of :mod:`mono3d_plugins.prt.tracklet_dataset`).

Per data sample the model reads ``gt_instances.track_bboxes`` ``(K, n + 1, 4)`` and
``track_valid`` ``(K, n + 1)`` (the objects' 2D boxes in frames ``t - j``: ground-truth boxes,
as the paper's benchmark, or a detector's), the metainfo ``cam2img`` (4x4, all frames) and
``cam2global`` ``(n + 1, 4, 4)`` with ``frame_valid`` ``(n + 1,)``; for training
``gt_instances_3d.depths`` ``(K,)``. An object is present in frame ``t - j`` when its
``track_valid`` and the frame's ``frame_valid`` are both True; a sample without
``track_bboxes`` uses ``gt_instances.bboxes`` as a tracklet of length one.

``predict`` returns, per sample, ``pred_instances_3d`` with ``depths`` ``(K,)`` and
``depth_uncertainties`` ``(K,)`` (the Laplace scale ``sigma``, metres), in the order of the
sample's objects (= ``eval_ann_info['gt_bboxes_3d']``: what
:class:`~mono3d_plugins.prt.ObjectDepthMetric` pairs by position), plus ``bboxes`` /
``labels`` / ``track_ids`` copied from the inputs when present.
"""
import copy
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
from mmdet3d.models.detectors import Base3DDetector
from mmdet3d.registry import MODELS
from mmdet3d.utils import ConfigType, OptConfigType, OptMultiConfig
from mmengine.structures import InstanceData
from torch import Tensor

from mono3d_plugins.geometry import sample_name

from .prt_fusion_head import TrackletBatch

__all__ = ['PRTDepthEstimator']

DEFAULT_DEPTH_SOURCE = dict(type='DenseDepthSource')


def _as_tensor(value, where: str, key: str, shape: Tuple[int, ...], dtype, device) -> Tensor:
    if value is None:
        raise KeyError(f'{where}: key {key} is missing')
    tensor = torch.as_tensor(np.asarray(value) if not isinstance(value, Tensor) else value,
                             dtype=dtype, device=device)
    if tuple(tensor.shape) != shape:
        raise ValueError(f'{where}: {key} must have shape {shape}, got {tuple(tensor.shape)}')
    return tensor


@MODELS.register_module()
class PRTDepthEstimator(Base3DDetector):
    """Per-object depth from pseudo-LiDAR, RGB and tracklets (module docstring).

    Args:
        head: a ``PRTFusionHead`` config.
        backbone, neck: ``F_RGB`` (needed by the RGB modes ``'rgb'``, ``'pr'``, ``'prt'``).
        depth_source: a ``DenseDepthSource`` config (default: the samples' ``depth_maps``).
        data_preprocessor, init_cfg: as :class:`~mmdet3d.models.detectors.Base3DDetector`.
    """

    def __init__(self, head: ConfigType, backbone: OptConfigType = None,
                 neck: OptConfigType = None, depth_source: OptConfigType = None,
                 data_preprocessor: OptConfigType = None,
                 init_cfg: OptMultiConfig = None) -> None:
        super().__init__(data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        self.head = MODELS.build(head)
        if self.head.use_rgb and backbone is None:
            raise ValueError(f'PRTDepthEstimator: head mode {self.head.mode!r} uses RGB features '
                             'and needs a backbone')
        self.backbone = MODELS.build(backbone) if backbone is not None else None
        self.neck = MODELS.build(neck) if neck is not None else None
        self.depth_source = MODELS.build(copy.deepcopy(depth_source or DEFAULT_DEPTH_SOURCE))

    # -- inputs ---------------------------------------------------------------------------
    def extract_feat(self, batch_inputs_dict: dict) -> Optional[Tuple[Tensor, ...]]:
        """``F_RGB(I_t)``: the backbone (+ neck) maps of the current image; None without RGB."""
        if not self.head.use_rgb:
            return None
        imgs = batch_inputs_dict['imgs']
        feats = self.backbone(imgs[:, 0] if imgs.ndim == 5 else imgs)
        if self.neck is not None:
            feats = self.neck(feats)
        return tuple(feats) if isinstance(feats, (list, tuple)) else (feats, )

    def tracklets(self, batch_inputs_dict: dict, batch_data_samples: Sequence) -> TrackletBatch:
        """The :class:`TrackletBatch` of a batch (module docstring for the fields read)."""
        depth = self.depth_source(batch_inputs_dict, batch_data_samples,
                                  num_frames=self.head.num_prev_frames + 1)
        b, t = depth.shape[:2]
        device = depth.device
        cam2img, cam2global, boxes, valid, batch_idx = [], [], [], [], []
        for i, sample in enumerate(batch_data_samples):
            where, meta = sample_name(sample, i), sample.metainfo
            k = _as_tensor(meta.get('cam2img'), where, 'cam2img', (4, 4), torch.float32, device)
            cam2img.append(k.expand(t, 4, 4))
            poses = meta.get('cam2global', np.eye(4)[None].repeat(t, 0))
            # float64: global translations (Waymo: ~1e4 m) would lose centimetres in float32
            # before H_t^-1 H_{t-j} cancels them (the head casts the relative poses)
            cam2global.append(_as_tensor(poses, where, 'cam2global', (t, 4, 4), torch.float64,
                                         device))
            frame_valid = _as_tensor(meta.get('frame_valid', np.ones(t, bool)), where,
                                     'frame_valid', (t, ), torch.bool, device)
            inst = sample.gt_instances
            if 'track_bboxes' in inst:
                num = len(inst.track_bboxes)
                track_boxes = _as_tensor(inst.track_bboxes, where, 'gt_instances.track_bboxes',
                                         (num, t, 4), torch.float32, device)
                track_valid = _as_tensor(inst.track_valid, where, 'gt_instances.track_valid',
                                         (num, t), torch.bool, device)
            else:
                current = torch.as_tensor(inst.bboxes, dtype=torch.float32, device=device)
                num = len(current)
                track_boxes = current.reshape(num, 1, 4).expand(num, t, 4)
                track_valid = torch.zeros(num, t, dtype=torch.bool, device=device)
                track_valid[:, 0] = True
            boxes.append(track_boxes)
            valid.append(track_valid & frame_valid[None])
            batch_idx.append(torch.full((num, ), i, dtype=torch.long, device=device))
        return TrackletBatch(depth=depth, cam2img=torch.stack(cam2img),
                             cam2global=torch.stack(cam2global), boxes=torch.cat(boxes),
                             box_valid=torch.cat(valid), batch_idx=torch.cat(batch_idx))

    # -- mmengine API ---------------------------------------------------------------------
    def loss(self, batch_inputs_dict: dict, batch_data_samples: Sequence) -> dict:
        """``loss_depth`` against ``gt_instances_3d.depths`` (+ logged counts)."""
        tracklets = self.tracklets(batch_inputs_dict, batch_data_samples)
        gt_depth = torch.cat([torch.as_tensor(s.gt_instances_3d.depths, dtype=torch.float32,
                                              device=tracklets.depth.device).reshape(-1)
                              for s in batch_data_samples])
        if len(gt_depth) != len(tracklets.batch_idx):
            raise ValueError(f'PRTDepthEstimator: {len(gt_depth)} ground-truth depths for '
                             f'{len(tracklets.batch_idx)} tracked objects')
        return self.head.loss(self.extract_feat(batch_inputs_dict), tracklets, gt_depth)

    def predict(self, batch_inputs_dict: dict, batch_data_samples: Sequence) -> List:
        """Per sample ``pred_instances_3d`` with ``depths`` and ``depth_uncertainties``."""
        tracklets = self.tracklets(batch_inputs_dict, batch_data_samples)
        depth, sigma = self.head.predict(self.extract_feat(batch_inputs_dict), tracklets)
        results = []
        for i, sample in enumerate(batch_data_samples):
            sel = tracklets.batch_idx == i
            pred = InstanceData(depths=depth[sel].detach(),
                                depth_uncertainties=sigma[sel].detach())
            for key in ('bboxes', 'labels', 'track_ids'):
                if key in sample.gt_instances:
                    setattr(pred, key, sample.gt_instances.get(key))
            results.append(pred)
        return self.add_pred_to_datasample(batch_data_samples, results)

    def _forward(self, batch_inputs_dict: dict, batch_data_samples: Sequence):
        """The head's raw outputs (``depth``, ``log_sigma``, ``has_patch``; all objects)."""
        tracklets = self.tracklets(batch_inputs_dict, batch_data_samples)
        return self.head(self.extract_feat(batch_inputs_dict), tracklets)
