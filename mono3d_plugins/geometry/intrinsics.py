"""Camera intrinsics: validation and the small conversions every plugin needs.

mmdet3d stores ``cam2img`` either as a 3x3 intrinsic matrix ``K`` or as a 3x4 /
4x4 projection ``P = K [R | t]`` (KITTI's ``P2`` carries the stereo baseline in
its last column). The focal lengths are ``P[0, 0]`` and ``P[1, 1]`` in all
three forms.
"""
from typing import Optional, Union

import numpy as np

ArrayLike = Union[np.ndarray, list, tuple]


class CameraInputError(ValueError):
    """A sample's camera data is missing or unusable (named in the message)."""


def check_cam2img(cam2img: Optional[ArrayLike], where: str = 'sample',
                  key: str = 'cam2img') -> np.ndarray:
    """Return ``cam2img`` as a float64 array after checking that it is usable.

    Args:
        cam2img: intrinsics of shape (3, 3), (3, 4) or (4, 4), or None.
        where: names the sample / file for the error message.
        key: the name of the key the matrix was read from.

    Returns:
        np.ndarray: the matrix, float64, of its original shape.

    Raises:
        CameraInputError: if it is missing, of a wrong shape, non-finite, or
            its focal lengths ``fx = P[0, 0]`` / ``fy = P[1, 1]`` are not positive.
    """
    if cam2img is None:
        raise CameraInputError(f'{where}: key {key} is missing')
    mat = np.asarray(cam2img, dtype=np.float64)
    if mat.shape not in ((3, 3), (3, 4), (4, 4)):
        raise CameraInputError(
            f'{where}: {key} must be 3x3, 3x4 or 4x4, got shape {mat.shape}')
    if not np.isfinite(mat).all():
        raise CameraInputError(f'{where}: {key} has non-finite entries: {mat.tolist()}')
    fx, fy = mat[0, 0], mat[1, 1]
    if fx <= 0 or fy <= 0:
        raise CameraInputError(
            f'{where}: {key} has a non-positive focal length (fx={fx}, fy={fy})')
    return mat


def to_4x4(cam2img: ArrayLike) -> np.ndarray:
    """Pad a (3, 3) or (3, 4) projection matrix to (4, 4) (mmdet3d's convention)."""
    mat = np.asarray(cam2img, dtype=np.float64)
    out = np.eye(4)
    out[:mat.shape[0], :mat.shape[1]] = mat
    return out
