"""OpenCV rasteriser for :class:`~.scene.Scene` objects seen by a :class:`~.cameras.CameraSpec`.

What one :func:`render` call draws, in the camera's pixel grid:

- **Sky** above the horizon: a vertical gradient in the ray's elevation angle.
- **Ground** below it: every pixel's ray is intersected with the plane
  ``z = 0`` and the scene's texture (checkerboard times plane waves, in
  metres on the ground) is evaluated there, so the horizon line, the
  checker's vanishing lines and its shrinking squares are exact perspective
  cues. The checker fades where one pixel covers half a square (no aliasing)
  and everything fades into the horizon colour with distance.
- **Objects**: each box face that faces the camera is clipped against the
  near plane ``z = Z_NEAR`` (so boxes partly behind the camera stay sane),
  projected and filled with ``cv2.fillConvexPoly``, Lambertian-shaded by
  the fixed :data:`SUN_DIRECTION` (the front face, the first of :data:`_FACES`, in
  ``Object3D.front_color`` where set). Objects are drawn in painter's order (far
  to near); every pixel of an object's silhouette takes the depth where its
  ray enters the box (the largest plane depth over the faces turned to the
  camera, which also picks the face, hence the shade, it sees) and passes a
  depth test, so the image, the depth map and the id mask agree even where
  painter's order of whole boxes would be wrong.

Depth is the camera-frame ``z`` (metres) of the surface seen at each pixel
centre: the face plane for objects, ``z = fy * h / (v - cy)`` for the ground
under a pitch-0 camera, and 0 for the sky.

Per-object annotations (:class:`ObjectView`) come from the same geometry:
the 3D box in camera coordinates as ``CameraInstance3DBoxes`` expects, the
projection of its gravity centre, the 2D box of the near-clipped projection
within the image, truncation (fraction of the unclipped 2D box outside the
image) and occlusion (fraction of the object's in-image silhouette hidden by
nearer objects).
"""
import functools
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple, Union

import cv2
import numpy as np

from .cameras import CameraSpec, get_camera
from .scene import GroundStyle, Object3D, Scene

#: Unit vector towards the sun in the ego frame (x forward, y left, z up).
SUN_DIRECTION = np.array([-0.3, 0.4, 0.87]) / np.linalg.norm([-0.3, 0.4, 0.87])
#: Ambient share of the Lambertian shading: ``ambient + (1 - ambient) * max(0, n . sun)``.
AMBIENT = 0.45
#: Near clipping plane (camera z, metres).
Z_NEAR = 0.1
#: Distance (m) at which the ground has faded ~63 % into the horizon colour.
FOG_DISTANCE = 250.0
#: Upper bounds of the occluded fraction of occlusion levels 0 and 1 (KITTI's
#: "fully visible" / "partly occluded"); larger fractions get level 2.
OCCLUSION_BINS = (0.1, 0.5)

# Faces as corner-index cycles of Object3D.corners() with local outward normals; the first
# (normal +x, the heading) is the front.
_FACES = ((4, 6, 7, 5), (0, 1, 3, 2), (2, 3, 7, 6), (0, 4, 5, 1), (1, 5, 7, 3), (0, 2, 6, 4))
_FACE_NORMALS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                         dtype=np.float64)
_SHIFT = 4  # fixed-point bits of the polygon vertices given to OpenCV


@dataclass
class ObjectView:
    """One scene object as one camera sees it.

    Attributes:
        index: Position of the object in ``scene.objects``; its id in the
            instance mask is ``index + 1``.
        bbox_3d: ``[x, y, z, l, h, w, ry]`` in camera coordinates, ``(x, y, z)``
            the bottom centre (mmdet3d ``CameraInstance3DBoxes`` with origin
            ``(0.5, 1.0, 0.5)``), ``ry`` in ``[-pi, pi)``.
        center_3d: (3,) gravity centre in camera coordinates.
        center_2d: (2,) projection ``(u, v)`` of ``center_3d``.
        depth: ``center_3d[2]``.
        bbox: ``[x1, y1, x2, y2]``: extent of the near-clipped projected box
            intersected with the pixel-centre extent ``[0, W-1] x [0, H-1]`` of
            the image (like mmdet3d's converters: hull of the corners in front
            of the camera, intersected with the canvas).
        bbox_unclipped: Extent of the near-clipped projected box.
        truncated: Fraction of ``bbox_unclipped``'s area outside the image.
        occlusion: Fraction of the in-image silhouette hidden by other objects.
        occluded: ``occlusion`` binned by :data:`OCCLUSION_BINS` into 0/1/2.
        alpha: Observation angle ``ry - arctan2(x, z)`` wrapped to ``[-pi, pi)``.
        visible_px: Pixels showing the object.
        silhouette_px: In-image pixels of its silhouette, occluders ignored.
        visible: Whether it is annotated for this camera: centre in front of
            the camera, at least ``min_visible_px`` visible pixels and a 2D box
            at least ``min_box_px`` wide and high.
    """

    index: int
    bbox_3d: np.ndarray
    center_3d: np.ndarray
    center_2d: np.ndarray
    depth: float
    bbox: np.ndarray
    bbox_unclipped: np.ndarray
    truncated: float
    occlusion: float
    occluded: int
    alpha: float
    visible_px: int
    silhouette_px: int
    visible: bool


@dataclass
class RenderResult:
    """Output of :func:`render` for one camera.

    Attributes:
        image: (H, W, 3) uint8, BGR channel order (OpenCV / mmcv).
        depth: (H, W) float32 camera-frame z in metres, 0 where there is sky.
        mask: (H, W) int32 instance ids (object ``index + 1``, 0 for ground and
            sky), or ``None`` unless ``return_masks=True``.
        views: One :class:`ObjectView` per scene object, in scene order.
    """

    image: np.ndarray
    depth: np.ndarray
    mask: Optional[np.ndarray]
    views: List[ObjectView]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to ``[-pi, pi)``."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class _GroundTable:
    """Per-camera ray/ground intersections.

    Without roll the horizon is a horizontal image line, so the pixels whose
    ray hits the ground are the rows ``first_row:``; arrays are (rows, W).
    """

    first_row: int           # first image row whose pixel-centre ray points down
    gx: np.ndarray           # ground X of the hit (m, ego frame)
    gy: np.ndarray           # ground Y of the hit
    depth: np.ndarray        # camera z of the hit
    fog: np.ndarray          # (rows, W, 1) weight of the horizon colour (distance haze)
    footprint: np.ndarray    # ground length covered by one pixel (m)
    sky_t: np.ndarray        # (first_row, W, 1) ray elevation, 0 at the horizon, 1 at >= 30 deg


@functools.lru_cache(maxsize=8)
def _ground_table(camera: CameraSpec) -> _GroundTable:
    u = (np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    v = (np.arange(camera.height, dtype=np.float64) - camera.cy) / camera.fy
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], 1.0), axis=-1)
    dirs = rays @ camera.cam2ego[:3, :3].T            # ego-frame directions, camera z = 1
    down = -dirs[..., 2]
    first = int(np.searchsorted(down[:, 0] > 1e-9, True))  # down grows with the row
    sky, dirs, down = dirs[:first], dirs[first:], down[first:]
    t = camera.mount_height / down                    # camera z of the ground hit
    norm2 = (dirs ** 2).sum(-1)
    elev = np.arctan2(sky[..., 2], np.hypot(sky[..., 0], sky[..., 1]))
    f32 = np.float32
    return _GroundTable(
        first_row=first, gx=(t * dirs[..., 0]).astype(f32), gy=(t * dirs[..., 1]).astype(f32),
        depth=t.astype(f32),
        fog=(1 - np.exp(-t * np.sqrt(norm2) / FOG_DISTANCE)).astype(f32)[..., None],
        footprint=(t * norm2 / (camera.fy * down)).astype(f32),
        sky_t=np.clip(elev / (math.pi / 6), 0, 1).astype(f32)[..., None])


def _background(camera: CameraSpec, style: GroundStyle) -> Tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) float32 RGB and (H, W) float32 depth of sky and ground."""
    tab = _ground_table(camera)
    rgb = np.empty((camera.height, camera.width, 3), np.float32)
    depth = np.zeros((camera.height, camera.width), np.float32)
    c, s = math.cos(style.angle), math.sin(style.angle)
    scale = 1.0 / style.checker
    cells = (np.floor((c * scale) * tab.gx + (s * scale) * tab.gy + style.offset[0] * scale)
             + np.floor((c * scale) * tab.gy - (s * scale) * tab.gx + style.offset[1] * scale))
    sign = 4 * np.floor(0.5 * cells) - 2 * cells + 1      # +1 on even cells, -1 on odd ones
    fade = np.clip(1 - tab.footprint * (2 * scale), 0, 1)
    shade = 1 + 0.15 * fade * sign
    for kx, ky, phase, amp in style.waves:
        shade += amp * np.sin(kx * tab.gx + ky * tab.gy + phase)
    horizon = np.asarray(style.sky_horizon, np.float32)
    zenith = np.asarray(style.sky_zenith, np.float32)
    rgb[tab.first_row:] = ((shade[..., None] * (1 - tab.fog)) * np.asarray(style.color, np.float32)
                           + tab.fog * horizon)
    depth[tab.first_row:] = tab.depth
    rgb[:tab.first_row] = horizon + tab.sky_t * (zenith - horizon)
    return rgb, depth


def clip_polygon(poly: np.ndarray, axis: int, bound: float, upper: bool = False) -> np.ndarray:
    """Clip a convex (N, D) polygon to the half-space ``poly[:, axis] >= bound``.

    With ``upper=True`` the half-space is ``poly[:, axis] <= bound``.
    Sutherland-Hodgman against one plane; returns (M, D), M == 0 when
    nothing is left.
    """
    sign = -1.0 if upper else 1.0
    if (sign * (poly[:, axis] - bound) >= 0).all():
        return poly
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        a_in, b_in = sign * (a[axis] - bound) >= 0, sign * (b[axis] - bound) >= 0
        if a_in:
            out.append(a)
        if a_in != b_in:
            out.append(a + (b - a) * ((bound - a[axis]) / (b[axis] - a[axis])))
    return np.array(out, dtype=np.float64).reshape(-1, poly.shape[1])


def clip_polygon_near(poly: np.ndarray, z_near: float = Z_NEAR) -> np.ndarray:
    """Clip a convex (N, 3) camera-frame polygon to ``z >= z_near``."""
    return clip_polygon(poly, 2, z_near)


def clip_polygon_image(pix: np.ndarray, width: int, height: int) -> np.ndarray:
    """Clip a convex (N, 2) pixel polygon to the pixel-centre extent ``[0, W-1] x [0, H-1]``."""
    for axis, bound, upper in ((0, 0, False), (0, width - 1, True), (1, 0, False),
                               (1, height - 1, True)):
        pix = clip_polygon(pix, axis, bound, upper)
    return pix


def project(points: np.ndarray, camera: CameraSpec) -> np.ndarray:
    """Project (N, 3) camera-frame points (z > 0) to (N, 2) pixel coordinates."""
    return np.stack([camera.fx * points[:, 0] / points[:, 2] + camera.cx,
                     camera.fy * points[:, 1] / points[:, 2] + camera.cy], axis=1)


def _occlusion_level(fraction: float) -> int:
    return int(np.searchsorted(OCCLUSION_BINS, fraction, side='right'))


def camera_box(obj: Object3D, camera: CameraSpec) -> Tuple[np.ndarray, np.ndarray]:
    """Box of ``obj`` in ``camera``'s frame.

    Returns:
        ``bbox_3d`` (7,) ``[x, y, z, l, h, w, ry]`` with ``(x, y, z)`` the bottom
        centre and ``ry`` the rotation about camera y (mmdet3d convention: the
        length axis points along ``(cos ry, 0, -sin ry)``), and the (3,) gravity
        centre. For a pitched camera the box is upright in the ego frame, so
        ``ry`` is the heading's angle in the camera's x-z plane.
    """
    ego2cam = camera.ego2cam
    rot, trans = ego2cam[:3, :3], ego2cam[:3, 3]
    bottom = rot @ [obj.x, obj.y, 0.0] + trans
    center = rot @ [obj.x, obj.y, obj.h / 2] + trans
    heading = rot @ [math.cos(obj.yaw), math.sin(obj.yaw), 0.0]
    ry = wrap_angle(math.atan2(-heading[2], heading[0]))
    return np.array([*bottom, obj.l, obj.h, obj.w, ry]), center


def render(scene: Scene,
           camera: Union[str, CameraSpec],
           return_masks: bool = False,
           min_box_px: float = 4.0,
           min_visible_px: int = 4) -> RenderResult:
    """Render ``scene`` with ``camera`` (a :class:`CameraSpec` or preset name).

    Args:
        scene: The scene (see :func:`~.scene.sample_scene`).
        camera: Camera spec or preset name.
        return_masks: Also return the (H, W) int32 instance-id mask.
        min_box_px: Minimum width and height (px) of an annotated object's
            image-clipped 2D box.
        min_visible_px: Minimum number of visible pixels of an annotated object.

    Returns:
        :class:`RenderResult` with the BGR image, the depth map, the optional
        mask and one :class:`ObjectView` per scene object.
    """
    camera = get_camera(camera)
    width, height = camera.width, camera.height
    rgb, ground_depth = _background(camera, scene.ground)
    zbuf = np.full((height, width), np.inf, np.float32)
    ids = np.zeros((height, width), np.int32)
    ego2cam = camera.ego2cam
    rot, trans = ego2cam[:3, :3], ego2cam[:3, 3]
    cam_pos = camera.cam2ego[:3, 3]
    kinv_u = (np.arange(width) - camera.cx) / camera.fx
    kinv_v = (np.arange(height) - camera.cy) / camera.fy

    drawn, extents = [], []
    for obj in scene.objects:
        corners = obj.corners()
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        normals = _FACE_NORMALS @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
        corners_cam = corners @ rot.T + trans
        faces, raw, inside = [], [], []
        colors = [obj.color if obj.front_color is None else obj.front_color] + [obj.color] * 5
        for face, normal, color in zip(_FACES if corners_cam[:, 2].max() >= Z_NEAR else (),
                                       normals, colors):
            poly = clip_polygon_near(corners_cam[list(face)])
            if len(poly) < 3:
                continue
            pix = project(poly, camera)
            raw.append(pix)
            inside.append(clip_polygon_image(pix, width, height))
            if normal @ (corners[face[0]] - cam_pos) < 0:  # faces the camera
                lit = AMBIENT + (1 - AMBIENT) * max(0.0, float(normal @ SUN_DIRECTION))
                normal_cam = rot @ normal
                faces.append((inside[-1], normal_cam, float(normal_cam @ poly[0]),
                              np.asarray(color) * lit))
        drawn.append([f for f in faces if len(f[0])])
        extents.append((np.concatenate(raw) if raw else None,
                        np.concatenate(inside) if any(len(p) for p in inside) else None))

    distance = [math.dist((o.x, o.y, o.h / 2), cam_pos) for o in scene.objects]
    order = sorted(range(len(scene.objects)), key=lambda i: -distance[i])  # far to near
    silhouette = np.zeros(len(scene.objects), np.int64)
    for i in order:
        if not drawn[i]:
            continue
        # The faces are clipped to the image, so the ROI is their extent.
        all_pix = np.concatenate([f[0] for f in drawn[i]])
        x0, y0 = np.floor(all_pix.min(0)).astype(np.int64)
        x1, y1 = np.minimum(np.floor(all_pix.max(0)).astype(np.int64) + 2, (width, height))
        sil = np.zeros((y1 - y0, x1 - x0), np.uint8)
        for pix, *_ in drawn[i]:
            pts = np.round((pix - (x0, y0)) * (1 << _SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(sil, pts, 1, cv2.LINE_8, _SHIFT)
        rows, cols = np.nonzero(sil)
        silhouette[i] = len(rows)
        rows, cols = rows + y0, cols + x0
        # Entry depth into a convex solid: the largest plane depth over the
        # faces turned to the camera; that face is the one seen.
        plane_z = np.full((len(drawn[i]), len(rows)), -np.inf)
        for k, (_, normal_cam, offset, _) in enumerate(drawn[i]):
            denom = (normal_cam[0] * kinv_u[cols] + normal_cam[1] * kinv_v[rows]
                     + normal_cam[2])
            with np.errstate(divide='ignore', invalid='ignore'):
                z = offset / denom
            plane_z[k] = np.where(np.isfinite(z) & (z > 0), z, -np.inf)
        face = plane_z.argmax(0)
        z = plane_z[face, np.arange(len(rows))]
        keep = (z > 0) & (z < zbuf[rows, cols])
        rows, cols, z, face = rows[keep], cols[keep], z[keep], face[keep]
        zbuf[rows, cols] = z
        ids[rows, cols] = i + 1
        rgb[rows, cols] = np.stack([f[3] for f in drawn[i]])[face]

    visible_px = np.bincount(ids.ravel(), minlength=len(scene.objects) + 1)[1:]
    views = [_view(i, obj, camera, *extents[i], int(visible_px[i]), int(silhouette[i]),
                   min_box_px, min_visible_px) for i, obj in enumerate(scene.objects)]
    depth = np.where(ids > 0, zbuf, ground_depth)
    image = cv2.cvtColor(np.clip(np.round(rgb), 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
    return RenderResult(image, depth, ids if return_masks else None, views)


def _view(index: int, obj: Object3D, camera: CameraSpec, raw_extent: Optional[np.ndarray],
          image_extent: Optional[np.ndarray], visible_px: int, silhouette_px: int,
          min_box_px: float, min_visible_px: int) -> ObjectView:
    bbox_3d, center = camera_box(obj, camera)
    depth = float(center[2])
    center_2d = (project(center[None], camera)[0] if depth > 0
                 else np.full(2, np.nan))
    alpha = wrap_angle(bbox_3d[6] - math.atan2(bbox_3d[0], bbox_3d[2]))
    raw, box = np.full(4, np.nan), np.full(4, np.nan)
    truncated = 1.0
    if raw_extent is not None:
        raw = np.concatenate([raw_extent.min(0), raw_extent.max(0)])
        limits = np.array([camera.width - 1, camera.height - 1], np.float64)
        inside = np.prod(np.clip(raw[2:], 0, limits) - np.clip(raw[:2], 0, limits))
        raw_area = float(np.prod(raw[2:] - raw[:2]))
        truncated = 1.0 - float(inside) / raw_area if raw_area > 0 else 1.0
    if image_extent is not None:
        box = np.concatenate([image_extent.min(0), image_extent.max(0)])
    occlusion = 1.0 - visible_px / silhouette_px if silhouette_px else 1.0
    visible = bool(depth > Z_NEAR and visible_px >= min_visible_px and image_extent is not None
                   and box[2] - box[0] >= min_box_px and box[3] - box[1] >= min_box_px)
    return ObjectView(index=index, bbox_3d=bbox_3d, center_3d=center, center_2d=center_2d,
                      depth=depth, bbox=box, bbox_unclipped=raw, truncated=float(truncated),
                      occlusion=float(occlusion), occluded=_occlusion_level(occlusion),
                      alpha=alpha, visible_px=visible_px, silhouette_px=silhouette_px,
                      visible=visible)
