"""``MonoVPRRoIHead``: Mask R-CNN's RoI head plus MonoVPR's 3D branches (paper Fig. 2).

mmdet's :class:`StandardRoIHead` keeps its bbox and mask branches and losses (lambda_d = 1);
the 3D branches run on ``N`` boxes of the batch (ground-truth boxes in training, the final
2D detections at inference) in the network-input frame:

* object-centric feature ``X_o`` (N, D): RoI features (N, C, S, S) -> three stride-2 3x3
  convs (``roi_convs_channels``, BAAM: 128) -> flatten -> FC, concatenated with an MLP of the
  normalised box ``(cx / W, cy / H, w / W, h / H)`` (image ``img_shape``) and, with a
  ``keypoint_head``, the K keypoints with visibility (box-normalised ``(u, v, p)``,
  :class:`~.keypoint_head.KeypointEncoder`: positions gated by visibilities, as BAAM's 66)
  -> FC -> D. The keypoints are the head's predictions, detached, at test time and, by
  default (``keypoints_in_training='predicted'``, BAAM's choice: it runs its keypoint head
  without gradients on the boxes and feeds that to X_o), in training too, so X_o sees the
  same kind of input in both; ``'gt'`` feeds the labels instead.
* 2D keypoints (``keypoint_head``, :class:`~.keypoint_head.MonoVPRKeypointHead`) on the same
  RoI features: heatmaps + visibilities, trained on the ground-truth boxes with
  ``gt_instances.keypoints`` (N, K, 3) pixels (``loss_keypoint_heatmap``,
  ``loss_keypoint_visibility``, also in the 2D stage); ``pred_instances.keypoints``
  (N, K, 3) ``(x, y, p_visible)`` pixels. None (default): no keypoints anywhere.
* translation ``(x, y, z, log sigma^2)`` from :class:`HDCAHead` on ``X_o`` and the pyramid;
* rotation from ``X_o`` by three FC layers: Euler ``(roll, pitch, yaw)`` (BAAM) or a
  quaternion ``(w, x, y, z)`` (``rotation_mode='quaternion'``);
* the mesh (N, V, 3), object frame, from :class:`BIMRHead` on ``X_o``.

Losses (Eq. 11): ``loss_translation``, ``loss_rotation``, ``loss_shape``, ``loss_spatial``
of :mod:`.losses`, weighted by ``loss_weights`` (the paper's 0.5 / 1.0 / 3.0 / 0.01). Ground
truth: ``gt_instances.translations`` (N, 3), ``rotations`` (N, 3, Euler) and ``car_ids``
(N,), the car id looked up in the shape-basis file's ``model_vertices``.

Inference: the 2D detections (before rescaling) get the 3D outputs; ``scores`` becomes the
3D score ``cls * exp(-sigma)`` (the 2D one is kept as ``scores_2d``), the distance-based 3D
NMS (:mod:`.nms3d`) drops duplicates, then the mask branch and mmdet's rescaling run on what
is left. ``pred_instances`` gains ``translations`` (N, 3), ``rotations`` (N, 3, Euler),
``vertices`` (N, V, 3), ``log_vars`` (N,) and ``car_ids`` (N,), the basis model nearest to
the predicted mesh (least RMS vertex distance).

The shape-basis file (``shape_basis``, an .npz path or a dict of arrays) has ``template``
(V, 3), ``basis`` (K, V, 3), ``faces`` (F, 3), ``model_vertices`` (M, V, 3), ``car_ids`` (M,).
"""
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from mmdet.models.roi_heads import StandardRoIHead
from mmdet.models.utils import unpack_gt_instances
from mmdet.structures.bbox import bbox2roi, get_box_tensor, scale_boxes
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..checks import check_choice
from ..geometry.rotations import (
    euler_to_matrix,
    euler_to_quaternion,
    quaternion_to_euler,
    quaternion_to_matrix,
)
from .keypoint_head import KeypointEncoder, keypoints_from_box, keypoints_to_box
from .losses import (
    PAPER_LOSS_WEIGHTS,
    cyclic_angle_loss,
    mesh_loss,
    quaternion_loss,
    score_3d,
    spatial_loss,
    translation_loss,
)
from .nms3d import distance_nms

SHAPE_BASIS_KEYS = ('template', 'basis', 'faces', 'model_vertices', 'car_ids')
ROTATION_MODES = dict(euler=3, quaternion=4)
PAPER_NMS_3D = dict(max_dx=2.0, max_dz=1.5)  # BAAM's thresholds, metres
KEYPOINT_SOURCES = ('predicted', 'gt')


def load_shape_basis(shape_basis: Union[str, Dict[str, np.ndarray]]) -> Dict[str, Tensor]:
    """The shape-basis arrays (module docstring) as tensors; a clear error for a missing key."""
    where = shape_basis if isinstance(shape_basis, str) else 'shape_basis dict'
    arrays = np.load(shape_basis) if isinstance(shape_basis, str) else shape_basis
    missing = [k for k in SHAPE_BASIS_KEYS if k not in arrays]
    if missing:
        raise KeyError(f'{where}: shape basis lacks {missing} (needs {SHAPE_BASIS_KEYS})')
    out = {k: torch.as_tensor(np.asarray(arrays[k])) for k in SHAPE_BASIS_KEYS}
    num_vertices = out['template'].shape[0]
    if out['model_vertices'].shape[1:] != (num_vertices, 3):
        raise ValueError(f'{where}: model_vertices must be (M, {num_vertices}, 3), got '
                         f'{tuple(out["model_vertices"].shape)}')
    return out


class ObjectEncoder(nn.Module):
    """X_o (module docstring): RoI features (N, C, S, S), normalised boxes (N, 4) and, when
    ``num_keypoints``, box-normalised keypoints (N, K, 3) -> (N, D)."""

    def __init__(self, roi_channels: int, roi_size: int, out_channels: int,
                 conv_channels: int = 128, box_channels: int = 64, num_keypoints: int = 0,
                 keypoint_channels: int = 128) -> None:
        super().__init__()
        layers, channels, size = [], roi_channels, roi_size
        for _ in range(3):
            layers += [nn.Conv2d(channels, conv_channels, 3, stride=2, padding=1),
                       nn.ReLU(inplace=True)]
            channels, size = conv_channels, (size + 1) // 2
        self.convs = nn.Sequential(*layers)
        self.box_mlp = nn.Sequential(nn.Linear(4, box_channels), nn.ReLU(inplace=True),
                                     nn.Linear(box_channels, box_channels), nn.ReLU(inplace=True))
        self.keypoint_encoder = (KeypointEncoder(num_keypoints, keypoint_channels)
                                 if num_keypoints else None)
        self.fuse = nn.Sequential(
            nn.Linear(conv_channels * size * size + box_channels
                      + (keypoint_channels if num_keypoints else 0), out_channels),
            nn.ReLU(inplace=True))

    def forward(self, roi_feats: Tensor, boxes: Tensor,
                keypoints: Optional[Tensor] = None) -> Tensor:
        parts = [self.convs(roi_feats).flatten(1), self.box_mlp(boxes)]
        if self.keypoint_encoder is not None:
            if keypoints is None:
                raise ValueError('ObjectEncoder: built with keypoints, called without')
            parts.append(self.keypoint_encoder(keypoints))
        return self.fuse(torch.cat(parts, dim=1))


def normalised_boxes(rois: Tensor, batch_img_metas: Sequence[dict]) -> Tensor:
    """(N, 4) ``(cx / W, cy / H, w / W, h / H)`` of rois (N, 5) in their image's img_shape."""
    sizes = rois.new_tensor([meta['img_shape'][:2] for meta in batch_img_metas])  # (B, 2) h, w
    h, w = sizes[rois[:, 0].long()].unbind(1)
    x1, y1, x2, y2 = rois[:, 1:].unbind(1)
    return torch.stack([(x1 + x2) / 2 / w, (y1 + y2) / 2 / h, (x2 - x1) / w, (y2 - y1) / h], 1)


@MODELS.register_module()
class MonoVPRRoIHead(StandardRoIHead):
    """Mask R-CNN RoI head with MonoVPR's 3D branches (module docstring).

    Args:
        shape_basis: path of the shape-basis .npz, or a dict with its arrays.
        obj_channels: ``D``, channels of X_o (ours: 128).
        obj_roi_extractor: RoI extractor of the 3D branches (None: the mask head's).
        hdca_head / bimr_head: configs of :class:`HDCAHead` / :class:`BIMRHead`
            (``in_channels`` and the basis are filled in).
        rotation_mode: 'euler' (BAAM, default) or 'quaternion'.
        loss_weights: lambda_t, lambda_r, lambda_shape, lambda_3D (keys translation,
            rotation, shape, spatial); the paper's by default.
        with_3d_loss: False for the 2D stage of the two-stage schedule (3D losses off).
        nms_3d: ``max_dx`` / ``max_dz`` of the distance-based 3D NMS (BAAM's 2 m, 1.5 m);
            None: no 3D NMS.
        keypoint_head: config of :class:`~.keypoint_head.MonoVPRKeypointHead`
            (``in_channels`` filled in) or None (no keypoints; the default, for data without
            them).
        keypoint_channels: channels of X_o's keypoint part.
        keypoints_in_training: X_o's keypoints in training, 'predicted' (detached, BAAM)
            or 'gt' (module docstring).
        The other arguments are :class:`StandardRoIHead`'s.
    """

    def __init__(self, shape_basis: Union[str, Dict[str, np.ndarray]], obj_channels: int = 128,
                 obj_roi_extractor: Optional[dict] = None,
                 hdca_head: Optional[dict] = None, bimr_head: Optional[dict] = None,
                 rotation_mode: str = 'euler', loss_weights: Optional[dict] = None,
                 with_3d_loss: bool = True, nms_3d: Optional[dict] = PAPER_NMS_3D,
                 keypoint_head: Optional[dict] = None, keypoint_channels: int = 128,
                 keypoints_in_training: str = 'predicted', **kwargs) -> None:
        super().__init__(**kwargs)
        check_choice('keypoints_in_training', keypoints_in_training, KEYPOINT_SOURCES)
        check_choice('rotation_mode', rotation_mode, ROTATION_MODES)
        basis = load_shape_basis(shape_basis)
        self.register_buffer('model_vertices', basis['model_vertices'].float())
        car_ids = basis['car_ids'].long()
        lookup = torch.full((int(car_ids.max()) + 1, ), -1, dtype=torch.long)
        lookup[car_ids] = torch.arange(len(car_ids))
        self.register_buffer('car_id_to_model', lookup)
        self.register_buffer('model_car_ids', car_ids)
        self.obj_roi_extractor = (MODELS.build(obj_roi_extractor) if obj_roi_extractor
                                  else self.mask_roi_extractor)
        self.keypoint_head = (MODELS.build(dict(type='MonoVPRKeypointHead', **keypoint_head,
                                                in_channels=self.obj_roi_extractor.out_channels))
                              if keypoint_head else None)
        self.keypoints_in_training = keypoints_in_training
        self.object_encoder = ObjectEncoder(
            self.obj_roi_extractor.out_channels,
            self.obj_roi_extractor.roi_layers[0].output_size[0], obj_channels,
            num_keypoints=self.keypoint_head.num_keypoints if self.keypoint_head else 0,
            keypoint_channels=keypoint_channels)
        self.hdca_head = MODELS.build(dict(type='HDCAHead', **(hdca_head or {}),
                                           in_channels=obj_channels))
        self.rotation_mode = rotation_mode
        self.rotation_head = nn.Sequential(
            nn.Linear(obj_channels, obj_channels), nn.ReLU(inplace=True),
            nn.Linear(obj_channels, obj_channels), nn.ReLU(inplace=True),
            nn.Linear(obj_channels, ROTATION_MODES[rotation_mode]))
        self.bimr_head = MODELS.build(dict(type='BIMRHead', **(bimr_head or {}),
                                           in_channels=obj_channels,
                                           template=basis['template'], basis=basis['basis']))
        self.loss_weights = dict(PAPER_LOSS_WEIGHTS, **(loss_weights or {}))
        self.with_3d_loss = with_3d_loss
        self.nms_3d = dict(nms_3d) if nms_3d is not None else None

    # ------------------------------------------------------------------ forward of the 3D part
    def forward_3d(self, x: Tuple[Tensor], rois: Tensor, batch_img_metas: Sequence[dict],
                   gt_keypoints: Optional[Tensor] = None) -> dict:
        """The 3D branches on rois (N, 5): dict(translation (N, 3), log_var (N,), rotation
        (N, 3 or 4, raw), rotation_matrix (N, 3, 3), vertices (N, V, 3), offsets) and, with a
        keypoint head, keypoints (N, K, 3) box-normalised ``(u, v, p)``, X_o's input: the
        head's predictions (no gradient) or ``gt_keypoints`` (N, K, 3) pixels when given."""
        roi_feats = self.obj_roi_extractor(x[:self.obj_roi_extractor.num_inputs], rois)
        out = {}
        if gt_keypoints is not None:
            out['keypoints'] = keypoints_to_box(gt_keypoints.to(rois), rois)
        elif self.keypoint_head is not None:
            with torch.no_grad():
                out['keypoints'] = self.keypoint_head.decode(*self.keypoint_head(roi_feats))
        obj_feats = self.object_encoder(roi_feats, normalised_boxes(rois, batch_img_metas),
                                        out.get('keypoints'))
        out.update(self.hdca_head(obj_feats, rois[:, 0].long(), x))
        rotation = self.rotation_head(obj_feats)
        out['rotation'] = rotation
        out['rotation_matrix'] = (euler_to_matrix(rotation) if self.rotation_mode == 'euler'
                                  else quaternion_to_matrix(rotation))
        out.update(self.bimr_head(obj_feats))
        return out

    def euler_of(self, rotation: Tensor) -> Tensor:
        """(N, 3) Euler angles of the raw rotation output."""
        if self.rotation_mode == 'euler':
            return rotation
        return quaternion_to_euler(rotation / rotation.norm(dim=1, keepdim=True).clamp_min(1e-8))

    def gt_vertices(self, car_ids: Tensor, batch_img_metas: Sequence[dict],
                    img_inds: Tensor) -> Tensor:
        """(N, V, 3) CAD vertices of the ground-truth car ids; KeyError naming the sample."""
        known = (car_ids >= 0) & (car_ids < len(self.car_id_to_model))
        index = torch.where(known, self.car_id_to_model[car_ids.clamp(0, len(
            self.car_id_to_model) - 1)], torch.full_like(car_ids, -1))
        if (index < 0).any():
            bad = int(torch.nonzero(index < 0)[0, 0])
            meta = batch_img_metas[int(img_inds[bad])]
            raise KeyError(f"sample {meta.get('img_path', int(img_inds[bad]))}: "
                           f"gt_instances.car_ids has {int(car_ids[bad])}, which the shape "
                           f"basis does not have (car_ids {self.model_car_ids.tolist()})")
        return self.model_vertices[index]

    # --------------------------------------------------------------------------------- training
    def batch_gt_keypoints(self, batch_gt_instances: Sequence, batch_img_metas: Sequence[dict]
                           ) -> Tensor:
        """(N, K, 3) ``gt_instances.keypoints`` of the batch; KeyError naming the sample."""
        for gt, meta in zip(batch_gt_instances, batch_img_metas):
            if 'keypoints' not in gt:
                raise KeyError(f"sample {meta.get('img_path')}: roi_head.keypoint_head is set "
                               'but gt_instances has no keypoints (convert a root with a '
                               'keypoints/ folder and load them with LoadApolloCar3DAnnotations('
                               'with_keypoints=True), or set keypoint_head=None)')
        return torch.cat([gt.keypoints for gt in batch_gt_instances]).float()

    def loss_keypoints(self, x: Tuple[Tensor], batch_data_samples) -> Dict[str, Tensor]:
        """The keypoint head's losses on the ground-truth boxes (module docstring)."""
        batch_gt_instances, _, batch_img_metas = unpack_gt_instances(batch_data_samples)
        rois = bbox2roi([get_box_tensor(gt.bboxes) for gt in batch_gt_instances])
        gt_keypoints = self.batch_gt_keypoints(batch_gt_instances, batch_img_metas)
        roi_feats = self.obj_roi_extractor(x[:self.obj_roi_extractor.num_inputs], rois)
        return self.keypoint_head.loss(*self.keypoint_head(roi_feats), rois,
                                       gt_keypoints.to(rois))

    def loss(self, x: Tuple[Tensor], rpn_results_list, batch_data_samples) -> dict:
        """mmdet's bbox and mask losses, the keypoint head's (when set) and, unless
        ``with_3d_loss`` is False, the 3D ones."""
        losses = super().loss(x, rpn_results_list, batch_data_samples)
        if self.keypoint_head is not None:
            losses.update(self.loss_keypoints(x, batch_data_samples))
        if self.with_3d_loss:
            losses.update(self.loss_3d(x, batch_data_samples))
        return losses

    def loss_3d(self, x: Tuple[Tensor], batch_data_samples) -> Dict[str, Tensor]:
        """Eq. 11's 3D terms on the ground-truth boxes of the batch."""
        batch_gt_instances, _, batch_img_metas = unpack_gt_instances(batch_data_samples)
        rois = bbox2roi([get_box_tensor(gt.bboxes) for gt in batch_gt_instances])
        use_gt_keypoints = self.keypoint_head is not None and self.keypoints_in_training == 'gt'
        out = self.forward_3d(x, rois, batch_img_metas, self.batch_gt_keypoints(
            batch_gt_instances, batch_img_metas) if use_gt_keypoints else None)
        gt = {key: torch.cat([getattr(g, key) for g in batch_gt_instances]).to(rois.device)
              for key in ('translations', 'rotations', 'car_ids')}
        gt_translation = gt['translations'].float()
        gt_euler = gt['rotations'].float()
        gt_vertices = self.gt_vertices(gt['car_ids'].long(), batch_img_metas, rois[:, 0])
        if self.rotation_mode == 'euler':
            loss_rotation = cyclic_angle_loss(out['rotation'], gt_euler)
        else:
            loss_rotation = quaternion_loss(out['rotation'], euler_to_quaternion(gt_euler))
        w = self.loss_weights
        return dict(
            loss_translation=w['translation'] * translation_loss(
                out['translation'], out['log_var'], gt_translation),
            loss_rotation=w['rotation'] * loss_rotation,
            loss_shape=w['shape'] * mesh_loss(out['vertices'], gt_vertices),
            loss_spatial=w['spatial'] * spatial_loss(
                out['vertices'], out['rotation_matrix'], out['translation'], gt_vertices,
                euler_to_matrix(gt_euler), gt_translation))

    # -------------------------------------------------------------------------------- inference
    def predict(self, x: Tuple[Tensor], rpn_results_list, batch_data_samples,
                rescale: bool = False) -> List:
        """2D detections (input frame) -> 3D outputs, 3D score and 3D NMS -> masks / rescale."""
        batch_img_metas = [s.metainfo for s in batch_data_samples]
        results_list = self.predict_bbox(x, batch_img_metas, rpn_results_list,
                                         rcnn_test_cfg=self.test_cfg, rescale=False)
        results_list = self.predict_3d(x, batch_img_metas, results_list)
        if rescale and self.keypoint_head is not None:
            for results, meta in zip(results_list, batch_img_metas):
                scale = results.keypoints.new_tensor([*meta['scale_factor'], 1.0])
                results.keypoints = results.keypoints / scale
        if self.with_mask:
            return self.predict_mask(x, batch_img_metas, results_list, rescale=rescale)
        if rescale:
            for results, meta in zip(results_list, batch_img_metas):
                results.bboxes = scale_boxes(results.bboxes,
                                             [1 / s for s in meta['scale_factor']])
        return results_list

    def predict_3d(self, x: Tuple[Tensor], batch_img_metas: Sequence[dict],
                   results_list: List) -> List:
        """Adds the 3D fields (module docstring) to each image's detections, 3D-scored and
        3D-NMSed."""
        rois = bbox2roi([get_box_tensor(r.bboxes) for r in results_list])
        num_vertices = self.model_vertices.shape[1]
        if rois.shape[0] == 0:
            out = dict(translation=rois.new_zeros((0, 3)), log_var=rois.new_zeros((0, )),
                       rotation=rois.new_zeros((0, ROTATION_MODES[self.rotation_mode])),
                       vertices=rois.new_zeros((0, num_vertices, 3)))
            if self.keypoint_head is not None:
                out['keypoints'] = rois.new_zeros((0, self.keypoint_head.num_keypoints, 3))
        else:
            out = self.forward_3d(x, rois, batch_img_metas)
        if 'keypoints' in out:
            out['keypoints'] = keypoints_from_box(out['keypoints'], rois)
        counts = [len(r) for r in results_list]
        per_image = {k: out[k].split(counts) for k in ('translation', 'log_var', 'rotation',
                                                        'vertices', 'keypoints') if k in out}
        outputs = []
        for i, results in enumerate(results_list):
            vertices = per_image['vertices'][i]
            results.scores_2d = results.scores
            results.scores = score_3d(results.scores, per_image['log_var'][i])
            results.translations = per_image['translation'][i]
            results.rotations = self.euler_of(per_image['rotation'][i])
            results.log_vars = per_image['log_var'][i]
            results.vertices = vertices
            if 'keypoints' in per_image:
                results.keypoints = per_image['keypoints'][i]
            results.car_ids = self.model_car_ids[
                torch.cdist(vertices.flatten(1), self.model_vertices.flatten(1)).argmin(1)
            ] if len(vertices) else self.model_car_ids.new_zeros((0, ))
            if self.nms_3d is not None:
                results = results[distance_nms(results.translations, results.scores,
                                               **self.nms_3d)]
            outputs.append(results)
        return outputs
