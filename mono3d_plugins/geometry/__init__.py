"""Pure geometry shared by the plugins (no mm registries here)."""
from .intrinsics import CameraInputError, check_cam2img, to_4x4

__all__ = ['CameraInputError', 'check_cam2img', 'to_4x4']
