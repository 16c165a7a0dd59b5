"""Pinhole cameras mounted on the synthetic ego vehicle.

Frames (all right-handed, metres):

- **ego** (nuScenes-style ``ego``): origin on the ground plane below the ego's
  reference point, x forward, y left, z up. The ground plane is ``z = 0``.
- **lidar** (KITTI-style LiDAR frame, also the mmdet3d ``LiDAR`` box frame):
  the ego axes, origin :data:`LIDAR_HEIGHT` above the ground (the KITTI
  Velodyne height), so ``lidar2ego`` is a pure translation.
- **camera** (mmdet3d ``Camera`` frame): x right, y down, z forward.

Every camera sits above the ego origin at ``mount_height``; it is turned by
``yaw_deg`` about the vertical axis (0 looks along ego +x, 90 looks left,
180 looks backwards) and tilted by ``pitch_deg`` (positive looks down).
Pixel coordinates follow OpenCV: pixel ``(row, col)`` has its centre at
``(u, v) = (col, row)``; ``u = fx * x / z + cx``, ``v = fy * y / z + cy``.
"""
import math
import re
from dataclasses import asdict, dataclass, replace
from typing import Dict, Optional, Union

import numpy as np

#: Height of the lidar frame's origin above the ground plane (metres).
LIDAR_HEIGHT = 1.73

_NAME_RE = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_\-]*$')


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera on the ego vehicle.

    Args:
        name: File-system safe identifier; names the output folders
            (``images/<name>``) and the per-camera info file
            (``<name>_infos_<split>.pkl``).
        fx, fy: Focal lengths in pixels (> 0).
        cx, cy: Principal point in pixels.
        width, height: Image size in pixels.
        mount_height: Height of the optical centre above the ground (m, > 0).
        yaw_deg: Heading about the ego's vertical axis in degrees, counter-
            clockwise seen from above (0 forward, 180 backwards).
        pitch_deg: Downward tilt in degrees (0: optical axis parallel to the
            ground, horizon at ``v = cy``).
        info_key: Key of this camera in multi-view (nuScenes-style) infos,
            e.g. ``'CAM_FRONT'``; defaults to ``'CAM_' + name.upper()``.
    """

    name: str
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    mount_height: float
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    info_key: Optional[str] = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name) or self.name == 'mv':
            raise ValueError(f'camera name {self.name!r} must match {_NAME_RE.pattern} '
                             "and not be 'mv' (it names files and folders)")
        for key in ('fx', 'fy', 'cx', 'cy', 'mount_height', 'yaw_deg', 'pitch_deg'):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f'camera {self.name!r}: {key} must be finite, '
                                 f'got {getattr(self, key)!r}')
        for key in ('fx', 'fy', 'mount_height'):
            if getattr(self, key) <= 0:
                raise ValueError(f'camera {self.name!r}: {key} must be > 0, '
                                 f'got {getattr(self, key)!r}')
        for key in ('width', 'height'):
            value = getattr(self, key)
            if int(value) != value or value <= 0:
                raise ValueError(f'camera {self.name!r}: {key} must be a positive integer, '
                                 f'got {value!r}')
            object.__setattr__(self, key, int(value))
        if not -89.0 < self.pitch_deg < 89.0:
            raise ValueError(f'camera {self.name!r}: pitch_deg must lie in (-89, 89), '
                             f'got {self.pitch_deg!r}')
        if self.info_key is None:
            object.__setattr__(self, 'info_key', 'CAM_' + self.name.upper())

    # ----------------------------------------------------------------- matrices
    @property
    def intrinsics(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix ``K``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def cam2img(self) -> np.ndarray:
        """(4, 4) float64 projection ``[[K, 0], [0, 1]]`` as in KITTI-style infos."""
        mat = np.eye(4)
        mat[:3, :3] = self.intrinsics
        return mat

    @property
    def cam2ego(self) -> np.ndarray:
        """(4, 4) float64 rigid transform from camera to ego coordinates.

        Its rotation's columns are the camera's x (right), y (down) and z
        (forward) axes written in the ego frame.
        """
        yaw, pitch = math.radians(self.yaw_deg), math.radians(self.pitch_deg)
        cy_, sy_, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        mat = np.eye(4)
        mat[:3, 0] = (sy_, -cy_, 0.0)                      # right
        mat[:3, 1] = (-sp * cy_, -sp * sy_, -cp)           # down
        mat[:3, 2] = (cp * cy_, cp * sy_, -sp)             # forward
        mat[:3, 3] = (0.0, 0.0, self.mount_height)
        return mat

    @property
    def ego2cam(self) -> np.ndarray:
        """(4, 4) float64 inverse of :attr:`cam2ego`."""
        return rigid_inverse(self.cam2ego)

    @property
    def lidar2cam(self) -> np.ndarray:
        """(4, 4) float64 transform from the lidar frame to this camera."""
        return self.ego2cam @ lidar2ego()

    @property
    def lidar2img(self) -> np.ndarray:
        """(4, 4) float64 ``cam2img @ lidar2cam``."""
        return self.cam2img @ self.lidar2cam

    def scaled(self, factor: float, name: Optional[str] = None) -> 'CameraSpec':
        """The same camera with the image resized by ``factor``.

        Focal lengths, principal point and image size scale together, so the
        field of view and the horizon stay where they were (``cx``/``cy`` use
        the pixel-centre convention: ``c' = (c + 0.5) * factor - 0.5``).
        """
        if not factor > 0:
            raise ValueError(f'scale factor must be > 0, got {factor!r}')
        return replace(self, name=name or self.name, fx=self.fx * factor, fy=self.fy * factor,
                       cx=(self.cx + 0.5) * factor - 0.5, cy=(self.cy + 0.5) * factor - 0.5,
                       width=max(1, round(self.width * factor)),
                       height=max(1, round(self.height * factor)),
                       info_key=self.info_key)

    def to_dict(self) -> dict:
        """JSON-serialisable dict of the fields (``CameraSpec(**d)`` rebuilds it)."""
        return asdict(self)


def rigid_inverse(mat: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform ``[[R, t], [0, 1]]``."""
    out = np.eye(4)
    out[:3, :3] = mat[:3, :3].T
    out[:3, 3] = -mat[:3, :3].T @ mat[:3, 3]
    return out


def lidar2ego() -> np.ndarray:
    """(4, 4) float64 transform from the lidar frame to the ego frame."""
    mat = np.eye(4)
    mat[2, 3] = LIDAR_HEIGHT
    return mat


# nuScenes intrinsics / mounting heights / yaws are those of the calibration in
# mmdet3d's nuScenes test sample (scene n015-2018-08-02); pitch and the
# horizontal mounting offsets are set to zero.
PRESETS: Dict[str, CameraSpec] = {
    spec.name: spec for spec in (
        CameraSpec('kitti', 721.5377, 721.5377, 609.5593, 172.854, 1242, 375, 1.65,
                   info_key='CAM2'),
        CameraSpec('nus_front', 1266.417, 1266.417, 816.267, 491.507, 1600, 900, 1.511,
                   info_key='CAM_FRONT'),
        CameraSpec('nus_front_left', 1272.598, 1272.598, 826.615, 479.752, 1600, 900, 1.509,
                   yaw_deg=55.2, info_key='CAM_FRONT_LEFT'),
        CameraSpec('nus_front_right', 1260.847, 1260.847, 807.968, 495.334, 1600, 900, 1.496,
                   yaw_deg=-56.4, info_key='CAM_FRONT_RIGHT'),
        CameraSpec('nus_rear', 809.221, 809.221, 829.220, 481.778, 1600, 900, 1.579,
                   yaw_deg=180.0, info_key='CAM_BACK'),
        CameraSpec('nus_rear_left', 1256.741, 1256.741, 792.113, 492.776, 1600, 900, 1.591,
                   yaw_deg=108.6, info_key='CAM_BACK_LEFT'),
        CameraSpec('nus_rear_right', 1259.514, 1259.514, 807.253, 501.196, 1600, 900, 1.562,
                   yaw_deg=-110.8, info_key='CAM_BACK_RIGHT'),
    )
}


def get_camera(camera: Union[str, CameraSpec]) -> CameraSpec:
    """Resolve a preset name (see :data:`PRESETS`) or pass a spec through.

    Raises:
        ValueError: ``camera`` is a string that names no preset; the message
            lists the valid names.
    """
    if isinstance(camera, CameraSpec):
        return camera
    if isinstance(camera, str) and camera in PRESETS:
        return PRESETS[camera]
    raise ValueError(f'unknown camera preset {camera!r}; valid presets: '
                     + ', '.join(PRESETS))
