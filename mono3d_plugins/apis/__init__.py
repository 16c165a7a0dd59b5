"""Inference on one's own images: :class:`Mono3DInferencer` (any monocular config of this
package or upstream's, the camera given with every image), the camera readers and the
headless pictures it draws."""
from .camera import (
    CameraCalib,
    Mono3DInputError,
    parse_intrinsics,
    read_kitti_calib,
    read_nuscenes_calib,
)
from .inferencer import Mono3DInferencer, boxes_to_json, input_size, read_image
from .visualization import bev_figure, box_corners, draw_boxes

__all__ = ['CameraCalib', 'Mono3DInferencer', 'Mono3DInputError', 'bev_figure', 'box_corners',
           'boxes_to_json', 'draw_boxes', 'input_size', 'parse_intrinsics', 'read_image',
           'read_kitti_calib', 'read_nuscenes_calib']
