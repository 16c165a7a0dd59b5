"""The camera of an image, from what a user has at hand: four numbers, a KITTI calib file
or a nuScenes ``calibrated_sensor`` record.

Every reader returns a :class:`CameraCalib`: ``cam2img`` as the (4, 4) projection
``[[P, 0], [0, 1]]`` of mmdet3d's KITTI infos (``P`` (3, 3) or KITTI's (3, 4) ``P2``)
and, where the file has it, ``lidar2cam`` (4, 4). Bad input raises
:class:`Mono3DInputError` with a one-line message naming the file and the problem.
"""
import json
import math
import os.path as osp
import pickle
from dataclasses import dataclass
from typing import Optional

import numpy as np


class Mono3DInputError(ValueError):
    """An input of the inferencer or ``mono3d-demo`` is unusable (one-line message)."""


@dataclass(frozen=True)
class CameraCalib:
    """``cam2img`` (4, 4) float64 and the optional ``lidar2cam`` (4, 4) of one camera."""

    cam2img: np.ndarray
    lidar2cam: Optional[np.ndarray] = None


def _pad4(mat: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:mat.shape[0], :mat.shape[1]] = mat
    return out


def check_projection(mat, where: str) -> np.ndarray:
    """``mat`` (3x3 / 3x4 / 4x4, finite, ``fx, fy > 0``) as a (4, 4) float64 array."""
    try:
        arr = np.asarray(mat, dtype=np.float64)
    except (TypeError, ValueError):
        raise Mono3DInputError(f'{where}: the camera matrix is not numeric') from None
    if arr.shape not in ((3, 3), (3, 4), (4, 4)):
        raise Mono3DInputError(f'{where}: the camera matrix must be 3x3, 3x4 or 4x4, '
                               f'got shape {arr.shape}')
    if not np.isfinite(arr).all():
        raise Mono3DInputError(f'{where}: the camera matrix has non-finite entries')
    if arr[0, 0] <= 0 or arr[1, 1] <= 0:
        raise Mono3DInputError(f'{where}: the camera matrix has a non-positive focal length '
                               f'(fx={arr[0, 0]:g}, fy={arr[1, 1]:g})')
    return _pad4(arr)


def parse_intrinsics(text: str) -> CameraCalib:
    """``'fx,fy,cx,cy'`` (four positive finite numbers, pixels) -> :class:`CameraCalib`."""
    parts = [p.strip() for p in str(text).split(',')]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) and v > 0 for v in values):
        raise Mono3DInputError(f'--intrinsics {text!r}: expected four positive finite numbers '
                               'fx,fy,cx,cy (pixels)')
    fx, fy, cx, cy = values
    return CameraCalib(_pad4(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])))


def _kitti_txt(path: str) -> CameraCalib:
    """KITTI object-detection calib text: ``P2:`` (12 numbers) and, if present,
    ``R0_rect:`` (9) and ``Tr_velo_to_cam:`` (12) -> ``lidar2cam = R0_rect Tr_velo_to_cam``."""
    fields = {}
    with open(path, encoding='utf-8', errors='replace') as f:
        for line in f:
            key, sep, rest = line.partition(':')
            if not sep:
                continue
            try:
                fields[key.strip()] = np.array([float(v) for v in rest.split()])
            except ValueError:
                continue
    p2 = fields.get('P2')
    if p2 is None or p2.size != 12:
        raise Mono3DInputError(f'calib file {path}: not a KITTI calib file (no "P2:" line '
                               'with 12 numbers)')
    cam2img = check_projection(p2.reshape(3, 4), f'calib file {path} (P2)')
    lidar2cam = None
    r0, tr = fields.get('R0_rect'), fields.get('Tr_velo_to_cam')
    if r0 is not None and tr is not None and r0.size == 9 and tr.size == 12:
        lidar2cam = _pad4(r0.reshape(3, 3)) @ _pad4(tr.reshape(3, 4))
    return CameraCalib(cam2img, lidar2cam)


class _PlainDataUnpickler(pickle.Unpickler):
    """Unpickles plain containers and numbers only (no classes: a calib file runs no code)."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f'refusing to load {module}.{name}')


def _matrix_dict(path: str) -> CameraCalib:
    """A ``.pkl`` / ``.json`` dict with ``cam2img`` (and optionally ``lidar2cam``), as
    mmdet3d's per-frame KITTI calib pickles hold them."""
    try:
        if path.endswith('.json'):
            with open(path, encoding='utf-8') as f:
                data = json.load(f)
        else:
            with open(path, 'rb') as f:
                data = _PlainDataUnpickler(f).load()
    except (pickle.UnpicklingError, json.JSONDecodeError, EOFError, UnicodeDecodeError,
            ValueError) as exc:
        raise Mono3DInputError(f'calib file {path}: unreadable ({exc})') from None
    if not isinstance(data, dict) or 'cam2img' not in data:
        raise Mono3DInputError(f'calib file {path}: expected a dict with a "cam2img" matrix')
    cam2img = check_projection(data['cam2img'], f'calib file {path} (cam2img)')
    lidar2cam = data.get('lidar2cam')
    if lidar2cam is not None:
        lidar2cam = np.asarray(lidar2cam, dtype=np.float64)
        if lidar2cam.shape not in ((3, 4), (4, 4)) or not np.isfinite(lidar2cam).all():
            raise Mono3DInputError(f'calib file {path}: lidar2cam must be a finite 3x4 or 4x4 '
                                   'matrix')
        lidar2cam = _pad4(lidar2cam)
    return CameraCalib(cam2img, lidar2cam)


def _existing(path: str, what: str) -> str:
    path = str(path)
    if not osp.isfile(path):
        raise Mono3DInputError(f'{what} {path}: no such file')
    return path


def read_kitti_calib(path: str) -> CameraCalib:
    """A KITTI calib file: ``.txt`` (``P2:`` line, see :func:`_kitti_txt`), or a ``.pkl`` /
    ``.json`` dict with ``cam2img`` (mmdet3d's per-frame calib pickles)."""
    path = _existing(path, 'calib file')
    if path.endswith(('.pkl', '.json')):
        return _matrix_dict(path)
    return _kitti_txt(path)


def read_nuscenes_calib(path: str) -> CameraCalib:
    """A nuScenes ``calibrated_sensor`` record (JSON dict with a 3x3 ``camera_intrinsic``),
    or a ``calibrated_sensor.json`` table holding exactly one camera record."""
    path = _existing(path, 'nuScenes calib file')
    try:
        with open(path, encoding='utf-8') as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise Mono3DInputError(f'nuScenes calib file {path}: not JSON ({exc})') from None
    records = data if isinstance(data, list) else [data]
    cameras = [r for r in records if isinstance(r, dict) and r.get('camera_intrinsic')]
    if len(cameras) != 1:
        raise Mono3DInputError(
            f'nuScenes calib file {path}: expected one calibrated_sensor record with a '
            f'camera_intrinsic, found {len(cameras)}')
    return CameraCalib(check_projection(cameras[0]['camera_intrinsic'],
                                        f'nuScenes calib file {path} (camera_intrinsic)'))
