"""HDCA: the Hierarchical Dual-Context Attention translation head of MonoVPR (paper Eqs. 1-3).

Shapes: ``B`` images, ``N`` objects of the whole batch (``img_inds`` (N,) says whose),
``D`` object channels, ``C`` context channels, pyramid levels (B, C_l, H_l, W_l).

1. Hierarchical context: the chosen pyramid levels are resized (bilinear) to the resolution
   of the coarsest of them, concatenated along channels and fused by a 1x1 conv -> ``X_F``
   (B, C, h, w).
2. GDA block (Fig. 3): two 1x1 convs split ``X_F`` into ``X_F1``, ``X_F2``;
   LDP: ``X_LDP = ConvBlock(X_F1)`` (3x3 conv, GroupNorm, GELU);
   GGP (Eqs. 1-2): ``x_s = MaxPool(X_F2)`` (adaptive max pool to ``gate_pool_size``, 1 =
   global), ``x_v = Var_hw(X_F2)`` (each channel's variance over the map),
   ``G = Up(GELU(Conv1x1(alpha x_s + beta x_v)))`` (alpha, beta learnable scalars, bilinear
   upsampling to (h, w)), ``X_GGP = X_F2 * G``;
   ``X_F* = Conv1x1(X_LDP + X_GGP)``. ``gda='ldp'`` / ``'ggp'`` keep one path (Table 4),
   ``gda='none'`` uses ``X_F* = X_F``.
3. Dual-context fusion (Eq. 3): ``X_rel`` = multi-head self-attention among the objects of
   the same image (an attention mask blocks pairs from different images, so no object sees
   another image's objects); ``X_ctx`` = cross-attention with the objects as queries and the
   ``h * w`` tokens of their own image's ``X_F*`` (plus a learned embedding of each token's
   normalised (x, y) position, our choice: the paper does not say how tokens know where they
   are) as keys and values; ``X~_t = X_o + lambda_rel * X_rel + lambda_ctx * X_ctx`` with
   channel-wise learnable scales (D,) initialised at ``layer_scale_init`` (BAAM's 1e-6).
4. Output: an MLP on ``X~_t`` gives ``(x, y, z, log sigma^2)`` (N, 4), camera frame, metres.

``with_relation=False`` / ``with_context=False`` drop one attention; with
``context_levels=(-1,)``, ``gda='none'`` and ``context_pool=(2, 4)`` (8 tokens of the top level)
the head is BAAM's bi-contextual attention, the baseline of Table 2.
"""
from typing import Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from mmcv.cnn import ConvModule
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn

from ..checks import check_choice

GDA_MODES = ('full', 'ldp', 'ggp', 'none')


class GatedDualPathAttention(nn.Module):
    """The GDA block (module docstring, step 2): X_F (B, C, h, w) -> X_F* (B, C, h, w)."""

    def __init__(self, channels: int, mode: str = 'full', gate_pool_size: int = 1,
                 norm_cfg: Optional[dict] = None) -> None:
        super().__init__()
        check_choice('GDA mode', mode, GDA_MODES)
        self.mode = mode
        self.gate_pool_size = gate_pool_size
        norm_cfg = norm_cfg or dict(type='GN', num_groups=min(32, channels))
        if mode in ('full', 'ldp'):
            self.split_ldp = nn.Conv2d(channels, channels, 1)
            self.ldp = ConvModule(channels, channels, 3, padding=1, norm_cfg=norm_cfg,
                                  act_cfg=dict(type='GELU'))
        if mode in ('full', 'ggp'):
            self.split_ggp = nn.Conv2d(channels, channels, 1)
            self.alpha = nn.Parameter(torch.ones(()))
            self.beta = nn.Parameter(torch.ones(()))
            self.gate_conv = nn.Conv2d(channels, channels, 1)
        if mode != 'none':
            self.out_conv = nn.Conv2d(channels, channels, 1)

    def gate(self, x: Tensor) -> Tensor:
        """Eq. 1: G_gate (B, C, h, w) from the GGP stream X_F2 (B, C, h, w)."""
        summary = F.adaptive_max_pool2d(x, self.gate_pool_size)
        variance = x.flatten(2).var(dim=2, unbiased=False)[..., None, None]
        gate = F.gelu(self.gate_conv(self.alpha * summary + self.beta * variance))
        return F.interpolate(gate, size=x.shape[-2:], mode='bilinear', align_corners=False)

    def forward(self, x: Tensor) -> Tensor:
        if self.mode == 'none':
            return x
        fused = 0
        if self.mode in ('full', 'ldp'):
            fused = fused + self.ldp(self.split_ldp(x))
        if self.mode in ('full', 'ggp'):
            stream = self.split_ggp(x)
            fused = fused + stream * self.gate(stream)  # Eq. 2
        return self.out_conv(fused)


@MODELS.register_module()
class HDCAHead(BaseModule):
    """Translation head of MonoVPR (module docstring: Eqs. 1-3).

    Args:
        in_channels: ``D``, channels of the object feature X_o.
        feat_channels: channels of each pyramid level (FPN: 256).
        context_channels: ``C`` of X_F / X_F*.
        context_levels: indices of the pyramid levels fused into the context.
        context_pool: optional (h, w): X_F* is average-pooled to this token grid (None: the
            coarsest chosen level's own size, the paper's).
        gda: 'full' (paper), 'ldp', 'ggp', 'none' (Table 4's ablations).
        gate_pool_size: output size of GGP's max pool (1: the global summary).
        with_relation / with_context: keep the inter-object / scene-object attention.
        num_heads: heads of both attentions.
        layer_scale_init: initial value of lambda_rel and lambda_ctx.
    """

    def __init__(self, in_channels: int = 256, feat_channels: int = 256,
                 context_channels: int = 256, context_levels: Sequence[int] = (0, 1, 2, 3),
                 context_pool: Optional[Tuple[int, int]] = None, gda: str = 'full',
                 gate_pool_size: int = 1, with_relation: bool = True, with_context: bool = True,
                 num_heads: int = 8, layer_scale_init: float = 1e-6,
                 init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        self.context_levels = tuple(context_levels)
        self.context_pool = tuple(context_pool) if context_pool is not None else None
        self.with_relation = with_relation
        self.with_context = with_context
        if with_context:
            self.level_fusion = nn.Conv2d(feat_channels * len(self.context_levels),
                                          context_channels, 1)
            self.gda = GatedDualPathAttention(context_channels, gda, gate_pool_size)
            self.token_position = nn.Linear(2, context_channels)
            self.context_attention = nn.MultiheadAttention(
                in_channels, num_heads, kdim=context_channels, vdim=context_channels,
                batch_first=True)
            self.lambda_ctx = nn.Parameter(torch.full((in_channels, ), layer_scale_init))
        if with_relation:
            self.relation_attention = nn.MultiheadAttention(in_channels, num_heads,
                                                            batch_first=True)
            self.lambda_rel = nn.Parameter(torch.full((in_channels, ), layer_scale_init))
        self.translation = nn.Sequential(
            nn.Linear(in_channels, in_channels), nn.ReLU(inplace=True),
            nn.Linear(in_channels, 4))

    def scene_context(self, feats: Sequence[Tensor]) -> Tensor:
        """Steps 1-2: pyramid levels -> X_F* (B, C, h, w)."""
        levels = [feats[i] for i in self.context_levels]
        size = min((f.shape[-2:] for f in levels), key=lambda s: s[0] * s[1])
        resized = [f if f.shape[-2:] == size else
                   F.interpolate(f, size=size, mode='bilinear', align_corners=False)
                   for f in levels]
        context = self.gda(self.level_fusion(torch.cat(resized, dim=1)))
        if self.context_pool is not None:
            context = F.adaptive_avg_pool2d(context, self.context_pool)
        return context

    def tokens(self, context: Tensor) -> Tensor:
        """X_F* (B, C, h, w) -> (B, h * w, C) tokens with their position embedding."""
        h, w = context.shape[-2:]
        ys = (torch.arange(h, device=context.device, dtype=context.dtype) + 0.5) / h
        xs = (torch.arange(w, device=context.device, dtype=context.dtype) + 0.5) / w
        grid = torch.stack(torch.meshgrid(xs, ys, indexing='xy'), dim=-1).view(h * w, 2)
        return context.flatten(2).transpose(1, 2) + self.token_position(grid)

    def forward(self, obj_feats: Tensor, img_inds: Tensor, feats: Sequence[Tensor]) -> dict:
        """X_o (N, D), img_inds (N,) long, pyramid levels -> dict(translation (N, 3),
        log_var (N,) = log sigma^2 of z, enhanced X~_t (N, D))."""
        enhanced = obj_feats
        if obj_feats.shape[0] > 0:
            queries = obj_feats.unsqueeze(0)  # one sequence of all objects, masked per image
            if self.with_relation:
                other_image = img_inds[:, None] != img_inds[None, :]  # True: blocked
                relation = self.relation_attention(queries, queries, queries,
                                                   attn_mask=other_image,
                                                   need_weights=False)[0][0]
                enhanced = enhanced + self.lambda_rel * relation
            if self.with_context:
                tokens = self.tokens(self.scene_context(feats))  # (B, T, C)
                num_imgs, num_tokens = tokens.shape[:2]
                token_img = torch.arange(num_imgs, device=tokens.device).repeat_interleave(
                    num_tokens)
                other_image = img_inds[:, None] != token_img[None, :]
                keys = tokens.reshape(1, num_imgs * num_tokens, -1)
                context = self.context_attention(queries, keys, keys, attn_mask=other_image,
                                                 need_weights=False)[0][0]
                enhanced = enhanced + self.lambda_ctx * context
        out = self.translation(enhanced)
        return dict(translation=out[:, :3], log_var=out[:, 3], enhanced=enhanced)
