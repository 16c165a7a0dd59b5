r"""Feature expansion (ImVoxelGNet, Xu et al. 2025, section "Feature expansion", Fig. 2 (d)-(f)).

A voxel projects to one point of the stride-4 feature map ``F_t`` and takes the feature of
the pixel it lands on; rounding and small pose errors make that pixel slightly wrong and
leave most pixels unused. The paper replaces the sampled feature by a weighted average of
the projected pixel and its neighbours, i.e. it convolves ``F_t`` with a 3x3 kernel
``w`` *before* back-projection (one kernel per channel, applied to every channel ``c``):

    F'_t[c, y, x] = sum_{dy, dx in {-1, 0, 1}} w_c[dy, dx] F_t[c, y + dy, x + dx]

Modes (paper Table 2, group a):

- ``'none'``: ``F' = F`` (the ImVoxelNet baseline; no parameters, the input is returned).
- ``'fixed4'`` (a1): centre 1/2, the 4 edge neighbours 1/8 each, corners 0.
- ``'fixed8'`` (a2): centre 1/2, the 8 neighbours 1/16 each.
- ``'learnable8'`` (a3, the paper's choice): a learnable 3x3 kernel initialised from
  ``'fixed8'`` (default) or ``'fixed4'``; ``shared=False`` (default) learns one kernel per
  channel (depthwise, ``9 C`` parameters: 2304 for ``C = 256``), ``shared=True`` one kernel
  for all channels (9 parameters). No bias: the fixed kernels sum to 1, a weighted average.

Shapes: ``(N, C, H, W) -> (N, C, H, W)``. Borders: ``padding_mode='zeros'`` (default, a plain
convolution, as the paper describes it) or ``'replicate'`` (border pixels keep the kernel's
full weight, so a constant map stays constant).
"""
from typing import Optional

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from ..checks import check_choice

MODES = ('none', 'fixed4', 'fixed8', 'learnable8')
FIXED_KERNELS = {
    'fixed4': ((0.0, 1 / 8, 0.0), (1 / 8, 1 / 2, 1 / 8), (0.0, 1 / 8, 0.0)),
    'fixed8': ((1 / 16, 1 / 16, 1 / 16), (1 / 16, 1 / 2, 1 / 16), (1 / 16, 1 / 16, 1 / 16)),
}
PADDING_MODES = ('zeros', 'replicate')


@MODELS.register_module()
class FeatureExpansion(BaseModule):
    """Neighbourhood expansion of the 2D feature map used for back-projection.

    Args:
        channels: ``C`` of the feature map (FPN ``out_channels``, 256 in the paper).
        mode: ``'none'``, ``'fixed4'``, ``'fixed8'`` or ``'learnable8'`` (module docstring).
        init: for ``'learnable8'``: the fixed kernel it starts from, ``'fixed8'`` or
            ``'fixed4'``.
        shared: for ``'learnable8'``: one kernel for all channels instead of one per channel.
        padding_mode: ``'zeros'`` or ``'replicate'``.
        init_cfg: mmengine's; the kernel is set here and ``init_weights`` keeps it.
    """

    def __init__(self, channels: int, mode: str = 'learnable8', init: str = 'fixed8',
                 shared: bool = False, padding_mode: str = 'zeros',
                 init_cfg: Optional[dict] = None):
        super().__init__(init_cfg=init_cfg)
        check_choice('mode', mode, MODES, 'FeatureExpansion')
        check_choice('init', init, FIXED_KERNELS, 'FeatureExpansion')
        check_choice('padding_mode', padding_mode, PADDING_MODES, 'FeatureExpansion')
        if int(channels) < 1:
            raise ValueError(f'FeatureExpansion: channels must be positive, got {channels}')
        self.channels = int(channels)
        self.mode = mode
        self.shared = bool(shared)
        self.padding_mode = padding_mode
        if mode in FIXED_KERNELS:
            self.register_buffer('kernel', torch.tensor(FIXED_KERNELS[mode]).view(1, 1, 3, 3))
        elif mode == 'learnable8':
            start = torch.tensor(FIXED_KERNELS[init]).view(1, 1, 3, 3)
            self.kernel = nn.Parameter(start if shared else start.repeat(self.channels, 1, 1, 1))

    def extra_repr(self) -> str:
        return (f'channels={self.channels}, mode={self.mode!r}, shared={self.shared}, '
                f'padding_mode={self.padding_mode!r}')

    def forward(self, features: Tensor) -> Tensor:
        """``(N, C, H, W) -> (N, C, H, W)``: the depthwise 3x3 convolution with ``kernel``."""
        if self.mode == 'none':
            return features
        if features.ndim != 4 or features.shape[1] != self.channels:
            raise ValueError(f'FeatureExpansion: expected (N, {self.channels}, H, W) features, '
                             f'got {tuple(features.shape)}')
        weight = self.kernel.to(features.dtype).expand(self.channels, 1, 3, 3)
        if self.padding_mode == 'replicate':
            return F.conv2d(F.pad(features, (1, 1, 1, 1), mode='replicate'), weight,
                            groups=self.channels)
        return F.conv2d(features, weight, padding=1, groups=self.channels)
