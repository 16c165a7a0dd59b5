"""SORT: the 2D Kalman / IoU / Hungarian tracker that builds PRT's tracklets.

PRT (Jing et al., 2022, Sec. III-D "2D Tracking") forms the tracklets of its T-fusion with the
Kalman-filter tracker of SORT (Bewley et al., ICIP 2016). :class:`Sort2DTracker` is our
implementation of it; with the defaults (``max_age=1``, ``min_hits=3``, ``iou_threshold=0.3``)
it reproduces the reference SORT (abewley/sort) track for track on MOT15 public detections
(``tests/prt/test_sort_tracker.py``).

Model (per track)
-----------------
State ``[u, v, s, r, du, dv, ds]``: box centre ``(u, v)``, area ``s = w h``, aspect ratio
``r = w / h`` and the velocities of ``u, v, s`` (``r`` is constant). Constant velocity:
``u <- u + du``, ``v <- v + dv``, ``s <- s + ds``. A detection ``[x1, y1, x2, y2]`` is measured
as ``z = [u, v, s, r]``; a state maps back to ``w = sqrt(s r)``, ``h = s / w``. Noise (unit
matrices scaled as in SORT): ``R = diag(1, 1, 10, 10)``; ``P0 = diag(10, 10, 10, 10, 1e4, 1e4,
1e4)`` (the unobserved velocities very uncertain); ``Q = diag(1, 1, 1, 1, 0.01, 0.01, 1e-4)``.
Before each prediction a track whose area would not stay positive (``s + ds <= 0``) has its
``ds`` set to 0; a track whose predicted box is not finite is dropped.

One frame (``update``)
----------------------
1. ``frame_count += 1``; predict every track.
2. IoU between detections and predicted boxes. If every detection and every track has at most
   one partner with IoU > ``iou_threshold`` (and some pair has one), those pairs are the
   matches; otherwise the Hungarian assignment (``scipy.optimize.linear_sum_assignment``)
   maximising the summed IoU, from which pairs with IoU < ``iou_threshold`` are removed.
3. Matched tracks are corrected with their detection (``hits``, ``hit_streak`` += 1,
   ``time_since_update = 0``); each unmatched detection starts a new track (new id) -- in the
   order of the detections left unassigned, then of the assigned pairs rejected by the
   threshold, which fixes the order of their ids.
4. Output: every track corrected in this frame whose ``hit_streak >= min_hits`` -- or any such
   track while ``frame_count <= min_hits`` (the start of a sequence) -- as its corrected box.
   (``predict`` resets ``hit_streak`` of a track that missed the previous frame, so a track is
   shown from its ``min_hits + 1``-th consecutive detection on.)
5. Tracks not corrected for more than ``max_age`` frames are deleted.

Ground-truth association (``association='gt'``, PRT Table IV's headroom rows): ``update``
takes the detections' true ids and pairs a detection with the live track of the same id
(a new id starts a track with that id); the filter, the output rule and the deletion are
unchanged, and the output ids are the given ones.

Ids count from 1 per tracker (the reference counts on across sequences; :meth:`reset` starts
a sequence). Detections with a non-finite coordinate or a non-positive width / height are
skipped and counted (``num_skipped_detections``, and a log line).
"""
import logging
from dataclasses import dataclass
from typing import Optional

import numpy as np
from mmdet3d.registry import TASK_UTILS
from mmengine.logging import print_log
from scipy.optimize import linear_sum_assignment

from ..checks import check_choice
from .kalman import BatchedKalmanFilter

__all__ = ['Sort2DTracker', 'Tracks2D', 'boxes_to_measurements', 'iou_2d',
           'states_to_boxes', 'track_mot_detections']


def boxes_to_measurements(bboxes: np.ndarray) -> np.ndarray:
    """``[x1, y1, x2, y2]`` (N, >=4) -> ``[u, v, s, r]`` (N, 4): centre, area, aspect w / h."""
    w = bboxes[:, 2] - bboxes[:, 0]
    h = bboxes[:, 3] - bboxes[:, 1]
    z = np.empty((len(bboxes), 4))
    z[:, 0], z[:, 1] = bboxes[:, 0] + w / 2., bboxes[:, 1] + h / 2.
    z[:, 2], z[:, 3] = w * h, w / h
    return z


def states_to_boxes(states: np.ndarray) -> np.ndarray:
    """States ``[u, v, s, r, ...]`` (N, >=4) -> boxes ``[x1, y1, x2, y2]`` (N, 4).

    ``w = sqrt(s r)``, ``h = s / w``; a negative ``s r`` or a zero ``w`` gives NaN (the
    caller drops such tracks).
    """
    area_ratio = states[:, 2] * states[:, 3]
    w = np.sqrt(np.where(area_ratio >= 0, area_ratio, np.nan))
    h = np.divide(states[:, 2], w, out=np.full(len(w), np.nan), where=w > 0)
    boxes = np.empty((len(states), 4))
    boxes[:, 0], boxes[:, 2] = states[:, 0] - w / 2., states[:, 0] + w / 2.
    boxes[:, 1], boxes[:, 3] = states[:, 1] - h / 2., states[:, 1] + h / 2.
    return boxes


def iou_2d(boxes_a: np.ndarray, boxes_b: np.ndarray) -> np.ndarray:
    """IoU of axis-aligned boxes ``[x1, y1, x2, y2]``: (A, >=4) x (B, >=4) -> (A, B).

    A pair whose union is empty (two degenerate boxes) has IoU 0.
    """
    a, b = boxes_a[:, None, :4], boxes_b[None, :, :4]
    inter = (np.maximum(0., np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]))
             * np.maximum(0., np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1])))
    union = ((a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
             + (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1]) - inter)
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


@dataclass
class Tracks2D:
    """The confirmed tracks of one frame.

    Attributes:
        bboxes: (K, 4) ``[x1, y1, x2, y2]``, the Kalman-corrected boxes.
        ids: (K,) int64 track ids.
        det_inds: (K,) int64, the index of each track's detection in the frame's input.
    """
    bboxes: np.ndarray
    ids: np.ndarray
    det_inds: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


ASSOCIATIONS = ('iou', 'gt')


@TASK_UTILS.register_module()
class Sort2DTracker:
    """SORT tracker for 2D boxes (see the module docstring for the exact rules).

    Args:
        max_age: frames a track survives without a detection (reference: 1).
        min_hits: consecutive corrections before a track is shown (reference: 3).
        iou_threshold: the smallest IoU of a match (reference: 0.3).
        association: ``'iou'`` (SORT) or ``'gt'`` (pair by the given true ids).
    """

    def __init__(self, max_age: int = 1, min_hits: int = 3, iou_threshold: float = 0.3,
                 association: str = 'iou') -> None:
        check_choice('association', association, ASSOCIATIONS, 'Sort2DTracker')
        if max_age < 0 or min_hits < 0 or not 0. <= iou_threshold <= 1.:
            raise ValueError('Sort2DTracker: need max_age >= 0, min_hits >= 0 and '
                             f'0 <= iou_threshold <= 1; got {max_age}, {min_hits}, '
                             f'{iou_threshold}')
        self.max_age, self.min_hits = int(max_age), int(min_hits)
        self.iou_threshold = float(iou_threshold)
        self.association = association
        self.reset()

    def reset(self) -> None:
        """Forget every track (start of a sequence): ids count from 1 again."""
        eye = np.eye(7)
        transition = eye.copy()
        transition[[0, 1, 2], [4, 5, 6]] = 1.
        self.kf = BatchedKalmanFilter(
            transition, 4,
            process_noise=np.diag([1., 1., 1., 1., 1e-2, 1e-2, 1e-4]),
            measurement_noise=np.diag([1., 1., 10., 10.]),
            initial_covariance=np.diag([10., 10., 10., 10., 1e4, 1e4, 1e4]))
        self.ids = np.zeros(0, dtype=np.int64)
        self.hit_streak = np.zeros(0, dtype=np.int64)
        self.time_since_update = np.zeros(0, dtype=np.int64)
        self.frame_count = 0
        self.next_id = 1
        self.num_skipped_detections = 0

    def __len__(self) -> int:
        return len(self.ids)

    def _valid_detections(self, bboxes: np.ndarray) -> np.ndarray:
        valid = (np.isfinite(bboxes[:, :4]).all(axis=1) & (bboxes[:, 2] > bboxes[:, 0])
                 & (bboxes[:, 3] > bboxes[:, 1]))
        skipped = int((~valid).sum())
        if skipped:
            self.num_skipped_detections += skipped
            print_log(f'Sort2DTracker: frame {self.frame_count}: skipped {skipped} detection(s) '
                      f'with a non-finite coordinate or non-positive size '
                      f'({self.num_skipped_detections} so far)', logger='current',
                      level=logging.WARNING)
        return np.flatnonzero(valid)

    def _drop_tracks(self, keep: np.ndarray) -> None:
        self.kf.keep(keep)
        self.ids, self.hit_streak = self.ids[keep], self.hit_streak[keep]
        self.time_since_update = self.time_since_update[keep]

    def _predict(self) -> np.ndarray:
        """Advance every track one frame; return the finite predicted boxes (N, 4)."""
        x = self.kf.x
        x[x[:, 6] + x[:, 2] <= 0, 6] = 0.
        self.kf.predict()
        self.hit_streak[self.time_since_update > 0] = 0
        self.time_since_update += 1
        boxes = states_to_boxes(self.kf.x)
        finite = np.isfinite(boxes).all(axis=1)
        if not finite.all():
            self._drop_tracks(finite)
            boxes = boxes[finite]
        return boxes

    def _associate_iou(self, dets: np.ndarray, predicted: np.ndarray):
        """Matches (K, 2) ``[det, track]`` and the unmatched detections in SORT's order."""
        if len(predicted) == 0 or len(dets) == 0:
            return np.zeros((0, 2), dtype=np.int64), np.arange(len(dets))
        iou = iou_2d(dets, predicted)
        above = iou > self.iou_threshold
        if above.sum(1).max() == 1 and above.sum(0).max() == 1:
            pairs = np.argwhere(above)
        else:
            pairs = np.stack(linear_sum_assignment(-iou), axis=1)
        accepted = iou[pairs[:, 0], pairs[:, 1]] >= self.iou_threshold
        unassigned = np.ones(len(dets), dtype=bool)
        unassigned[pairs[:, 0]] = False
        return pairs[accepted], np.concatenate([np.flatnonzero(unassigned), pairs[~accepted, 0]])

    def _associate_gt(self, gt_ids: np.ndarray):
        if len(np.unique(gt_ids)) != len(gt_ids):
            raise ValueError(f'Sort2DTracker: frame {self.frame_count} repeats a ground-truth '
                             f'id: {np.sort(gt_ids).tolist()}')
        det_rows, track_rows = np.nonzero(gt_ids[:, None] == self.ids[None, :])
        unmatched = np.setdiff1d(np.arange(len(gt_ids)), det_rows, assume_unique=True)
        return np.stack([det_rows, track_rows], axis=1), unmatched

    def update(self, bboxes: np.ndarray, gt_ids: Optional[np.ndarray] = None) -> Tracks2D:
        """Track one frame; call it for every frame, with an empty array when there is none.

        Args:
            bboxes: (D, 4+) detections ``[x1, y1, x2, y2, ...]`` (extra columns ignored).
            gt_ids: (D,) true ids; required with ``association='gt'``, ignored otherwise.

        Returns:
            :class:`Tracks2D` of the tracks shown in this frame.
        """
        bboxes = np.asarray(bboxes, dtype=np.float64)
        if bboxes.size == 0:
            bboxes = np.zeros((0, 4))
        self.frame_count += 1
        if self.association == 'gt':
            if gt_ids is None or len(gt_ids) != len(bboxes):
                raise ValueError("Sort2DTracker(association='gt').update needs one gt_id per "
                                 'detection')
            gt_ids = np.asarray(gt_ids, dtype=np.int64)
        valid = self._valid_detections(bboxes)
        dets = bboxes[valid]
        predicted = self._predict()

        if self.association == 'gt':
            matches, unmatched = self._associate_gt(gt_ids[valid])
            new_ids = gt_ids[valid][unmatched]
        else:
            matches, unmatched = self._associate_iou(dets, predicted)
            new_ids = np.arange(self.next_id, self.next_id + len(unmatched), dtype=np.int64)
            self.next_id += len(unmatched)

        det_of_track = np.full(len(self.ids) + len(unmatched), -1, dtype=np.int64)
        det_of_track[matches[:, 1]] = matches[:, 0]
        det_of_track[len(self.ids):] = unmatched
        self.kf.update(matches[:, 1], boxes_to_measurements(dets[matches[:, 0]]))
        self.hit_streak[matches[:, 1]] += 1
        self.time_since_update[matches[:, 1]] = 0
        if len(unmatched):
            self.kf.append(boxes_to_measurements(dets[unmatched]))
            self.ids = np.concatenate([self.ids, new_ids])
            zeros = np.zeros(len(unmatched), np.int64)
            self.hit_streak = np.concatenate([self.hit_streak, zeros])
            self.time_since_update = np.concatenate([self.time_since_update, zeros])

        shown = (self.time_since_update == 0) & (
            (self.hit_streak >= self.min_hits) | (self.frame_count <= self.min_hits))
        tracks = Tracks2D(bboxes=states_to_boxes(self.kf.x[shown]), ids=self.ids[shown].copy(),
                          det_inds=valid[det_of_track[shown]])
        alive = self.time_since_update <= self.max_age
        if not alive.all():
            self._drop_tracks(alive)
        return tracks


def track_mot_detections(tracker: Sort2DTracker, det_rows: np.ndarray) -> np.ndarray:
    """Run ``tracker`` (reset first) over one sequence of MOTChallenge detection rows.

    Args:
        det_rows: (K, >=7) ``frame, id, x, y, w, h, score, ...`` (frames from 1; the
            ``det.txt`` layout). Every frame from 1 to the last one is tracked, empty or not.

    Returns:
        (T, 6) float64 rows ``frame, id, x, y, w, h`` of the shown tracks, frame by frame.
    """
    tracker.reset()
    det_rows = np.asarray(det_rows, dtype=np.float64)
    frames = det_rows[:, 0].astype(np.int64)
    order = np.argsort(frames, kind='stable')
    det_rows, frames = det_rows[order], frames[order]
    boxes = det_rows[:, 2:6].copy()
    boxes[:, 2:4] += boxes[:, 0:2]
    last = int(frames.max()) if len(frames) else 0
    starts = np.searchsorted(frames, np.arange(1, last + 2))
    out = []
    for frame in range(1, last + 1):
        tracks = tracker.update(boxes[starts[frame - 1]:starts[frame]])
        if len(tracks):
            xywh = tracks.bboxes.copy()
            xywh[:, 2:4] -= xywh[:, 0:2]
            out.append(np.column_stack([np.full(len(tracks), frame), tracks.ids, xywh]))
    return np.concatenate(out) if out else np.zeros((0, 6))
