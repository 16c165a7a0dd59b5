"""Synthetic ego sequences: a moving ego camera among moving objects, with poses and depth.

The sequence-level companion of :mod:`.scene` / :mod:`.writer` (PRT fusion, Jing et al. 2022,
needs tracklets, camera-to-global poses and dense depth). A sequence lives in a **world**
frame (x east, y north, z up, ground ``z = 0``); frame ``f`` is the time ``t = f * dt``.

Motion (constant speed and turn rate, for the ego and every object)::

    yaw(t) = yaw0 + omega t
    x(t) = x0 + v / omega (sin yaw(t) - sin yaw0),  y(t) = y0 - v / omega (cos yaw(t) - cos yaw0)

(the straight line ``x0 + v t cos yaw0, ...`` when ``omega = 0``). The ego starts at the world
origin heading east, so ``ego2global`` of frame 0 is the identity. Objects start in front of
the ego and move with their own speed and turn rate (some parked, some oncoming); a candidate
whose footprint would touch the ego's or an earlier object's at any frame is redrawn.

Each frame is a :class:`~.scene.Scene` in the ego frame (objects moved by ``ego2global^-1``,
the ground texture by :func:`ground_in_ego`, so the texture stays fixed in the world) rendered
by :func:`~.render.render`: image, dense depth (camera z) and per-object views, each keyed by
the object's **track id** (1, 2, ... per sequence).

Files (:func:`generate_sequences`), a KITTI-tracking-like layout under ``out_dir``::

    training/image_02/<seq>/<frame>.png     rendered image (BGR PNG), <seq> = %04d, <frame> = %06d
    training/depth_02/<seq>/<frame>.png     GT depth, uint16 = round(z * 256), 0 = sky
    training/label_02/<seq>.txt             KITTI tracking labels (with track ids, see below)
    training/calib/<seq>.txt                P0-P3, R_rect, Tr_velo_cam, Tr_imu_velo
    training/oxts/<seq>.txt                 one OXTS line per frame (lat, lon, alt, roll, ...)
    tracklet_infos_{train,val}.pkl          the frames as TrackletDataset infos (exact poses)
    ego_sequences_meta.json                 manifest

``label_02`` rows are KITTI's ``frame track_id type truncated occluded alpha x1 y1 x2 y2 h w l
x y z ry`` (camera frame, bottom centre). The OXTS lines encode the ego pose with KITTI's
Mercator convention (:func:`oxts_from_ego_pose`; the IMU is the ego frame on the ground, the
lidar :data:`~.cameras.LIDAR_HEIGHT` above it), so a KITTI-tracking reader recovers the
camera poses from ``oxts`` + ``calib`` alone.

Info records (``tracklet_infos_*.pkl``, ``dict(metainfo=..., data_list=[...])``, one record
per frame, ordered by sequence then frame)::

    sample_idx, sequence ('0000'), frame (int), timestamp (s),
    images=dict(CAM2=dict(img_path='image_02/<seq>/<frame>.png',
                          depth_path='depth_02/<seq>/<frame>.png', height, width,
                          cam2img (4x4), lidar2cam (4x4))),
    cam2global (4x4, camera -> world), ego2global (4x4),
    instances=[dict(bbox, bbox_label, bbox_3d (camera, bottom centre), bbox_label_3d, depth,
                    center_2d, track_id, truncated, occluded, alpha)]

Paths are relative to ``out_dir/training`` (``data_prefix=dict(img='training')``).
Importing this module needs numpy and OpenCV only.
"""
import json
import math
import os
import os.path as osp
import pickle
from dataclasses import dataclass, replace
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from .cameras import LIDAR_HEIGHT, CameraSpec, get_camera
from .render import render
from .scene import (
    EGO_FOOTPRINT,
    GroundStyle,
    Object3D,
    Scene,
    _rects_overlap,
    get_taxonomy,
    sample_scene,
)
from .writer import _imwrite, _matrix, _write_depth

__all__ = ['EARTH_RADIUS', 'EgoSequence', 'MovingObject', 'SEQUENCE_WORLD_VERSION',
           'ego_pose_matrix', 'generate_sequences', 'ground_in_ego', 'oxts_from_ego_pose',
           'render_sequence_frame', 'sample_ego_sequence', 'small_kitti_camera']

SEQUENCE_WORLD_VERSION = 'synthetic-ego-sequences-v1'
MANIFEST = 'ego_sequences_meta.json'
#: Earth radius of KITTI's OXTS -> pose conversion (Mercator), metres.
EARTH_RADIUS = 6378137.0
#: Latitude / longitude (degrees) of the world origin written into the OXTS files.
ORIGIN_LAT_LON = (49.0, 8.4)
#: KITTI tracking object types of the synthetic ``kitti`` taxonomy's labels.
KITTI_TYPES = {0: 'Pedestrian', 1: 'Cyclist', 2: 'Car'}


@dataclass(frozen=True)
class MovingObject:
    """An upright box moving on the ground with constant speed and turn rate (world frame).

    Args:
        track_id: id of the object in its sequence (>= 1); the ego has 0.
        label, name, l, h, w, color: as :class:`~.scene.Object3D`.
        x0, y0, yaw0: bottom centre and heading at ``t = 0``.
        speed: along the heading (m/s, >= 0).
        yaw_rate: ``omega`` (rad/s, counter-clockwise).
    """

    track_id: int
    label: int
    name: str
    l: float  # noqa: E741  (mmdet3d's name for the length)
    h: float
    w: float
    color: Tuple[float, float, float]
    x0: float
    y0: float
    yaw0: float
    speed: float
    yaw_rate: float

    def pose(self, t: float) -> Tuple[float, float, float]:
        """``(x, y, yaw)`` at time ``t`` (module docstring's motion model)."""
        yaw = self.yaw0 + self.yaw_rate * t
        if abs(self.yaw_rate) < 1e-9:
            return (self.x0 + self.speed * t * math.cos(self.yaw0),
                    self.y0 + self.speed * t * math.sin(self.yaw0), yaw)
        radius = self.speed / self.yaw_rate
        return (self.x0 + radius * (math.sin(yaw) - math.sin(self.yaw0)),
                self.y0 - radius * (math.cos(yaw) - math.cos(self.yaw0)), yaw)

    def box(self, t: float) -> Object3D:
        """The world-frame :class:`~.scene.Object3D` at time ``t``."""
        x, y, yaw = self.pose(t)
        return Object3D(self.label, self.name, x, y, self.l, self.h, self.w, yaw, self.color)


@dataclass(frozen=True)
class EgoSequence:
    """One sequence: the ego's motion, the moving objects and the world's ground style."""

    seed: int
    sequence: int
    num_frames: int
    dt: float
    taxonomy: str
    ego: MovingObject
    objects: Tuple[MovingObject, ...]
    ground: GroundStyle

    def ego2global(self, frame: int) -> np.ndarray:
        """(4, 4) ego -> world pose of ``frame``."""
        return ego_pose_matrix(*self.ego.pose(frame * self.dt))


def ego_pose_matrix(x: float, y: float, yaw: float) -> np.ndarray:
    """(4, 4) pose of a ground vehicle at ``(x, y)`` heading ``yaw`` (rotation about z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def ground_in_ego(style: GroundStyle, x: float, y: float, yaw: float) -> GroundStyle:
    """The ground style of a world-fixed texture, written in the ego frame of pose ``(x, y, yaw)``.

    The renderer evaluates the texture at ego-frame ground points ``q``; the world point is
    ``p = R(yaw) q + (x, y)``. Substituting it into the checker (angle ``a``, offset ``o``) and
    the plane waves ``k . p + phase`` gives the same forms in ``q`` with angle ``a - yaw``,
    offset ``o + (cos a x + sin a y, cos a y - sin a x)``, wave vectors ``R(yaw)^T k`` and
    phases ``phase + k . (x, y)``, so every frame sees the same texture on the ground.
    """
    ca, sa = math.cos(style.angle), math.sin(style.angle)
    cy, sy = math.cos(yaw), math.sin(yaw)
    waves = tuple((kx * cy + ky * sy, -kx * sy + ky * cy, phase + kx * x + ky * y, amp)
                  for kx, ky, phase, amp in style.waves)
    offset = (style.offset[0] + ca * x + sa * y, style.offset[1] + ca * y - sa * x)
    return replace(style, angle=style.angle - yaw, offset=offset, waves=waves)


def small_kitti_camera(width: int = 320) -> CameraSpec:
    """The KITTI preset scaled to ``width`` pixels (320 -> 320 x 97), named ``kitti_small``."""
    kitti = get_camera('kitti')
    return kitti.scaled(width / kitti.width, name='kitti_small')


def _footprints_clear(candidate: MovingObject, placed: Sequence[MovingObject],
                      times: np.ndarray, ego: MovingObject, gap: float) -> bool:
    ego_box = [Object3D(-1, 'ego', *ego.pose(t)[:2], EGO_FOOTPRINT[0], 1.0, EGO_FOOTPRINT[1],
                        ego.pose(t)[2], (0, 0, 0)) for t in times]
    for k, t in enumerate(times):
        rect = candidate.box(t).footprint(gap / 2)
        if _rects_overlap(rect, ego_box[k].footprint(gap / 2)):
            return False
        for other in placed:
            if _rects_overlap(rect, other.box(t).footprint(gap / 2)):
                return False
    return True


def sample_ego_sequence(seed: int, sequence: int, num_frames: int = 20, dt: float = 0.1,
                        taxonomy: str = 'kitti', num_objects: Tuple[int, int] = (6, 12),
                        ego_speed: Tuple[float, float] = (4.0, 12.0),
                        max_yaw_rate: float = 0.15, gap: float = 0.5,
                        max_tries: int = 40) -> EgoSequence:
    """Sample sequence ``sequence`` of the world seeded by ``seed`` (deterministic).

    The ego drives at a speed drawn from ``ego_speed`` with a turn rate in
    ``[-max_yaw_rate, max_yaw_rate]``. Each object is drawn with the class frequencies and
    sizes of ``taxonomy``, 6-45 m ahead of the ego and up to 12 m to either side; vehicles
    head along the ego's direction (30 % oncoming), 25 % of them parked, the others at
    2-14 m/s with a turn rate in ``[-0.2, 0.2]`` rad/s; pedestrians walk at up to 1.5 m/s in
    any direction. Candidates whose footprint (grown by ``gap / 2``) touches another one's at
    any frame are redrawn up to ``max_tries`` times, then dropped.
    """
    for key, value in (('seed', seed), ('sequence', sequence)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f'{key} must be a non-negative integer, got {value!r}')
    if num_frames < 1 or not dt > 0:
        raise ValueError(f'need num_frames >= 1 and dt > 0, got {num_frames}, {dt}')
    tax = get_taxonomy(taxonomy)
    rng = np.random.default_rng([int(seed), int(sequence), 7])
    times = np.arange(num_frames) * dt
    ego = MovingObject(0, -1, 'ego', EGO_FOOTPRINT[0], 1.5, EGO_FOOTPRINT[1], (0, 0, 0),
                       0.0, 0.0, 0.0, float(rng.uniform(*ego_speed)),
                       float(rng.uniform(-max_yaw_rate, max_yaw_rate)))
    freq = np.array([c.frequency for c in tax.classes])
    objects: List[MovingObject] = []
    for _ in range(int(rng.integers(num_objects[0], num_objects[1] + 1))):
        cls = tax.classes[int(rng.choice(len(tax.classes), p=freq / freq.sum()))]
        size = np.asarray(cls.size_mean) + np.asarray(cls.size_std) * np.clip(
            rng.standard_normal(3), -2.0, 2.0)
        tint = rng.uniform(0.75, 1.15) * rng.uniform(0.9, 1.1, size=3)
        color = tuple(float(v) for v in np.clip(np.asarray(cls.color) * tint, 0, 255))
        walker = cls.size_mean[0] < 1.0
        for _try in range(max_tries):
            ahead, side = rng.uniform(6.0, 45.0), rng.uniform(-12.0, 12.0)
            if walker:
                yaw0, speed, omega = rng.uniform(-math.pi, math.pi), rng.uniform(0, 1.5), 0.0
            else:
                yaw0 = rng.normal(0.0, 0.15) + (math.pi if rng.random() < 0.3 else 0.0)
                parked = rng.random() < 0.25
                speed = 0.0 if parked else rng.uniform(2.0, 14.0)
                omega = 0.0 if parked else rng.uniform(-0.2, 0.2)
            cand = MovingObject(len(objects) + 1, cls.label, cls.name, float(size[0]),
                                float(size[1]), float(size[2]), color, float(ahead),
                                float(side), float(yaw0), float(speed), float(omega))
            if _footprints_clear(cand, objects, times, ego, gap):
                objects.append(cand)
                break
    ground = sample_scene(seed, sequence, taxonomy, num_objects=(0, 0)).ground
    return EgoSequence(int(seed), int(sequence), int(num_frames), float(dt), tax.name, ego,
                       tuple(objects), ground)


def render_sequence_frame(seq: EgoSequence, frame: int, camera: CameraSpec):
    """Render frame ``frame`` of ``seq``: ``(RenderResult, track_ids (N,), ego2global (4, 4))``.

    ``track_ids[i]`` is the track id of ``result.views[i]``.
    """
    t = frame * seq.dt
    ex, ey, eyaw = seq.ego.pose(t)
    ego2global = ego_pose_matrix(ex, ey, eyaw)
    c, s = math.cos(eyaw), math.sin(eyaw)
    objects = []
    for obj in seq.objects:
        x, y, yaw = obj.pose(t)
        dx, dy = x - ex, y - ey
        objects.append(Object3D(obj.label, obj.name, c * dx + s * dy, -s * dx + c * dy,
                                obj.l, obj.h, obj.w, yaw - eyaw, obj.color))
    scene = Scene(int(frame), seq.taxonomy, tuple(objects), ground_in_ego(seq.ground, ex, ey, eyaw))
    result = render(scene, camera)
    return result, np.array([o.track_id for o in seq.objects], np.int64), ego2global


def oxts_from_ego_pose(ego2global: np.ndarray,
                       origin_lat_lon: Tuple[float, float] = ORIGIN_LAT_LON) -> List[float]:
    """The 30 OXTS values of a ground-vehicle pose (world x east, y north), KITTI's Mercator.

    KITTI converts OXTS to poses (devkit ``convertOxtsToPose``) with ``scale = cos(lat_0)``
    (``lat_0`` the sequence's first latitude), ``t = (scale lon pi r / 180, scale r log tan((90
    + lat) pi / 360), alt)``, ``R = Rz(yaw) Ry(pitch) Rx(roll)``, relative to the first frame.
    This is its inverse for a world whose origin sits at ``origin_lat_lon`` (the first frame's
    position: the synthetic ego starts there): roll = pitch = 0, altitude 0; the velocity /
    acceleration / accuracy fields are zeros.
    """
    lat0, lon0 = origin_lat_lon
    scale = math.cos(math.radians(lat0))
    mx0 = scale * lon0 * math.pi * EARTH_RADIUS / 180.0
    my0 = scale * EARTH_RADIUS * math.log(math.tan((90.0 + lat0) * math.pi / 360.0))
    mx, my = mx0 + ego2global[0, 3], my0 + ego2global[1, 3]
    lon = mx * 180.0 / (math.pi * EARTH_RADIUS * scale)
    lat = 360.0 / math.pi * math.atan(math.exp(my / (scale * EARTH_RADIUS))) - 90.0
    yaw = math.atan2(ego2global[1, 0], ego2global[0, 0])
    return [lat, lon, 0.0, 0.0, 0.0, yaw] + [0.0] * 24


def _calib_lines(camera: CameraSpec) -> List[str]:
    p2 = camera.cam2img[:3]
    imu2velo = np.eye(4)
    imu2velo[2, 3] = -LIDAR_HEIGHT
    rows = [f'P{i}: ' + ' '.join(f'{v:.12e}' for v in p2.ravel()) for i in range(4)]
    rows.append('R_rect ' + ' '.join(f'{v:.12e}' for v in np.eye(3).ravel()))
    rows.append('Tr_velo_cam ' + ' '.join(f'{v:.12e}' for v in camera.lidar2cam[:3].ravel()))
    rows.append('Tr_imu_velo ' + ' '.join(f'{v:.12e}' for v in imu2velo[:3].ravel()))
    return rows


def _label_line(frame: int, track_id: int, name: str, inst: dict) -> str:
    x, y, z, length, h, w, ry = inst['bbox_3d']
    x1, y1, x2, y2 = inst['bbox']
    return (f'{frame} {track_id} {name} {inst["truncated"]:.6f} {inst["occluded"]} '
            f'{inst["alpha"]:.6f} {x1:.6f} {y1:.6f} {x2:.6f} {y2:.6f} {h:.6f} {w:.6f} {length:.6f} '
            f'{x:.6f} {y:.6f} {z:.6f} {ry:.6f}')


def generate_sequences(out_dir: str, sequences: int = 4, val_sequences: int = 2,
                       num_frames: int = 20, seed: int = 0,
                       camera: Optional[Union[str, CameraSpec]] = None, dt: float = 0.1,
                       taxonomy: str = 'kitti') -> Dict[str, str]:
    """Render ``sequences`` train and ``val_sequences`` val sequences into ``out_dir``.

    Sequence ``s`` (``0 .. sequences + val_sequences - 1``, train first) is
    ``sample_ego_sequence(seed, s, num_frames, dt, taxonomy)`` seen by ``camera`` (default
    :func:`small_kitti_camera`, 320 x 97); output is deterministic for the same arguments.
    Writes the layout of the module docstring and returns ``{'train': pkl, 'val': pkl,
    'manifest': json}`` (absolute paths).
    """
    if taxonomy != 'kitti':
        raise ValueError("generate_sequences writes KITTI tracking labels: taxonomy must be "
                         f"'kitti', got {taxonomy!r}")
    camera = small_kitti_camera() if camera is None else get_camera(camera)
    out_dir = osp.abspath(out_dir)
    root = osp.join(out_dir, 'training')
    for sub in ('label_02', 'calib', 'oxts'):
        os.makedirs(osp.join(root, sub), exist_ok=True)
    lists = {'train': [], 'val': []}
    for s in range(sequences + val_sequences):
        split = 'train' if s < sequences else 'val'
        seq = sample_ego_sequence(seed, s, num_frames, dt, taxonomy)
        name = f'{s:04d}'
        for sub in ('image_02', 'depth_02'):
            os.makedirs(osp.join(root, sub, name), exist_ok=True)
        labels, oxts = [], []
        for frame in range(num_frames):
            result, track_ids, ego2global = render_sequence_frame(seq, frame, camera)
            img_rel = f'image_02/{name}/{frame:06d}.png'
            depth_rel = f'depth_02/{name}/{frame:06d}.png'
            _imwrite(osp.join(root, img_rel), result.image)
            _write_depth(osp.join(root, depth_rel), result.depth)
            instances = []
            for view in result.views:
                if not view.visible:
                    continue
                obj = seq.objects[view.index]
                inst = dict(bbox=[float(v) for v in view.bbox], bbox_label=obj.label,
                            bbox_3d=[float(v) for v in view.bbox_3d], bbox_label_3d=obj.label,
                            depth=float(view.depth),
                            center_2d=[float(v) for v in view.center_2d],
                            track_id=int(track_ids[view.index]),
                            truncated=float(view.truncated), occluded=int(view.occluded),
                            alpha=float(view.alpha))
                instances.append(inst)
                labels.append(_label_line(frame, inst['track_id'], KITTI_TYPES[obj.label], inst))
            oxts.append(' '.join(f'{v:.12f}' for v in oxts_from_ego_pose(ego2global)))
            lists[split].append(dict(
                sample_idx=len(lists[split]), sequence=name, frame=frame,
                timestamp=frame * dt,
                images=dict(CAM2=dict(img_path=img_rel, depth_path=depth_rel,
                                      height=camera.height, width=camera.width,
                                      cam2img=_matrix(camera.cam2img),
                                      lidar2cam=_matrix(camera.lidar2cam))),
                cam2global=_matrix(ego2global @ camera.cam2ego),
                ego2global=_matrix(ego2global), instances=instances))
        _write_lines(osp.join(root, 'label_02', name + '.txt'), labels)
        _write_lines(osp.join(root, 'oxts', name + '.txt'), oxts)
        _write_lines(osp.join(root, 'calib', name + '.txt'), _calib_lines(camera))
    tax = get_taxonomy(taxonomy)
    meta = dict(dataset='synthetic-ego-sequences', world_version=SEQUENCE_WORLD_VERSION,
                categories=tax.categories, info_version='tracklet-1.0', dt=dt)
    paths = {}
    for split, data_list in lists.items():
        paths[split] = osp.join(out_dir, f'tracklet_infos_{split}.pkl')
        with open(paths[split], 'wb') as f:
            pickle.dump(dict(metainfo=meta, data_list=data_list), f, protocol=4)
    paths['manifest'] = osp.join(out_dir, MANIFEST)
    with open(paths['manifest'], 'w') as f:
        json.dump(dict(world_version=SEQUENCE_WORLD_VERSION, seed=seed, sequences=sequences,
                       val_sequences=val_sequences, num_frames=num_frames, dt=dt,
                       taxonomy=taxonomy, camera=camera.to_dict(),
                       files={k: osp.basename(v) for k, v in paths.items() if k != 'manifest'}),
                  f, indent=2, sort_keys=True)
        f.write('\n')
    return paths


def _write_lines(path: str, lines: Sequence[str]) -> None:
    with open(path, 'w') as f:
        f.write(''.join(line + '\n' for line in lines))
