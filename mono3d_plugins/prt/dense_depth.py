r"""``DenseDepthSource``: the dense depth ``d = F_d(I)`` (PRT Eq. 2) of frames ``t .. t-n``.

Two sources, one output ``(B, T, H, W)`` (metres, camera ``z``; ``<= 0`` or non-finite =
no depth; ``T = n + 1``, index ``j`` = frame ``t - j``):

- **data** (``depth_net=None``, default): the maps the pipeline put into each data sample
  (``data_sample.depth_maps``, ``(T, H, W)``; the contract of
  :class:`~mono3d_plugins.prt.TrackletDataset`): read from files (``LoadTrackletDepth``: 16-bit
  PNG holding ``depth * 256`` as KITTI, or ``.npy`` metres), e.g. written offline by a depth
  network, or on the synthetic world the rendered depth with the configurable noise of
  ``AddDepthNoise`` (the noise level of the estimate is the knob). Samples whose maps differ
  in size are zero-padded (no depth) at the bottom / right, as the data preprocessor pads
  images.
- **network** (``depth_net`` = any MODELS module mapping images ``(N, 3, H, W)`` to depth
  ``(N, 1, H, W)``): run on the preprocessed images. With multi-frame inputs
  ``imgs`` ``(B, T, 3, H, W)`` every frame gets the network's depth; with ``(B, 3, H, W)``
  (the current frame only) frame ``t`` gets it and the previous frames keep the sample's
  ``depth_maps[1:]`` where present (e.g. the same network's cached outputs), else they have no
  depth (the head then treats them as missing). ``freeze_depth_net=True`` (default; the paper
  trains the depth network separately) runs it in eval mode without gradients.
"""
from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor

from mono3d_plugins.geometry import sample_name

__all__ = ['DenseDepthSource', 'stack_sample_depths']


def stack_sample_depths(data_samples: Sequence, key: str = 'depth_maps',
                        shape: Optional[Sequence[int]] = None) -> Tensor:
    """Stack ``data_sample.<key>`` ``(T, H_i, W_i)`` into ``(B, T, H, W)``, zero-padded.

    ``shape = (H, W)`` pads (never crops) to that size; default the largest map. Raises a
    KeyError / ValueError naming the sample for a missing key or a wrong shape.
    """
    maps = []
    for i, sample in enumerate(data_samples):
        if key not in sample:
            raise KeyError(f'{sample_name(sample.metainfo, i)}: the data sample has no {key!r} '
                           '(pack it with PackTrackletInputs, or configure a depth_net)')
        value = torch.as_tensor(sample.get(key))
        if value.ndim == 2:
            value = value[None]
        if value.ndim != 3:
            raise ValueError(f'{sample_name(sample.metainfo, i)}: {key} must be (T, H, W), '
                             f'got {tuple(value.shape)}')
        maps.append(value.float())
    if len({m.shape[0] for m in maps}) > 1:
        raise ValueError(f'{key}: the samples of a batch have different numbers of frames '
                         f'{[m.shape[0] for m in maps]}')
    height = max(m.shape[1] for m in maps) if shape is None else int(shape[0])
    width = max(m.shape[2] for m in maps) if shape is None else int(shape[1])
    out = []
    for i, m in enumerate(maps):
        if m.shape[1] > height or m.shape[2] > width:
            raise ValueError(f'{sample_name(data_samples[i].metainfo, i)}: {key} is '
                             f'{tuple(m.shape[1:])}, larger than the batch ({height}, {width})')
        out.append(F.pad(m, (0, width - m.shape[2], 0, height - m.shape[1])))
    return torch.stack(out)


@MODELS.register_module()
class DenseDepthSource(BaseModule):
    """Dense depth of every frame of a tracklet sample (module docstring).

    Args:
        depth_net: optional MODELS config of the depth network.
        freeze_depth_net: run ``depth_net`` frozen (eval mode, no gradients).
        key: the data-sample field of the maps.
        init_cfg: as :class:`mmengine.model.BaseModule`.
    """

    def __init__(self, depth_net: Optional[dict] = None, freeze_depth_net: bool = True,
                 key: str = 'depth_maps', init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.depth_net = MODELS.build(depth_net) if depth_net is not None else None
        self.freeze_depth_net, self.key = freeze_depth_net, key
        if self.depth_net is not None and freeze_depth_net:
            self.depth_net.requires_grad_(False)

    def train(self, mode: bool = True) -> 'DenseDepthSource':
        super().train(mode)
        if self.depth_net is not None and self.freeze_depth_net:
            self.depth_net.eval()
        return self

    def _network(self, imgs: Tensor) -> Tensor:
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.freeze_depth_net):
            depth = self.depth_net(imgs)
        if isinstance(depth, (tuple, list)):
            depth = depth[0]
        if depth.ndim != 4 or depth.shape[1] != 1 or depth.shape[0] != imgs.shape[0]:
            raise ValueError(f'DenseDepthSource: depth_net must map ({imgs.shape[0]}, 3, H, W) '
                             f'images to ({imgs.shape[0]}, 1, H, W) depth, got '
                             f'{tuple(depth.shape)}')
        if depth.shape[-2:] != imgs.shape[-2:]:
            depth = F.interpolate(depth, size=imgs.shape[-2:], mode='bilinear',
                                  align_corners=False)
        return depth[:, 0]

    def forward(self, batch_inputs: dict, data_samples: Sequence,
                num_frames: Optional[int] = None) -> Tensor:
        """``(B, T, H, W)`` depth; ``T`` from the data (or ``num_frames`` for a network on
        single-frame inputs without sample maps), ``(H, W)`` the batch input size."""
        if self.depth_net is None:
            return stack_sample_depths(data_samples, self.key)
        imgs = batch_inputs['imgs']
        if imgs.ndim == 5:
            b, t = imgs.shape[:2]
            return self._network(imgs.flatten(0, 1)).reshape(b, t, *imgs.shape[-2:])
        current = self._network(imgs)[:, None]
        if all(self.key in s for s in data_samples):
            cached = stack_sample_depths(data_samples, self.key, imgs.shape[-2:]).to(current)
            return torch.cat([current, cached[:, 1:]], 1)
        frames = 1 if num_frames is None else int(num_frames)
        return torch.cat([current, current.new_zeros(current.shape[0], frames - 1,
                                                     *current.shape[2:])], 1)
