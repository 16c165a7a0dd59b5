"""``IPD3D``: the IPD3D detector (paper Sec. III, Fig. 2) on mmdet3d's single-stage mono 3D base.

Data flow (shapes for a batch of ``B`` images ``(B, 3, H_in, W_in)``)::

    backbone -> neck -> ipd_neck(feats, samples) -> bbox_head(feats, samples)
                        (L levels (B, C_l, H_l, W_l), same shapes out)

``ipd_neck`` (normally :class:`~mono3d_plugins.ipd3d.IPDNeck`) resamples every
feature level into each sample's virtual camera of focal length ``Phi``
(Eq. 3, ``s = Phi / f``) and returns, with the features, new data samples in
that camera (:class:`~mono3d_plugins.ipd3d.ipd_neck.IPDNeckOutput`): metainfo
``cam2img = A K``, ``ori_cam2img = K``, ``ipd_affine = A`` and 2D ground truth
(``centers_2d``, ``gt_instances.bboxes``) moved by the input-frame affine
``A_in``. The detector hands both to the head (:meth:`IPD3D.head_inputs`), so
any head that reads ``cam2img`` / ``trans_mat`` from the metainfo (upstream
``SMOKEMono3DHead``, :class:`~mono3d_plugins.ipd3d.IPD3DHead`) trains and
decodes in the virtual camera unchanged. ``ipd_neck=None`` is upstream
``SMOKEMono3D``: same modules, parameter names, losses and predictions.

Why predictions are already in the real camera frame. ``A`` scales the image
plane and keeps the pinhole's third row, so a 3D point ``P`` at depth ``z``
satisfies ``z (A p) = (A K) P`` with ``z p = K P`` (Eq. 1): the head's decoder,
which inverts ``trans_mat @ cam2img = T_0 A K`` on the virtual feature map,
returns the same ``P`` the real camera sees. 3D boxes are therefore returned
as decoded. Only image-plane quantities differ: 2D boxes a head predicts
(``pred_instances.bboxes``, network-input pixels, the frame of
``gt_instances.bboxes``) are mapped back with ``A_in^-1``, where
``A_in = T_in A T_in^-1`` and ``T_in``
(:func:`~mono3d_plugins.geometry.virtual_camera.input_frame`) maps the
``cam2img`` frame to the network input (``T_in = D_0^-1 trans_mat`` with
``D_0 = diag(W_0 / W_in, H_0 / H_in, 1)`` for the level-0 map of size
``(H_0, W_0)``; the identity without ``trans_mat``, where ``cam2img`` is already
in input pixels). ``A`` is the sample's whole ``ipd_affine``, so an image-level
IPD (:class:`VirtualCameraTransform` in the pipeline) is undone the same way.

Metainfo. Neither the neck nor the detector changes the data samples it is
given, other than ``predict`` adding the predictions (mmdet3d's
``add_pred_to_datasample``): every mode sees the samples as the pipeline packed
them, and predicting twice gives the same result. A sample's real camera is
its ``cam2img``, or its ``ori_cam2img`` where the pipeline applied IPD.

Test-time options read from ``test_cfg`` (all off by default; the head gets
the same ``test_cfg`` and ignores them):

- ``label_mapping``: list of ``num_classes`` ints, the evaluation label of
  each predicted label, ``-1`` to drop it; applied to ``labels_3d`` and 2D
  ``labels``. For the zero-shot nuScenes -> KITTI test (paper Sec. IV-E 2,
  Table IV) with car -> Car, pedestrian -> Pedestrian, bicycle -> Cyclist
  and KITTI's ``['Pedestrian', 'Cyclist', 'Car']``, it is
  ``[2, -1, -1, -1, -1, 1, -1, 0, -1, -1]``.
- ``pred_box_dim``: pad predicted ``bboxes_3d`` with zero columns up to this
  box dimension; 9 for nuScenes, whose ``NuScenesMetric`` reads the velocity
  columns 7:9 that SMOKE-style heads do not predict.
"""
from typing import List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.models.detectors import SingleStageMono3DDetector
from mmdet3d.registry import MODELS
from mmdet3d.structures import Det3DDataSample
from mmdet3d.utils import ConfigType, OptConfigType, OptMultiConfig
from mmengine.structures import InstanceData
from torch import Tensor

from mono3d_plugins.geometry.intrinsics import sample_name
from mono3d_plugins.geometry.virtual_camera import apply_affine, input_frame

from .ipd_neck import IPDNeckOutput, network_input_shape


@MODELS.register_module()
class IPD3D(SingleStageMono3DDetector):
    """Monocular 3D detector with an optional IPD neck before the head (IPD3D, Fig. 2).

    See the module docstring for the data flow, why decoded 3D boxes are in the
    real camera frame, why the samples' metainfo stays as packed and the
    ``test_cfg`` options ``label_mapping`` / ``pred_box_dim``.

    Args:
        backbone (dict): backbone config (``DLANet``, ``mmdet.HourglassNet``,
            ``mmdet.ResNet``, ...).
        neck (dict, optional): neck giving the head its feature map(s)
            (``DLANeck``, ``mmdet.CTResNetNeck``, ...).
        ipd_neck (dict, optional): the IPD module, e.g.
            ``dict(type='IPDNeck', virtual_focal=1000.0)``; called as
            ``ipd_neck(feats, batch_data_samples)`` and returning the virtual
            ``(feats, batch_data_samples)`` (:class:`IPDNeckOutput`), which go to
            the head. None: upstream SMOKE.
        bbox_head (dict): head config; it reads ``cam2img`` / ``trans_mat`` from
            the samples' metainfo (``SMOKEMono3DHead``, ``IPD3DHead``).
        train_cfg (dict, optional): passed to the head.
        test_cfg (dict, optional): passed to the head; the keys
            ``label_mapping`` and ``pred_box_dim`` are the detector's.
        data_preprocessor (dict, optional): ``Det3DDataPreprocessor`` config.
        init_cfg (dict | list[dict], optional): initialisation config.
    """

    def __init__(self,
                 backbone: ConfigType,
                 neck: OptConfigType = None,
                 ipd_neck: OptConfigType = None,
                 bbox_head: OptConfigType = None,
                 train_cfg: OptConfigType = None,
                 test_cfg: OptConfigType = None,
                 data_preprocessor: OptConfigType = None,
                 init_cfg: OptMultiConfig = None) -> None:
        if bbox_head is None:
            raise ValueError('IPD3D needs a bbox_head (e.g. IPD3DHead or SMOKEMono3DHead)')
        super().__init__(backbone=backbone, neck=neck, bbox_head=bbox_head,
                         train_cfg=train_cfg, test_cfg=test_cfg,
                         data_preprocessor=data_preprocessor, init_cfg=init_cfg)
        if ipd_neck is not None:
            self.ipd_neck = MODELS.build(ipd_neck)
        test_cfg = test_cfg or {}
        self.label_mapping = self._check_label_mapping(test_cfg.get('label_mapping'))
        self.pred_box_dim = test_cfg.get('pred_box_dim')
        if self.pred_box_dim is not None and int(self.pred_box_dim) != self.pred_box_dim:
            raise ValueError(f'IPD3D: test_cfg.pred_box_dim must be an integer, got '
                             f'{self.pred_box_dim!r}')

    @property
    def with_ipd_neck(self) -> bool:
        """Whether the detector applies IPD to the features."""
        return getattr(self, 'ipd_neck', None) is not None

    def _check_label_mapping(self, mapping: Optional[Sequence[int]]) -> Optional[List[int]]:
        if mapping is None:
            return None
        mapping = list(mapping)
        num_classes = getattr(self.bbox_head, 'num_classes', len(mapping))
        bad = [v for v in mapping if isinstance(v, bool) or not isinstance(v, int) or v < -1]
        if len(mapping) != num_classes or bad:
            raise ValueError(
                f'IPD3D: test_cfg.label_mapping must list one int >= -1 (the evaluation label, '
                f'-1 drops) for each of the head\'s {num_classes} classes, got {mapping}')
        return mapping

    # ----------------------------------------------------------------- features
    def head_inputs(self, batch_inputs_dict: dict,
                    batch_data_samples: Optional[List[Det3DDataSample]] = None
                    ) -> IPDNeckOutput:
        """Backbone, neck and (with ``ipd_neck``) IPD: the features and samples the head gets.

        Args:
            batch_inputs_dict (dict): ``imgs`` of shape (B, 3, H_in, W_in).
            batch_data_samples (list[Det3DDataSample], optional): the batch's
                samples (not changed); needed with ``ipd_neck``.

        Returns:
            IPDNeckOutput: feature levels (B, C_l, H_l, W_l) and samples; with
            ``ipd_neck`` both in each sample's virtual camera, else the features
            of backbone and neck and ``batch_data_samples`` as given.
        """
        feats = super().extract_feat(batch_inputs_dict)
        if not self.with_ipd_neck:
            return IPDNeckOutput(feats, batch_data_samples)
        if batch_data_samples is None:
            raise ValueError('IPD3D with an ipd_neck needs the batch data samples (cam2img, '
                             'trans_mat of every image) to compute the features')
        return self.ipd_neck(feats, batch_data_samples)

    def extract_feat(self, batch_inputs_dict: dict,
                     batch_data_samples: Optional[List[Det3DDataSample]] = None
                     ) -> Tuple[Tensor, ...]:
        """The features of :meth:`head_inputs` (virtual camera with ``ipd_neck``)."""
        return self.head_inputs(batch_inputs_dict, batch_data_samples).feats

    # -------------------------------------------------------------------- modes
    def loss(self, batch_inputs_dict: dict, batch_data_samples: List[Det3DDataSample]) -> dict:
        """Head losses on the (virtual-camera) features and samples."""
        return self.bbox_head.loss(*self.head_inputs(batch_inputs_dict, batch_data_samples))

    def predict(self, batch_inputs_dict: dict, batch_data_samples: List[Det3DDataSample],
                rescale: bool = True) -> List[Det3DDataSample]:
        """Detections in each sample's real camera (module docstring).

        Returns:
            list[Det3DDataSample]: the input samples with ``pred_instances_3d``
            (``bboxes_3d``, ``scores_3d``, ``labels_3d``) and ``pred_instances``
            (the head's 2D results, if any, in real network-input pixels); their
            metainfo is unchanged.
        """
        feats, samples = self.head_inputs(batch_inputs_dict, batch_data_samples)
        results = self.bbox_head.predict(feats, samples, rescale=rescale)
        results_3d, results_2d = results if isinstance(results, tuple) else (results, None)
        if results_2d is not None:
            feat_size = tuple(feats[0].shape[-2:])
            for i, (sample, result) in enumerate(zip(samples, results_2d)):
                meta = sample.metainfo
                if meta.get('ipd_affine') is None or 'bboxes' not in result:
                    continue
                to_input = input_frame(meta.get('trans_mat'),
                                       network_input_shape(meta, sample_name(meta, i)),
                                       feat_size)
                result.bboxes = self._to_real_pixels(
                    result.bboxes, np.asarray(meta['ipd_affine'], dtype=np.float64), to_input)
        results_3d = [self._evaluation_labels(r, 'labels_3d') for r in results_3d]
        for r in results_3d:
            self._pad_boxes(r)
        if results_2d is not None:
            results_2d = [self._evaluation_labels(r, 'labels') for r in results_2d]
        return self.add_pred_to_datasample(batch_data_samples, results_3d, results_2d)

    def _forward(self, batch_inputs_dict: dict,
                 data_samples: Optional[List[Det3DDataSample]] = None) -> Tuple[List[Tensor]]:
        """Raw head outputs (``tensor`` mode); with ``ipd_neck`` the samples are required."""
        return self.bbox_head.forward(self.extract_feat(batch_inputs_dict, data_samples))

    # ---------------------------------------------------------- post-processing
    @staticmethod
    def _to_real_pixels(bboxes: Tensor, affine: np.ndarray, to_input: np.ndarray) -> Tensor:
        """Map (N, 4) virtual input-pixel boxes back with ``A_in^-1`` (axis-aligned hull)."""
        inverse = to_input @ np.linalg.inv(affine) @ np.linalg.inv(to_input)
        corners = bboxes[:, [0, 1, 2, 1, 0, 3, 2, 3]].view(-1, 4, 2)
        moved = apply_affine(torch.as_tensor(inverse, dtype=bboxes.dtype,
                                             device=bboxes.device), corners)
        return torch.cat([moved.min(1).values, moved.max(1).values], dim=1)

    def _evaluation_labels(self, instances: InstanceData, key: str) -> InstanceData:
        """Apply ``test_cfg.label_mapping`` to ``instances[key]``; drop labels mapped to -1."""
        if self.label_mapping is None or key not in instances:
            return instances
        labels = instances.get(key)
        mapped = labels.new_tensor(self.label_mapping)[labels.long()]
        keep = mapped >= 0
        instances = instances[keep]
        setattr(instances, key, mapped[keep])
        return instances

    def _pad_boxes(self, instances: InstanceData) -> None:
        """Zero columns up to ``test_cfg.pred_box_dim`` (nuScenes' velocity)."""
        boxes = instances.get('bboxes_3d')
        if self.pred_box_dim is None or boxes is None or boxes.box_dim >= self.pred_box_dim:
            return
        tensor = F.pad(boxes.tensor, (0, int(self.pred_box_dim) - boxes.box_dim))
        instances.bboxes_3d = type(boxes)(tensor, box_dim=int(self.pred_box_dim),
                                          with_yaw=boxes.with_yaw)


__all__ = ['IPD3D']
