r"""``PRTFusionHead``: per-object depth from pseudo-LiDAR, RGB and tracklets (Jing et al., III).

For ``K`` objects, each seen in frames ``t, t-1, ..., t-n`` (frame index ``j = 0 .. n``, a
:class:`TrackletBatch`), the head computes

- ``R_t = Pool(F_RGB(I_t), b_t)`` (Eq. 1): RoIAlign (mmcv, through mmdet's
  ``SingleRoIExtractor``) of the backbone maps in the current box, then two fully connected
  layers -> ``(K, C_rgb)``;
- ``P'_{t-j} = H_t^-1 H_{t-j} P_{t-j}`` (Eq. 6): the pseudo-LiDAR patch of every frame
  (:class:`~mono3d_plugins.prt.PseudoLidarPatchEncoder`, Eq. 3) moved into the camera frame of
  ``t`` with the camera-to-global poses ``H`` (``geometry.poses``), all centred on one
  reference point (the compensated foreground centroid of the latest frame with a non-empty
  patch, normally ``t``) so that the patches keep their offsets;
- ``PL_{t-n->t} = G_TF(F_p(P'_t), ..., F_p(P'_{t-n}))`` (Eq. 7): each frame's feature plus a
  learned embedding of ``j`` through a shared MLP, then a masked pooling over the present
  frames (``'attention'``: softmax of a learned score; ``'max'``; ``'mean'``; with ``n = 0``
  the one frame's feature itself);
- ``PRT = G_PR(PL_{t-n->t}, R_t)`` (Eq. 5 / 8): an MLP on ``[PL, R, c / s]`` (``c`` the
  reference point, ``s`` the prior depth scale), then a linear layer to the depth residual
  ``delta`` and the log-uncertainty ``log sigma``.

Modes (``mode``): ``'rgb'`` (``R_t`` only, the RGB baseline of Table IV), ``'pl'`` (``PL_t``,
the pseudo-LiDAR baseline), ``'pr'`` (PR fusion, Eq. 5), ``'t'`` (T fusion over ``n``
previous frames, Eq. 7) and ``'prt'`` (Eq. 8). ``'rgb'``, ``'pl'`` and ``'pr'`` use the
current frame only (``n = 0``); ``'t'`` and ``'prt'`` need ``num_prev_frames = n >= 1``.

Depth: ``z = c_z + delta`` when the tracklet has a non-empty patch (pseudo-LiDAR modes), else
(and in ``'rgb'``) ``z = mu + s * delta`` with the prior ``depth_prior = (mu, s)``; the
uncertainty is ``sigma = exp(log sigma)`` (metres, the Laplace scale of ``UncertainL1Loss``:
``exp(-log sigma) |z - z*| + log sigma``).

Missing frames (a track's start, a frame without pose, a box not tracked there): their
``box_valid`` is False and they are left out of ``G_TF`` exactly: the encoder runs on the
present patches only and the pooling masks the others, so a tracklet whose previous frames are
all missing gives the same output as the ``n = 0`` input of the same head.

Choices where the paper is silent (each an option): the fusion MLPs (two layers of 256), the
temporal embedding and attention pooling, the residual-to-centroid depth, the reference point
as an input to ``G_PR``, ``box_geometry`` (appends ``log(f_y / h)``, ``log(f_x / w)`` and the
box centre's normalised image coordinates to ``R``; off by default: the paper pools only).
"""
import copy
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from mono3d_plugins.geometry import compose_poses, invert_pose

from ..checks import check_choice
from .pseudo_lidar_encoder import PatchBatch

__all__ = ['MODES', 'PRTFusionHead', 'TrackletBatch', 'ego_motion_compensation']

MODES = ('rgb', 'pl', 'pr', 't', 'prt')
TEMPORAL_POOLS = ('attention', 'max', 'mean')
RGB_MODES = ('rgb', 'pr', 'prt')
PL_MODES = ('pl', 'pr', 't', 'prt')
TEMPORAL_MODES = ('t', 'prt')
DEFAULT_PL_ENCODER = dict(type='PseudoLidarPatchEncoder')
DEFAULT_ROI_EXTRACTOR = dict(   # ResNet-50 C5 (the paper's CenterNet backbone)
    type='mmdet.SingleRoIExtractor',
    roi_layer=dict(type='RoIAlign', output_size=7, sampling_ratio=2, aligned=True),
    out_channels=2048, featmap_strides=[32])
DEFAULT_LOSS_DEPTH = dict(type='UncertainL1Loss', alpha=1.0, loss_weight=1.0)


@dataclass
class TrackletBatch:
    """Tracklets of ``K`` objects over ``T = n + 1`` frames ``t, t-1, ..., t-n`` (index ``j``).

    Attributes:
        depth: ``(B, T, H, W)`` dense depth of each sample's frames (metres; invalid <= 0).
        cam2img: ``(B, T, 3|4, 3|4)`` intrinsics of those frames.
        cam2global: ``(B, T, 4, 4)`` camera-to-global poses ``H`` (Eq. 6).
        boxes: ``(K, T, 4)`` 2D boxes ``(x1, y1, x2, y2)`` of each object in each frame, in
            the pixels of ``depth`` (and, for ``j = 0``, of the network input image).
        box_valid: ``(K, T)`` bool: the object is in frame ``j`` (frame present, posed and the
            object tracked there); column 0 (the current frame) should be all True.
        batch_idx: ``(K,)`` the sample of each object.
    """
    depth: Tensor
    cam2img: Tensor
    cam2global: Tensor
    boxes: Tensor
    box_valid: Tensor
    batch_idx: Tensor

    @property
    def num_frames(self) -> int:
        return self.depth.shape[1]

    def check(self) -> None:
        """Shapes agree (a ValueError naming the field otherwise)."""
        b, t = self.depth.shape[:2]
        k = len(self.batch_idx)
        expected = dict(cam2img=(b, t), cam2global=(b, t, 4, 4), boxes=(k, t, 4),
                        box_valid=(k, t))
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got[:len(shape)] != shape or (name == 'cam2img' and len(got) != 4):
                raise ValueError(f'TrackletBatch: {name} must be {shape} (+ matrix dims), got '
                                 f'{got} (depth {tuple(self.depth.shape)}, {k} objects)')

    def frames(self, count: int) -> 'TrackletBatch':
        """The first ``count`` frames (``t .. t-count+1``), padded with missing frames."""
        t = self.num_frames
        if count <= t:
            return TrackletBatch(self.depth[:, :count], self.cam2img[:, :count],
                                 self.cam2global[:, :count], self.boxes[:, :count],
                                 self.box_valid[:, :count], self.batch_idx)
        pad = count - t

        def repeat_last(x: Tensor, dim: int) -> Tensor:
            index = [slice(None)] * x.ndim
            index[dim] = slice(t - 1, t)
            reps = [1] * x.ndim
            reps[dim] = pad
            return torch.cat([x, x[tuple(index)].repeat(*reps)], dim)

        return TrackletBatch(
            torch.cat([self.depth, self.depth.new_zeros(self.depth.shape[0], pad,
                                                        *self.depth.shape[2:])], 1),
            repeat_last(self.cam2img, 1), repeat_last(self.cam2global, 1),
            repeat_last(self.boxes, 1),
            torch.cat([self.box_valid, self.box_valid.new_zeros(len(self.box_valid), pad)], 1),
            self.batch_idx)


def ego_motion_compensation(cam2global: Tensor) -> Tensor:
    """``H_t^-1 H_{t-j}`` of Eq. 6 for every frame: ``(B, T, 4, 4)`` -> ``(B, T, 4, 4)``.

    ``cam2global[:, 0]`` is ``H_t``; the result maps points of frame ``t-j`` into the camera
    frame of ``t`` (identity for ``j = 0``).
    """
    return compose_poses(invert_pose(cam2global[:, :1]), cam2global)


def _mlp(in_channels: int, channels: Sequence[int]) -> nn.Sequential:
    layers, last = [], in_channels
    for out in channels:
        layers += [nn.Linear(last, out), nn.ReLU(inplace=True)]
        last = out
    return nn.Sequential(*layers)


def _masked_softmax_pool(values: Tensor, scores: Tensor, mask: Tensor) -> Tensor:
    """``sum_j softmax_j(scores | mask) values_j``: ``(K, T, C)``, ``(K, T)``, ``(K, T)``."""
    scores = scores.masked_fill(~mask, float('-inf'))
    weights = torch.softmax(scores, -1).nan_to_num(0.0)      # rows without a frame -> 0
    return (weights[..., None] * values).sum(1)


@MODELS.register_module()
class PRTFusionHead(BaseModule):
    """PR / T / PRT fusion head (module docstring) with the Table IV baselines.

    Args:
        mode: one of :data:`MODES`.
        num_prev_frames: ``n`` (previous frames fused by ``'t'`` / ``'prt'``; must be 0 for
            the other modes).
        pl_encoder: a ``PseudoLidarPatchEncoder`` config (pseudo-LiDAR modes; default
            :data:`DEFAULT_PL_ENCODER`).
        roi_extractor: an mmdet RoI extractor config (RGB modes; default
            :data:`DEFAULT_ROI_EXTRACTOR`, RoIAlign 7 x 7 on a stride-32 2048-channel map).
        rgb_channels: width of the two fully connected layers after the RoI features.
        temporal_channels: width of ``G_TF``'s per-frame MLP (two layers).
        fused_channels: width of ``G_PR``'s two layers.
        temporal_pool: one of ``'attention'``, ``'max'``, ``'mean'``.
        box_geometry: append the box geometry to ``R`` (module docstring).
        depth_prior: ``(mu, s)`` metres.
        loss_depth: an uncertainty-aware loss called as ``loss(pred, target, log_sigma,
            weight=..., avg_factor=...)`` (default mmdet3d's ``UncertainL1Loss``,
            :data:`DEFAULT_LOSS_DEPTH`).
        init_cfg: as :class:`mmengine.model.BaseModule`.
    """

    def __init__(self, mode: str = 'prt', num_prev_frames: int = 1,
                 pl_encoder: Optional[dict] = None, roi_extractor: Optional[dict] = None,
                 rgb_channels: int = 256, temporal_channels: int = 256,
                 fused_channels: int = 256, temporal_pool: str = 'attention',
                 box_geometry: bool = False, depth_prior: Sequence[float] = (28.01, 16.32),
                 loss_depth: Optional[dict] = None, init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        pl_encoder = copy.deepcopy(pl_encoder or DEFAULT_PL_ENCODER)
        roi_extractor = copy.deepcopy(roi_extractor or DEFAULT_ROI_EXTRACTOR)
        loss_depth = copy.deepcopy(loss_depth or DEFAULT_LOSS_DEPTH)
        check_choice('mode', mode, MODES, 'PRTFusionHead')
        check_choice('temporal_pool', temporal_pool, TEMPORAL_POOLS, 'PRTFusionHead')
        if (mode in TEMPORAL_MODES) != (num_prev_frames >= 1) or num_prev_frames < 0:
            raise ValueError(f'PRTFusionHead: mode {mode!r} needs num_prev_frames '
                             f"{'>= 1' if mode in TEMPORAL_MODES else '= 0'}, got "
                             f'{num_prev_frames}')
        self.mode, self.num_prev_frames = mode, int(num_prev_frames)
        self.temporal_pool, self.box_geometry = temporal_pool, box_geometry
        self.depth_prior = (float(depth_prior[0]), float(depth_prior[1]))
        self.use_rgb, self.use_pl = mode in RGB_MODES, mode in PL_MODES
        fused_in = 0
        if self.use_rgb:
            self.roi_extractor = MODELS.build(roi_extractor)
            size = self.roi_extractor.roi_layers[0].output_size
            roi_in = self.roi_extractor.out_channels * size[0] * size[1]
            self.rgb_fc = _mlp(roi_in + (4 if box_geometry else 0), (rgb_channels, ) * 2)
            fused_in += rgb_channels
        if self.use_pl:
            self.pl_encoder = MODELS.build(pl_encoder)
            channels = self.pl_encoder.out_channels
            self.frame_embedding = nn.Embedding(self.num_prev_frames + 1, channels)
            self.temporal_mlp = _mlp(channels, (temporal_channels, ) * 2)
            attention = temporal_pool == 'attention' and self.num_prev_frames >= 1
            self.temporal_score = nn.Linear(temporal_channels, 1) if attention else None
            fused_in += temporal_channels + 3
        self.fusion_mlp = _mlp(fused_in, (fused_channels, ) * 2)
        self.output = nn.Linear(fused_channels, 2)
        self.loss_depth = MODELS.build(loss_depth)

    def init_weights(self) -> None:
        super().init_weights()
        nn.init.zeros_(self.output.weight)   # start at the reference / prior depth, sigma = 1
        nn.init.zeros_(self.output.bias)
        if self.use_pl:
            nn.init.zeros_(self.frame_embedding.weight)

    # -- branches -------------------------------------------------------------------------
    def rgb_features(self, feats: Sequence[Tensor], tracklets: TrackletBatch) -> Tensor:
        """``R_t`` (Eq. 1): ``(K, C_rgb)`` from the current boxes ``boxes[:, 0]``."""
        boxes = tracklets.boxes[:, 0]
        rois = torch.cat([tracklets.batch_idx[:, None].to(boxes.dtype), boxes], 1)
        roi_feats = self.roi_extractor(tuple(feats)[:self.roi_extractor.num_inputs], rois)
        flat = roi_feats.flatten(1)
        if self.box_geometry:
            flat = torch.cat([flat, self._box_geometry(tracklets)], 1)
        return self.rgb_fc(flat)

    @staticmethod
    def _box_geometry(tracklets: TrackletBatch) -> Tensor:
        """``(K, 4)``: ``log(f_y / h)``, ``log(f_x / w)``, ``(u_c - c_x) / f_x`` and
        ``(v_c - c_y) / f_y`` of the current boxes."""
        k = tracklets.cam2img[tracklets.batch_idx, 0]
        fx, fy, cx, cy = k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2]
        box = tracklets.boxes[:, 0]
        w = (box[:, 2] - box[:, 0]).clamp(min=1.0)
        h = (box[:, 3] - box[:, 1]).clamp(min=1.0)
        uc, vc = (box[:, 0] + box[:, 2]) / 2, (box[:, 1] + box[:, 3]) / 2
        return torch.stack([torch.log(fy / h), torch.log(fx / w), (uc - cx) / fx,
                            (vc - cy) / fy], 1)

    def compensated_patches(self, tracklets: TrackletBatch) -> Tuple[PatchBatch, Tensor]:
        """Patches of every (object, frame), moved into frame ``t`` (Eq. 6).

        Returns the :class:`PatchBatch` of ``K * T`` patches (object-major) with the missing
        frames' masks cleared, and the per-(object, frame) presence ``(K, T)`` (valid box and a
        non-empty patch).
        """
        b, t, h, w = tracklets.depth.shape
        k = len(tracklets.batch_idx)
        frame = torch.arange(t, device=tracklets.batch_idx.device)
        flat_idx = (tracklets.batch_idx[:, None] * t + frame[None]).flatten()
        patch = self.pl_encoder.patches(tracklets.depth.reshape(b * t, h, w),
                                        tracklets.cam2img.reshape(b * t,
                                                                  *tracklets.cam2img.shape[2:]),
                                        tracklets.boxes.reshape(k * t, 4), flat_idx)
        present = tracklets.box_valid.reshape(-1)
        fg = patch.foreground & present[:, None, None]
        relative = ego_motion_compensation(tracklets.cam2global)[tracklets.batch_idx]
        moved = PatchBatch(patch.points, patch.valid & present[:, None, None], fg).transformed(
            relative.reshape(k * t, 4, 4))
        return moved, (~moved.empty).reshape(k, t)

    def pl_features(self, tracklets: TrackletBatch) -> Tuple[Tensor, Tensor, Tensor]:
        """``PL_{t-n->t}`` (Eq. 7): features ``(K, C_tf)``, reference points ``(K, 3)`` and
        whether the tracklet had any non-empty patch ``(K,)``."""
        k, t = tracklets.box_valid.shape
        patch, present = self.compensated_patches(tracklets)
        centroids = patch.centroid().reshape(k, t, 3)
        has_any = present.any(1)
        first = present.to(torch.int8).argmax(1)                    # latest present frame
        reference = centroids[torch.arange(k, device=first.device), first]
        reference = torch.where(has_any[:, None], reference, torch.zeros_like(reference))
        keep = present.reshape(-1)
        channels = self.pl_encoder.out_channels
        feats = patch.points.new_zeros(k * t, channels)
        if keep.any():
            sel = torch.nonzero(keep).flatten()
            sub = PatchBatch(patch.points[sel], patch.valid[sel], patch.foreground[sel])
            feats = feats.index_put((sel, ), self.pl_encoder.encode(
                sub, reference.repeat_interleave(t, 0)[sel]))
        frame = torch.arange(t, device=feats.device)
        per_frame = self.temporal_mlp(feats.reshape(k, t, channels)
                                      + self.frame_embedding(frame)[None])
        if self.temporal_score is not None:
            fused = _masked_softmax_pool(per_frame, self.temporal_score(per_frame)[..., 0],
                                         present)
        elif self.temporal_pool == 'max':
            pooled = per_frame.masked_fill(~present[..., None], float('-inf')).amax(1)
            fused = torch.where(has_any[:, None], pooled, torch.zeros_like(pooled))
        else:
            weight = present.to(per_frame.dtype)[..., None]
            fused = (per_frame * weight).sum(1) / weight.sum(1).clamp(min=1)
        return fused, reference, has_any

    # -- head API -------------------------------------------------------------------------
    def forward(self, feats: Optional[Sequence[Tensor]],
                tracklets: TrackletBatch) -> Dict[str, Tensor]:
        """Per-object ``depth`` ``(K,)``, ``log_sigma`` ``(K,)`` and ``has_patch`` ``(K,)``.

        ``feats``: the backbone / neck maps of the current frame ``(B, C, h, w)`` (RGB
        modes; ignored otherwise). ``tracklets`` is cut or padded to ``n + 1`` frames.
        """
        tracklets.check()
        tracklets = tracklets.frames(self.num_prev_frames + 1)
        k = len(tracklets.batch_idx)
        parts, mu, scale = [], self.depth_prior[0], self.depth_prior[1]
        has_patch = torch.zeros(k, dtype=torch.bool, device=tracklets.depth.device)
        reference_z = tracklets.depth.new_full((k, ), mu)
        if self.use_pl:
            pl, reference, has_patch = self.pl_features(tracklets)
            parts += [pl, reference / scale]
            reference_z = torch.where(has_patch, reference[:, 2], reference_z)
        if self.use_rgb:
            if feats is None:
                raise ValueError(f'PRTFusionHead(mode={self.mode!r}) needs image features')
            parts.append(self.rgb_features(feats, tracklets))
        out = self.output(self.fusion_mlp(torch.cat(parts, 1)))
        delta, log_sigma = out[:, 0], out[:, 1]
        depth = reference_z + torch.where(has_patch, delta, scale * delta)
        return dict(depth=depth, log_sigma=log_sigma, has_patch=has_patch)

    def loss(self, feats: Optional[Sequence[Tensor]], tracklets: TrackletBatch,
             gt_depth: Tensor) -> Dict[str, Tensor]:
        """``loss_depth`` over the objects with a finite, positive ground truth ``(K,)``.

        Also logs ``num_objects`` and ``num_without_patch`` (pseudo-LiDAR modes).
        """
        out = self.forward(feats, tracklets)
        valid = torch.isfinite(gt_depth) & (gt_depth > 0)
        if valid.any():
            target = torch.where(valid, gt_depth, out['depth'].detach())
            loss = self.loss_depth(out['depth'], target, out['log_sigma'],
                                   weight=valid.to(out['depth'].dtype),
                                   avg_factor=int(valid.sum()))
        else:   # no object with a ground truth: a zero loss that keeps the graph
            loss = (out['depth'].sum() + out['log_sigma'].sum()) * 0
        losses = dict(loss_depth=loss, num_objects=valid.sum().to(loss.dtype))
        if self.use_pl:
            losses['num_without_patch'] = (~out['has_patch']).sum().to(loss.dtype)
        return losses

    def predict(self, feats: Optional[Sequence[Tensor]],
                tracklets: TrackletBatch) -> Tuple[Tensor, Tensor]:
        """Per-object depth ``(K,)`` and its uncertainty ``sigma = exp(log_sigma)`` ``(K,)``."""
        out = self.forward(feats, tracklets)
        return out['depth'], out['log_sigma'].exp()
