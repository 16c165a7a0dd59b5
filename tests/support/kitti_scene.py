"""A deterministic KITTI-like scene (16 frames x 3 cars): camera, boxes, KITTI annotations."""
import numpy as np
import torch
from mmdet3d.structures import CameraInstance3DBoxes, points_cam2img

from .cameras import KITTI_IMAGE_SIZE, KITTI_P2_000007

# KITTI CAM2 projection and image size.
CAM2IMG = np.array(KITTI_P2_000007)
IMG_WIDTH, IMG_HEIGHT = KITTI_IMAGE_SIZE
# LiDAR (x forward, y left, z up) -> camera (x right, y down, z forward).
LIDAR2CAM = np.array([[0.0, -1.0, 0.0, 0.0],
                      [0.0, 0.0, -1.0, 0.0],
                      [1.0, 0.0, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 1.0]])
NUM_FRAMES = 16


def image_boxes(boxes_3d):
    """``(N, 4)`` image boxes (x1, y1, x2, y2) of camera boxes ``(N, 7)``, clipped to the image.

    Computed the way ``KittiMetric.convert_valid_bboxes`` does for predictions (projected
    corners, min / max, clipped), so ground truth and perfect predictions agree in 2D too.
    """
    corners = CameraInstance3DBoxes(torch.as_tensor(boxes_3d, dtype=torch.float32)).corners
    uv = points_cam2img(corners, torch.as_tensor(CAM2IMG, dtype=torch.float32))
    boxes = torch.cat([uv.min(dim=1)[0], uv.max(dim=1)[0]], dim=1).numpy().astype(np.float64)
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, IMG_WIDTH)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, IMG_HEIGHT)
    return boxes


def _frame_boxes(rng):
    """``(3, 7)`` camera boxes (x, y, z, l, h, w, ry), bottom centre on a ground 1.65 m below.

    Lanes x = -4, 0, 4 (+-0.3); the outer lanes at 11-14 m depth, the middle one at 18-21 m, so
    that no two cars overlap (centres > 5.2 m apart, half-diagonals < 2.43 m), every car is
    fully in the image and taller than 40 px (KITTI 'easy').
    """
    x = np.array([-4.0, 0.0, 4.0]) + rng.uniform(-0.3, 0.3, 3)
    z = np.array([rng.uniform(11, 14), rng.uniform(18, 21), rng.uniform(11, 14)])
    y = 1.65 + rng.uniform(-0.05, 0.05, 3)
    dims = np.stack([rng.uniform(3.5, 4.5, 3), rng.uniform(1.45, 1.7, 3),
                     rng.uniform(1.5, 1.8, 3)], axis=1)
    ry = rng.uniform(-np.pi, np.pi, 3)
    return np.concatenate([np.stack([x, y, z], axis=1), dims, ry[:, None]], axis=1)


def kitti_annos(boxes_3d, scores, dtype=np.float64):
    """KITTI annotation dict (the format of ``kitti_eval``) of Cars ``(N, 7)`` with scores.

    ``dtype`` float32 gives detections as ``KittiMetric`` makes them from model outputs (and
    lets the kitti_eval tests share numba's compiled specialisations with the metric's test).
    """
    num = len(boxes_3d)
    annos = {
        'truncated': np.zeros(num),
        'alpha': boxes_3d[:, 6] - np.arctan2(boxes_3d[:, 0], boxes_3d[:, 2]),
        'bbox': image_boxes(boxes_3d),
        'dimensions': boxes_3d[:, 3:6],
        'location': boxes_3d[:, :3],
        'rotation_y': boxes_3d[:, 6],
        'score': np.asarray(scores),
    }
    annos = {k: v.astype(dtype) for k, v in annos.items()}
    return dict(annos, name=np.array(['Car'] * num), occluded=np.zeros(num, dtype=np.int64))


def make_scene(seed=2026):
    """``(frames, scores)``: per frame ``(3, 7)`` camera boxes and ``(3,)`` detection scores."""
    rng = np.random.default_rng(seed)
    frames = [_frame_boxes(rng) for _ in range(NUM_FRAMES)]
    scores = [rng.uniform(0.3, 1.0, 3) for _ in range(NUM_FRAMES)]
    return frames, scores
