r"""The GAC3D geometric ground-guide module (thesis Sec. 5.5, Figs. 5.18-5.19), used at inference.

The keypoint least squares
(:func:`~mono3d_plugins.geometry.keypoint_solver.solve_center_from_keypoints`) determines
the depth of an object only through the spread of its keypoints, which is small and noisy
for distant objects. The ground guide adds the flat-ground model
(:mod:`mono3d_plugins.geometry.ground_plane`: a level camera ``h_cam`` above the ground,
the plane ``y = h_cam``) as a prior, a "pseudo-position" of the object (Sec. 5.5.1):

* the object stands on the ground, so its gravity centre has ``y = h_cam - h / 2``;
* its pseudo-contact point (keypoint 9, the ground point under the centre) lies on the
  ground, so the row ``v_c`` of that keypoint gives the depth

      z_suggest = z(v_c) = (f_y h_cam + T_y - v_c P23) / (v_c - c_y),  clipped to [0, max_depth]

  (:func:`~mono3d_plugins.geometry.ground_plane.ground_depth_per_row`; ``max_depth`` for
  rows at or above the horizon).

Both enter the normalised keypoint system ``A C = b`` (``A (N, 18, 3)``, rows divided by
``f_x`` / ``f_y``) as a ridge (Sec. 5.5.2):

    C = (A^T A + Lambda)^-1 (A^T b + theta)
    Lambda = diag(0, lambda, r lambda)
    theta  = (0, (h_cam - h / 2) lambda, r lambda z_suggest),        r = 0.0025

i.e. the minimiser of ``|A C - b|^2 + lambda (C_y - (h_cam - h/2))^2
+ r lambda (C_z - z_suggest)^2``. The weight depends on the contact row,

    lambda(v_c) = lambda_scale * exp(-(clamp(v_c, v_min, v_max) - v_min) / v_range)

with the thesis' ``lambda_scale = 0.5, v_min = 170, v_max = 380, v_range = 210``: KITTI
pixel rows (375-row images, horizon ``c_y`` ~ 173-180), so far objects (``v_c`` near the
horizon) lean on the ground most (``lambda = 0.5``) and near ones least
(``0.5 e^-1 = 0.18``). For other cameras / image sizes set them accordingly (e.g. scale
the rows with the image height). ``lambda = 0`` (``enabled=False`` or
``lambda_scale=0``) is the plain least squares, exactly.

Shapes: ``N`` detections, ``keypoints_2d (N, 10, 2)`` original-image pixels (8 corners in
``CameraInstance3DBoxes.corners`` order, the projected gravity centre, the pseudo-contact
point), ``dims (N, 3)`` ``(l, h, w)``, ``yaw (N,)``, ``cam2img`` one 3x3 / 3x4 / 4x4 matrix
or ``(N or 1, r, c)``, ``camera_height`` a float or ``(N,)`` (per detection, e.g. one
image's value repeated). Output: gravity centres ``(N, 3)`` (camera frame) and
``z_suggest (N,)``; :func:`gravity_to_bottom_center` gives mmdet3d's bottom centre.

**Camera height** (:meth:`GroundGuide.camera_height_for`). ``height_source='fixed'``:
``camera_height`` (KITTI: 1.65 m). ``'extrinsics'``: from the sample's metainfo, the
``cam2ego`` matrix when present (nuScenes; its ego frame has the origin on the ground; not
in mmdet3d's default ``Pack3DDetInputs.meta_keys``, add it), else ``lidar2cam`` with the
LiDAR ``lidar_height_above_ground`` (KITTI Velodyne: 1.73 m) above the ground. A sample
with neither: ``strict=True`` raises :class:`CameraInputError` naming it; ``strict=False``
(default) uses ``camera_height`` and warns once per ``GroundGuide``.
"""
import warnings
from typing import Optional, Tuple, Union

import torch
from mmdet3d.registry import TASK_UTILS
from torch import Tensor

from mono3d_plugins.geometry.ground_plane import camera_height_from_extrinsics, ground_depth_per_row
from mono3d_plugins.geometry.intrinsics import Cam2Img, CameraInputError, sample_name
from mono3d_plugins.geometry.keypoint_solver import solve_center_from_keypoints
from mono3d_plugins.geometry.keypoints import (
    CONTACT_INDEX,
    NUM_BOX_KEYPOINTS,
    NUM_SOLVER_KEYPOINTS,
    bottom_to_gravity_center,
    gravity_to_bottom_center,
)

from ..checks import check_choice

__all__ = ['GroundGuide', 'gravity_to_bottom_center']

HEIGHT_SOURCES = ('extrinsics', 'fixed')


@TASK_UTILS.register_module()
class GroundGuide:
    """Ground-plane prior on the keypoint least-squares centre (see the module docstring).

    Args:
        camera_height: metres above the ground; the value for ``height_source='fixed'``
            and the fallback of ``'extrinsics'`` (KITTI: 1.65).
        height_source: ``'extrinsics'`` (metainfo ``cam2ego``, else ``lidar2cam``) or
            ``'fixed'``.
        lidar_height_above_ground: height of the ``lidar2cam`` frame's origin above the
            ground (KITTI Velodyne 1.73 m); only for the ``lidar2cam`` path.
        strict: with ``'extrinsics'``, raise on a sample without ``cam2ego`` / ``lidar2cam``
            instead of falling back to ``camera_height`` (with a one-time warning).
        max_depth: clip of the ground depth, and the depth of rows at / above the horizon.
        lambda_scale, v_min, v_max, v_range: ``lambda(v) = lambda_scale *
            exp(-(clamp(v, v_min, v_max) - v_min) / v_range)``; defaults are the thesis'
            KITTI pixel rows.
        depth_prior_ratio: ``r``, the weight of the depth prior relative to the height
            prior (thesis: 0.0025).
        enabled: ``False`` makes :meth:`refine` the plain least squares (``lambda = 0``).
        on_degenerate: passed to ``solve_center_from_keypoints`` (``'raise'`` / ``'nan'``);
            with ``lambda > 0`` the system is never rank-deficient.
        cam2ego_key, lidar2cam_key, cam2img_key: metainfo keys.
    """

    def __init__(self,
                 camera_height: float = 1.65,
                 height_source: str = 'extrinsics',
                 lidar_height_above_ground: float = 1.73,
                 strict: bool = False,
                 max_depth: float = 75.0,
                 lambda_scale: float = 0.5,
                 v_min: float = 170.0,
                 v_max: float = 380.0,
                 v_range: float = 210.0,
                 depth_prior_ratio: float = 0.0025,
                 enabled: bool = True,
                 on_degenerate: str = 'raise',
                 cam2ego_key: str = 'cam2ego',
                 lidar2cam_key: str = 'lidar2cam',
                 cam2img_key: str = 'cam2img') -> None:
        check_choice('height_source', height_source, HEIGHT_SOURCES, 'GroundGuide')
        if not camera_height > 0:
            raise ValueError(f'GroundGuide: camera_height must be positive, got {camera_height}')
        if not max_depth > 0:
            raise ValueError(f'GroundGuide: max_depth must be positive, got {max_depth}')
        if not (v_range > 0 and v_max >= v_min and lambda_scale >= 0
                and depth_prior_ratio >= 0):
            raise ValueError('GroundGuide: need v_range > 0, v_max >= v_min, lambda_scale >= 0 '
                             f'and depth_prior_ratio >= 0; got v_range={v_range}, v_min={v_min}, '
                             f'v_max={v_max}, lambda_scale={lambda_scale}, '
                             f'depth_prior_ratio={depth_prior_ratio}')
        if on_degenerate not in ('raise', 'nan'):
            raise ValueError(f"GroundGuide: on_degenerate must be 'raise' or 'nan', got "
                             f'{on_degenerate!r}')
        self.camera_height = float(camera_height)
        self.height_source = height_source
        self.lidar_height_above_ground = float(lidar_height_above_ground)
        self.strict = strict
        self.max_depth = float(max_depth)
        self.lambda_scale = float(lambda_scale)
        self.v_min, self.v_max, self.v_range = float(v_min), float(v_max), float(v_range)
        self.depth_prior_ratio = float(depth_prior_ratio)
        self.enabled = enabled
        self.on_degenerate = on_degenerate
        self.cam2ego_key, self.lidar2cam_key = cam2ego_key, lidar2cam_key
        self.cam2img_key = cam2img_key
        self._warned_fallback = False

    to_bottom_center = staticmethod(gravity_to_bottom_center)

    # ------------------------------------------------------------------ camera height
    def camera_height_for(self, img_meta: dict) -> float:
        """The camera height (m) of one sample from its metainfo (class docstring)."""
        if self.height_source == 'fixed':
            return self.camera_height
        name = sample_name(img_meta)
        cam2ego = img_meta.get(self.cam2ego_key)
        lidar2cam = img_meta.get(self.lidar2cam_key)
        if cam2ego is not None:
            height = self._height(name, self.cam2ego_key, cam2ego, as_frame2cam=False)
        elif lidar2cam is not None:
            height = self._height(name, self.lidar2cam_key, lidar2cam, as_frame2cam=True,
                                  origin_height=self.lidar_height_above_ground)
        elif self.strict:
            raise CameraInputError(
                f'GroundGuide: {name} has neither {self.cam2ego_key} nor {self.lidar2cam_key} '
                "in its metainfo (height_source='extrinsics', strict=True); add the key to "
                "Pack3DDetInputs.meta_keys or use height_source='fixed'")
        else:
            if not self._warned_fallback:
                warnings.warn(
                    f'GroundGuide: {name} has neither {self.cam2ego_key} nor '
                    f'{self.lidar2cam_key} in its metainfo; using the fixed camera_height '
                    f'{self.camera_height} m for it and any other such sample (warned once)',
                    stacklevel=2)
                self._warned_fallback = True
            height = self.camera_height
        return height

    def _height(self, name: str, key: str, matrix, as_frame2cam: bool,
                origin_height: float = 0.0) -> float:
        if isinstance(matrix, Tensor):
            matrix = matrix.detach().cpu().double()
        kwargs = {'frame2cam' if as_frame2cam else 'cam2frame': matrix}
        height = camera_height_from_extrinsics(ground_height_of_frame_origin=origin_height,
                                               where=f'GroundGuide: {name} {key}', **kwargs)
        if height.ndim != 0:
            raise CameraInputError(f'GroundGuide: {name}: {key} must be one 4x4 matrix, got '
                                   f'shape {tuple(height.shape)} + (4, 4)')
        height = float(height)
        if not height > 0:
            raise CameraInputError(f'GroundGuide: {name}: the camera height from {key} is '
                                   f'{height:.4g} m (not above the ground)')
        return height

    # ------------------------------------------------------------------ maths
    def ridge_weights(self, v_contact: Tensor) -> Tensor:
        """``lambda(v_c)`` of the class docstring, shape of ``v_contact`` (0 if disabled)."""
        v = v_contact.clamp(self.v_min, self.v_max)
        lam = self.lambda_scale * torch.exp(-(v - self.v_min) / self.v_range)
        return lam if self.enabled else torch.zeros_like(lam)

    def refine(self, keypoints_2d: Tensor, dims: Tensor, yaw: Tensor, cam2img: Cam2Img,
               camera_height: Optional[Union[float, Tensor]] = None,
               weights: Optional[Tensor] = None) -> Tuple[Tensor, Tensor]:
        """Ground-guided gravity centres.

        Args:
            keypoints_2d: ``(N, 10, 2)`` original-image pixels (8 corners, centre, contact).
            dims: ``(N, 3)`` ``(l, h, w)``.
            yaw: ``(N,)``.
            cam2img: one matrix or ``(N or 1, r, c)``.
            camera_height: float, 0-d, ``(1,)`` or ``(N,)`` metres; ``None``: the configured
                ``camera_height``.
            weights: optional ``(N, 9)`` keypoint weights (``W`` in ``A^T W A``).

        Returns:
            tuple: centres ``(N, 3)`` (gravity centre, camera frame) and ``z_suggest (N,)``.
        """
        if keypoints_2d.ndim != 3 or tuple(keypoints_2d.shape[1:]) != (NUM_BOX_KEYPOINTS, 2):
            raise ValueError('GroundGuide.refine: keypoints_2d must be (N, 10, 2) (8 corners, '
                             f'centre, contact point), got {tuple(keypoints_2d.shape)}')
        n = keypoints_2d.shape[0]
        if tuple(dims.shape) != (n, 3) or tuple(yaw.shape) != (n, ):
            raise ValueError(f'GroundGuide.refine: {n} detections of keypoints but dims '
                             f'{tuple(dims.shape)} (want ({n}, 3)) and yaw {tuple(yaw.shape)} '
                             f'(want ({n},))')
        if camera_height is None:
            camera_height = self.camera_height
        height = torch.as_tensor(camera_height, dtype=keypoints_2d.dtype,
                                 device=keypoints_2d.device)
        if height.ndim > 1 or height.ndim == 1 and height.shape[0] not in (1, n):
            raise ValueError(f'GroundGuide.refine: camera_height must be a float or have shape '
                             f'(1,) or ({n},), got {tuple(height.shape)}')
        height = height.reshape(-1).expand(n) if height.ndim else height.expand(n)
        v_contact = keypoints_2d[:, CONTACT_INDEX, 1]
        z_suggest = ground_depth_per_row(v_contact, cam2img, height,
                                         max_depth=self.max_depth)
        lam = self.ridge_weights(v_contact)
        zero = torch.zeros_like(lam)
        ratio = self.depth_prior_ratio
        lam_diag = torch.stack([zero, lam, ratio * lam], dim=-1)
        # an object standing on the ground y = h_cam: its gravity centre's y
        ground_y = bottom_to_gravity_center(torch.stack([zero, height, zero], dim=-1),
                                            dims.to(lam))[:, 1]
        theta = torch.stack([zero, ground_y * lam, ratio * lam * z_suggest], dim=-1)
        centers = solve_center_from_keypoints(keypoints_2d[:, :NUM_SOLVER_KEYPOINTS], dims,
                                              yaw, cam2img,
                                              weights=weights, ridge=(lam_diag, theta),
                                              on_degenerate=self.on_degenerate)
        return centers, z_suggest

    def refine_from_meta(self, keypoints_2d: Tensor, dims: Tensor, yaw: Tensor,
                         img_meta: dict) -> Tuple[Tensor, Tensor]:
        """:meth:`refine` with ``cam2img`` and the camera height read from one image's meta."""
        cam2img = img_meta.get(self.cam2img_key)
        if cam2img is None:
            raise CameraInputError(f'GroundGuide: {sample_name(img_meta)} has no '
                                   f'{self.cam2img_key}')
        return self.refine(keypoints_2d, dims, yaw, cam2img, self.camera_height_for(img_meta))

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(height_source={self.height_source!r}, '
                f'camera_height={self.camera_height}, lambda_scale={self.lambda_scale}, '
                f'v=({self.v_min}, {self.v_max}, {self.v_range}), max_depth={self.max_depth}, '
                f'enabled={self.enabled})')
