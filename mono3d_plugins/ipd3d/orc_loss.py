r"""Object Reallocation Confidence (ORC) loss of IPD3D (paper Sec. III-C, eq. (4)-(5)).

Every object ``i`` carries a confidence logit ``o_i`` (read from an extra head
channel at the object's centre) and the residual of its 3D regression
``r_i = ||D_i - \hat D_i||_1``. With ``m_i = sigmoid(o_i)`` and the ``N``
objects of one normalisation set ``S`` (an image, or the whole batch):

.. math::

    w_i = N \frac{m_i}{\sum_{k \in S} m_k + \epsilon} \qquad (4)

    L_{reg}(S) = \frac{1}{N} \sum_{i \in S} \left(w_i r_i + w_i^2\right) \qquad (5)

Because ``sum_i w_i = N`` (up to ``eps``), ``(1/N) sum_i w_i^2 = 1 + Var(w)``:
the regulariser keeps the weights near uniform unless residuals differ. The
unconstrained optimum is ``w_i = 1 + (mean_k r_k - r_i) / 2``, so the scale of the
residual sets how strongly ORC reallocates weight (a residual gap of 2 is
enough to drive an object's weight to zero).

Conventions (the paper leaves them open):

- ``normalize='image'`` (eq. (4)'s text: "N objects in an image") normalises
  within each image; ``normalize='batch'`` (the text's "within each batch")
  normalises over all objects of the batch.
- The batch loss is the mean of eq. (5) over the non-empty normalisation sets
  (for ``'batch'`` that is eq. (5) itself).
- ``N = 0`` gives an exact zero that stays connected to the inputs' graph.
- A set of one object has ``w = m / (m + eps) = 1``: its ``o`` gets no gradient
  (with ``'image'``, images holding a single object do not train the branch).
- Only the weights' *ratios* enter eq. (4): the common level of ``m`` is not
  determined by the loss (see :class:`~mono3d_plugins.ipd3d.IPD3DHead` for
  what that means for score fusion at inference).
"""
from typing import Optional

import torch
from mmdet3d.registry import MODELS
from torch import Tensor, nn

from ..checks import check_choice

NORMALIZE_MODES = ('image', 'batch')


def _set_index(conf_logits: Tensor, batch_idx: Optional[Tensor], normalize: str) -> Tensor:
    """Map every object to its normalisation set, as indices ``0 .. S-1`` (shape (N,))."""
    check_choice('normalize', normalize, NORMALIZE_MODES)
    if normalize == 'batch':
        return conf_logits.new_zeros(conf_logits.shape, dtype=torch.long)
    if batch_idx is None:
        raise ValueError("normalize='image' needs batch_idx (the image index of every object)")
    if batch_idx.shape != conf_logits.shape:
        raise ValueError(f'batch_idx must have the shape of conf_logits {tuple(conf_logits.shape)}'
                         f', got {tuple(batch_idx.shape)}')
    return torch.unique(batch_idx, return_inverse=True)[1]


def _check_1d(conf_logits: Tensor, residual: Optional[Tensor] = None) -> None:
    if conf_logits.dim() != 1:
        raise ValueError(f'conf_logits must be 1-D (one logit per object), got shape '
                         f'{tuple(conf_logits.shape)}')
    if residual is not None and residual.shape != conf_logits.shape:
        raise ValueError(f'residual must have the shape of conf_logits {tuple(conf_logits.shape)}'
                         f', got {tuple(residual.shape)}')


def _weights(conf_logits: Tensor, sets: Tensor, num_sets: int, eps: float) -> Tensor:
    """Eq. (4) for objects already mapped to sets ``0 .. num_sets-1``."""
    m = conf_logits.sigmoid()
    m_sum = m.new_zeros(num_sets).index_add(0, sets, m)
    count = torch.bincount(sets, minlength=num_sets).to(m.dtype)
    return count[sets] * m / (m_sum[sets] + eps)


def orc_weights(conf_logits: Tensor, batch_idx: Optional[Tensor] = None, *,
                eps: float = 1e-6, normalize: str = 'image') -> Tensor:
    """Normalised object weights ``w_i`` of eq. (4).

    Args:
        conf_logits (Tensor): ORC logits ``o_i``, shape (N,).
        batch_idx (Tensor, optional): image index of every object, shape (N,)
            (any integers; objects with equal values form one image). Needed
            for ``normalize='image'``, ignored for ``'batch'``.
        eps (float): the ``epsilon`` of eq. (4).
        normalize (str): ``'image'`` or ``'batch'``: the set the ``N`` of eq. (4)
            counts.

    Returns:
        Tensor: ``w``, shape (N,); ``sum(w) = N * S / (S + eps)`` in every set,
        where ``S = sum(m)`` of the set.
    """
    _check_1d(conf_logits)
    sets = _set_index(conf_logits, batch_idx, normalize)
    num_sets = int(sets.max()) + 1 if sets.numel() else 0
    return _weights(conf_logits, sets, num_sets, eps)


def orc_loss(conf_logits: Tensor, residual: Tensor, batch_idx: Optional[Tensor] = None, *,
             eps: float = 1e-6, normalize: str = 'image') -> Tensor:
    """ORC regression loss, eq. (5) averaged over the non-empty normalisation sets.

    Args:
        conf_logits (Tensor): ORC logits ``o_i``, shape (N,).
        residual (Tensor): per-object regression residual
            ``||D_i - \\hat D_i||_1 >= 0``, shape (N,).
        batch_idx (Tensor, optional): image index of every object, shape (N,);
            required for ``normalize='image'``.
        eps (float): the ``epsilon`` of eq. (4).
        normalize (str): ``'image'`` or ``'batch'``.

    Returns:
        Tensor: scalar loss; for ``N = 0`` an exact zero connected to the
        inputs' graph (backward works, gradients are zero).
    """
    _check_1d(conf_logits, residual)
    if conf_logits.numel() == 0:
        return conf_logits.sum() * 0 + residual.sum() * 0
    sets = _set_index(conf_logits, batch_idx, normalize)
    num_sets = int(sets.max()) + 1
    w = _weights(conf_logits, sets, num_sets, eps)
    per_object = w * residual + w * w
    per_set = per_object.new_zeros(num_sets).index_add(0, sets, per_object)
    count = torch.bincount(sets, minlength=num_sets).to(per_set.dtype)
    return (per_set / count).mean()


@MODELS.register_module()
class ORCLoss(nn.Module):
    """Registered module of :func:`orc_loss` (IPD3D eq. (4)-(5)).

    Args:
        normalize (str): ``'image'`` (default, eq. (4)) or ``'batch'``.
        eps (float): the ``epsilon`` of eq. (4). Defaults to 1e-6.
        loss_weight (float): multiplies the loss. Defaults to 1.0.
    """

    def __init__(self, normalize: str = 'image', eps: float = 1e-6,
                 loss_weight: float = 1.0) -> None:
        super().__init__()
        check_choice('normalize', normalize, NORMALIZE_MODES)
        self.normalize = normalize
        self.eps = eps
        self.loss_weight = loss_weight

    def forward(self, conf_logits: Tensor, residual: Tensor,
                batch_idx: Optional[Tensor] = None) -> Tensor:
        """Args and shapes as :func:`orc_loss`; returns ``loss_weight * orc_loss(...)``."""
        return self.loss_weight * orc_loss(conf_logits, residual, batch_idx, eps=self.eps,
                                           normalize=self.normalize)

    def extra_repr(self) -> str:
        return f'normalize={self.normalize!r}, eps={self.eps}, loss_weight={self.loss_weight}'
