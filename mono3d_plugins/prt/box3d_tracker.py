"""AB3DMOT-style 3D tracking-by-detection, with ego-motion compensation of the track states.

PRT (Jing et al., 2022, Sec. IV-C, Table VI) measures tracking with the AB3D tracker (Weng et
al., IROS 2020) run on a monocular detector's 3D boxes, before and after replacing their depth.
:class:`KalmanBox3DTracker` is our tracker of that kind.

Boxes are mmdet3d camera boxes, ``CameraInstance3DBoxes.tensor`` layout
``(x, y, z, l, h, w, ry)``: bottom centre in the camera frame (x right, y down, z forward),
length along the heading ``(cos ry, 0, -sin ry)``, height along -y, yaw ``ry`` about y.

Model (per track)
-----------------
State ``[x, y, z, theta, l, w, h, dx, dy, dz]`` (``theta = ry``), constant velocity
``(x, y, z) <- (x, y, z) + (dx, dy, dz)``; a detection measures the first seven entries.
Noise as AB3DMOT: ``P0 = diag(10 x 7, 1e4 x 3)`` (``P[7:, 7:] *= 1000`` then ``P *= 10``),
``Q = diag(1 x 7, 0.01 x 3)``, ``R = I_7``.

One frame (``update``)
----------------------
1. Ego-motion (``pose_delta``, the 4x4 ``T`` taking points of the previous frame's camera
   coordinates to the current one's, ``T = H_t^-1 H_{t-1}`` for camera-to-global poses ``H``,
   PRT eq. 6): every track's centre ``p <- R p + t``, velocity ``v <- R v``, heading vector
   ``d <- R d`` (``theta = atan2(-d_z, d_x)``), covariance ``P <- A P A^T`` with ``A`` the
   block rotation. Exact for ``R`` a rotation about the camera's y axis (the box stays upright).
2. Predict every track; wrap ``theta`` to ``[-pi, pi)``.
3. Per class, the Hungarian assignment between that class's detections and tracks on the class'
   cost: ``'iou_3d'`` (3D IoU of the boxes, a pair allowed if IoU >= threshold; BEV overlap
   from :func:`~mono3d_plugins.evaluation.rotate_iou_cpu_eval` in the ``(x, z)`` plane, times
   the overlap of the ``[y - h, y]`` extents) or ``'center_distance'`` (3D distance of the
   gravity centres, allowed if <= threshold, in metres).
4. Orientation correction, then the Kalman correction of the matched tracks. A box is the same
   box turned by ``pi``, so a detection's yaw is compared with the track's modulo ``pi``: when
   they differ by more than ``pi / 2``, ``orientation_correction='ab3dmot'`` turns the track's
   ``theta`` by ``pi`` (AB3DMOT: the track takes the detection's heading);
   ``'keep_track'`` turns the detection's instead (the track keeps its heading); ``None``
   compares the raw angles. In every mode the innovation of ``theta`` is then wrapped to
   ``[-pi, pi)``, so -pi + e and pi - e are 2e apart, not 2 pi - 2e.
5. Unmatched detections start tracks (new ids, from 1); a track is shown when corrected in
   this frame and ``hits >= min_hits`` (total corrections, as AB3DMOT: one missed frame does
   not hide a confirmed track) or while ``frame_count <= min_hits``; tracks without a detection
   for more than ``max_age`` frames are deleted (so ``max_age`` missed frames in a row are
   bridged; AB3DMOT's ``max_age = 2`` is ``max_age = 1`` here).

Per-class settings: ``class_settings = {label or class name: dict(cost=..., threshold=...,
max_age=..., min_hits=...)}``, any key missing falls back to the tracker's arguments.
"""
import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Union

import numpy as np
from mmdet3d.registry import TASK_UTILS
from scipy.optimize import linear_sum_assignment

from mono3d_plugins.evaluation import rotate_iou_cpu_eval

from ..checks import check_choice
from .kalman import BatchedKalmanFilter

__all__ = ['KalmanBox3DTracker', 'Tracks3D', 'box3d_center_distance', 'box3d_iou_camera',
           'wrap_angle']

COSTS = ('iou_3d', 'center_distance')
ORIENTATION_CORRECTIONS = ('ab3dmot', 'keep_track', None)
# infeasible pairs get this cost in the assignment and are dropped afterwards
_INFEASIBLE = 1e9


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap radians to ``[-pi, pi)``."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def box3d_iou_camera(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """3D IoU of camera boxes ``(x, y, z, l, h, w, ry)``: (A, 7) x (B, 7) -> (A, B).

    BEV intersection of ``(x, z, l, w, ry)`` rectangles (KITTI's convention, as upstream's
    ``d3_box_overlap``) times the overlap of the vertical extents ``[y - h, y]``, over the
    union of the volumes.
    """
    if len(boxes_a) == 0 or len(boxes_b) == 0:
        return np.zeros((len(boxes_a), len(boxes_b)))
    bev = [0, 2, 3, 5, 6]
    area = rotate_iou_cpu_eval(boxes_a[:, bev], boxes_b[:, bev], criterion=2).astype(np.float64)
    top_a, top_b = boxes_a[:, 1] - boxes_a[:, 4], boxes_b[:, 1] - boxes_b[:, 4]
    height = np.maximum(0., np.minimum(boxes_a[:, None, 1], boxes_b[None, :, 1])
                        - np.maximum(top_a[:, None], top_b[None, :]))
    inter = area * height
    volume_a = boxes_a[:, 3] * boxes_a[:, 4] * boxes_a[:, 5]
    volume_b = boxes_b[:, 3] * boxes_b[:, 4] * boxes_b[:, 5]
    return inter / (volume_a[:, None] + volume_b[None, :] - inter)


def box3d_center_distance(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """Distance of the gravity centres of camera boxes: (A, 7) x (B, 7) -> (A, B) metres."""
    centre_a, centre_b = boxes_a[:, :3].copy(), boxes_b[:, :3].copy()
    centre_a[:, 1] -= boxes_a[:, 4] / 2
    centre_b[:, 1] -= boxes_b[:, 4] / 2
    return np.linalg.norm(centre_a[:, None] - centre_b[None], axis=-1)


def _boxes_to_measurements(boxes: np.ndarray) -> np.ndarray:
    """``(x, y, z, l, h, w, ry)`` -> ``[x, y, z, theta, l, w, h]``."""
    return boxes[:, [0, 1, 2, 6, 3, 5, 4]]


def _states_to_boxes(states: np.ndarray) -> np.ndarray:
    """``[x, y, z, theta, l, w, h, ...]`` -> ``(x, y, z, l, h, w, ry)``."""
    return states[:, [0, 1, 2, 4, 6, 5, 3]]


@dataclass
class Tracks3D:
    """The shown tracks of one frame.

    Attributes:
        bboxes: (K, 7) camera boxes ``(x, y, z, l, h, w, ry)``, Kalman-corrected.
        ids: (K,) int64 track ids.
        labels: (K,) int64 class labels.
        velocities: (K, 3) ``(dx, dy, dz)`` per frame, in the current camera frame.
        det_inds: (K,) int64, the index of each track's detection in the frame's input.
    """
    bboxes: np.ndarray
    ids: np.ndarray
    labels: np.ndarray
    velocities: np.ndarray
    det_inds: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


@TASK_UTILS.register_module()
class KalmanBox3DTracker:
    """3D Kalman tracker with per-class association (see the module docstring).

    Args:
        cost: default association cost, ``'iou_3d'`` or ``'center_distance'``.
        threshold: default gate: the smallest 3D IoU, or the largest centre distance (m).
        max_age: default number of missed frames a track survives.
        min_hits: default number of corrections before a track is shown.
        class_settings: per-class overrides ``{label | class name: dict(cost, threshold,
            max_age, min_hits)}``.
        classes: class names, index = label; needed only for names in ``class_settings``.
        orientation_correction: ``'ab3dmot'``, ``'keep_track'`` or ``None``.
    """

    def __init__(self, cost: str = 'iou_3d', threshold: float = 0.01, max_age: int = 2,
                 min_hits: int = 3, class_settings: Optional[Dict[Union[int, str], dict]] = None,
                 classes: Optional[Sequence[str]] = None,
                 orientation_correction: Optional[str] = 'ab3dmot') -> None:
        check_choice('orientation_correction', orientation_correction, ORIENTATION_CORRECTIONS,
                     'KalmanBox3DTracker')
        self.default = self._check_setting(
            dict(cost=cost, threshold=threshold, max_age=max_age, min_hits=min_hits), 'default')
        self.class_settings = {}
        for key, overrides in (class_settings or {}).items():
            if isinstance(key, str):
                if classes is None or key not in classes:
                    raise ValueError(f'KalmanBox3DTracker: class_settings key {key!r} is not in '
                                     f'classes={classes}')
                key = list(classes).index(key)
            self.class_settings[int(key)] = self._check_setting(
                {**self.default, **overrides}, f'class {key}')
        self.orientation_correction = orientation_correction
        self.reset()

    @staticmethod
    def _check_setting(setting: dict, where: str) -> dict:
        unknown = set(setting) - {'cost', 'threshold', 'max_age', 'min_hits'}
        if unknown:
            raise ValueError(f'KalmanBox3DTracker ({where}): unknown setting(s) {sorted(unknown)}')
        check_choice('cost', setting['cost'], COSTS, f'KalmanBox3DTracker ({where})')
        if setting['max_age'] < 0 or setting['min_hits'] < 0:
            raise ValueError(f'KalmanBox3DTracker ({where}): max_age and min_hits must be >= 0')
        return dict(setting, threshold=float(setting['threshold']))

    def setting(self, label: int) -> dict:
        """The association / life-cycle setting of class ``label``."""
        return self.class_settings.get(int(label), self.default)

    def reset(self) -> None:
        """Forget every track (start of a sequence): ids count from 1 again."""
        transition = np.eye(10)
        transition[[0, 1, 2], [7, 8, 9]] = 1.
        self.kf = BatchedKalmanFilter(
            transition, 7, process_noise=np.diag([1.] * 7 + [1e-2] * 3),
            measurement_noise=np.eye(7), initial_covariance=np.diag([10.] * 7 + [1e4] * 3))
        self.ids = np.zeros(0, dtype=np.int64)
        self.labels = np.zeros(0, dtype=np.int64)
        self.hits = np.zeros(0, dtype=np.int64)
        self.time_since_update = np.zeros(0, dtype=np.int64)
        self.frame_count = 0
        self.next_id = 1

    def __len__(self) -> int:
        return len(self.ids)

    def compensate_ego_motion(self, pose_delta: np.ndarray) -> None:
        """Move every track from the previous camera frame into the current one (step 1)."""
        pose_delta = np.asarray(pose_delta, dtype=np.float64)
        if pose_delta.shape != (4, 4) or not np.isfinite(pose_delta).all():
            raise ValueError('KalmanBox3DTracker: pose_delta must be a finite 4x4 matrix, got '
                             f'shape {pose_delta.shape}')
        rotation, translation = pose_delta[:3, :3], pose_delta[:3, 3]
        heading = np.stack([np.cos(self.kf.x[:, 3]), np.zeros(len(self)),
                            -np.sin(self.kf.x[:, 3])], axis=1) @ rotation.T
        linear = np.eye(10)
        linear[0:3, 0:3] = rotation
        linear[7:10, 7:10] = rotation
        offset = np.zeros(10)
        offset[:3] = translation
        self.kf.transform(linear, offset)
        self.kf.x[:, 3] = np.arctan2(-heading[:, 2], heading[:, 0])

    def _associate(self, boxes: np.ndarray, labels: np.ndarray, predicted: np.ndarray):
        """Per-class Hungarian matches (K, 2) ``[det, track]`` and unmatched detections."""
        matches = []
        for label in np.unique(labels):
            det_rows = np.flatnonzero(labels == label)
            track_rows = np.flatnonzero(self.labels == label)
            if len(track_rows) == 0:
                continue
            setting = self.setting(label)
            if setting['cost'] == 'iou_3d':
                score = box3d_iou_camera(boxes[det_rows], predicted[track_rows])
                feasible, cost = score >= setting['threshold'], -score
            else:
                cost = box3d_center_distance(boxes[det_rows], predicted[track_rows])
                feasible = cost <= setting['threshold']
            rows, cols = linear_sum_assignment(np.where(feasible, cost, _INFEASIBLE))
            keep = feasible[rows, cols]
            matches.append(np.stack([det_rows[rows[keep]], track_rows[cols[keep]]], axis=1))
        matches = np.concatenate(matches) if matches else np.zeros((0, 2), dtype=np.int64)
        unmatched = np.setdiff1d(np.arange(len(boxes)), matches[:, 0], assume_unique=True)
        return matches, unmatched

    def _measurements_with_orientation(self, track_rows: np.ndarray,
                                       z: np.ndarray) -> np.ndarray:
        """Orientation correction (step 4): z's theta made the track's theta + wrapped gap."""
        z = z.copy()
        theta = self.kf.x[track_rows, 3]
        flipped = np.abs(wrap_angle(z[:, 3] - theta)) > math.pi / 2
        if self.orientation_correction == 'ab3dmot':
            theta = np.where(flipped, wrap_angle(theta + math.pi), theta)
            self.kf.x[track_rows, 3] = theta
        elif self.orientation_correction == 'keep_track':
            z[:, 3] = np.where(flipped, z[:, 3] + math.pi, z[:, 3])
        z[:, 3] = theta + wrap_angle(z[:, 3] - theta)
        return z

    def update(self, bboxes: np.ndarray, labels: Optional[np.ndarray] = None,
               pose_delta: Optional[np.ndarray] = None) -> Tracks3D:
        """Track one frame; call it for every frame, with an empty array when there is none.

        Args:
            bboxes: (D, 7) camera boxes ``(x, y, z, l, h, w, ry)`` (an mmdet3d
                ``CameraInstance3DBoxes`` works too: its ``.tensor`` is used).
            labels: (D,) class labels (default all 0).
            pose_delta: 4x4 transform from the previous camera frame to this one
                (``None``: a static camera).

        Returns:
            :class:`Tracks3D` of the tracks shown in this frame.
        """
        bboxes = getattr(bboxes, 'tensor', bboxes)
        bboxes = np.asarray(bboxes, dtype=np.float64).reshape(-1, 7)
        labels = (np.zeros(len(bboxes), dtype=np.int64) if labels is None
                  else np.asarray(labels, dtype=np.int64).reshape(-1))
        if len(labels) != len(bboxes):
            raise ValueError(f'KalmanBox3DTracker: {len(bboxes)} boxes but {len(labels)} labels')
        if not np.isfinite(bboxes).all():
            raise ValueError('KalmanBox3DTracker: boxes must be finite')
        self.frame_count += 1
        if pose_delta is not None:
            self.compensate_ego_motion(pose_delta)
        self.kf.predict()
        self.kf.x[:, 3] = wrap_angle(self.kf.x[:, 3])
        self.time_since_update += 1
        matches, unmatched = self._associate(bboxes, labels, _states_to_boxes(self.kf.x))

        z = self._measurements_with_orientation(
            matches[:, 1], _boxes_to_measurements(bboxes[matches[:, 0]]))
        self.kf.update(matches[:, 1], z)
        self.kf.x[:, 3] = wrap_angle(self.kf.x[:, 3])
        self.hits[matches[:, 1]] += 1
        self.time_since_update[matches[:, 1]] = 0
        det_of_track = np.full(len(self.ids) + len(unmatched), -1, dtype=np.int64)
        det_of_track[matches[:, 1]] = matches[:, 0]
        det_of_track[len(self.ids):] = unmatched
        self.kf.append(_boxes_to_measurements(bboxes[unmatched]))
        self.ids = np.concatenate(
            [self.ids, np.arange(self.next_id, self.next_id + len(unmatched), dtype=np.int64)])
        self.next_id += len(unmatched)
        self.labels = np.concatenate([self.labels, labels[unmatched]])
        self.hits = np.concatenate([self.hits, np.ones(len(unmatched), dtype=np.int64)])
        self.time_since_update = np.concatenate(
            [self.time_since_update, np.zeros(len(unmatched), dtype=np.int64)])

        settings = [self.setting(label) for label in self.labels]
        min_hits = np.array([s['min_hits'] for s in settings], dtype=np.int64)
        max_age = np.array([s['max_age'] for s in settings], dtype=np.int64)
        shown = (self.time_since_update == 0) & (
            (self.hits >= min_hits) | (self.frame_count <= min_hits))
        tracks = Tracks3D(bboxes=_states_to_boxes(self.kf.x[shown]), ids=self.ids[shown].copy(),
                          labels=self.labels[shown].copy(),
                          velocities=self.kf.x[shown, 7:10].copy(),
                          det_inds=det_of_track[shown])
        alive = self.time_since_update <= max_age
        if not alive.all():
            self.kf.keep(alive)
            self.ids, self.labels = self.ids[alive], self.labels[alive]
            self.hits, self.time_since_update = self.hits[alive], self.time_since_update[alive]
        return tracks
