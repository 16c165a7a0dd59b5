"""Pixel-adaptive convolution (PAC) without the ``k^2`` memory blow-up (GAC3D, thesis Sec. 5.2.1).

Equation (Su et al.'s PAC, as used by GAC3D's depth-adaptive heads), for output pixel ``i``
with window centre ``p_i`` and window taps ``j``::

    v'_i = sum_{j in window(i)} K(g_i, g_j) W[p_i - p_j] v_j + b                  (1)

* ``v``: the input ``(B, Cin, H, W)``, zero-padded, so padded taps contribute nothing.
* ``g``: the guidance ``(B, Cg, H, W)``, any ``Cg >= 1``, zero-padded like the input.
  ``g_i`` is the guidance under the kernel centre, i.e. at padded coordinates
  ``(y * stride + (k // 2) * dilation, x * stride + (k // 2) * dilation)`` (this is a
  padded pixel only when ``padding > (k // 2) * dilation``).
* ``W``: the weight ``(Cout, Cin, k, k)``, laid out as for ``F.conv2d`` (cross-correlation,
  groups = 1, odd square ``k``); ``b``: the bias ``(Cout,)``.
* ``K``: one adaptive kernel per output pixel and tap, shared by all channels, with
  ``d_ij = sum_c (g_j,c - g_i,c)^2``:

  - ``'gaussian'`` (the paper's): ``K = exp(-0.5 d)`` (no bandwidth: the guidance's scale
    sets it);
  - ``'inv'``: ``K = 1 / (alpha + (d + 1e-4) ** (0.5 * lambda))`` with learnable
    ``alpha`` and ``lambda`` (defaults 1, 1). The reference notes write this kernel without
    the reciprocal; the reciprocal is what makes it decrease with the guidance distance
    like the Gaussian, and it is the form implemented here. Keep ``alpha > 0``: for
    ``alpha <= -(1e-4) ** (0.5 * lambda)`` the kernel has a pole.

* ``normalize=True`` divides the kernel by its sum over the window's *valid* (non-padded)
  taps, ``K_ij / sum_{j' valid} K_ij'``; padded taps are left out of that sum. A window
  whose kernel sum is 0 (every tap padded, or every kernel value underflowed) outputs ``b``.

Output: ``(B, Cout, Ho, Wo)`` with ``Ho = (H + 2 padding - dilation (k - 1) - 1) // stride + 1``
(likewise ``Wo``), as ``F.conv2d``.

Memory and speed. The reference notes: the reference implementation unfolds the input to
``B * Cin * k^2 * H * W`` (9-18x the activations for a 3x3 kernel) and users hit
out-of-memory errors. Here (1) is evaluated by tiles of output rows, one image at a time: for
the tile's ``n = rows * Wo`` output pixels, one multiply fills a ``(Cin k^2, n)`` slab with
``x_t * K_t`` for all taps (``x_t``: the strided, shifted window of the padded input under
tap ``t``, read through one ``as_strided`` view; ``K_t`` its kernel map), i.e. the tile's
im2col weighted by the kernel, and one GEMM with the ``(Cout, Cin k^2)`` weights (plus the
bias as one more column, against a row of ones) writes the tile's output once:
``out[:, tile] = [W | b] @ [slab; 1]``. That is a convolution's FLOPs plus ``Cin k^2``
multiplies per output pixel. A slab holds about ``TILE_BYTES`` (16 MiB on the CPU), so there
are few Python calls and thread-pool synchronisations per image and the transient memory is
bounded. Autograd keeps only ``input``, ``guidance``, ``weight`` (and ``alpha``, ``lambda``);
the backward pass recomputes the slabs tile by tile (``dW += G slab^T``,
``q = W^T G``, ``dx_t += K_t q_t``, ``dL/dK_t = sum_c q_t x_t``). Peak memory is the output,
the padded input, ``k^2`` one-channel kernel maps and one or two slabs, i.e. about that of a
plain convolution, never ``k^2 x`` the input (``benchmarks/pac_conv.py`` measures it).
Double backward is not supported.
"""
from typing import NamedTuple, Optional, Union

import torch
import torch.nn.functional as F
from mmdet3d.registry import MODELS
from torch import Tensor, nn
from torch.autograd.function import once_differentiable

KERNEL_TYPES = ('gaussian', 'inv')
INV_EPS = 1e-4  # the ``1e-4`` of the 'inv' kernel
#: bytes of one tile's ``(Cin k^2, rows * Wo)`` slab: a few large ops per tile (few Python
#: calls and thread-pool synchronisations; a GEMM of that size is compute-bound anyway) and
#: a bounded transient buffer
TILE_BYTES = dict(cpu=2 ** 24, cuda=2 ** 28)


class _Taps(NamedTuple):
    """Geometry of the ``k * k`` taps, numbered row-major: tap ``t = (t // k, t % k)``."""
    k: int
    stride: int
    padding: int
    dilation: int
    h: int
    w: int

    @property
    def out_size(self):
        return tuple((n + 2 * self.padding - self.dilation * (self.k - 1) - 1) // self.stride + 1
                     for n in (self.h, self.w))

    def row_tiles(self, channels: int, ref: Tensor):
        """Output-row ranges whose slabs ``(channels k^2, rows * Wo)`` of ``ref``'s dtype hold
        about ``TILE_BYTES`` (at least one row each), and the most rows in one."""
        ho, wo = self.out_size
        row_bytes = self.k * self.k * channels * wo * ref.element_size()
        rows = min(ho, max(1, TILE_BYTES.get(ref.device.type, TILE_BYTES['cuda']) // row_bytes))
        return [range(y, min(y + rows, ho)) for y in range(0, ho, rows)], rows

    def pad(self, t: Tensor) -> Tensor:
        """``F.pad(t, [padding] * 4)``, writing each element once (the interior copied, only
        the border zeroed)."""
        p = self.padding
        if p == 0:
            return t.contiguous()
        out = t.new_empty(*t.shape[:2], self.h + 2 * p, self.w + 2 * p)
        out[:, :, :p].zero_()
        out[:, :, -p:].zero_()
        out[:, :, p:-p, :p].zero_()
        out[:, :, p:-p, -p:].zero_()
        self.crop(out).copy_(t)
        return out

    def crop(self, t: Tensor) -> Tensor:
        """The inverse of :meth:`pad` (a view)."""
        p = self.padding
        return t[:, :, p:p + self.h, p:p + self.w]

    def windows(self, t: Tensor) -> Tensor:
        """The ``(B, C, k, k, Ho, Wo)`` view of padded ``t`` (``[..., ky, kx, y, x]`` =
        ``t[..., y s + ky dilation, x s + kx dilation]``, an unfold without copying)."""
        (ho, wo), s, d = self.out_size, self.stride, self.dilation
        sb, sc, sh, sw = t.stride()
        return t.as_strided((t.shape[0], t.shape[1], self.k, self.k, ho, wo),
                            (sb, sc, sh * d, sw * d, sh * s, sw * s), t.storage_offset())

    def centre(self, t: Tensor) -> Tensor:
        """The ``(B, C, Ho, Wo)`` view of padded ``t`` under the kernel centre."""
        return self.windows(t)[:, :, self.k // 2, self.k // 2]

    def valid(self, ref: Tensor) -> Optional[Tensor]:
        """``(1, k * k, Ho, Wo)`` 1/0: is the tap inside the image (None: no padding)."""
        if self.padding == 0:
            return None
        ones = ref.new_ones(1, 1, self.h, self.w)
        return F.unfold(ones, self.k, self.dilation, self.padding, self.stride).view(
            1, self.k * self.k, *self.out_size)


def _kernel_maps(gp: Tensor, taps: _Taps, kernel_type: str, alpha: Optional[Tensor],
                 lam: Optional[Tensor]):
    """``(K, d)``, both ``(B, k * k, Ho, Wo)``: per tap ``d_t = sum_c (g_t - g_c)^2`` and
    ``K_t = exp(-0.5 d_t)`` ('gaussian') or ``1 / (alpha + (d_t + 1e-4)^(0.5 lambda))``."""
    diff = taps.windows(gp) - taps.centre(gp)[:, :, None, None]
    dist = diff.square_().sum(1).flatten(1, 2)
    if kernel_type == 'gaussian':
        return dist.mul(-0.5).exp_(), dist
    return dist.add(INV_EPS).pow_(0.5 * lam).add_(alpha).reciprocal_(), dist


def _kernel_sum(kern: Tensor, valid: Optional[Tensor]) -> Tensor:
    """``S = sum_t valid_t K_t`` ``(B, 1, Ho, Wo)``, zeros replaced by 1 (their windows'
    numerators are 0 too)."""
    ksum = (kern if valid is None else kern * valid).sum(1, keepdim=True)
    return torch.where(ksum > 0, ksum, torch.ones_like(ksum))


class _Tile(NamedTuple):
    """Output rows ``rows`` of image ``image``: its views into the (padded) input / kernel."""
    image: int
    rows: range

    def x(self, windows: Tensor) -> Tensor:
        """``(C, k, k, n_rows, Wo)`` of a :meth:`_Taps.windows` view."""
        return windows[self.image, :, :, :, self.rows.start:self.rows.stop]

    def kern(self, kern: Tensor, k: int) -> Tensor:
        """``(1, k, k, n_rows, Wo)`` of the kernel maps ``(B, k^2, Ho, Wo)``."""
        return kern[self.image, :, self.rows.start:self.rows.stop].unflatten(0, (1, k, k))

    def cols(self, flat: Tensor, wo: int) -> Tensor:
        """``(C, n_rows Wo)`` of an image-flattened ``(B, C, Ho Wo)`` tensor."""
        return flat[self.image, :, self.rows.start * wo:self.rows.stop * wo]


def _fill_slab(buf: Tensor, x_windows: Tensor, kern: Tensor, k: int, tile: _Tile,
               ones_row: bool = False) -> Tensor:
    """The tile's ``(Cin k^2, n)`` slab ``x_t K_t`` (rows ``c k^2 + t``, the order of
    ``weight.view(Cout, -1)``), written into the flat buffer ``buf``; with ``ones_row`` a last
    row of ones follows (``(Cin k^2 + 1, n)``: the GEMM adds the bias as one more column of
    weights, and writes the output without a separate pass)."""
    x_tile = tile.x(x_windows)
    slab = buf[:x_tile.numel()].view(x_tile.shape)
    torch.mul(x_tile, tile.kern(kern, k), out=slab)
    rows, n = x_tile.shape[0] * k * k + int(ones_row), slab[0, 0, 0].numel()
    if ones_row:
        buf[x_tile.numel():rows * n].fill_(1)
    return buf[:rows * n].view(rows, n)


class _PacConv2dFunction(torch.autograd.Function):
    """Eq. (1) by tiles of output rows (module docstring); saves only
    ``input, guidance, weight, alpha, lambda``."""

    @staticmethod
    def forward(ctx, x, guidance, weight, bias, alpha, lam, stride, padding, dilation,
                kernel_type, normalize):
        b, cin, h, w = x.shape
        cout, k = weight.shape[0], weight.shape[-1]
        taps = _Taps(k, stride, padding, dilation, h, w)
        (ho, wo), hw = taps.out_size, taps.out_size[0] * taps.out_size[1]
        x_windows = taps.windows(taps.pad(x))
        kern, _ = _kernel_maps(taps.pad(guidance), taps, kernel_type, alpha, lam)
        # The bias is added by the GEMMs (a column of the weights against a row of ones of
        # the slab), unless the sum is normalised first.
        fold_bias = bias is not None and not normalize
        w_mat = weight.reshape(cout, cin * k * k)
        if fold_bias:
            w_mat = torch.cat([w_mat, bias.view(cout, 1)], 1)
        # the output is the base tensor, not a view of one made here, so that callers may
        # modify it in place (e.g. ReLU(inplace=True)); the GEMMs write into its flat view
        result = x.new_empty(b, cout, ho, wo)
        out = result.view(b, cout, hw)
        tiles, max_rows = taps.row_tiles(cin, x)
        buf = x.new_empty((cin * k * k + 1) * max_rows * wo)
        for tile in (_Tile(i, rows) for i in range(b) for rows in tiles):
            slab = _fill_slab(buf, x_windows, kern, k, tile, ones_row=fold_bias)
            torch.mm(w_mat, slab, out=tile.cols(out, wo))
        if normalize:
            result.div_(_kernel_sum(kern, taps.valid(x)))
            if bias is not None:
                result.add_(bias.view(1, cout, 1, 1))

        ctx.save_for_backward(x, guidance, weight, alpha, lam)
        ctx.conf = (taps, kernel_type, normalize, bias is not None)
        return result

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_out):
        x, guidance, weight, alpha, lam = ctx.saved_tensors
        taps, kernel_type, normalize, has_bias = ctx.conf
        need_x, need_g, need_w, need_b, need_alpha, need_lam = ctx.needs_input_grad[:6]
        need_kernel = need_g or need_alpha or need_lam
        b, cin = x.shape[:2]
        cout, k = weight.shape[0], weight.shape[-1]
        (ho, wo), hw = taps.out_size, taps.out_size[0] * taps.out_size[1]
        xp, gp = taps.pad(x), taps.pad(guidance)
        x_windows = taps.windows(xp)
        kern, dist = _kernel_maps(gp, taps, kernel_type, alpha, lam)
        valid = taps.valid(x) if normalize else None
        ksum = _kernel_sum(kern, valid) if normalize else None

        grad_b = grad_out.sum((0, 2, 3)) if has_bias and need_b else None
        # out = A / S + b, A = W @ slab  =>  dL/dA = G / S (S = 1 unnormalised)
        g_a = (grad_out / ksum if normalize else grad_out).contiguous().view(b, cout, hw)
        w_mat = weight.reshape(cout, cin * k * k)
        grad_xp = torch.zeros_like(xp) if need_x else None
        grad_windows = taps.windows(grad_xp) if need_x else None
        grad_w = weight.new_zeros(cout, cin * k * k) if need_w else None
        u = kern.new_empty(b, 1, k, k, ho, wo) if need_kernel else None  # sum_c q_t x_t
        tiles, max_rows = taps.row_tiles(cin, x)
        buf = x.new_empty(cin * k * k * max_rows * wo)
        q_buf = x.new_empty(buf.shape) if need_x or need_kernel else None
        for tile in (_Tile(i, rows) for i in range(b) for rows in tiles):
            g_tile = tile.cols(g_a, wo)  # (Cout, n)
            if need_w:  # dL/dW = sum over tiles dL/dA slab^T
                grad_w.addmm_(g_tile, _fill_slab(buf, x_windows, kern, k, tile).t())
            if not (need_x or need_kernel):
                continue
            # q = W^T dL/dA, (Cin k^2, n): q_t of every tap
            x_tile = tile.x(x_windows)
            q = torch.mm(w_mat.t(), g_tile, out=q_buf[:x_tile.numel()].view(cin * k * k, -1))
            q = q.view(x_tile.shape)
            if need_x:  # dL/dx_t = K_t q_t, added back to the padded grid tap by tap
                g_x, k_tile = tile.x(grad_windows), tile.kern(kern, k)[0]
                for ky in range(k):
                    for kx in range(k):
                        g_x[:, ky, kx].addcmul_(q[:, ky, kx], k_tile[ky, kx])
            if need_kernel:
                torch.sum(q.mul_(x_tile), 0, keepdim=True, out=tile.x(u))
        grad_x = taps.crop(grad_xp) if need_x else None
        if need_w:
            grad_w = grad_w.view_as(weight)

        grad_g = grad_alpha = grad_lam = None
        if need_kernel:
            grad_g, grad_alpha, grad_lam = _kernel_backward(
                gp, taps, kern, dist, u.view_as(kern), valid, ksum, kernel_type, alpha, lam,
                (need_g, need_alpha, need_lam))
        return (grad_x, grad_g, grad_w, grad_b, grad_alpha, grad_lam,
                None, None, None, None, None)


def _kernel_backward(gp, taps, kern, dist, u, valid, ksum, kernel_type, alpha, lam, needs):
    """Gradients through the kernel maps ``K`` ``(B, k * k, Ho, Wo)``: guidance, alpha, lambda.

    ``dL/dK_t = u_t`` without normalisation; with it (``S = sum_t valid_t K_t``,
    ``out = A / S + b``) ``dL/dK_t = u_t - valid_t (sum_t' u_t' K_t') / S``, ``u_t`` having
    been computed with ``dL/dA = G / S``. With ``d_t = |g_t - g_c|^2``:
    ``dL/dg_t += 2 dL/dK_t K'(d_t) (g_t - g_c)`` and ``dL/dg_c -=`` the same, where
    ``K'(d) = -0.5 K`` ('gaussian') or ``-0.5 lambda K^2 (d + eps)^(0.5 lambda) / (d + eps)``
    ('inv', ``eps = 1e-4``); ``dK/dalpha = -K^2``,
    ``dK/dlambda = -0.5 K^2 (d + eps)^(0.5 lambda) ln(d + eps)``.
    """
    need_g, need_alpha, need_lam = needs
    grad_k = u
    if ksum is not None:
        r = (u * kern).sum(1, keepdim=True).div_(ksum)
        grad_k = u.sub_(r if valid is None else r * valid)
    grad_alpha = grad_lam = None
    if kernel_type == 'gaussian':
        dk_dd = kern * -0.5
    else:
        d_eps = dist.add_(INV_EPS)
        p = d_eps.pow(0.5 * lam)  # (d + eps)^(0.5 lambda)
        gk_k2 = grad_k * kern.square()
        if need_alpha:
            grad_alpha = gk_k2.sum().neg_().reshape(alpha.shape)
        if need_lam:
            grad_lam = (gk_k2 * p * d_eps.log()).sum().mul_(-0.5).reshape(lam.shape)
        dk_dd = kern.square().mul_(p).div_(d_eps).mul_(-0.5 * lam)
    if not need_g:
        return None, grad_alpha, grad_lam
    b, cg, k = gp.shape[0], gp.shape[1], taps.k
    e = grad_k.mul_(dk_dd).mul_(2.0).view(b, 1, k, k, *taps.out_size)  # 2 dL/dK_t K'(d_t)
    g_c = taps.centre(gp)
    e_g = (taps.windows(gp) - g_c[:, :, None, None]).mul_(e)  # (B, Cg, k, k, Ho, Wo)
    grad_gp = F.fold(e_g.reshape(b, cg * k * k, -1), gp.shape[2:], k, dilation=taps.dilation,
                     stride=taps.stride)
    taps.centre(grad_gp).sub_(e_g.sum((2, 3)))
    return taps.crop(grad_gp), grad_alpha, grad_lam


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f'pac_conv2d: {name} must be an int >= {minimum}, got {value!r}')
    return value


def _as_param(value, name: str, ref: Tensor) -> Tensor:
    """``alpha`` / ``lambda`` of the 'inv' kernel as a one-element tensor like ``ref``."""
    if value is None:
        value = 1.0
    if not isinstance(value, Tensor):
        return torch.tensor(float(value), dtype=ref.dtype, device=ref.device)
    if value.numel() != 1:
        raise ValueError(f'pac_conv2d: {name} must hold one value, got shape '
                         f'{tuple(value.shape)}')
    return value


def pac_conv2d(input: Tensor, guidance: Tensor, weight: Tensor, bias: Optional[Tensor] = None,
               stride: int = 1, padding: int = 0, dilation: int = 1,
               kernel_type: str = 'gaussian', normalize: bool = False,
               inv_alpha: Union[Tensor, float, None] = None,
               inv_lambda: Union[Tensor, float, None] = None) -> Tensor:
    """Pixel-adaptive convolution, Eq. (1) of the module docstring, per tap (no unfold).

    Args:
        input: ``(B, Cin, H, W)`` features ``v``, float32 or float64.
        guidance: ``(B, Cg, H, W)`` guidance ``g`` (e.g. a depth map, ``Cg = 1``); must be
            finite.
        weight: ``(Cout, Cin, k, k)`` with odd ``k`` (``F.conv2d`` layout, groups = 1).
        bias: ``(Cout,)`` or None.
        stride, padding, dilation: ints, as for ``F.conv2d`` (zero padding).
        kernel_type: ``'gaussian'`` ``K = exp(-0.5 d)`` or ``'inv'``
            ``K = 1 / (alpha + (d + 1e-4)^(0.5 lambda))``, ``d = sum_c (g_j,c - g_i,c)^2``.
        normalize: divide the kernel by its sum over the window's valid taps.
        inv_alpha, inv_lambda: the 'inv' kernel's ``alpha`` / ``lambda`` (one-element tensors,
            differentiable, or floats; default 1.0). Only for ``kernel_type='inv'``.

    Returns:
        ``(B, Cout, Ho, Wo)``, sizes as ``F.conv2d``.

    Raises:
        ValueError: non-4D tensors, guidance batch / spatial size differing from the
            input's, even or non-square kernel, weight in-channels differing from the
            input's, bad bias shape, unknown ``kernel_type``, non-finite guidance, bad
            stride / padding / dilation, an empty output.
    """
    for name, t in (('input', input), ('guidance', guidance), ('weight', weight)):
        if not isinstance(t, Tensor) or t.dim() != 4:
            shape = tuple(t.shape) if isinstance(t, Tensor) else type(t).__name__
            raise ValueError(f'pac_conv2d: {name} must be a 4D tensor, got {shape}')
    if kernel_type not in KERNEL_TYPES:
        raise ValueError(f'pac_conv2d: unknown kernel_type {kernel_type!r}; expected one of '
                         f'{KERNEL_TYPES}')
    if kernel_type != 'inv' and (inv_alpha is not None or inv_lambda is not None):
        raise ValueError("pac_conv2d: inv_alpha / inv_lambda only apply to kernel_type='inv'")
    if guidance.shape[0] != input.shape[0] or guidance.shape[2:] != input.shape[2:]:
        raise ValueError(f'pac_conv2d: guidance {tuple(guidance.shape)} must match the input '
                         f'{tuple(input.shape)} in batch and spatial size')
    for name, t in (('guidance', guidance), ('weight', weight), ('bias', bias)):
        if t is not None and (t.dtype != input.dtype or t.device != input.device):
            raise ValueError(f'pac_conv2d: {name} is {t.dtype} on {t.device}, the input '
                             f'{input.dtype} on {input.device}; they must match')
    if not input.is_floating_point():
        raise ValueError(f'pac_conv2d: input must be floating point, got {input.dtype}')
    cout, cin, kh, kw = weight.shape
    if kh != kw or kh % 2 == 0:
        raise ValueError(f'pac_conv2d: the kernel must be square with an odd size, got '
                         f'{kh}x{kw}')
    if cin != input.shape[1]:
        raise ValueError(f'pac_conv2d: weight {tuple(weight.shape)} expects {cin} input '
                         f'channels, the input {tuple(input.shape)} has {input.shape[1]} '
                         '(groups=1 only)')
    if bias is not None and tuple(bias.shape) != (cout,):
        raise ValueError(f'pac_conv2d: bias must have shape ({cout},), got {tuple(bias.shape)}')
    stride = _check_int('stride', stride, 1)
    padding = _check_int('padding', padding, 0)
    dilation = _check_int('dilation', dilation, 1)
    for n, size in zip('HW', input.shape[2:]):
        if (size + 2 * padding - dilation * (kh - 1) - 1) // stride + 1 < 1:
            raise ValueError(f'pac_conv2d: input {tuple(input.shape)} is too small for a '
                             f'{kh}x{kh} kernel (dilation {dilation}, padding {padding}) '
                             f'along {n}')
    if not torch.isfinite(guidance).all():
        raise ValueError(f'pac_conv2d: guidance {tuple(guidance.shape)} holds non-finite '
                         'values (NaN or inf)')
    alpha = lam = None
    if kernel_type == 'inv':
        alpha = _as_param(inv_alpha, 'inv_alpha', input)
        lam = _as_param(inv_lambda, 'inv_lambda', input)
    return _PacConv2dFunction.apply(input, guidance, weight, bias, alpha, lam, stride, padding,
                                    dilation, kernel_type, bool(normalize))


@MODELS.register_module()
class PacConv2d(nn.Module):
    """Pixel-adaptive 2D convolution layer: :func:`pac_conv2d` with learnable parameters.

    ``forward(input (B, Cin, H, W), guidance (B, Cg, H, W)) -> (B, Cout, Ho, Wo)``, Eq. (1)
    of :mod:`mono3d_plugins.ops.pac_conv`. Parameters: ``weight (Cout, Cin, k, k)`` and
    ``bias (Cout,)`` initialised as ``nn.Conv2d``'s; for ``kernel_type='inv'`` also the
    scalars ``inv_alpha`` and ``inv_lambda`` (init 1.0) of
    ``K = 1 / (alpha + (d + 1e-4)^(0.5 lambda))``. GAC3D's heads use 3x3, padding 1, the
    Gaussian kernel, no normalisation.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 padding: int = 0, dilation: int = 1, bias: bool = True,
                 kernel_type: str = 'gaussian', normalize: bool = False):
        super().__init__()
        if isinstance(kernel_size, (tuple, list)):
            if len(kernel_size) != 2 or kernel_size[0] != kernel_size[1]:
                raise ValueError(f'PacConv2d: kernel_size must be square, got {kernel_size}')
            kernel_size = kernel_size[0]
        _check_int('kernel_size', kernel_size, 1)
        if kernel_size % 2 == 0:
            raise ValueError(f'PacConv2d: kernel_size must be odd, got {kernel_size}')
        if kernel_type not in KERNEL_TYPES:
            raise ValueError(f'PacConv2d: unknown kernel_type {kernel_type!r}; expected one '
                             f'of {KERNEL_TYPES}')
        self.in_channels, self.out_channels = in_channels, out_channels
        self.kernel_size = kernel_size
        self.stride = _check_int('stride', stride, 1)
        self.padding = _check_int('padding', padding, 0)
        self.dilation = _check_int('dilation', dilation, 1)
        self.kernel_type, self.normalize = kernel_type, bool(normalize)
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, kernel_size,
                                               kernel_size))
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        if kernel_type == 'inv':
            self.inv_alpha = nn.Parameter(torch.tensor(1.0))
            self.inv_lambda = nn.Parameter(torch.tensor(1.0))
        else:
            self.inv_alpha = self.inv_lambda = None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """``nn.Conv2d``'s initialisation of ``weight`` and ``bias``."""
        nn.init.kaiming_uniform_(self.weight, a=5 ** 0.5)
        if self.bias is not None:
            bound = 1 / (self.in_channels * self.kernel_size ** 2) ** 0.5
            nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, input: Tensor, guidance: Tensor) -> Tensor:
        return pac_conv2d(input, guidance, self.weight, self.bias, self.stride, self.padding,
                          self.dilation, self.kernel_type, self.normalize, self.inv_alpha,
                          self.inv_lambda)

    def extra_repr(self) -> str:
        return (f'{self.in_channels}, {self.out_channels}, kernel_size={self.kernel_size}, '
                f'stride={self.stride}, padding={self.padding}, dilation={self.dilation}, '
                f'bias={self.bias is not None}, kernel_type={self.kernel_type!r}, '
                f'normalize={self.normalize}')
