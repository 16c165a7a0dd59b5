"""Multi-object tracking metrics (CLEAR MOT, identity, HOTA) computed by TrackEval.

PRT (Table VI) reports MOTA and ID switches of a tracker before and after its depth
enhancement. This module only arranges ground truth and tracker output into TrackEval's
per-sequence input and calls TrackEval's own metric classes (``trackeval.metrics.CLEAR``,
``Identity``, ``HOTA``; Luiten et al., IJCV 2021), so the definitions are the library's:

- ``MOTA = 1 - (FN + FP + IDSW) / num_gt_dets``; ``MOTP`` = mean similarity (IoU) of the
  matches; ``IDSW`` = identity switches (a ground truth matched to a different tracker id than
  at its previous match); matches need similarity >= ``threshold`` (MOTChallenge: IoU 0.5);
- ``IDF1`` (Ristani et al., 2016);
- ``HOTA = sqrt(DetA * AssA)``, ``DetA``, ``AssA``, ``LocA``, each averaged over TrackEval's
  19 localisation thresholds alpha = 0.05 .. 0.95.

Input rows are ``frame, id, box...`` (MOTChallenge text layout; boxes ``x, y, w, h`` for the
default IoU similarity). Rows are taken as they are: no MOTChallenge preprocessing (distractor
classes, ignore regions, visibility) is applied.
"""
from typing import Callable, Dict, Optional

import numpy as np
from trackeval.metrics import CLEAR, HOTA, Identity

from .sort_tracker import iou_2d

__all__ = ['mot_metrics', 'mot_metrics_sequences', 'mot_sequence_data', 'xywh_iou']

SUMMARY_KEYS = ('MOTA', 'MOTP', 'IDSW', 'CLR_TP', 'CLR_FN', 'CLR_FP', 'MT', 'ML', 'Frag',
                'IDF1', 'HOTA', 'DetA', 'AssA', 'LocA')


def xywh_iou(gt_boxes: np.ndarray, track_boxes: np.ndarray) -> np.ndarray:
    """IoU of ``x, y, w, h`` boxes: (G, 4) x (T, 4) -> (G, T)."""
    def corners(boxes):
        return np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:4]], axis=1)
    return iou_2d(corners(gt_boxes), corners(track_boxes))


def _check_rows(rows: np.ndarray, name: str) -> np.ndarray:
    rows = np.asarray(rows, dtype=np.float64)
    if rows.size == 0:
        return np.zeros((0, 6))
    if rows.ndim != 2 or rows.shape[1] < 3:
        raise ValueError(f'mot_metrics: {name} rows must be (K, >=3) frame, id, box...; got '
                         f'shape {rows.shape}')
    keys = rows[:, :2]
    if len(np.unique(keys, axis=0)) != len(keys):
        raise ValueError(f'mot_metrics: {name} has an id twice in one frame')
    return rows


def mot_sequence_data(gt_rows: np.ndarray, track_rows: np.ndarray,
                      similarity: Optional[Callable] = None) -> dict:
    """TrackEval's per-sequence input from ground-truth and tracker rows.

    Args:
        gt_rows, track_rows: (K, >=3) ``frame, id, box...``.
        similarity: ``f(gt_boxes (G, B), track_boxes (T, B)) -> (G, T)`` in [0, 1]
            (default :func:`xywh_iou` on columns 2:6).

    Returns:
        dict with ``num_timesteps``, ``num_gt_ids``, ``num_tracker_ids``, ``num_gt_dets``,
        ``num_tracker_dets``, ``gt_ids``, ``tracker_ids`` (per frame, ids renumbered to
        0..n-1) and ``similarity_scores`` (per frame, (G, T)); frames are the sorted union of
        both inputs' frames.
    """
    gt_rows, track_rows = _check_rows(gt_rows, 'gt'), _check_rows(track_rows, 'tracks')
    similarity = similarity or (lambda g, t: xywh_iou(g[:, :4], t[:, :4]))
    frames = np.union1d(gt_rows[:, 0], track_rows[:, 0])
    gt_id_values, gt_ids = np.unique(gt_rows[:, 1], return_inverse=True)
    track_id_values, track_ids = np.unique(track_rows[:, 1], return_inverse=True)
    data = dict(num_timesteps=len(frames), num_gt_ids=len(gt_id_values),
                num_tracker_ids=len(track_id_values), num_gt_dets=len(gt_rows),
                num_tracker_dets=len(track_rows), gt_ids=[], tracker_ids=[],
                similarity_scores=[])
    for frame in frames:
        in_gt, in_track = gt_rows[:, 0] == frame, track_rows[:, 0] == frame
        data['gt_ids'].append(gt_ids[in_gt].astype(np.int64))
        data['tracker_ids'].append(track_ids[in_track].astype(np.int64))
        if in_gt.any() and in_track.any():
            scores = similarity(gt_rows[in_gt, 2:], track_rows[in_track, 2:])
        else:
            scores = np.zeros((int(in_gt.sum()), int(in_track.sum())))
        data['similarity_scores'].append(np.asarray(scores, dtype=np.float64))
    return data


def _summary(results: dict, num_gt_dets: int) -> Dict[str, float]:
    out = {key: float(np.mean(results[key])) for key in SUMMARY_KEYS}
    for key in ('IDSW', 'CLR_TP', 'CLR_FN', 'CLR_FP', 'MT', 'ML', 'Frag'):
        out[key] = int(out[key])
    out['num_gt_dets'] = int(num_gt_dets)
    return out


def _metric_classes(threshold: float):
    config = {'THRESHOLD': float(threshold), 'PRINT_CONFIG': False}
    return CLEAR(config), Identity(config), HOTA()


def mot_metrics(gt_rows: np.ndarray, track_rows: np.ndarray, threshold: float = 0.5,
                similarity: Optional[Callable] = None) -> Dict[str, float]:
    """CLEAR MOT, IDF1 and HOTA of one sequence, by TrackEval (see the module docstring).

    Args:
        gt_rows, track_rows: (K, >=3) ``frame, id, box...``.
        threshold: the similarity a CLEAR / identity match needs (MOTChallenge: 0.5 IoU).
        similarity: as :func:`mot_sequence_data`.

    Returns:
        ``MOTA, MOTP, IDSW, CLR_TP, CLR_FN, CLR_FP, MT, ML, Frag, IDF1, HOTA, DetA, AssA,
        LocA`` (fractions in [0, 1] and counts) and ``num_gt_dets``.
    """
    return mot_metrics_sequences({'sequence': (gt_rows, track_rows)}, threshold, similarity)


def mot_metrics_sequences(sequences: Dict[str, tuple], threshold: float = 0.5,
                          similarity: Optional[Callable] = None) -> Dict[str, float]:
    """The metrics of :func:`mot_metrics` over several sequences, combined as TrackEval does.

    Args:
        sequences: ``{name: (gt_rows, track_rows)}``; ids are per sequence.
        threshold, similarity: as :func:`mot_metrics`.

    Returns:
        the keys of :func:`mot_metrics`; counts are summed over the sequences and the ratios
        recomputed from the sums (TrackEval's ``combine_sequences``: MOTA from the summed
        FN / FP / IDSW, AssA weighted by the true positives, ...).
    """
    metrics = _metric_classes(threshold)
    per_seq = {name: {} for name in sequences}
    num_gt = 0
    for name, (gt_rows, track_rows) in sequences.items():
        data = mot_sequence_data(gt_rows, track_rows, similarity)
        num_gt += data['num_gt_dets']
        for metric in metrics:
            per_seq[name][metric.get_name()] = metric.eval_sequence(data)
    if len(per_seq) == 1:
        results = {k: v for res in next(iter(per_seq.values())).values() for k, v in res.items()}
    else:
        results = {}
        for metric in metrics:
            results.update(metric.combine_sequences(
                {name: res[metric.get_name()] for name, res in per_seq.items()}))
    return _summary(results, num_gt)
