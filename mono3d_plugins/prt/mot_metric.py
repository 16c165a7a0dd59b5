"""``MOTMetric``: multi-object tracking metrics of a sequence-aware evaluation (PRT Table VI).

An mmengine metric over the data samples of a :class:`~.tracklet_dataset.TrackletDataset`
test pass. Every sample is one frame (its metainfo ``sequence`` and ``frame_idx``); the ground
truth is the sample's ``gt_instances`` (``bboxes``, ``gt_track_ids``) and ``gt_instances_3d``
(``bboxes_3d``), the predictions its ``pred_instances_3d`` (``bboxes_3d``, ``labels_3d``,
``scores_3d``) or, for ``similarity='iou_2d'``, ``pred_instances`` (``bboxes``). The tracks are
either the predictions' ``track_ids`` or, with ``tracker`` given (tracking-by-detection, as
the paper's AB3D tracker on CenterNet's boxes), made here: the tracker (a ``TASK_UTILS``
config, e.g. ``KalmanBox3DTracker``) is run over each sequence in frame order on the
predicted 3D boxes, with the ego motion ``pose_delta = H_t^-1 H_{t-1}`` (eq. 6) from the
samples' ``cam2global`` when consecutive frames are both valid.

MOTA, MOTP, IDSW, IDF1, HOTA, ... are TrackEval's (:func:`~.mot_metrics.mot_metrics_sequences`,
sequences combined as TrackEval combines them). Similarities: ``'iou_2d'`` (image boxes,
MOTChallenge, threshold 0.5), ``'iou_3d'`` (camera boxes), ``'center_distance'``
(``max(0, 1 - d / max_distance)`` of the gravity centres, so a match needs
``d < max_distance`` metres and MOTP is ``1 - mean(d) / max_distance``).
"""
from collections import defaultdict
from typing import Dict, List, Optional, Sequence

import numpy as np
from mmdet3d.registry import METRICS, TASK_UTILS
from mmengine.evaluator import BaseMetric

from ..checks import check_choice
from ..geometry import compose_poses, invert_pose
from .box3d_tracker import box3d_center_distance, box3d_iou_camera
from .depth_metric import _numpy
from .mot_metrics import mot_metrics_sequences
from .sort_tracker import iou_2d

__all__ = ['MOTMetric']

SIMILARITIES = ('iou_2d', 'iou_3d', 'center_distance')


@METRICS.register_module()
class MOTMetric(BaseMetric):
    """CLEAR MOT / identity / HOTA metrics per class set, over the sequences of a test pass.

    Args:
        similarity: ``'iou_2d'``, ``'iou_3d'`` or ``'center_distance'`` (module docstring).
        threshold: the similarity of a match (default 0.5 for the IoUs; for
            ``'center_distance'`` it is ``max_distance`` in metres, default 2.0).
        tracker: optional ``TASK_UTILS`` config of a 3D tracker (``update(bboxes, labels,
            pose_delta)``, ``reset()``); without it the predictions carry ``track_ids``.
        labels: optional class labels to evaluate (default all).
        score_threshold: predictions below it are left out before tracking.
    """

    default_prefix = 'MOT'

    def __init__(self, similarity: str = 'iou_3d', threshold: Optional[float] = None,
                 tracker: Optional[dict] = None, labels: Optional[Sequence[int]] = None,
                 score_threshold: float = 0.0, collect_device: str = 'cpu',
                 prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        check_choice('similarity', similarity, SIMILARITIES, 'MOTMetric')
        if similarity == 'iou_2d' and tracker is not None:
            raise ValueError("MOTMetric: a 3D tracker needs 3D predictions, not 'iou_2d'")
        self.similarity = similarity
        self.threshold = float(threshold if threshold is not None else
                               (2.0 if similarity == 'center_distance' else 0.5))
        self.tracker_cfg = tracker
        self.labels = None if labels is None else set(int(v) for v in labels)
        self.score_threshold = float(score_threshold)

    def process(self, data_batch, data_samples: Sequence[dict]) -> None:
        """Keep, per frame, the ground-truth ids / boxes and the predicted boxes (and ids)."""
        two_d = self.similarity == 'iou_2d'
        width = 4 if two_d else 7
        for sample in data_samples:
            gt2d, gt3d = sample['gt_instances'], sample.get('gt_instances_3d', {})
            pred = sample['pred_instances' if two_d else 'pred_instances_3d']
            pred_boxes = _numpy(pred['bboxes' if two_d else 'bboxes_3d']).reshape(-1, width)
            num = len(pred_boxes)
            labels = pred.get('labels' if two_d else 'labels_3d', np.zeros(num))
            scores = pred.get('scores' if two_d else 'scores_3d', np.ones(num))
            valid = np.asarray(sample['frame_valid'], bool)
            self.results.append(dict(
                sequence=str(sample['sequence']), frame=int(sample['frame_idx']),
                cam2global=np.asarray(sample['cam2global'][0], np.float64),
                prev_valid=bool(len(valid) > 1 and valid[1]),
                gt_ids=_numpy(gt2d['gt_track_ids']).astype(np.int64),
                gt_boxes=_numpy(gt2d['bboxes'] if two_d else gt3d['bboxes_3d']).reshape(
                    -1, width),
                gt_labels=_numpy(gt2d['labels'] if two_d else gt3d['labels_3d']).astype(
                    np.int64),
                pred_boxes=pred_boxes, pred_labels=_numpy(labels).astype(np.int64),
                pred_scores=_numpy(scores),
                pred_ids=(_numpy(pred['track_ids']).astype(np.int64) if 'track_ids' in pred
                          else None)))

    def _similarity(self):
        if self.similarity == 'iou_2d':
            return lambda g, t: iou_2d(g, t)
        if self.similarity == 'iou_3d':
            return lambda g, t: box3d_iou_camera(g, t)
        return lambda g, t: np.maximum(0., 1. - box3d_center_distance(g, t) / self.threshold)

    def _track(self, frames: List[dict]) -> None:
        tracker = TASK_UTILS.build(self.tracker_cfg)
        tracker.reset()
        previous = None
        for frame in frames:
            delta = None
            if previous is not None and frame['prev_valid'] and \
                    frame['frame'] == previous['frame'] + 1:
                delta = compose_poses(invert_pose(frame['cam2global']), previous['cam2global'])
            tracks = tracker.update(frame['pred_boxes'], frame['pred_labels'], pose_delta=delta)
            frame['pred_ids'] = np.full(len(frame['pred_boxes']), -1, np.int64)
            frame['pred_ids'][tracks.det_inds] = tracks.ids
            frame['pred_boxes'][tracks.det_inds] = tracks.bboxes
            previous = frame

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        by_seq = defaultdict(list)
        for frame in results:
            keep = frame['pred_scores'] >= self.score_threshold
            if self.labels is not None:
                keep &= np.isin(frame['pred_labels'], list(self.labels))
                gt_keep = np.isin(frame['gt_labels'], list(self.labels))
                for k in ('gt_ids', 'gt_boxes', 'gt_labels'):
                    frame[k] = frame[k][gt_keep]
            for k in ('pred_boxes', 'pred_labels', 'pred_scores'):
                frame[k] = frame[k][keep]
            if frame['pred_ids'] is not None:
                frame['pred_ids'] = frame['pred_ids'][keep]
            by_seq[frame['sequence']].append(frame)
        sequences = {}
        for name, frames in by_seq.items():
            frames.sort(key=lambda f: f['frame'])
            if self.tracker_cfg is not None:
                self._track(frames)
            elif any(f['pred_ids'] is None for f in frames):
                raise KeyError(f'MOTMetric: sequence {name!r}: predictions carry no track_ids; '
                               'give the metric a tracker')
            gt_rows = [np.column_stack([np.full(len(f['gt_ids']), f['frame']), f['gt_ids'],
                                        f['gt_boxes']]) for f in frames]
            track_rows = [np.column_stack([np.full(int((f['pred_ids'] >= 0).sum()), f['frame']),
                                           f['pred_ids'][f['pred_ids'] >= 0],
                                           f['pred_boxes'][f['pred_ids'] >= 0]])
                          for f in frames]
            width = 2 + (4 if self.similarity == 'iou_2d' else 7)
            sequences[name] = (np.concatenate(gt_rows).reshape(-1, width),
                               np.concatenate(track_rows).reshape(-1, width))
        threshold = 1e-6 if self.similarity == 'center_distance' else self.threshold
        return mot_metrics_sequences(sequences, threshold, self._similarity())
