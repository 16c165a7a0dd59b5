"""``DepthGuidance``: the guidance of GAC3D's depth-adaptive heads (Sec. 5.2, 5.3, Table 11.1).

Three modes give a (B, 1, h, w) guidance at the feature resolution:

- ``'external'``: an external dense depth map per sample (``data_sample.depth_map``,
  packed by :class:`~mono3d_plugins.gac3d.depth_maps.PackGAC3DInputs`),
  downsampled to the feature stride, normalised ``(d - depth_mean) / depth_std``
  and passed through ``depth_net`` (Table 11.1 rows 72-78: 3x3 1->16, ReLU,
  3x3 16->32, ReLU, 3x3 32->64, ReLU, 1x1 64->1).
- ``'raw'``: the normalised downsampled map itself (no parameters).
- ``'e2e'``: an internal depth head on the features (rows 68-71: 3x3 C->64,
  ReLU, 1x1 64->1, sigmoid * ``max_depth``), normalised, then ``depth_net``
  (or used raw with ``use_depth_net=False``). The reference trains it only
  through the heads; ``loss_depth`` (ours) adds a masked L1 to LiDAR depth
  projected into the image (``data_sample.gt_depth_map``, from
  :class:`~mono3d_plugins.gac3d.depth_maps.ProjectLidarDepth`).

"Variant guidance" (Sec. 5.2.3): ``head_names=['hm', 'wh', ...]`` gives each
head its own ``depth_net`` on the shared normalised depth and ``guidance``
becomes ``{name: (B, 1, h, w)}``.

Choices the thesis leaves open (ours, each an option):

- Downsampling (``reduce``): ``'mean'`` (default) = average of the *valid*
  (> 0) pixels of each non-overlapping ``stride x stride`` cell; ``'min'`` =
  their minimum (nearest surface). A cell without a valid pixel is invalid:
  depth 0, ``valid`` False, and its normalised value is that of
  ``fill_invalid`` metres (default ``depth_mean``, i.e. 0 after
  normalisation: a neutral guidance value). Cell ``(i, j)`` covers input pixels
  ``[s*i, s*i + s) x [s*j, s*j + s)`` (stride-s convolutions' footprint).
- Stride (``stride=None``): the ratio of the batch input size
  (``batch_input_shape`` metainfo set by ``Det3DDataPreprocessor``, else the
  largest map) to the feature size; it must be the same integer on both axes.
  An explicit ``stride`` crops / zero-pads the maps to ``(h*s, w*s)``.
- Maps smaller than the batch input (the preprocessor pads images at the
  bottom / right) are zero-padded the same way; a map larger than the batch
  input, or of another size than its sample's ``img_shape``, is an error.
- Supervision: ``loss_depth`` (default ``None`` = the reference's unsupervised
  branch) is an mmdet loss called with a 0/1 weight of the valid cells and
  ``avg_factor`` = their number, i.e. the mean over all valid cells of the
  batch. A sample without ``gt_depth_map`` contributes nothing; a batch with
  none gives a zero loss that keeps the graph.
- ``depth_head``'s last bias starts at ``logit(depth_mean / max_depth)`` so
  the initial depth is about the data mean rather than 40 m.
"""
import math
import warnings
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from mono3d_plugins.geometry.intrinsics import sample_name

from ..checks import check_choice

DEPTH_MEAN = 30.837
DEPTH_STD = 19.993
MAX_DEPTH = 80.0
MODES = ('external', 'raw', 'e2e')
REDUCTIONS = ('mean', 'min')


def _as_map(value, name: str, key: str) -> Tensor:
    if not isinstance(value, (Tensor, np.ndarray)):
        raise TypeError(f'{name}: {key} must be a tensor (1, H, W), got {type(value).__name__}')
    tensor = torch.as_tensor(value)
    if tensor.dim() == 3 and tensor.shape[0] == 1:
        tensor = tensor[0]
    if tensor.dim() != 2:
        raise ValueError(f'{name}: {key} must be (1, H, W) or (H, W), got {tuple(tensor.shape)}')
    return tensor.float()


def stack_depth_maps(batch_data_samples: Sequence, key: str = 'depth_map',
                     required: bool = True,
                     device: Union[str, torch.device, None] = None) -> Tuple[Tensor, Tensor]:
    """Stack ``data_sample.<key>`` into (B, 1, H, W) at the batch input size.

    ``H, W`` = ``batch_input_shape`` (metainfo) when present, else the largest
    map. Each map must match its sample's ``img_shape`` (when known) and fit
    into the batch input; it is zero-padded at the bottom / right like the
    image. Non-finite and negative values become 0 (invalid) with a warning.

    Args:
        batch_data_samples: the batch's ``Det3DDataSample`` list.
        key: data field of the maps.
        required: raise if a sample lacks the map; else it gets zeros.
        device: target device (default: the maps').

    Returns:
        ``(maps, present)``: float32 (B, 1, H, W) metres (0 = invalid) and a
        (B,) bool tensor, True where the sample had a map.

    Raises:
        KeyError: ``required`` and a sample has no map (names its ``img_path``).
        ValueError: a map's size disagrees with ``img_shape`` / the batch input.
    """
    if not batch_data_samples:
        raise ValueError('stack_depth_maps needs at least one data sample')
    maps: List[Optional[Tensor]] = []
    for sample in batch_data_samples:
        name = sample_name(sample)
        value = sample.get(key, None) if hasattr(sample, 'get') else None
        if value is None:
            if required:
                raise KeyError(f'{name}: data sample has no {key!r} (load it with '
                               f'LoadDepthMap / ProjectLidarDepth and pack it with '
                               f'PackGAC3DInputs)')
            maps.append(None)
            continue
        depth = _as_map(value, name, key)
        img_shape = sample.metainfo.get('img_shape')
        if img_shape is not None and tuple(depth.shape) != tuple(img_shape[:2]):
            raise ValueError(f'{name}: {key} is {tuple(depth.shape)} but img_shape is '
                             f'{tuple(img_shape[:2])}')
        bad = ~torch.isfinite(depth) | (depth < 0)
        if bad.any():
            warnings.warn(f'{name}: {int(bad.sum())} non-finite or negative values in {key} '
                          'set to 0 (invalid)', stacklevel=2)
            depth = depth.masked_fill(bad, 0.0)
        maps.append(depth)
    shape = batch_data_samples[0].metainfo.get('batch_input_shape')
    if shape is None:
        present = [m for m in maps if m is not None]
        if not present:
            raise ValueError(f'no data sample has {key!r} and none has batch_input_shape')
        shape = (max(m.shape[0] for m in present), max(m.shape[1] for m in present))
    height, width = int(shape[0]), int(shape[1])
    ref = next((m for m in maps if m is not None), None)
    dev = device if device is not None else (ref.device if ref is not None else 'cpu')
    out = torch.zeros(len(maps), 1, height, width, device=dev)
    for i, (depth, sample) in enumerate(zip(maps, batch_data_samples)):
        if depth is None:
            continue
        if depth.shape[0] > height or depth.shape[1] > width:
            raise ValueError(f'{sample_name(sample)}: {key} is {tuple(depth.shape)}, larger '
                             f'than the batch input {(height, width)}')
        out[i, 0, :depth.shape[0], :depth.shape[1]] = depth.to(dev)
    present = torch.tensor([m is not None for m in maps], device=dev)
    return out, present


def downsample_depth(depth: Tensor, stride: int, reduce: str = 'mean') -> Tuple[Tensor, Tensor]:
    """Reduce (B, 1, H, W) depth over non-overlapping ``stride`` cells, ignoring 0 pixels.

    Returns ``(depth, valid)`` of shape (B, 1, H/stride, W/stride); cells
    without a valid pixel have depth 0 and ``valid`` False. ``reduce``:
    ``'mean'`` (average of the valid pixels) or ``'min'``.
    """
    check_choice('reduce', reduce, REDUCTIONS)
    stride = int(stride)
    if depth.shape[-2] % stride or depth.shape[-1] % stride:
        raise ValueError(f'depth size {tuple(depth.shape[-2:])} is not a multiple of the '
                         f'stride {stride}')
    valid_px = depth > 0
    if stride == 1:
        return depth * valid_px, valid_px
    count = F.avg_pool2d(valid_px.float(), stride, stride, divisor_override=1)
    valid = count > 0
    if reduce == 'mean':
        total = F.avg_pool2d(depth * valid_px, stride, stride, divisor_override=1)
        out = total / count.clamp(min=1)
    else:
        masked = depth.masked_fill(~valid_px, float('inf'))
        out = -F.max_pool2d(-masked, stride, stride)
        out = out.masked_fill(~valid, 0.0)
    return out, valid


def infer_stride(batch_data_samples: Optional[Sequence], feat_hw: Tuple[int, int],
                 input_hw: Optional[Tuple[int, int]] = None) -> int:
    """Stride = batch input size / feature size (``batch_input_shape``, else ``input_hw``).

    Raises ValueError when the ratio is not the same integer on both axes.
    """
    shape = None
    if batch_data_samples:
        meta = batch_data_samples[0].metainfo
        shape = meta.get('batch_input_shape') or meta.get('pad_shape') or meta.get('img_shape')
    if shape is None:
        shape = input_hw
    if shape is None:
        raise ValueError('cannot infer the feature stride: no batch_input_shape metainfo; '
                         'pass stride')
    (height, width), (h, w) = tuple(int(v) for v in shape[:2]), feat_hw
    if height % h or width % w or height // h != width // w:
        raise ValueError(f'cannot infer the feature stride: input {(height, width)} vs '
                         f'features {(h, w)} is not one integer ratio; pass stride')
    return height // h


def fit_to(maps: Tensor, height: int, width: int) -> Tensor:
    """Crop / zero-pad (B, 1, H, W) maps at the bottom / right to (height, width)."""
    maps = maps[..., :height, :width]
    pad_h, pad_w = height - maps.shape[-2], width - maps.shape[-1]
    if pad_h or pad_w:
        maps = F.pad(maps, (0, pad_w, 0, pad_h))
    return maps


def build_depth_net(channels: Sequence[int] = (16, 32, 64)) -> nn.Sequential:
    """GAC3D's ``depth_net``: 3x3 convs 1 -> c1 -> c2 -> c3 with ReLU, then 1x1 c3 -> 1."""
    layers, in_ch = [], 1
    for ch in channels:
        layers += [nn.Conv2d(in_ch, ch, 3, padding=1), nn.ReLU(inplace=True)]
        in_ch = ch
    layers.append(nn.Conv2d(in_ch, 1, 1))
    return nn.Sequential(*layers)


@MODELS.register_module()
class DepthGuidance(BaseModule):
    """Depth guidance of GAC3D's PAC heads (see the module docstring for the maths).

    Args:
        mode (str): ``'external'``, ``'raw'`` or ``'e2e'``.
        in_channels (int): Feature channels, ``'e2e'`` only (64: mmdet3d's
            ``DLANeck`` / SMOKE; the thesis table has 128 after its ``transfer``).
        head_channels (int): Hidden channels of ``depth_head`` (64).
        head_names (Sequence[str] | None): ``None``: one shared guidance;
            names: one ``depth_net`` per head, ``guidance`` is a dict.
        use_depth_net (bool | None): Pass the normalised depth through
            ``depth_net``; default True for ``'external'`` / ``'e2e'``, and
            must be False (the default) for ``'raw'``.
        depth_net_channels (Sequence[int]): (16, 32, 64) as in the thesis.
        depth_mean, depth_std (float): Normalisation (thesis: 30.837, 19.993).
        max_depth (float): Range of the e2e depth, ``sigmoid * max_depth`` (80 m).
        stride (int | None): Feature stride; ``None`` infers it.
        reduce (str): ``'mean'`` or ``'min'`` over each cell's valid pixels.
        fill_invalid (float | None): Depth (m) given to invalid cells before
            normalisation in the external / raw modes; ``None`` = ``depth_mean``.
        loss_depth (dict | None): e2e supervision, e.g.
            ``dict(type='mmdet.L1Loss', loss_weight=1.0)``; ``None`` = none.
        depth_key, gt_depth_key (str): Data sample fields of the maps.
        init_cfg (dict | None): mmengine init config.

    ``forward(feats, batch_data_samples)`` returns ``dict(guidance=(B, 1, h, w)
    or {name: (B, 1, h, w)}, depth=(B, 1, h, w) metres, valid=(B, 1, h, w)
    bool)``; ``loss(outputs, batch_data_samples)`` returns ``{'loss_depth': ...}``
    in supervised e2e mode, else ``{}``.
    """

    def __init__(self, mode: str = 'external', in_channels: int = 64, head_channels: int = 64,
                 head_names: Optional[Sequence[str]] = None,
                 use_depth_net: Optional[bool] = None,
                 depth_net_channels: Sequence[int] = (16, 32, 64),
                 depth_mean: float = DEPTH_MEAN, depth_std: float = DEPTH_STD,
                 max_depth: float = MAX_DEPTH, stride: Optional[int] = None,
                 reduce: str = 'mean', fill_invalid: Optional[float] = None,
                 loss_depth: Optional[dict] = None, depth_key: str = 'depth_map',
                 gt_depth_key: str = 'gt_depth_map', init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        check_choice('mode', mode, MODES)
        check_choice('reduce', reduce, REDUCTIONS)
        if not (depth_std > 0 and max_depth > 0):
            raise ValueError(f'depth_std and max_depth must be positive, got {depth_std}, '
                             f'{max_depth}')
        if stride is not None and not (isinstance(stride, int) and stride >= 1):
            raise ValueError(f'stride must be a positive int or None, got {stride!r}')
        if use_depth_net is None:
            use_depth_net = mode != 'raw'
        if mode == 'raw' and use_depth_net:
            raise ValueError("mode='raw' uses the normalised depth as guidance: "
                             "use_depth_net must be False (use mode='external')")
        if head_names is not None:
            head_names = list(head_names)
            if not use_depth_net:
                raise ValueError('head_names (variant guidance) gives one depth_net per head; '
                                 'it needs use_depth_net=True')
            if not head_names or len(set(head_names)) != len(head_names) or any(
                    not isinstance(n, str) or not n or '.' in n for n in head_names):
                raise ValueError(f'head_names must be distinct non-empty names without '
                                 f"'.', got {head_names!r}")
        if loss_depth is not None and mode != 'e2e':
            raise ValueError("loss_depth supervises the e2e depth head: needs mode='e2e'")
        self.mode = mode
        self.head_names = head_names
        self.use_depth_net = use_depth_net
        self.depth_mean = float(depth_mean)
        self.depth_std = float(depth_std)
        self.max_depth = float(max_depth)
        self.stride = stride
        self.reduce = reduce
        self.fill_invalid = self.depth_mean if fill_invalid is None else float(fill_invalid)
        self.depth_key = depth_key
        self.gt_depth_key = gt_depth_key
        if mode == 'e2e':
            self.depth_head = nn.Sequential(
                nn.Conv2d(in_channels, head_channels, 3, padding=1), nn.ReLU(inplace=True),
                nn.Conv2d(head_channels, 1, 1))
            prior = min(max(self.depth_mean / self.max_depth, 1e-3), 1 - 1e-3)
            nn.init.constant_(self.depth_head[-1].bias, math.log(prior / (1 - prior)))
        if use_depth_net:
            if head_names is None:
                self.depth_net = build_depth_net(depth_net_channels)
            else:
                self.depth_nets = nn.ModuleDict(
                    {name: build_depth_net(depth_net_channels) for name in head_names})
        self.loss_depth = MODELS.build(loss_depth) if loss_depth is not None else None

    def normalize(self, depth: Tensor) -> Tensor:
        """``(depth - depth_mean) / depth_std``."""
        return (depth - self.depth_mean) / self.depth_std

    def target_maps(self, batch_data_samples: Sequence, key: str, feat_hw: Tuple[int, int],
                    required: bool, device) -> Tuple[Tensor, Tensor, Tensor]:
        """Stacked maps of ``key`` reduced to ``feat_hw``: (depth, valid, present)."""
        maps, present = stack_depth_maps(batch_data_samples, key, required, device)
        stride = self.stride or infer_stride(None, feat_hw, tuple(maps.shape[-2:]))
        maps = fit_to(maps, feat_hw[0] * stride, feat_hw[1] * stride)
        depth, valid = downsample_depth(maps, stride, self.reduce)
        return depth, valid, present

    def forward(self, feats: Tensor, batch_data_samples: Optional[Sequence] = None) -> dict:
        """Guidance and depth at the resolution of ``feats`` (B, C, h, w); see the class doc."""
        if feats.dim() != 4:
            raise ValueError(f'feats must be (B, C, h, w), got {tuple(feats.shape)}')
        if self.mode == 'e2e':
            depth = self.depth_head(feats).sigmoid() * self.max_depth
            valid = torch.ones_like(depth, dtype=torch.bool)
            norm = self.normalize(depth)
        else:
            if not batch_data_samples:
                raise ValueError(f'mode={self.mode!r} reads {self.depth_key!r} from the data '
                                 'samples; got none')
            if len(batch_data_samples) != feats.shape[0]:
                raise ValueError(f'{len(batch_data_samples)} data samples for a batch of '
                                 f'{feats.shape[0]} features')
            depth, valid, _ = self.target_maps(batch_data_samples, self.depth_key,
                                               tuple(feats.shape[-2:]), True, feats.device)
            depth = depth.to(feats.dtype)
            norm = torch.where(valid, self.normalize(depth),
                               torch.full_like(depth, self.normalize(self.fill_invalid)))
        if not self.use_depth_net:
            guidance = norm
        elif self.head_names is None:
            guidance = self.depth_net(norm)
        else:
            guidance = {name: net(norm) for name, net in self.depth_nets.items()}
        return dict(guidance=guidance, depth=depth, valid=valid)

    def loss(self, outputs: dict, batch_data_samples: Sequence) -> Dict[str, Tensor]:
        """``{'loss_depth': masked loss}`` to ``gt_depth_map`` (supervised e2e), else ``{}``."""
        if self.loss_depth is None:
            return {}
        pred = outputs['depth']
        if len(batch_data_samples) != pred.shape[0]:
            raise ValueError(f'{len(batch_data_samples)} data samples for a batch of '
                             f'{pred.shape[0]} depth maps')
        if all(s.get(self.gt_depth_key, None) is None for s in batch_data_samples):
            return dict(loss_depth=pred.sum() * 0.0)
        target, valid, _ = self.target_maps(batch_data_samples, self.gt_depth_key,
                                            tuple(pred.shape[-2:]), False, pred.device)
        weight = valid.to(pred.dtype)
        loss = self.loss_depth(pred, target.to(pred.dtype), weight=weight,
                               avg_factor=weight.sum())
        return dict(loss_depth=loss)
