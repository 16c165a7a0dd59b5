"""nuScenes detection matching, AP and true-positive errors of camera-frame 3D boxes.

The per-class maths of :class:`~mono3d_plugins.evaluation.CameraGroupMetric` (IPD3D,
Table III), on plain arrays: boxes are ``(N, 7)`` float64 rows in the layout
:data:`BOX_COLS`, one array per image.

Definitions (nuScenes detection benchmark, Caesar et al., CVPR 2020, and the devkit's
``eval/detection/README.md``), transposed to the camera frame (x right, y down, z forward):

- Box centres are the boxes' **gravity centres** (``CameraInstance3DBoxes.gravity_center``),
  for predictions and ground truth alike; the *ground plane* is the camera's (x, z) plane.
- **Matching** (per class and distance threshold ``d``): predictions of the class, pooled over
  all images of the group, are visited by descending score (ties: the later prediction in
  dataset order first, as the devkit's sort); each takes the nearest (ground-plane centre
  distance) not yet matched ground truth of the class *in the same image*, and is a true
  positive (TP) iff that distance is ``< d``, otherwise a false positive.
- **AP** at ``d``: with cumulative ``precision = TP / (TP + FP)`` and ``recall = TP / n_gt``
  over the visited predictions, precision is linearly interpolated at the 101 recall points
  ``r_i = i / 100`` (0 beyond the highest recall reached, no monotone envelope), and
  ``AP = mean_{i > 100 * min_recall} max(p(r_i) - min_precision, 0) / (1 - min_precision)``
  (``min_recall = min_precision = 0.1``: the 90 points ``i = 11..100``). AP lies in
  ``[0, 1]`` (not percent). A class's AP is the mean over ``dist_thresholds``
  ``{0.5, 1, 2, 4}`` m; **mAP** is the mean over classes.
- **TP errors**, from the matches at ``tp_dist_threshold = 2`` m:
  ATE = ground-plane centre distance (m);
  ASE = ``1 - prod(min(dims_gt, dims_pred)) / (V_gt + V_pred - prod(min(...)))``, the 3D IoU
  after aligning centres and orientation (dimensionless);
  AOE = smallest yaw difference ``|((yaw_gt - yaw_pred + T / 2) mod T) - T / 2|`` with period
  ``T = 2 pi``, ``pi`` for ``barrier``; not evaluated (``None``) for ``traffic_cone``; both
  configurable by ``orientation_period`` (radians).
  ``tp_error_mode='nuscenes'`` (default): as the devkit, the running mean of each error over
  the TPs in score order is interpolated against confidence onto the 101 recall points, and
  the class error is its mean over ``r_i`` from ``min_recall`` (exclusive) to the highest
  recall reached; 1.0 if that recall does not exceed ``min_recall``.
  ``tp_error_mode='mean'``: the plain mean over all TPs at 2 m; 1.0 without TPs.
  mATE / mASE / mAOE are the means over classes.
- **Depth errors** of the TPs at 2 m, pooled over the group's classes (plain means, both
  modes): ``mean_depth_err = mean |z_pred - z_gt|`` (m) and
  ``mean_depth_abs_rel = mean |z_pred - z_gt| / z_gt`` of the gravity centres' depths.
"""
import math
from typing import Optional, Sequence, Tuple

import numpy as np

__all__ = ['BOX_COLS', 'TP_ERROR_NAMES', 'accumulate_class', 'center_distance', 'scale_error',
           'yaw_difference']

#: Box array layout: gravity centre (x, y, z) in the camera frame (m), dims as in mmdet3d
#: (l, h, w) (m), yaw about the camera's y axis (rad).
BOX_COLS = 7

#: The true-positive errors :func:`accumulate_class` reports.
TP_ERROR_NAMES = ('ATE', 'ASE', 'AOE')


def center_distance(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Ground-plane distance between box centres.

    Args:
        gt (np.ndarray): ``(..., 7)`` boxes (layout :data:`BOX_COLS`).
        pred (np.ndarray): ``(..., 7)`` boxes, broadcastable against ``gt``.

    Returns:
        np.ndarray: ``(...)`` Euclidean distances in the camera's (x, z) plane (m).
    """
    return np.hypot(gt[..., 0] - pred[..., 0], gt[..., 2] - pred[..., 2])


def scale_error(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """``1 - IoU`` of the boxes after aligning their centres and orientations (nuScenes ASE).

    Args:
        gt (np.ndarray): ``(..., 7)`` boxes with positive dims.
        pred (np.ndarray): ``(..., 7)`` boxes with positive dims.

    Returns:
        np.ndarray: ``(...)`` values in ``[0, 1)``;
        ``1 - prod(min(d_gt, d_pred)) / (prod(d_gt) + prod(d_pred) - prod(min(d_gt, d_pred)))``.
    """
    dims_gt, dims_pred = gt[..., 3:6], pred[..., 3:6]
    inter = np.prod(np.minimum(dims_gt, dims_pred), axis=-1)
    union = np.prod(dims_gt, axis=-1) + np.prod(dims_pred, axis=-1) - inter
    return 1.0 - inter / union


def yaw_difference(gt: np.ndarray, pred: np.ndarray, period: float) -> np.ndarray:
    """Smallest absolute yaw difference modulo ``period`` (nuScenes AOE).

    Args:
        gt (np.ndarray): ``(..., 7)`` boxes.
        pred (np.ndarray): ``(..., 7)`` boxes.
        period (float): Symmetry period of the class in radians (``2 pi``; ``pi`` for
            objects that look the same when turned around, e.g. barriers).

    Returns:
        np.ndarray: ``(...)`` ``|((yaw_gt - yaw_pred + period / 2) mod period) - period / 2|``
        (rad), in ``[0, period / 2]`` (wrapped into ``[0, pi]`` for periods above ``2 pi``).
    """
    diff = np.mod(gt[..., 6] - pred[..., 6] + period / 2, period) - period / 2
    diff = np.where(diff > np.pi, diff - 2 * np.pi, diff)
    return np.abs(diff)


def _greedy_match(gts: Sequence[np.ndarray], preds: Sequence[np.ndarray],
                  scores: Sequence[np.ndarray], dists: Sequence[np.ndarray], dist_th: float
                  ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """nuScenes matching of one class at one distance threshold (see the module docstring).

    The greedy state (which ground truth is taken) is per image, so each image is matched on
    its own in its score order; the pooled visiting order only orders the outcome.

    Args:
        gts (Sequence[np.ndarray]): Per image, ``(M_s, 7)`` ground-truth boxes.
        preds (Sequence[np.ndarray]): Per image, ``(N_s, 7)`` predicted boxes.
        scores (Sequence[np.ndarray]): Per image, ``(N_s,)`` prediction scores.
        dists (Sequence[np.ndarray]): Per image, ``(N_s, M_s)`` centre distances (m).
        dist_th (float): A match needs a centre distance ``< dist_th`` (m).

    Returns:
        tuple: For the ``N = sum N_s`` predictions in visiting order: ``is_tp`` ``(N,)`` bool,
        ``conf`` ``(N,)`` scores; for the ``K`` TPs in visiting order: matched ground truth
        ``(K, 7)`` and predictions ``(K, 7)``.
    """
    tp_flags, gt_index = [], []
    for dist, score in zip(dists, scores):
        is_tp = np.zeros(len(score), dtype=bool)
        match = np.full(len(score), -1)
        if dist.size:
            order = np.lexsort((np.arange(len(score)), score))[::-1]
            taken = np.zeros(dist.shape[1], dtype=bool)
            # Predictions without any ground truth closer than dist_th are false positives
            # and take nothing; only the others need the sequential pass.
            for k in order[dist[order].min(axis=1) < dist_th]:
                row = np.where(taken, np.inf, dist[k])
                j = int(np.argmin(row))
                if row[j] < dist_th:
                    taken[j] = is_tp[k] = True
                    match[k] = j
        tp_flags.append(is_tp)
        gt_index.append(match)
    all_scores = np.concatenate([np.zeros(0)] + list(scores))
    # Descending score; among equal scores the later pooled prediction first.
    order = np.lexsort((np.arange(len(all_scores)), all_scores))[::-1]
    is_tp = np.concatenate([np.zeros(0, dtype=bool)] + tp_flags)[order]
    sample_of = np.concatenate([np.zeros(0, dtype=np.int64)] +
                               [np.full(len(sc), i) for i, sc in enumerate(scores)])[order]
    local_of = np.concatenate([np.zeros(0, dtype=np.int64)] +
                              [np.arange(len(sc)) for sc in scores])[order]
    matched_gt = [gts[s][gt_index[s][k]] for s, k in zip(sample_of[is_tp], local_of[is_tp])]
    matched_pred = [preds[s][k] for s, k in zip(sample_of[is_tp], local_of[is_tp])]
    as_boxes = lambda rows: np.asarray(rows, dtype=np.float64).reshape(-1, BOX_COLS)
    return is_tp, all_scores[order], as_boxes(matched_gt), as_boxes(matched_pred)


def accumulate_class(gts: Sequence[np.ndarray],
                     preds: Sequence[np.ndarray],
                     scores: Sequence[np.ndarray],
                     dist_thresholds: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
                     tp_dist_threshold: float = 2.0,
                     orientation_period: Optional[float] = 2 * math.pi,
                     min_recall: float = 0.1,
                     min_precision: float = 0.1,
                     tp_error_mode: str = 'nuscenes') -> dict:
    """nuScenes AP and TP errors of one class over a set of images (module docstring).

    Args:
        gts (Sequence[np.ndarray]): Per image, ``(M_s, 7)`` ground-truth boxes of the class
            (layout :data:`BOX_COLS`).
        preds (Sequence[np.ndarray]): Per image, ``(N_s, 7)`` predicted boxes of the class.
        scores (Sequence[np.ndarray]): Per image, ``(N_s,)`` scores.
        dist_thresholds (Sequence[float]): AP matching thresholds (m).
        tp_dist_threshold (float): Matching threshold of the TP errors (m).
        orientation_period (float, optional): Yaw period (rad); ``None``: no AOE.
        min_recall (float): Recall at and below which the curves are ignored.
        min_precision (float): Precision floor subtracted before integrating.
        tp_error_mode (str): ``'nuscenes'`` (recall-averaged running mean) or ``'mean'``.

    Returns:
        dict: ``num_gts`` (int), ``AP_dist`` (dict threshold -> AP in [0, 1]), ``AP`` (mean
        over thresholds), ``ATE`` (m), ``ASE``, ``AOE`` (rad; ``None`` without a period),
        ``depth_abs`` and ``depth_rel`` (``(K,)`` arrays of ``|dz|`` and ``|dz| / z_gt`` of the
        ``K`` TPs at ``tp_dist_threshold``).
    """
    npos = int(sum(len(g) for g in gts))
    first = round(100 * min_recall) + 1
    rec_grid = np.linspace(0.0, 1.0, 101)

    def curves(is_tp, conf):
        tp = np.cumsum(is_tp, dtype=np.float64)
        fp = np.cumsum(~is_tp, dtype=np.float64)
        recall = tp / max(npos, 1)
        precision = np.interp(rec_grid, recall, tp / np.maximum(tp + fp, 1), right=0)
        return precision, np.interp(rec_grid, recall, conf, right=0)

    dists = [center_distance(g[None], p[:, None]) for g, p in zip(gts, preds)]
    ap_dist = {}
    for th in dist_thresholds:
        is_tp, conf, _, _ = _greedy_match(gts, preds, scores, dists, th)
        if npos == 0 or not is_tp.any():
            ap_dist[float(th)] = 0.0
            continue
        precision = curves(is_tp, conf)[0]
        ap_dist[float(th)] = float(np.mean(np.clip(precision[first:] - min_precision, 0, None))
                                   / (1.0 - min_precision))

    is_tp, conf, gt_m, pred_m = _greedy_match(gts, preds, scores, dists, tp_dist_threshold)
    errors = dict(ATE=center_distance(gt_m, pred_m), ASE=scale_error(gt_m, pred_m))
    if orientation_period is not None:
        errors['AOE'] = yaw_difference(gt_m, pred_m, orientation_period)
    out = dict(num_gts=npos, AP_dist=ap_dist, AP=float(np.mean(list(ap_dist.values()))),
               AOE=None, depth_abs=np.abs(pred_m[:, 2] - gt_m[:, 2]))
    out['depth_rel'] = out['depth_abs'] / gt_m[:, 2]
    if len(gt_m) == 0:
        out.update({name: 1.0 for name in errors})
        return out
    if tp_error_mode == 'mean':
        out.update({name: float(np.mean(err)) for name, err in errors.items()})
        return out
    conf_grid = curves(is_tp, conf)[1]
    tp_conf = conf[is_tp]
    nonzero = np.nonzero(conf_grid)[0]
    last = int(nonzero[-1]) if len(nonzero) else 0
    for name, err in errors.items():
        running = np.cumsum(err) / np.arange(1, len(err) + 1)
        curve = np.interp(conf_grid[::-1], tp_conf[::-1], running[::-1])[::-1]
        out[name] = 1.0 if last < first else float(np.mean(curve[first:last + 1]))
    return out
