"""Camera intrinsics: the one validation path, padding to 4x4, and how errors name a sample.

mmdet3d stores ``cam2img`` either as a 3x3 intrinsic matrix ``K`` or as a 3x4 /
4x4 projection ``P = K [R | t]`` (KITTI's ``P2`` carries the stereo baseline in
its last column). The focal lengths are ``P[0, 0]`` and ``P[1, 1]`` in all
three forms; padded to 4x4 as mmdet3d does (the missing rows / columns of the
identity), the three forms project every point to the same pixel.

Every check of a ``cam2img`` in the package runs through :func:`check_cam2img`
(one matrix) or :func:`check_cam2img_batch` (any leading shape, numpy or torch),
and every error message names its sample with :func:`sample_name`, so a bad
camera reads the same wherever it is caught::

    infos.pkl sample 7: images['CAM2'][cam2img] has a non-positive focal length (fx=0.0, fy=700.0)
    cams[2]: cam2img has non-finite entries: [[nan, 0.0, 1.0], ...]
    sample_idx=000123, img_path='a/b.png': key cam2img is missing
"""
from typing import Any, Optional, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

ArrayLike = Union[np.ndarray, list, tuple]
#: one ``(3, 3)`` / ``(3, 4)`` / ``(4, 4)`` matrix or a batch of them, torch or numpy / lists.
Cam2Img = Union[Tensor, np.ndarray, Sequence]

__all__ = ['Cam2Img', 'CameraInputError', 'cam2img_4x4', 'camera_entries', 'check_cam2img',
           'check_cam2img_batch', 'per_leading', 'sample_name', 'to_4x4']

_SHAPES = ((3, 3), (3, 4), (4, 4))


class CameraInputError(ValueError):
    """A sample's camera data is missing or unusable (named in the message)."""


def sample_name(sample: Any = None, index: Optional[Union[int, Sequence[int]]] = None) -> str:
    """How every error message of the package names a sample.

    Args:
        sample: what the caller holds: a pipeline ``results`` dict, a sample's metainfo
            or info record (``sample_idx`` / ``img_path``, else the first
            ``images[<cam>]['img_path']``), a data sample (its ``metainfo``), or a
            string that already names the input (a file, ``'cams'``).
        index: the position in a batch: an int, or a tuple for a batch of several
            leading dimensions (the index of an element of a batched array).

    Returns:
        str: ``"sample_idx=3, img_path='a/b.png'"`` (either part alone when only one is
        known); with an int ``index``, ``"batch sample 1 (sample_idx=3, ...)"``; for a
        string ``sample`` the string, with an ``index`` ``"cams[1]"`` / ``"cams[0, 2]"``.
    """
    if isinstance(sample, str):
        if index is None:
            return sample
        flat = (index, ) if isinstance(index, (int, np.integer)) else tuple(index)
        return f'{sample}[{", ".join(str(int(i)) for i in flat)}]' if flat else sample
    info = getattr(sample, 'metainfo', sample)
    info = info if isinstance(info, dict) else {}
    path = info.get('img_path')
    if path is None:
        images = info.get('images')
        if isinstance(images, dict):
            path = next((v.get('img_path') for v in images.values()
                         if isinstance(v, dict) and v.get('img_path')), None)
    parts = []
    if info.get('sample_idx') is not None:
        parts.append(f'sample_idx={info["sample_idx"]}')
    if path is not None:
        parts.append(f'img_path={path!r}')
    body = ', '.join(parts)
    if index is not None:
        return f'batch sample {index}' + (f' ({body})' if body else '')
    return body or 'a sample without sample_idx / img_path'


def check_cam2img(cam2img: Optional[ArrayLike], where: str = 'sample',
                  key: str = 'cam2img') -> np.ndarray:
    """Return one ``cam2img`` as a float64 array after checking that it is usable.

    Args:
        cam2img: intrinsics of shape (3, 3), (3, 4) or (4, 4), or None.
        where: names the sample / file for the error message (:func:`sample_name`).
        key: the name of the key the matrix was read from.

    Returns:
        np.ndarray: the matrix, float64, of its original shape.

    Raises:
        CameraInputError: if it is missing, of a wrong shape, non-finite, or
            its focal lengths ``fx = P[0, 0]`` / ``fy = P[1, 1]`` are not positive.
    """
    if cam2img is None:
        raise CameraInputError(f'{where}: key {key} is missing')
    if isinstance(cam2img, Tensor):
        cam2img = cam2img.detach().cpu().double().numpy()
    mat = np.asarray(cam2img, dtype=np.float64)
    if mat.shape not in _SHAPES:
        raise CameraInputError(
            f'{where}: {key} must be 3x3, 3x4 or 4x4, got shape {mat.shape}')
    if not np.isfinite(mat).all():
        raise CameraInputError(f'{where}: {key} has non-finite entries: {mat.tolist()}')
    fx, fy = mat[0, 0], mat[1, 1]
    if fx <= 0 or fy <= 0:
        raise CameraInputError(
            f'{where}: {key} has a non-positive focal length (fx={fx}, fy={fy})')
    return mat


def check_cam2img_batch(cam2img: Cam2Img, where: str = 'cam2img', key: str = 'cam2img') -> None:
    """Check a batch ``(..., r, c)`` of ``cam2img`` matrices (numpy / lists or torch).

    The test is vectorised (a tensor stays on its device until a matrix fails); the
    first bad matrix raises :func:`check_cam2img`'s message, its sample named
    ``where[i, ...]`` (:func:`sample_name`; a single matrix is named ``where``).

    Raises:
        CameraInputError: a wrong shape, non-finite entries or ``f_x, f_y <= 0``.
    """
    if cam2img is None:
        raise CameraInputError(f'{where}: key {key} is missing')
    if isinstance(cam2img, Tensor):
        mat = cam2img.detach()
        shape = tuple(mat.shape)
    else:
        mat = np.asarray(cam2img, dtype=np.float64)
        shape = mat.shape
    if len(shape) < 2 or shape[-2:] not in _SHAPES:
        raise CameraInputError(f'{where}: {key} must be 3x3, 3x4 or 4x4 matrices of shape '
                               f'(..., 3|4, 3|4), got shape {shape}')
    batch_shape = shape[:-2]
    flat = mat.reshape(-1, *shape[-2:])
    if isinstance(flat, Tensor):
        with torch.no_grad():
            ok = torch.isfinite(flat).flatten(1).all(1) & (flat[:, 0, 0] > 0) \
                & (flat[:, 1, 1] > 0)
            bad = torch.nonzero(~ok).flatten().tolist()
    else:
        ok = np.isfinite(flat).reshape(len(flat), -1).all(1) & (flat[:, 0, 0] > 0) \
            & (flat[:, 1, 1] > 0)
        bad = np.flatnonzero(~ok).tolist()
    if bad:
        index = np.unravel_index(bad[0], batch_shape) if batch_shape else None
        check_cam2img(flat[bad[0]], where=sample_name(where, index), key=key)


def to_4x4(cam2img: ArrayLike) -> np.ndarray:
    """Pad ``(..., 3, 3)`` / ``(..., 3, 4)`` projections to ``(..., 4, 4)`` (mmdet3d's rule)."""
    mat = np.asarray(cam2img, dtype=np.float64)
    out = np.broadcast_to(np.eye(4), mat.shape[:-2] + (4, 4)).copy()
    out[..., :mat.shape[-2], :mat.shape[-1]] = mat
    return out


def cam2img_4x4(cam2img: Cam2Img, num: Optional[int] = None, *,
                dtype: Optional[torch.dtype] = None,
                device: Optional[torch.device] = None,
                where: str = 'cam2img') -> Tensor:
    """``cam2img`` as a ``(B, 4, 4)`` tensor (3x3 / 3x4 padded as mmdet3d does).

    Args:
        cam2img: one matrix ``(3, 3)``, ``(3, 4)`` or ``(4, 4)``, or a batch ``(B, r, c)``
            of them; tensor (kept on its device, differentiable) or array / nested list.
        num: when given, the number of objects: ``B`` must be 1 (expanded) or ``num``.
        dtype, device: of the result (default: the tensor's own, or float32 / CPU).
        where: names the caller / sample in error messages.

    Raises:
        CameraInputError: wrong shape, non-finite entries or ``f_x, f_y <= 0``
            (:func:`check_cam2img_batch`).
        ValueError: ``B`` does not match ``num``.
    """
    if isinstance(cam2img, Tensor):
        mat = cam2img.to(dtype=dtype or (cam2img.dtype if cam2img.is_floating_point()
                                         else torch.float32),
                         device=device or cam2img.device)
    else:
        mat = torch.as_tensor(np.asarray(cam2img, dtype=np.float64),
                              dtype=dtype or torch.float32, device=device)
    if mat.ndim not in (2, 3):
        raise CameraInputError(
            f'{where}: cam2img must be (3, 3), (3, 4) or (4, 4), or a batch of them; '
            f'got shape {tuple(mat.shape)}')
    # tensors are checked in the requested dtype, arrays in float64
    check_cam2img_batch(mat if isinstance(cam2img, Tensor) else cam2img, where=where)
    if mat.ndim == 2:
        mat = mat[None]
    rows, cols = mat.shape[-2:]
    out = F.pad(mat, (0, 4 - cols, 0, 4 - rows))
    if rows == 3:
        corner = torch.zeros(4, 4, dtype=out.dtype, device=out.device)
        corner[3, 3] = 1
        out = out + corner
    if num is not None and out.shape[0] != num:
        if out.shape[0] != 1:
            raise ValueError(f'{where}: {out.shape[0]} cam2img matrices for {num} objects '
                             '(give 1 or one per object)')
        out = out.expand(num, 4, 4)
    return out


def per_leading(value: Tensor, ref: Tensor) -> Tensor:
    """Reshape a per-image ``(B,)`` value to broadcast against the leading dim of ``ref``."""
    if value.ndim == 1 and ref.ndim > 1:
        return value.reshape(-1, *([1] * (ref.ndim - 1)))
    return value


def camera_entries(cam2img: Cam2Img, ref: Tensor, where: str) -> Tensor:
    """``P (4, 4)`` entries broadcastable against ``ref``: shape ``(*lead, 4, 4)``.

    An unbatched matrix gives a plain ``(4, 4)``; a batch ``(B, r, c)`` pairs with the
    leading dimension of ``ref`` (``B`` or 1 on either side).

    Raises:
        ValueError: ``B`` does not match the leading dimension of ``ref``.
    """
    batched = (cam2img.ndim if isinstance(cam2img, Tensor) else np.ndim(cam2img)) == 3
    mat = cam2img_4x4(cam2img, dtype=ref.dtype, device=ref.device, where=where)
    if not batched or (ref.ndim == 0 and mat.shape[0] == 1):
        return mat[0]
    if ref.ndim == 0 or (mat.shape[0] != 1 and ref.shape[0] not in (1, mat.shape[0])):
        raise ValueError(f'{where}: {mat.shape[0]} cam2img matrices do not match the leading '
                         f'dimension of an input of shape {tuple(ref.shape)}')
    return mat.reshape(mat.shape[0], *([1] * (ref.ndim - 1)), 4, 4)

