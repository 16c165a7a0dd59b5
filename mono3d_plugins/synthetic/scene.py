"""Seeded procedural scenes: upright 3D boxes on a flat ground plane.

A scene lives in the ego frame of :mod:`.cameras` (x forward, y left, z up,
ground ``z = 0``) and does not depend on the cameras that later render it: the
same ``(seed, frame, taxonomy)`` always gives the same objects, whichever
cameras look at them and however many frames are generated.

Object boxes use mmdet3d's size convention ``(l, h, w)``: ``l`` along the
heading, ``w`` across it, ``h`` vertical. ``yaw`` is the heading in the ego
frame (radians, counter-clockwise from ego +x seen from above), i.e. the
mmdet3d LiDAR-box yaw.
"""
import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import numpy as np


@dataclass(frozen=True)
class ClassSpec:
    """One object class.

    Args:
        name: Class name as the upstream dataset spells it.
        label: Upstream label index (``KittiDataset`` / ``NuScenesDataset``
            ``METAINFO['classes'].index(name)``).
        size_mean: Mean ``(l, h, w)`` in metres.
        size_std: Standard deviation of ``(l, h, w)`` in metres (samples are
            clipped to two standard deviations).
        color: Base colour ``(r, g, b)`` in 0..255.
        frequency: Relative sampling frequency.
        attr_label: Attribute label written to the infos. For nuScenes it is
            the index in mmdet3d's ``nus_attributes`` of the attribute of a
            static object (the world does not move): ``vehicle.parked`` (6),
            ``pedestrian.standing`` (3), ``cycle.without_rider`` (1), ``None``
            (8); KITTI has no attributes (0).
    """

    name: str
    label: int
    size_mean: Tuple[float, float, float]
    size_std: Tuple[float, float, float]
    color: Tuple[int, int, int]
    frequency: float
    attr_label: int = 0


@dataclass(frozen=True)
class Taxonomy:
    """A label set: ``classes`` in upstream label order and its metainfo name."""

    name: str
    dataset: str
    classes: Tuple[ClassSpec, ...]

    @property
    def categories(self) -> Dict[str, int]:
        """``{class name: label}`` as in info files' ``metainfo['categories']``."""
        return {c.name: c.label for c in self.classes}

    @property
    def class_names(self) -> Tuple[str, ...]:
        """Class names ordered by label."""
        return tuple(c.name for c in self.classes)


TAXONOMIES: Dict[str, Taxonomy] = {
    # Labels are KittiDataset.METAINFO['classes'] indices; sizes are the KITTI
    # training-set statistics.
    'kitti': Taxonomy('kitti', 'kitti', (
        ClassSpec('Pedestrian', 0, (0.84, 1.76, 0.66), (0.20, 0.11, 0.12), (40, 90, 220), 0.2),
        ClassSpec('Cyclist', 1, (1.76, 1.74, 0.60), (0.18, 0.09, 0.10), (235, 190, 30), 0.1),
        ClassSpec('Car', 2, (3.88, 1.53, 1.63), (0.40, 0.13, 0.10), (200, 40, 40), 0.7),
    )),
    # Labels are NuScenesDataset.METAINFO['classes'] indices; sizes are the
    # nuScenes class means (lhw) with an ~8 % spread.
    'nuscenes': Taxonomy('nuscenes', 'nuscenes', (
        ClassSpec('car', 0, (4.63, 1.73, 1.96), (0.40, 0.15, 0.15), (200, 40, 40), 0.36, 6),
        ClassSpec('truck', 1, (6.94, 2.84, 2.52), (1.20, 0.40, 0.25), (230, 120, 30), 0.08, 6),
        ClassSpec('trailer', 2, (12.01, 3.87, 2.91), (1.50, 0.35, 0.20), (140, 90, 60), 0.03, 6),
        ClassSpec('bus', 3, (11.19, 3.47, 2.94), (1.20, 0.30, 0.15), (240, 210, 40), 0.03, 6),
        ClassSpec('construction_vehicle', 4, (6.37, 3.19, 2.85), (1.00, 0.40, 0.30),
                  (250, 160, 0), 0.03, 6),
        ClassSpec('bicycle', 5, (1.70, 1.28, 0.60), (0.15, 0.10, 0.08), (40, 200, 200), 0.03, 1),
        ClassSpec('motorcycle', 6, (2.11, 1.47, 0.77), (0.18, 0.12, 0.08), (170, 40, 200), 0.03, 1),
        ClassSpec('pedestrian', 7, (0.73, 1.77, 0.67), (0.15, 0.12, 0.10), (40, 90, 220), 0.18, 3),
        ClassSpec('traffic_cone', 8, (0.41, 1.07, 0.41), (0.05, 0.10, 0.05), (255, 100, 0),
                  0.10, 8),
        ClassSpec('barrier', 9, (0.48, 0.98, 2.49), (0.05, 0.06, 0.30), (220, 220, 220), 0.13, 8),
    )),
}


def get_taxonomy(name: str) -> Taxonomy:
    """Look a taxonomy up by name; unknown names raise ``ValueError`` listing the valid ones."""
    if name not in TAXONOMIES:
        raise ValueError(f'unknown taxonomy {name!r}; valid taxonomies: ' + ', '.join(TAXONOMIES))
    return TAXONOMIES[name]


@dataclass(frozen=True)
class Object3D:
    """An upright box standing on the ground (ego frame).

    Args:
        label: Upstream label index of ``name``.
        name: Class name.
        x, y: Bottom centre on the ground plane (m, ego frame).
        l, h, w: Size (m), ``l`` along the heading.
        yaw: Heading (rad, ego frame, counter-clockwise from +x).
        color: Base colour ``(r, g, b)`` in 0..255 before shading.
        front_color: Colour of the front face (the one the heading points through);
            None: the body colour, so the box looks the same at ``yaw`` and ``yaw + pi``.
    """

    label: int
    name: str
    x: float
    y: float
    l: float  # noqa: E741  (mmdet3d's name for the length)
    h: float
    w: float
    yaw: float
    color: Tuple[float, float, float]
    front_color: Optional[Tuple[float, float, float]] = None

    def corners(self) -> np.ndarray:
        """(8, 3) float64 corners in the ego frame.

        Corner ``i = 4 * ix + 2 * iy + iz`` sits at local offsets
        ``((ix - 0.5) * l, (iy - 0.5) * w, iz * h)`` (x along the heading, y to
        its left, z up), rotated by ``yaw`` about the vertical and moved to
        ``(x, y, 0)``.
        """
        bits = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=np.float64)
        local = (bits - [0.5, 0.5, 0.0]) * [self.l, self.w, self.h]
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return local @ rot.T + [self.x, self.y, 0.0]

    def footprint(self, margin: float = 0.0) -> np.ndarray:
        """(4, 2) float64 ground rectangle, grown by ``margin`` on every side."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.l / 2 + margin, self.w / 2 + margin
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        return local @ np.array([[c, s], [-s, c]]) + [self.x, self.y]


@dataclass(frozen=True)
class GroundStyle:
    """Per-scene appearance of the ground plane and the sky.

    The texture is a function of ground coordinates ``(X, Y)`` (ego frame),
    so every camera sees it in correct perspective: a checkerboard of
    ``checker`` metres rotated by ``angle`` and shifted by ``offset``, times a
    sum of plane waves (``waves`` rows: ``kx, ky, phase, amplitude``, ``k`` in
    rad/m).
    """

    color: Tuple[float, float, float]
    checker: float
    angle: float
    offset: Tuple[float, float]
    waves: Tuple[Tuple[float, float, float, float], ...]
    sky_horizon: Tuple[float, float, float]
    sky_zenith: Tuple[float, float, float]


@dataclass(frozen=True)
class Scene:
    """One frame: ``objects`` (non-overlapping footprints) and its ground style."""

    frame: int
    taxonomy: str
    objects: Tuple[Object3D, ...]
    ground: GroundStyle


#: Footprint of the ego vehicle around the ego origin (length, width in m);
#: objects never overlap it.
EGO_FOOTPRINT = (4.8, 2.1)


def _check_seed(seed: int, frame: int) -> None:
    for key, value in (('seed', seed), ('frame', frame)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{key} must be a non-negative integer, got {value!r}')


def _rects_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex (4, 2) polygons."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa, pb = a @ (nx, ny), b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def front_color(color: Tuple[float, float, float]) -> Tuple[float, float, float]:
    """The front-face colour of ``marked_fronts`` objects: the body colour blended 60 % of
    the way to white, so that the front stands out from every other face."""
    return tuple(float(0.4 * c + 0.6 * 255.0) for c in color)


def sample_scene(seed: int,
                 frame: int,
                 taxonomy: str = 'kitti',
                 num_objects: Tuple[int, int] = (15, 40),
                 distance: Tuple[float, float] = (5.0, 60.0),
                 gap: float = 0.3,
                 max_tries: int = 50,
                 marked_fronts: bool = False,
                 heading_spread: Optional[float] = None,
                 azimuth: Tuple[float, float] = (-math.pi, math.pi)) -> Scene:
    """Sample frame ``frame`` of the world seeded by ``seed``.

    Objects are placed at a ground distance drawn uniformly from ``distance``
    and an azimuth drawn uniformly from ``azimuth`` (default all around the ego),
    with uniform random yaw (or road-aligned, ``heading_spread``) and class-typical
    sizes. A candidate whose footprint (grown by
    ``gap / 2``) overlaps an earlier one or the ego's footprint is redrawn up
    to ``max_tries`` times and then dropped, so a scene may hold fewer than
    the drawn number of objects.

    Args:
        seed: Non-negative world seed.
        frame: Non-negative frame index; frames are independent draws.
        taxonomy: ``'kitti'`` or ``'nuscenes'`` (see :data:`TAXONOMIES`).
        num_objects: Inclusive range of the number of objects drawn.
        distance: Range of ground distances of box centres from the ego (m).
        azimuth: Range of the box centres' azimuths (rad, ego frame, counter-clockwise from
            the ego's heading +x); e.g. ``(-0.7, 0.7)`` keeps the objects in front, within
            a forward camera's field of view.
        gap: Minimum free space between two footprints (m).
        max_tries: Placement attempts per object.
        marked_fronts: Paint each object's front face in :func:`front_color` of its body
            colour, so that its heading is visible, not only the heading modulo pi (a box
            looks the same from the front and the back). The draws (hence the objects'
            placement, size, yaw and colour) are the same either way.
        heading_spread: ``None`` (default): the yaw is uniform over the circle. A number
            ``s`` in ``[0, pi/2]``: road-aligned traffic, as in driving datasets where most
            cars follow the road: every object heads along the ego's x axis, forwards or
            backwards with equal odds, turned by at most ``s`` rad. The yaw is a function of
            the same uniform draw ``u`` (``0`` or ``pi`` by the sign of ``u``, turned by
            ``s (2 (u mod pi) / pi - 1)``), so the scene differs from the default one only in
            the yaws and where a turned footprint changes which placement tries succeed.
    """
    _check_seed(seed, frame)
    if heading_spread is not None and not 0.0 <= heading_spread <= math.pi / 2:
        raise ValueError(f'heading_spread must be None or within [0, pi/2] rad, got '
                         f'{heading_spread!r}')
    if not -math.pi <= azimuth[0] < azimuth[1] <= math.pi:
        raise ValueError(f'azimuth must be a range (low, high) within [-pi, pi], got {azimuth!r}')
    tax = get_taxonomy(taxonomy)
    rng = np.random.default_rng([int(seed), int(frame)])
    freq = np.array([c.frequency for c in tax.classes])
    count = int(rng.integers(num_objects[0], num_objects[1] + 1))
    ego = Object3D(-1, 'ego', 0.0, 0.0, EGO_FOOTPRINT[0], 1.0, EGO_FOOTPRINT[1], 0.0, (0, 0, 0))
    placed = [ego.footprint(gap / 2)]
    centres = [(0.0, 0.0)]
    radii = [math.hypot(*EGO_FOOTPRINT) / 2 + gap / 2]
    objects = []
    for _ in range(count):
        cls = tax.classes[int(rng.choice(len(tax.classes), p=freq / freq.sum()))]
        size = np.asarray(cls.size_mean) + np.asarray(cls.size_std) * np.clip(
            rng.standard_normal(3), -2.0, 2.0)
        tint = rng.uniform(0.75, 1.15) * rng.uniform(0.9, 1.1, size=3)
        color = tuple(float(v) for v in np.clip(np.asarray(cls.color) * tint, 0, 255))
        for _try in range(max_tries):
            dist, azim = rng.uniform(*distance), rng.uniform(*azimuth)
            yaw = rng.uniform(-math.pi, math.pi)
            if heading_spread is not None:
                yaw = math.remainder((0.0 if yaw >= 0 else math.pi) + heading_spread * (
                    2 * (yaw % math.pi) / math.pi - 1), 2 * math.pi)
            obj = Object3D(cls.label, cls.name, dist * math.cos(azim), dist * math.sin(azim),
                           float(size[0]), float(size[1]), float(size[2]), yaw, color,
                           front_color(color) if marked_fronts else None)
            rect = obj.footprint(gap / 2)
            radius = math.hypot(obj.l, obj.w) / 2 + gap / 2
            near = np.flatnonzero(np.hypot(*(np.asarray(centres) - (obj.x, obj.y)).T)
                                  < np.asarray(radii) + radius)
            if not any(_rects_overlap(rect, placed[j]) for j in near):
                placed.append(rect)
                centres.append((obj.x, obj.y))
                radii.append(radius)
                objects.append(obj)
                break
    grey = rng.uniform(95, 140)
    ground = GroundStyle(
        color=tuple(float(v) for v in grey * rng.uniform(0.9, 1.1, size=3)),
        checker=float(rng.uniform(1.5, 4.0)),
        angle=float(rng.uniform(0, math.pi / 2)),
        offset=tuple(float(v) for v in rng.uniform(0, 10, size=2)),
        waves=tuple(
            (float(k * math.cos(d)), float(k * math.sin(d)), float(p), float(a))
            for k, d, p, a in zip(2 * math.pi / rng.uniform(2.0, 15.0, size=3),
                                  rng.uniform(0, 2 * math.pi, size=3),
                                  rng.uniform(0, 2 * math.pi, size=3),
                                  rng.uniform(0.02, 0.06, size=3))),
        sky_horizon=tuple(float(v) for v in rng.uniform([185, 200, 215], [215, 225, 240])),
        sky_zenith=tuple(float(v) for v in rng.uniform([60, 110, 180], [110, 150, 230])),
    )
    return Scene(int(frame), tax.name, tuple(objects), ground)


def scene_from_objects(objects: Sequence[Object3D], frame: int = 0, taxonomy: str = 'kitti',
                       seed: int = 0) -> Scene:
    """A scene holding exactly ``objects`` (e.g. for tests), styled like ``sample_scene``."""
    style = sample_scene(seed, frame, taxonomy, num_objects=(0, 0)).ground
    return Scene(int(frame), get_taxonomy(taxonomy).name, tuple(objects), style)
