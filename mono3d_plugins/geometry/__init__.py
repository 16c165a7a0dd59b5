"""Pure geometry shared by the plugins (no mm registries here)."""
from .ground_plane import camera_height_from_extrinsics, ground_depth_per_row
from .intrinsics import CameraInputError, check_cam2img, to_4x4
from .keypoints import (
    DegenerateKeypointsError,
    alpha_to_yaw,
    box3d_keypoints,
    project_points,
    solve_center_from_keypoints,
    wrap_to_pi,
    yaw_to_alpha,
)
from .virtual_camera import apply_affine, virtual_camera, warp_instances_2d

__all__ = ['CameraInputError', 'DegenerateKeypointsError', 'alpha_to_yaw', 'apply_affine',
           'box3d_keypoints', 'camera_height_from_extrinsics', 'check_cam2img',
           'ground_depth_per_row', 'project_points', 'solve_center_from_keypoints', 'to_4x4',
           'virtual_camera', 'warp_instances_2d', 'wrap_to_pi', 'yaw_to_alpha']
