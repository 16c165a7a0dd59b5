"""Pure geometry shared by the plugins (no mm registries here)."""
from .intrinsics import CameraInputError, check_cam2img, to_4x4
from .virtual_camera import apply_affine, virtual_camera, warp_instances_2d

__all__ = ['CameraInputError', 'apply_affine', 'check_cam2img', 'to_4x4', 'virtual_camera',
           'warp_instances_2d']
