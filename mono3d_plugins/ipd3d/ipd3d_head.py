r"""IPD3DHead: upstream SMOKE head + ORC branch + enlarged positives + multi-group refinement.

IPD3D (paper Sec. III and the ablation of Table II) builds on SMOKE. Relative to
mmdet3d's :class:`~mmdet3d.models.dense_heads.SMOKEMono3DHead` this head adds,
each as an option:

- **ORC branch** (Sec. III-C, eq. (4)-(5)): a 9th regression channel ``o`` read
  at each object centre. Training replaces SMOKE's summed corner L1 by the
  ORC loss (:class:`~mono3d_plugins.ipd3d.ORCLoss`) of the per-object residual
  ``r_i`` below; inference reports ``score = score_cls * sigmoid(o_i)``
  (Table V "w/ ORC (infer)", switch ``orc_score``).
- **Positive sample selection** (Table II, row 2): the Gaussian radius of the
  GT heatmap is ``max(min_radius, int(gaussian_radius_scale * r_CenterNet))``;
  the defaults ``1.0 / 0`` are upstream's ``max(0, int(r_CenterNet))``.
- **Direct orientation loss** (``loss_ori``; not in SMOKE or IPD3D, off by default): a loss
  between each object's L2-normalised orientation channels ``(s, c)`` and the encoding of
  its true observation angle ``alpha = yaw - atan(x / z)`` that upstream's
  ``SMOKECoder._decode_orientation`` (``alpha = atan2(s, c) - pi / 2``) maps back to the
  true yaw, ``(cos alpha, -sin alpha)``, averaged over the objects. SMOKE supervises the
  orientation only through the corner L1 of ``B_i^ori``; in the CPU quickstart's 800
  iterations (with its earlier CenterNet neck) that does not learn the yaw, and adding this
  term lifts Car 2D AP40 about sevenfold (two seeds,
  ``benchmarks/results/quickstart_orientation_loss.md``).
- **Direct depth loss** (``loss_depth``; not in SMOKE or IPD3D, off by default): a loss
  on each object's relative depth ``z_pred / z_gt`` against 1, i.e. its absolute relative
  depth error ``|z_pred - z_gt| / z_gt`` with an L1 loss, averaged over the objects. SMOKE
  supervises the depth only through the corner L1 of ``B_i^loc``. On the CPU quickstart
  with its earlier CenterNet neck it does not lift Car 2D AP40 (two seeds,
  ``benchmarks/results/quickstart_arms.md``).
- **Front/back-symmetric orientation** (``symmetric_orientation``; not in SMOKE or IPD3D, off
  by default): for objects whose front and back look alike (the synthetic world's boxes), a
  yaw and the yaw turned by ``pi`` give the same box, yet SMOKE's corner L1 matches corners
  by index and charges the turned one the largest residual. With this switch the corner
  residual of ``B_i^ori`` is the smaller of ``B_i^ori``'s and that of ``B_i^ori`` turned by
  ``pi``, and ``loss_ori`` the smaller of the losses to ``t`` and ``-t``. On the CPU
  quickstart with its earlier CenterNet neck it does not lift Car 2D AP40 (two seeds,
  ``benchmarks/results/quickstart_arms.md``).
- **Multi-group refinement** (Table II, row 4; CBGS [24]): ``class_groups``
  splits the classes into groups, each with its own 1x1 classification conv
  (its classes' heatmap channels) and 1x1 regression conv (8 SMOKE channels, +1
  ORC) on the shared 3x3 branch features; an object is regressed by its
  group's conv, and the heatmap / regression losses are computed per group
  (each heatmap loss normalised by its group's positives; with ORC, each
  group's objects form their own normalisation sets of eq. (4)) and summed.

What ``D_i`` is (eq. (5)). SMOKE decodes three *disentangled* boxes per object,
each with one predicted group of parameters and the others from the ground
truth: ``B_i^loc`` (predicted depth + centre offset), ``B_i^dim`` (predicted
dimensions), ``B_i^ori`` (predicted orientation). The ORC residual of object
``i`` is the per-object value of the configured ``loss_bbox`` summed over the
8 corners x 3 coordinates of the three boxes; with SMOKE's
``L1Loss(loss_weight=1/300)``:

.. math::

    r_i = \frac{1}{300} \sum_{b \in \{loc, dim, ori\}} \sum_{k=1}^{8}
          \| C_k(B_i^b) - C_k(B_i^{gt}) \|_1

so ``sum_i r_i`` is exactly upstream's ``loss_bbox``, and ``loss_bbox``'s weight
sets the residual scale that ORC's ``w_i^2`` term is balanced against (the
unconstrained optimum is ``w_i = 1 + (mean r - r_i) / 2``). Eq. (5)'s ``1 / N``
makes the ORC regression loss a per-object mean where upstream's is a sum over
the batch's objects; ``loss_orc.loss_weight`` scales it. As upstream, ``B_i^loc`` is
moved to its bottom centre with the *predicted* height, and objects of
shift/scale-augmented images (``affine_aug``) get no regression loss; they are
left out of the ORC normalisation too.

Layout. Shared features as upstream (``cls_convs`` / ``conv_cls_prev``,
``reg_convs`` / ``conv_reg_prevs[0]``). Because the output channels of a 1x1
conv are independent, the per-group 1x1 convs are stored as the rows of
upstream's ``conv_cls`` (row ``c`` = class ``c``, owned by the group of ``c``)
and ``conv_regs[0]`` (channels ``[g * C, (g + 1) * C)`` = group ``g``,
``C = 8 + use_orc``). With ``class_groups=None`` and ``use_orc=False`` the module
tree, parameter names and shapes are upstream's: SMOKE checkpoints load as they
are. Outputs of :meth:`forward`: heatmap ``(B, num_classes, H, W)`` (sigmoid,
clamped to [1e-4, 1 - 1e-4]); regression ``(B, G * C, H, W)`` with, per group,
``[depth offset, dx, dy, dims offsets (sigmoid - 0.5) x3, (sin, cos) normalised,
o (raw logit)]``.

Inference. Peaks and top-k as upstream (``test_cfg`` keys ``topk``,
``local_maximum_kernel`` are honoured, defaults 100 / 3 as upstream's hard-coded
values; ``topk`` is spelled as in ``GAC3DHead``, the older ``topK`` is a deprecated
alias); a peak is kept when its *classification* score exceeds
``test_cfg.score_thr`` (default upstream's 0.25) and its reported score is then
fused with ``m``. The threshold is on ``score_cls`` because eq. (4) only sees the
ratios of the ``m_i``: the common level of ``m`` is not fixed by training, and a
threshold on the fused score would drop a level-dependent share of detections.
"""
import math
import warnings
from typing import List, Optional, Sequence, Tuple

import torch
from mmdet.models.utils import gaussian_radius, gen_gaussian_target
from mmdet.models.utils.gaussian_target import (
    get_local_maximum,
    get_topk_from_heatmap,
    transpose_and_gather_feat,
)
from mmdet3d.models.dense_heads import SMOKEMono3DHead
from mmdet3d.registry import MODELS
from mmdet3d.utils import ConfigType, InstanceList, OptConfigType, OptInstanceList
from mmengine.structures import InstanceData
from torch import Tensor
from torch.nn import functional as F

from mono3d_plugins.geometry.keypoints import gravity_to_bottom_center

from .orc_loss import ORCLoss  # noqa: F401  (registers the default loss_orc)

#: CBGS' six nuScenes class groups (IPD3D's multi-group refinement default).
NUSCENES_CLASS_GROUPS = (('car', ), ('truck', 'construction_vehicle'), ('bus', 'trailer'),
                         ('barrier', ), ('motorcycle', 'bicycle'),
                         ('pedestrian', 'traffic_cone'))

#: SMOKECoder's regression layout: depth 1, centre offset 2, dims 3, orientation 2.
SMOKE_REG_CHANNELS = 8
#: Index of the ORC logit within a group's regression channels.
ORC_CHANNEL = SMOKE_REG_CHANNELS

#: Upstream SMOKE's head settings (``mmdet3d::_base_/models/smoke.py``) used as
#: defaults; any of them can be overridden by keyword.
SMOKE_HEAD_DEFAULTS = dict(
    stacked_convs=0, feat_channels=64, use_direction_classifier=False, diff_rad_by_sin=False,
    pred_attrs=False, pred_velo=False, dir_offset=0, strides=None,
    group_reg_dims=(SMOKE_REG_CHANNELS, ), cls_branch=(256, ), reg_branch=((256, ), ),
    num_attrs=0, bbox_code_size=7, dir_branch=(), attr_branch=(),
    loss_cls=dict(type='mmdet.GaussianFocalLoss', loss_weight=1.0),
    loss_bbox=dict(type='mmdet.L1Loss', reduction='sum', loss_weight=1 / 300),
    loss_dir=dict(type='mmdet.CrossEntropyLoss', use_sigmoid=False, loss_weight=1.0),
    loss_attr=None, conv_bias=True, dcn_on_last_conv=False)

_DISENTANGLED = ('dim', 'loc', 'ori')  # upstream's order of summation


def orientation_target(gt_yaws: Tensor, gt_locations: Tensor) -> Tensor:
    """The ``(s, c)`` that ``SMOKECoder._decode_orientation`` decodes to the true yaw.

    The decoder reads ``alpha = atan2(s, c) - pi / 2`` and returns
    ``yaw = alpha + atan(x / z)``, so the unit vector of the true observation angle
    ``alpha = yaw - atan(x / z)`` is ``(cos alpha, -sin alpha)``.

    Args:
        gt_yaws (Tensor): true yaws (N,) or (N, 1), camera frame (rad).
        gt_locations (Tensor): the objects' locations (N, 3), camera frame; only ``x / z``
            enters (the ray's azimuth, as in the decoder).

    Returns:
        Tensor: (N, 2) unit vectors ``(s, c)``.
    """
    rays = torch.atan(gt_locations[:, 0] / (gt_locations[:, 2] + 1e-7))
    alphas = gt_yaws.reshape(-1) - rays
    return torch.stack([alphas.cos(), -alphas.sin()], dim=1)


def resolve_class_groups(class_groups: Optional[Sequence[Sequence[str]]],
                         class_names: Optional[Sequence[str]],
                         num_classes: int) -> List[List[int]]:
    """Turn class groups given by name into lists of label indices.

    Args:
        class_groups: groups of class names, or None for one group of all classes.
        class_names: the head's classes in label order (the dataset's ``classes``).
        num_classes: number of classes of the head.

    Returns:
        list[list[int]]: label indices of every group, in the given order.

    Raises:
        ValueError: names missing from ``class_names``, an empty group, a class
            in no group or in several, or ``class_names`` absent / of the wrong
            length.
    """
    if class_groups is None:
        return [list(range(num_classes))]
    if class_names is None:
        raise ValueError('IPD3DHead: class_groups names classes, so class_names (the dataset '
                         "classes in label order) is needed; class_groups=None gives one group "
                         '(upstream SMOKE)')
    if len(class_names) != num_classes:
        raise ValueError(f'IPD3DHead: class_names has {len(class_names)} names but '
                         f'num_classes={num_classes}: {list(class_names)}')
    index = {name: i for i, name in enumerate(class_names)}
    groups = []
    for group in class_groups:
        if not group:
            raise ValueError(f'IPD3DHead: empty class group in class_groups {class_groups}')
        unknown = [name for name in group if name not in index]
        if unknown:
            raise ValueError(f'IPD3DHead: class group {list(group)} names classes that are not '
                             f'in class_names {list(class_names)}: {unknown}')
        groups.append([index[name] for name in group])
    members = [label for group in groups for label in group]
    missing = [class_names[i] for i in range(num_classes) if i not in members]
    repeated = sorted({class_names[i] for i in members if members.count(i) > 1})
    if missing or repeated:
        raise ValueError(f'IPD3DHead: every class must be in exactly one class group; '
                         f'in none: {missing}, in several: {repeated}')
    return groups


def resolve_topk_alias(test_cfg: OptConfigType) -> OptConfigType:
    """``test_cfg`` with the deprecated key ``topK`` renamed ``topk`` (with a warning).

    ``topk`` wins when both are given; a config without ``topK`` is returned as it is.
    """
    if not test_cfg or 'topK' not in test_cfg:
        return test_cfg
    warnings.warn("IPD3DHead: test_cfg key 'topK' is deprecated, use 'topk' (the spelling of "
                  'GAC3DHead)', DeprecationWarning, stacklevel=3)
    cfg = {key: value for key, value in test_cfg.items() if key != 'topK'}
    cfg.setdefault('topk', test_cfg['topK'])
    return cfg


@MODELS.register_module()
class IPD3DHead(SMOKEMono3DHead):
    """SMOKE head with IPD3D's ORC branch, enlarged positives and class groups.

    See the module docstring for the equations, ``D_i`` and the layout.

    Args:
        num_classes (int): number of classes.
        in_channels (int): channels of the input feature map (with upstream's
            ``stacked_convs=0`` it must equal ``feat_channels``).
        bbox_coder (dict): ``SMOKECoder`` config (per-class ``base_dims`` (l, h, w)
            and ``base_depth`` (mean, std); see :mod:`mono3d_plugins.ipd3d.priors`).
        dim_channel, ori_channel (Sequence[int]): dims / orientation channels
            within a group's regression (upstream's, defaults [3, 4, 5] / [6, 7]).
        class_names (Sequence[str], optional): classes in label order; needed to
            resolve ``class_groups``.
        class_groups (Sequence[Sequence[str]], optional): class groups by name;
            default :data:`NUSCENES_CLASS_GROUPS`; None = one group (upstream).
        use_orc (bool): add the ORC channel and train with ``loss_orc``.
            Default True.
        orc_score (bool): with ORC, report ``score_cls * sigmoid(o)`` at
            inference (else ``score_cls``). Default True.
        loss_orc (dict, optional): the ORC loss config; None means
            ``dict(type='ORCLoss')`` (``normalize='image'``, ``eps=1e-6``,
            ``loss_weight=1.0``).
        loss_ori (dict, optional): direct orientation loss config (e.g.
            ``dict(type='mmdet.L1Loss', loss_weight=1.0)``) on the normalised ``(s, c)``
            channels against ``(cos alpha, -sin alpha)``, summed over the two channels and
            averaged over the objects; reported as ``loss_ori``. Default None (off, as
            SMOKE and IPD3D).
        loss_depth (dict, optional): direct depth loss config (e.g.
            ``dict(type='mmdet.L1Loss', loss_weight=1.0)``) on ``z_pred / z_gt`` of the
            objects' ``B_i^loc`` against 1, averaged over the objects; reported as
            ``loss_depth``. Default None (off, as SMOKE and IPD3D).
        symmetric_orientation (bool): score the orientation box and ``loss_ori`` up to a
            turn by ``pi`` (see above). Default False (as SMOKE and IPD3D).
        gaussian_radius_scale (float): multiplies the CenterNet Gaussian radius
            (min IoU 0.7) of the GT heatmap. Default 1.0 (upstream).
        min_radius (int): lower bound of the radius. Default 0 (upstream).
        **kwargs: the other arguments of ``SMOKEMono3DHead`` /
            ``AnchorFreeMono3DHead``; missing ones take :data:`SMOKE_HEAD_DEFAULTS`.
    """

    def __init__(self,
                 num_classes: int,
                 in_channels: int,
                 bbox_coder: ConfigType,
                 dim_channel: Sequence[int] = (3, 4, 5),
                 ori_channel: Sequence[int] = (6, 7),
                 class_names: Optional[Sequence[str]] = None,
                 class_groups: Optional[Sequence[Sequence[str]]] = NUSCENES_CLASS_GROUPS,
                 use_orc: bool = True,
                 orc_score: bool = True,
                 loss_orc: OptConfigType = None,
                 loss_ori: OptConfigType = None,
                 loss_depth: OptConfigType = None,
                 symmetric_orientation: bool = False,
                 gaussian_radius_scale: float = 1.0,
                 min_radius: int = 0,
                 **kwargs) -> None:
        kwargs = {**SMOKE_HEAD_DEFAULTS, **kwargs}
        if (tuple(kwargs['group_reg_dims']) != (SMOKE_REG_CHANNELS, )
                or len(kwargs['reg_branch']) != 1):
            raise ValueError(
                'IPD3DHead keeps SMOKE\'s single regression branch of 8 channels (SMOKECoder '
                f'layout): group_reg_dims=(8,) and one reg_branch, got group_reg_dims='
                f'{kwargs["group_reg_dims"]}, reg_branch={kwargs["reg_branch"]}')
        if gaussian_radius_scale <= 0 or min_radius < 0:
            raise ValueError(f'IPD3DHead: need gaussian_radius_scale > 0 and min_radius >= 0, '
                             f'got {gaussian_radius_scale} and {min_radius}')
        groups = resolve_class_groups(class_groups, class_names, num_classes)
        reg_channels = SMOKE_REG_CHANNELS + int(use_orc)
        kwargs['group_reg_dims'] = (len(groups) * reg_channels, )
        super().__init__(num_classes, in_channels, list(dim_channel), list(ori_channel),
                         bbox_coder, **kwargs)
        self.class_groups = groups
        self.reg_channels = reg_channels
        self.use_orc = use_orc
        self.orc_score = orc_score
        self.loss_orc = MODELS.build(loss_orc or dict(type='ORCLoss')) if use_orc else None
        self.loss_ori = MODELS.build(loss_ori) if loss_ori is not None else None
        self.loss_depth = MODELS.build(loss_depth) if loss_depth is not None else None
        self.symmetric_orientation = bool(symmetric_orientation)
        self.gaussian_radius_scale = float(gaussian_radius_scale)
        self.min_radius = int(min_radius)
        self.test_cfg = resolve_topk_alias(self.test_cfg)
        label_to_group = torch.empty(num_classes, dtype=torch.long)
        for g, labels in enumerate(groups):
            label_to_group[labels] = g
        self.register_buffer('label_to_group', label_to_group, persistent=False)

    # ----------------------------------------------------------------- forward
    def forward_single(self, x: Tensor) -> Tuple[Tensor, Tensor]:
        """Heatmap ``(B, num_classes, H, W)`` and regression ``(B, G * C, H, W)``.

        Upstream's activations, applied in every group: heatmap sigmoid clamped
        to [1e-4, 1 - 1e-4], dims ``sigmoid - 0.5``, (sin, cos) L2-normalised; the
        ORC logit is left raw.
        """
        cls_score, bbox_pred = super(SMOKEMono3DHead, self).forward_single(x)[:2]
        cls_score = cls_score.sigmoid().clamp(min=1e-4, max=1 - 1e-4)
        b, _, h, w = bbox_pred.shape
        reg = bbox_pred.view(b, len(self.class_groups), self.reg_channels, h, w)
        reg[:, :, self.dim_channel] = reg[:, :, self.dim_channel].sigmoid() - 0.5
        reg[:, :, self.ori_channel] = F.normalize(reg[:, :, self.ori_channel], dim=2)
        return cls_score, bbox_pred

    def _gather_regression(self, pred_reg: Tensor, inds: Tensor, labels: Tensor) -> Tensor:
        """Regression of each object from its class group's channels.

        Args:
            pred_reg (Tensor): regression map, (B, G * C, H, W).
            inds (Tensor): flat feature-map index ``y * W + x`` per object, (B, K).
            labels (Tensor): class label per object, (B, K).

        Returns:
            Tensor: (B * K, C).
        """
        feats = transpose_and_gather_feat(pred_reg, inds)
        feats = feats.view(-1, len(self.class_groups), self.reg_channels)
        groups = self.label_to_group[labels.flatten().long()]
        return feats[torch.arange(feats.shape[0], device=feats.device), groups]

    @staticmethod
    def _cam_matrices(batch_img_metas: List[dict], like: Tensor) -> Tuple[Tensor, Tensor]:
        """Stack ``cam2img`` (B, 3|4, 3|4) and ``trans_mat`` (B, 3, 3) of the metas."""
        cam2imgs = torch.stack([like.new_tensor(meta['cam2img']) for meta in batch_img_metas])
        trans_mats = torch.stack([like.new_tensor(meta['trans_mat'])
                                  for meta in batch_img_metas])
        return cam2imgs, trans_mats

    # ----------------------------------------------------------------- targets
    def _radius(self, box_h: Tensor, box_w: Tensor) -> int:
        """Gaussian radius on the feature map for a 2D box of (h, w) feature pixels."""
        radius = gaussian_radius([box_h, box_w], min_overlap=0.7)
        return max(self.min_radius, int(self.gaussian_radius_scale * radius))

    def _center_heatmap(self, batch_gt_instances_3d: InstanceList,
                        batch_gt_instances: InstanceList, feat_shape: Tuple[int],
                        batch_img_metas: List[dict]) -> Tensor:
        """GT heatmap (B, num_classes, H, W) as upstream's, with :meth:`_radius`."""
        img_w = batch_img_metas[0]['pad_shape'][1]
        bs, _, feat_h, feat_w = feat_shape
        ratio = float(feat_w / img_w)
        heatmap = batch_gt_instances[0].bboxes.new_zeros([bs, self.num_classes, feat_h, feat_w])
        for b in range(bs):
            bboxes, labels = batch_gt_instances[b].bboxes, batch_gt_instances[b].labels
            centers = batch_gt_instances_3d[b].centers_2d * ratio
            for center, bbox, label in zip(centers, bboxes, labels):
                radius = self._radius((bbox[3] - bbox[1]) * ratio, (bbox[2] - bbox[0]) * ratio)
                gen_gaussian_target(heatmap[b, label], center.int().tolist(), radius)
        return heatmap

    def get_targets(self, batch_gt_instances_3d: InstanceList,
                    batch_gt_instances: InstanceList, feat_shape: Tuple[int],
                    batch_img_metas: List[dict]) -> Tuple[Tensor, int, dict]:
        """Upstream's targets; the heatmap is redrawn when the radius is not upstream's.

        Returns the same ``(heatmap (B, num_classes, H, W), avg_factor, dict)`` as
        :meth:`SMOKEMono3DHead.get_targets` (``avg_factor`` counts the heatmap's
        peaks, which the radius does not change).
        """
        heatmap, avg_factor, targets = super().get_targets(
            batch_gt_instances_3d, batch_gt_instances, feat_shape, batch_img_metas)
        if self.gaussian_radius_scale != 1.0 or self.min_radius > 0:
            heatmap = self._center_heatmap(batch_gt_instances_3d, batch_gt_instances,
                                           feat_shape, batch_img_metas)
        return heatmap, avg_factor, targets

    # ------------------------------------------------------------------- losses
    def get_predictions(self, labels_3d: Tensor, centers_2d: Tensor, gt_locations: Tensor,
                        gt_dimensions: Tensor, gt_orientations: Tensor, indices: Tensor,
                        batch_img_metas: List[dict], pred_reg: Tensor) -> dict:
        """Upstream's three disentangled boxes, each object regressed by its group.

        Args:
            labels_3d (Tensor): (B, K) labels (K = most objects in an image).
            centers_2d (Tensor): (B * K, 2) integer feature-map centres.
            gt_locations (Tensor): (B * K, 3) GT bottom centres.
            gt_dimensions (Tensor): (N, 3); gt_orientations (Tensor): (N, 1).
            indices (Tensor): (B * K,) bool, the N real objects.
            batch_img_metas (list[dict]): metas with ``cam2img``, ``trans_mat``,
                ``box_type_3d``.
            pred_reg (Tensor): (B, G * C, H, W).

        Returns:
            dict: ``ori`` / ``dim`` / ``loc``: boxes (N, 7) with only that group of
            parameters predicted (with ``symmetric_orientation`` also ``ori_turned``,
            ``ori`` turned by ``pi``); ``ori_vector``: the normalised ``(s, c)`` (N, 2); with
            ORC also ``orc``: logits ``o`` (N,).
        """
        width = pred_reg.shape[3]
        cam2imgs, trans_mats = self._cam_matrices(batch_img_metas, gt_locations)
        inds = (centers_2d[:, 1] * width + centers_2d[:, 0]).view(pred_reg.shape[0], -1)
        regression = self._gather_regression(pred_reg, inds, labels_3d)
        locations, dimensions, orientations = self.bbox_coder.decode(
            regression, centers_2d, labels_3d, cam2imgs, trans_mats, gt_locations)
        locations, dimensions = locations[indices], dimensions[indices]
        orientations, gt_locations = orientations[indices], gt_locations[indices]
        locations = gravity_to_bottom_center(locations, dimensions)  # upstream: predicted h
        encode = self.bbox_coder.encode
        preds = dict(ori=encode(gt_locations, gt_dimensions, orientations, batch_img_metas),
                     dim=encode(gt_locations, dimensions, gt_orientations, batch_img_metas),
                     loc=encode(locations, gt_dimensions, gt_orientations, batch_img_metas),
                     ori_vector=regression[indices][:, self.ori_channel])
        if self.symmetric_orientation:
            preds['ori_turned'] = encode(gt_locations, gt_dimensions, orientations + math.pi,
                                         batch_img_metas)
        if self.use_orc:
            preds['orc'] = regression[indices, ORC_CHANNEL]
        return preds

    def _corner_residuals(self, preds: dict, gt_corners: Tensor) -> dict:
        """Per-object corner residual (N,) of each disentangled box: the configured
        ``loss_bbox`` summed over the 8 corners x 3 coordinates; with
        ``symmetric_orientation`` the ``ori`` one is the smaller of ``B_i^ori``'s and
        ``B_i^ori`` turned by ``pi``'s."""
        def residual(boxes):
            return self.loss_bbox(boxes.corners, gt_corners,
                                  reduction_override='none').flatten(1).sum(1)
        residuals = {key: residual(preds[key]) for key in _DISENTANGLED}
        if self.symmetric_orientation:
            residuals['ori'] = torch.minimum(residuals['ori'], residual(preds['ori_turned']))
        return residuals

    def _loss_heatmap(self, heatmap: Tensor, target: Tensor) -> Tensor:
        """Focal loss summed over class groups, each averaged over its own peaks."""
        loss = 0
        for labels in self.class_groups:
            group_target = target[:, labels]
            loss = loss + self.loss_cls(heatmap[:, labels], group_target,
                                        avg_factor=max(1, group_target.eq(1).sum()))
        return loss

    def loss_by_feat(self,
                     cls_scores: List[Tensor],
                     bbox_preds: List[Tensor],
                     batch_gt_instances_3d: InstanceList,
                     batch_gt_instances: InstanceList,
                     batch_img_metas: List[dict],
                     batch_gt_instances_ignore: OptInstanceList = None) -> dict:
        """Heatmap and regression losses.

        Args:
            cls_scores (list[Tensor]): one heatmap (B, num_classes, H, W).
            bbox_preds (list[Tensor]): one regression map (B, G * C, H, W).
            batch_gt_instances_3d, batch_gt_instances, batch_img_metas: as
                :meth:`SMOKEMono3DHead.loss_by_feat`.
            batch_gt_instances_ignore: unused (as upstream).

        Returns:
            dict: ``loss_cls`` (summed over groups) and ``loss_bbox``: upstream's
            summed corner L1 of the three disentangled boxes, or with ORC
            ``sum_g ORCLoss(o, r, image)`` over each group's objects; with ``loss_ori``
            / ``loss_depth`` also ``loss_ori`` / ``loss_depth``. A batch without objects
            gives zero regression losses (upstream raises).
        """
        assert len(cls_scores) == len(bbox_preds) == 1
        heatmap, pred_reg = cls_scores[0], bbox_preds[0]
        if sum(len(inst.labels_3d) for inst in batch_gt_instances_3d) == 0:
            losses = dict(loss_cls=self._loss_heatmap(heatmap, torch.zeros_like(heatmap)),
                          loss_bbox=pred_reg.sum() * 0)
            for name in ('loss_ori', 'loss_depth'):
                if getattr(self, name) is not None:
                    losses[name] = pred_reg.sum() * 0
            return losses
        heatmap_target, _, targets = self.get_targets(
            batch_gt_instances_3d, batch_gt_instances, heatmap.shape, batch_img_metas)
        preds = self.get_predictions(
            labels_3d=targets['gt_labels_3d'], centers_2d=targets['gt_centers_2d'],
            gt_locations=targets['gt_locs'], gt_dimensions=targets['gt_dims'],
            gt_orientations=targets['gt_yaws'], indices=targets['indices'],
            batch_img_metas=batch_img_metas, pred_reg=pred_reg)
        reg_inds, gt_corners = targets['reg_indices'], targets['gt_cors']
        if self.use_orc or self.symmetric_orientation:
            residual = sum(self._corner_residuals(preds, gt_corners).values())
        if not self.use_orc and self.symmetric_orientation:
            loss_bbox = residual[reg_inds].sum()
        elif not self.use_orc:
            loss_bbox = sum(self.loss_bbox(preds[key].corners[reg_inds], gt_corners[reg_inds])
                            for key in _DISENTANGLED)
        else:
            labels_3d = targets['gt_labels_3d']
            image_ids = torch.arange(labels_3d.shape[0], device=labels_3d.device)
            image_ids = image_ids.repeat_interleave(labels_3d.shape[1])[targets['indices']]
            groups = self.label_to_group[labels_3d.flatten()[targets['indices']]]
            residual, conf = residual[reg_inds], preds['orc'][reg_inds]
            image_ids, groups = image_ids[reg_inds], groups[reg_inds]
            loss_bbox = sum(self.loss_orc(conf[groups == g], residual[groups == g],
                                          image_ids[groups == g])
                            for g in range(len(self.class_groups)))
        losses = dict(loss_cls=self._loss_heatmap(heatmap, heatmap_target), loss_bbox=loss_bbox)
        if self.loss_ori is not None:
            target = orientation_target(targets['gt_yaws'], gt_locations=targets['gt_locs'][
                targets['indices']])
            vector, target = preds['ori_vector'][reg_inds], target[reg_inds]
            if self.symmetric_orientation:
                error = torch.minimum(
                    self.loss_ori(vector, target, reduction_override='none').sum(1),
                    self.loss_ori(vector, -target, reduction_override='none').sum(1))
                losses['loss_ori'] = error.sum() / max(1, int(reg_inds.sum()))
            else:
                losses['loss_ori'] = self.loss_ori(vector, target,
                                                   avg_factor=max(1, int(reg_inds.sum())))
        if self.loss_depth is not None:
            gt_depths = targets['gt_locs'][targets['indices']][reg_inds, 2]
            relative = preds['loc'].tensor[reg_inds, 2] / gt_depths
            losses['loss_depth'] = self.loss_depth(relative, torch.ones_like(relative),
                                                   avg_factor=max(1, int(reg_inds.sum())))
        return losses

    # --------------------------------------------------------------- inference
    def _decode_heatmap(self,
                        cls_score: Tensor,
                        reg_pred: Tensor,
                        batch_img_metas: List[dict],
                        cam2imgs: Tensor,
                        trans_mats: Tensor,
                        topk: int = 100,
                        kernel: int = 3) -> Tuple[Tensor, Tensor, Tensor, Optional[Tensor]]:
        """Top-k peaks decoded as upstream, each with its group's regression.

        Returns:
            tuple: boxes (B, k, bbox_code_size), classification scores (B, k),
            labels (B, k) and, with ORC, ``m = sigmoid(o)`` (B, k) (else None).
        """
        bs = cls_score.shape[0]
        heat = get_local_maximum(cls_score, kernel=kernel)
        scores, inds, labels, ys, xs = get_topk_from_heatmap(heat, k=topk)
        regression = self._gather_regression(reg_pred, inds, labels)
        points = torch.cat([xs.view(-1, 1), ys.view(-1, 1).float()], dim=1)
        locations, dimensions, orientations = self.bbox_coder.decode(
            regression, points, labels, cam2imgs, trans_mats)
        bboxes = torch.cat((locations, dimensions, orientations), dim=1)
        conf = regression[:, ORC_CHANNEL].sigmoid().view(bs, -1) if self.use_orc else None
        return bboxes.view(bs, -1, self.bbox_code_size), scores, labels, conf

    def predict_by_feat(self,
                        cls_scores: List[Tensor],
                        bbox_preds: List[Tensor],
                        batch_img_metas: Optional[List[dict]] = None,
                        rescale: bool = None) -> InstanceList:
        """3D detections per image: ``bboxes_3d``, ``labels_3d``, ``scores_3d``.

        A peak is kept when ``score_cls > test_cfg.score_thr`` (default 0.25);
        ``scores_3d = score_cls * m`` with ORC and ``orc_score``, else ``score_cls``.
        """
        assert len(cls_scores) == len(bbox_preds) == 1
        cfg = self.test_cfg or {}
        cam2imgs, trans_mats = self._cam_matrices(batch_img_metas, cls_scores[0])
        bboxes, scores, labels, conf = self._decode_heatmap(
            cls_scores[0], bbox_preds[0], batch_img_metas, cam2imgs, trans_mats,
            topk=cfg.get('topk', 100), kernel=cfg.get('local_maximum_kernel', 3))
        fused = scores * conf if self.use_orc and self.orc_score else scores
        results = []
        for i, meta in enumerate(batch_img_metas):
            keep = scores[i] > cfg.get('score_thr', 0.25)
            result = InstanceData()
            result.bboxes_3d = meta['box_type_3d'](bboxes[i][keep], box_dim=self.bbox_code_size,
                                                   origin=(0.5, 0.5, 0.5))
            result.labels_3d = labels[i][keep]
            result.scores_3d = fused[i][keep]
            results.append(result)
        return results
