"""mono3d_plugins.apis.visualization: corners, edges and drawing of camera boxes."""
import numpy as np
import torch
from mmdet3d.structures import CameraInstance3DBoxes

from mono3d_plugins.apis.visualization import (
    EDGES,
    FOOTPRINT,
    FRONT_FACE,
    bev_figure,
    box_corners,
    draw_boxes,
    project,
)


def _boxes(seed=0, n=6):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform([-5, 0.5, 5], [5, 2, 40], (n, 3)),
                           rng.uniform([3, 1.4, 1.5], [5, 1.7, 1.9], (n, 3)),
                           rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)


def test_corners_are_mmdet3d_camera_box_corners():
    boxes = _boxes()
    expected = CameraInstance3DBoxes(torch.from_numpy(boxes)).corners.numpy()
    np.testing.assert_allclose(box_corners(boxes), expected, atol=1e-6)


def test_edges_footprint_and_front_face():
    boxes = _boxes(1)
    corners = box_corners(boxes)
    assert len(EDGES) == 12
    for k, box in enumerate(boxes):
        lengths = sorted(np.linalg.norm(corners[k, i] - corners[k, j]) for i, j in EDGES)
        expected = sorted([box[3]] * 4 + [box[4]] * 4 + [box[5]] * 4)
        np.testing.assert_allclose(lengths, expected, rtol=1e-9)
        # the footprint lies on the ground (bottom y) and the front face ahead along the heading
        np.testing.assert_allclose(corners[k, list(FOOTPRINT), 1], box[1])
        heading = np.array([np.cos(box[6]), 0.0, -np.sin(box[6])])
        front = corners[k, list(FRONT_FACE)].mean(0) - (box[:3] - [0, box[4] / 2, 0])
        np.testing.assert_allclose(front, heading * box[3] / 2, atol=1e-9)


def test_drawing_marks_the_projected_box_and_keeps_the_input():
    cam2img = np.array([[700.0, 0, 320, 0], [0, 700.0, 120, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    image = np.zeros((240, 640, 3), np.uint8)
    box = np.array([[0.0, 1.6, 15.0, 4.0, 1.5, 1.7, 0.3]])
    out = draw_boxes(image, box, cam2img, [(0, 0, 255)], ['Car 0.90'])
    assert image.max() == 0 and out.shape == image.shape
    uv, depth = project(box_corners(box)[0], cam2img)
    assert (depth > 0).all()
    x0, y0 = np.floor(uv.min(0)).astype(int)
    x1, y1 = np.ceil(uv.max(0)).astype(int)
    red = out[..., 2] > 0
    ys, xs = np.nonzero(red)
    # every drawn pixel lies within the projected hull (+ line width and the label above it)
    assert xs.min() >= x0 - 2 and xs.max() <= max(x1 + 2, x0 + 80) and ys.max() <= y1 + 2
    assert red[:, x0:x1].any() and red.sum() > 200
    # a box behind the camera draws nothing
    behind = box.copy()
    behind[0, 2] = -15.0
    assert draw_boxes(image, behind, cam2img, [(0, 0, 255)]).max() == 0


def test_bev_figure_draws_headless(tmp_path):
    fig = bev_figure(_boxes(2), [(0, 0, 255)] * 6, _boxes(3), np.eye(3) * 700, 1242, 'test')
    fig.savefig(tmp_path / 'bev.png')
    assert (tmp_path / 'bev.png').stat().st_size > 1000
