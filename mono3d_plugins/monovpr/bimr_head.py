"""BIMR: the Bounded Iterative Mesh Refiner of MonoVPR (paper Eqs. 4-10).

Shapes: ``N`` objects, ``D`` object-feature channels, ``K`` basis shapes, ``V`` mesh vertices.

* Eq. 4, feature enhancement: ``L`` layers
  ``X^(l+1) = LayerNorm(X^(l) + MHA(Q = X^(l), K = E, V = E))`` over ``num_concepts``
  learnable shape-concept embeddings ``E`` (num_concepts, D); ``X* = X^(L)`` (N, D).
* Eqs. 5-6, template branch: ``W_V = softmax(Linear(X*))`` (N, K) and
  ``M_base = M_s + W_V . V`` (N, V, 3), with the template ``M_s`` (V, 3) and the deformable
  basis ``V`` (K, V, 3) of the shape-basis file (buffers: they are data, not parameters).
* Eqs. 7-9, offset branch: ``O(0) = MLP(X*)``; for t = 1..T a shared MLP gives
  ``dO(t) = MLP([X*; O(t-1)])`` and ``O(t) = O(t-1) + 0.5 tanh(dO(t))``, so each iteration
  moves every coordinate by less than ``offset_bound`` = 0.5 (the paper's bound).
* Eq. 10: ``M_final = w1 M_base + w2 O(T)`` with learnable scalars ``w1``, ``w2`` (initialised
  at 1; ``learnable_fusion=False`` keeps them at 1, the paper's Table 7 "fixed weights").

Eq. 5's softmax keeps ``W_V`` on the simplex, so ``M_base`` lies in the convex hull of
``M_s + V_k``: right for a basis of the CAD models' deviations from their mean (BAAM's 79
models), too narrow for a PCA basis (directions used with either sign);
``basis_weighting='linear'`` drops the softmax for such a basis (an option, not the paper's).

``num_iters=0`` keeps the single unbounded offset ``O(0)``; ``with_offsets=False`` drops the
offset branch (``M_final = w1 M_base``), which is the single-step template deformation of the
BAAM baseline (Table 2's "Baseline" shape stream).
The paper's module is ~0.93 M parameters; :func:`count_parameters` reports ours
(``tests/monovpr/test_bimr_head.py`` prints it at the defaults with the 1352-vertex mesh).
"""
from typing import Optional

import torch
from mmdet3d.registry import MODELS
from mmengine.model import BaseModule
from torch import Tensor, nn


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def _mlp(in_dim: int, hidden: int, out_dim: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(inplace=True),
                         nn.Linear(hidden, out_dim))


@MODELS.register_module()
class BIMRHead(BaseModule):
    """Shape head of MonoVPR (module docstring: Eqs. 4-10).

    Args:
        in_channels: ``D``, channels of the object feature X_o.
        template: ``M_s`` (V, 3), metres, object frame.
        basis: ``V`` (K, V, 3), the deformable shape basis.
        num_mha_layers: ``L`` of Eq. 4 (ours: 2; the paper does not give it).
        num_concepts: number of shape-concept embeddings ``E`` (ours: 16).
        num_heads: attention heads of Eq. 4.
        num_iters: ``T`` of Eq. 9 (paper: 3, Table 3).
        offset_hidden: hidden width of the O(0) and dO MLPs (ours: 64, which puts the head
            at ~0.9 M parameters for a 1352-vertex mesh and D = 128, the paper's size).
        offset_bound: the factor before tanh in Eq. 9 (paper: 0.5).
        learnable_fusion: learn ``w1``, ``w2`` of Eq. 10 (paper), else fix both at 1.
        with_offsets: build the offset branch (Eqs. 7-9); False is the baseline.
        basis_weighting: 'softmax' (Eq. 5, the paper) or 'linear' (``W_V = Linear(X*)``).
    """

    def __init__(self, in_channels: int, template: Tensor, basis: Tensor,
                 num_mha_layers: int = 2, num_concepts: int = 16, num_heads: int = 4,
                 num_iters: int = 3, offset_hidden: int = 64, offset_bound: float = 0.5,
                 learnable_fusion: bool = True, with_offsets: bool = True,
                 basis_weighting: str = 'softmax', init_cfg: Optional[dict] = None) -> None:
        super().__init__(init_cfg=init_cfg)
        template = torch.as_tensor(template, dtype=torch.float32)
        basis = torch.as_tensor(basis, dtype=torch.float32)
        if template.ndim != 2 or template.shape[1] != 3:
            raise ValueError(f'BIMRHead: template must be (V, 3), got {tuple(template.shape)}')
        if basis.ndim != 3 or basis.shape[1:] != template.shape:
            raise ValueError(f'BIMRHead: basis must be (K, {template.shape[0]}, 3), '
                             f'got {tuple(basis.shape)}')
        if basis_weighting not in ('softmax', 'linear'):
            raise ValueError(f"BIMRHead: basis_weighting must be 'softmax' or 'linear', "
                             f'got {basis_weighting!r}')
        self.basis_weighting = basis_weighting
        if num_iters < 0:
            raise ValueError(f'BIMRHead: num_iters must be >= 0, got {num_iters}')
        self.register_buffer('template', template)
        self.register_buffer('basis', basis)
        self.num_vertices = template.shape[0]
        self.num_iters = num_iters
        self.offset_bound = offset_bound
        self.concepts = nn.Parameter(torch.randn(num_concepts, in_channels) * 0.02)
        self.attentions = nn.ModuleList(
            nn.MultiheadAttention(in_channels, num_heads, batch_first=True)
            for _ in range(num_mha_layers))
        self.norms = nn.ModuleList(nn.LayerNorm(in_channels) for _ in range(num_mha_layers))
        self.basis_weights = nn.Linear(in_channels, basis.shape[0])
        coords = 3 * self.num_vertices
        self.with_offsets = with_offsets
        if with_offsets:
            self.initial_offset = _mlp(in_channels, offset_hidden, coords)
            self.offset_update = _mlp(in_channels + coords, offset_hidden, coords)
        fusion = torch.ones(2)
        self.fusion = nn.Parameter(fusion) if learnable_fusion else None
        if not learnable_fusion:
            self.register_buffer('fixed_fusion', fusion)

    @property
    def fusion_weights(self) -> Tensor:
        """(2,) ``(w1, w2)`` of Eq. 10."""
        return self.fusion if self.fusion is not None else self.fixed_fusion

    def enhance(self, feats: Tensor) -> Tensor:
        """Eq. 4: (N, D) -> X* (N, D); each object queries the concepts on its own."""
        x = feats.unsqueeze(1)  # (N, 1, D): one query per object
        concepts = self.concepts.unsqueeze(0).expand(feats.shape[0], -1, -1)
        for attention, norm in zip(self.attentions, self.norms):
            x = norm(x + attention(x, concepts, concepts, need_weights=False)[0])
        return x.squeeze(1)

    def offsets(self, feats: Tensor) -> list:
        """Eqs. 7-9: ``[O(0), ..., O(T)]``, each (N, V, 3), from X* (N, D)."""
        offset = self.initial_offset(feats)
        history = [offset]
        for _ in range(self.num_iters):
            delta = self.offset_update(torch.cat([feats, offset], dim=1))
            offset = offset + self.offset_bound * torch.tanh(delta)
            history.append(offset)
        return [o.view(-1, self.num_vertices, 3) for o in history]

    def forward(self, feats: Tensor) -> dict:
        """X_o (N, D) -> dict(vertices=M_final (N, V, 3), base=M_base (N, V, 3),
        basis_weights=W_V (N, K), offsets=[O(0)..O(T)] (each (N, V, 3); empty without the
        offset branch))."""
        enhanced = self.enhance(feats)
        weights = self.basis_weights(enhanced)
        if self.basis_weighting == 'softmax':
            weights = weights.softmax(dim=-1)
        base = self.template + torch.einsum('nk,kvc->nvc', weights, self.basis)
        w1, w2 = self.fusion_weights
        if not self.with_offsets:
            return dict(vertices=w1 * base, base=base, basis_weights=weights, offsets=[])
        offsets = self.offsets(enhanced)
        return dict(vertices=w1 * base + w2 * offsets[-1], base=base, basis_weights=weights,
                    offsets=offsets)
