"""Headless pictures of monocular 3D boxes: projected into the image (OpenCV) and seen from
above (matplotlib, Agg backend).

Boxes are mmdet3d camera boxes ``(N, 7)`` ``[x, y, z, l, h, w, ry]`` with ``(x, y, z)`` the
bottom centre (``CameraInstance3DBoxes``, KITTI's convention: x right, y down, z forward,
``ry`` about y). Their corners follow ``CameraInstance3DBoxes.corners``: corner ``k`` sits at
local offsets ``(b_x - 1/2) l, (b_y - 1) h, (b_z - 1/2) w`` with the bits ``b`` of
:data:`CORNER_BITS`, so two corners share an edge iff their bits differ in one place.
"""
from typing import Optional, Sequence, Tuple

import cv2
import numpy as np

#: (b_x, b_y, b_z) of the 8 corners in ``CameraInstance3DBoxes.corners`` order.
CORNER_BITS = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 0],
                        [1, 0, 0], [1, 0, 1], [1, 1, 1], [1, 1, 0]])
#: The 12 box edges: corner pairs whose bits differ in exactly one place.
EDGES = tuple((i, j) for i in range(8) for j in range(i + 1, 8)
              if np.abs(CORNER_BITS[i] - CORNER_BITS[j]).sum() == 1)
#: The front face (local +x, the heading) and the footprint (b_y = 1) as corner cycles.
FRONT_FACE = (4, 5, 6, 7)
FOOTPRINT = (3, 2, 6, 7)
#: Ground truth colour (BGR) in the image and in the bird's-eye view.
GT_COLOR = (60, 200, 60)
#: Per-label colours (BGR), matplotlib's tab10 order.
PALETTE = ((180, 119, 31), (14, 127, 255), (40, 39, 214), (44, 160, 44), (189, 103, 148),
           (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23))
#: Nearest depth (m) a drawn corner may have.
MIN_DEPTH = 0.1


def label_color(label: int) -> Tuple[int, int, int]:
    """BGR colour of a class label."""
    return PALETTE[int(label) % len(PALETTE)]


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 8, 3) corners of (N, 7) bottom-centre camera boxes (module docstring order)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    local = (CORNER_BITS - [0.5, 1.0, 0.5])[None] * boxes[:, None, 3:6]
    c, s = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    zeros, ones = np.zeros_like(c), np.ones_like(c)
    # rotation about the camera's y axis by ry (CameraInstance3DBoxes' convention)
    rot = np.stack([np.stack([c, zeros, s], -1), np.stack([zeros, ones, zeros], -1),
                    np.stack([-s, zeros, c], -1)], -2)
    return np.einsum('nij,nkj->nki', rot, local) + boxes[:, None, :3]


def project(points: np.ndarray, cam2img: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Pixels (..., 2) and depths (...) of camera-frame points (..., 3) under ``cam2img``."""
    mat = np.eye(4)
    cam2img = np.asarray(cam2img, dtype=np.float64)
    mat[:cam2img.shape[0], :cam2img.shape[1]] = cam2img
    hom = points @ mat[:3, :3].T + mat[:3, 3]
    depth = hom[..., 2]
    return hom[..., :2] / np.maximum(depth, 1e-6)[..., None], depth


def draw_boxes(image: np.ndarray, boxes: np.ndarray, cam2img: np.ndarray,
               colors: Sequence[Tuple[int, int, int]], texts: Optional[Sequence[str]] = None,
               thickness: int = 2) -> np.ndarray:
    """Draw the projected edges of ``boxes`` on a copy of ``image`` (BGR uint8).

    The front face gets a cross (heading); edges with a corner nearer than
    :data:`MIN_DEPTH` are skipped; ``texts`` are written above each box.
    """
    out = image.copy()
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    if not len(boxes):
        return out
    uv, depth = project(box_corners(boxes), cam2img)
    size = (out.shape[1], out.shape[0])
    for k, color in enumerate(colors):
        lines = list(EDGES) + [(FRONT_FACE[0], FRONT_FACE[2]), (FRONT_FACE[1], FRONT_FACE[3])]
        for i, j in lines:
            if min(depth[k, i], depth[k, j]) < MIN_DEPTH:
                continue
            p, q = uv[k, i], uv[k, j]
            if not np.isfinite([*p, *q]).all() or np.abs([*p, *q]).max() > 1e5:
                continue
            ok, a, b = cv2.clipLine((0, 0, *size), tuple(int(round(v)) for v in p),
                                    tuple(int(round(v)) for v in q))
            if ok:
                cv2.line(out, a, b, color, thickness, cv2.LINE_AA)
        if texts is not None and (depth[k] >= MIN_DEPTH).all():
            x, y = uv[k, :, 0].min(), uv[k, :, 1].min()
            org = (int(np.clip(x, 0, size[0] - 60)), int(np.clip(y - 4, 12, size[1] - 2)))
            cv2.putText(out, texts[k], org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1,
                        cv2.LINE_AA)
    return out


def draw_bev(ax, boxes: np.ndarray, colors: Sequence, label: Optional[str] = None,
             linestyle: str = '-') -> None:
    """Footprints of ``boxes`` on a matplotlib axis, x (right) horizontal, z (forward) up;
    the front edge is drawn thicker. ``colors`` are BGR tuples (converted) or matplotlib
    colours."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 7)
    corners = box_corners(boxes)[:, :, [0, 2]] if len(boxes) else np.zeros((0, 8, 2))
    for k, color in enumerate(colors):
        if isinstance(color, tuple) and len(color) == 3 and max(color) > 1:
            color = tuple(c / 255.0 for c in color[::-1])
        ring = corners[k, list(FOOTPRINT) + [FOOTPRINT[0]]]
        ax.plot(ring[:, 0], ring[:, 1], color=color, lw=1.2, ls=linestyle,
                label=label if k == 0 else None)
        front = corners[k, [FOOTPRINT[2], FOOTPRINT[3]]]
        ax.plot(front[:, 0], front[:, 1], color=color, lw=2.6, ls=linestyle)


def bev_figure(pred_boxes: np.ndarray, pred_colors: Sequence,
               gt_boxes: Optional[np.ndarray] = None, cam2img: Optional[np.ndarray] = None,
               image_width: Optional[int] = None, title: str = '',
               max_range: Optional[float] = None):
    """A matplotlib figure (Agg) of predicted (class colours) and GT (green, dashed)
    footprints, the camera at the origin and, given ``cam2img`` and ``image_width``, the
    edges of its field of view."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5.5))
    if gt_boxes is not None and len(gt_boxes):
        draw_bev(ax, gt_boxes, [GT_COLOR] * len(gt_boxes), label='ground truth',
                 linestyle='--')
    draw_bev(ax, pred_boxes, pred_colors, label='prediction')
    all_boxes = [b for b in (pred_boxes, gt_boxes) if b is not None and len(b)]
    far = max([np.asarray(b)[:, 2].max() for b in all_boxes], default=20.0)
    z_max = max_range or max(10.0, 1.1 * far)
    if cam2img is not None and image_width:
        fx, cx = float(cam2img[0][0]), float(cam2img[0][2])
        for u in (0.0, float(image_width)):
            ax.plot([0, (u - cx) / fx * z_max], [0, z_max], color='0.6', lw=0.8)
    ax.plot([0], [0], marker='^', color='k', ms=8)
    ax.set_xlim(-z_max * 0.6, z_max * 0.6)
    ax.set_ylim(-1, z_max)
    ax.set_aspect('equal')
    ax.set_xlabel('x (m, right)')
    ax.set_ylabel('z (m, forward)')
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=9)
    if all_boxes:
        ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    return fig
