"""Per-object depth metrics (PRT Tables I-IV; the benchmark of Zhu & Fang, ICCV 2019).

For objects ``i`` with ground-truth depth ``d*_i`` and predicted depth ``d_i`` (metres, both
valid), over the ``n`` objects of a set:

- threshold accuracy ``delta_k = #{i : max(d_i / d*_i, d*_i / d_i) < 1.25^k} / n``, k = 1, 2, 3;
- ``AbsRel = mean |d - d*| / d*``;      ``SqRel = mean (d - d*)^2 / d*``;
- ``RMSE = sqrt(mean (d - d*)^2)``;     ``RMSElog = sqrt(mean (log d - log d*)^2)``.

The ground-truth depth of an object is either its 3D box centre's depth (``z`` of the camera
box, ``gt_depth='box_center'``) or, as the benchmark, a low percentile (default the 10th) of the
depths of the LiDAR points inside its 3D box (``gt_depth='lidar_percentile'``). The benchmark
evaluates on ground-truth 2D boxes, one predicted depth per ground-truth object, so predictions
and ground truth pair by position.

Bad input never yields NaN: a pair is left out, and counted, when the prediction is not finite
or ``<= 0`` (``num_invalid_pred``), when the ground truth is (``num_invalid_gt``, which also
counts boxes with fewer than ``min_points`` LiDAR points), or when the ground truth lies outside
``depth_range`` (``num_out_of_range``). A set without valid pairs reports its count only.
"""
import logging
from typing import Dict, List, Optional, Sequence

import numpy as np
from mmdet3d.registry import METRICS
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log

from ..checks import check_choice

__all__ = ['ObjectDepthMetric', 'depth_errors', 'lidar_percentile_depth',
           'points_in_camera_boxes']

GT_DEPTHS = ('box_center', 'lidar_percentile')
ERROR_NAMES = ('delta1', 'delta2', 'delta3', 'abs_rel', 'sq_rel', 'rmse', 'rmse_log')


def depth_errors(pred: np.ndarray, gt: np.ndarray) -> Dict[str, float]:
    """The seven errors of the module docstring for valid pairs (n,) x (n,), n >= 1."""
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    ratio = np.maximum(pred / gt, gt / pred)
    diff = pred - gt
    out = {f'delta{k}': float(np.mean(ratio < 1.25 ** k)) for k in (1, 2, 3)}
    out.update(abs_rel=float(np.mean(np.abs(diff) / gt)), sq_rel=float(np.mean(diff ** 2 / gt)),
               rmse=float(np.sqrt(np.mean(diff ** 2))),
               rmse_log=float(np.sqrt(np.mean((np.log(pred) - np.log(gt)) ** 2))))
    return out


def points_in_camera_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Which points lie in which camera boxes: (P, >=3) x (N, 7) -> (P, N) bool.

    Boxes ``(x, y, z, l, h, w, ry)`` (bottom centre, y down, length along
    ``(cos ry, 0, -sin ry)``): a point is inside when its offset from the centre projects to
    at most ``l / 2`` on the heading, ``w / 2`` on ``(sin ry, 0, cos ry)`` and its ``y`` is in
    ``[y - h, y]``; boundaries count as inside.
    """
    offset = points[:, None, :3] - boxes[None, :, :3]
    cos, sin = np.cos(boxes[:, 6]), np.sin(boxes[:, 6])
    along = offset[..., 0] * cos - offset[..., 2] * sin
    across = offset[..., 0] * sin + offset[..., 2] * cos
    return ((np.abs(along) <= boxes[:, 3] / 2) & (np.abs(across) <= boxes[:, 5] / 2)
            & (offset[..., 1] <= 0) & (offset[..., 1] >= -boxes[:, 4]))


def lidar_percentile_depth(points: np.ndarray, boxes: np.ndarray, percentile: float = 10.,
                           min_points: int = 1) -> np.ndarray:
    """Per box, the ``percentile`` of the depths (z) of the points inside it: (N,).

    Points (P, >=3) in the camera frame; NaN for a box with fewer than ``min_points`` points
    (``np.percentile`` with linear interpolation).
    """
    points = np.asarray(points, dtype=np.float64)
    inside = points_in_camera_boxes(points, boxes)
    out = np.full(len(boxes), np.nan)
    for i in range(len(boxes)):
        depths = points[inside[:, i], 2]
        if len(depths) >= max(min_points, 1):
            out[i] = np.percentile(depths, percentile)
    return out


def _field(container, key: str):
    """``container[key]`` for dicts, ``container.key`` for data elements, else None."""
    if isinstance(container, dict):
        return container.get(key)
    return getattr(container, key, None)


def _numpy(value) -> np.ndarray:
    value = getattr(value, 'tensor', value)
    if hasattr(value, 'detach'):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float64)


@METRICS.register_module()
class ObjectDepthMetric(BaseMetric):
    """Per-object depth errors, overall and per ground-truth distance bin.

    Each data sample needs ``pred_instances_3d`` with ``depths`` (``pred_depth_key``; (N,)
    metres) or else ``bboxes_3d`` (their ``z``), one per ground-truth object in the order of
    ``eval_ann_info['gt_bboxes_3d']`` (camera boxes); with ``gt_depth='lidar_percentile'``
    also ``eval_ann_info[points_key]``: (P, >=3) LiDAR points in that camera's frame.

    Args:
        gt_depth: ``'box_center'`` or ``'lidar_percentile'``.
        percentile: the percentile of ``'lidar_percentile'`` (benchmark: 10).
        min_points: fewest points in a box for a LiDAR ground truth.
        depth_range: ``(low, high)``: ground truth outside ``[low, high]`` is left out.
        distance_bins: increasing bin edges on the ground-truth depth; bins are
            ``[e_i, e_{i+1})``, the last one closed.
        pred_depth_key, points_key: field names (see above).
        collect_device, prefix: as :class:`mmengine.evaluator.BaseMetric`.

    Keys (under the ``depth/`` prefix): ``delta1 .. rmse_log`` and ``num_objects`` overall;
    ``{lo}-{hi}m/<name>`` per bin; ``num_invalid_pred``, ``num_invalid_gt``,
    ``num_out_of_range``.
    """
    default_prefix = 'depth'

    def __init__(self, gt_depth: str = 'box_center', percentile: float = 10.,
                 min_points: int = 1, depth_range: Sequence[float] = (0., 80.),
                 distance_bins: Optional[Sequence[float]] = (0., 20., 40., 60., 80.),
                 pred_depth_key: str = 'depths', points_key: str = 'points',
                 collect_device: str = 'cpu', prefix: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix)
        check_choice('gt_depth', gt_depth, GT_DEPTHS, 'ObjectDepthMetric')
        if not 0. <= percentile <= 100.:
            raise ValueError(f'ObjectDepthMetric: percentile must be in [0, 100], got {percentile}')
        self.depth_range = tuple(float(v) for v in depth_range)
        self.distance_bins = np.asarray(distance_bins if distance_bins is not None else [],
                                        dtype=np.float64)
        if len(self.depth_range) != 2 or not self.depth_range[0] < self.depth_range[1]:
            raise ValueError(f'ObjectDepthMetric: depth_range must be (low, high) with low < '
                             f'high, got {depth_range}')
        if len(self.distance_bins) == 1 or np.any(np.diff(self.distance_bins) <= 0):
            raise ValueError('ObjectDepthMetric: distance_bins must be at least two increasing '
                             f'edges, got {distance_bins}')
        self.gt_depth, self.percentile, self.min_points = gt_depth, float(percentile), min_points
        self.pred_depth_key, self.points_key = pred_depth_key, points_key

    def _pred_depths(self, sample) -> np.ndarray:
        pred = _field(sample, 'pred_instances_3d')
        depths = _field(pred, self.pred_depth_key) if pred is not None else None
        if depths is None:
            boxes = _field(pred, 'bboxes_3d') if pred is not None else None
            if boxes is None:
                raise KeyError(f"ObjectDepthMetric: pred_instances_3d has neither "
                               f"'{self.pred_depth_key}' nor 'bboxes_3d'")
            boxes = _numpy(boxes)
            return boxes.reshape(-1, boxes.shape[-1])[:, 2]
        return _numpy(depths).reshape(-1)

    def _gt_depths(self, sample) -> np.ndarray:
        ann = _field(sample, 'eval_ann_info')
        boxes = _field(ann, 'gt_bboxes_3d') if ann is not None else None
        if boxes is None:
            raise KeyError("ObjectDepthMetric: the sample has no eval_ann_info['gt_bboxes_3d']")
        boxes = _numpy(boxes).reshape(-1, 7)
        if self.gt_depth == 'box_center':
            return boxes[:, 2]
        points = _field(ann, self.points_key)
        if points is None:
            raise KeyError(f"ObjectDepthMetric(gt_depth='lidar_percentile'): the sample has no "
                           f"eval_ann_info['{self.points_key}']")
        return lidar_percentile_depth(_numpy(points), boxes, self.percentile, self.min_points)

    def process(self, data_batch, data_samples: Sequence) -> None:
        """Store (predicted, ground-truth) depth pairs of every sample."""
        for sample in data_samples:
            pred, gt = self._pred_depths(sample), self._gt_depths(sample)
            if len(pred) != len(gt):
                raise ValueError(f'ObjectDepthMetric: {len(pred)} predicted depths for '
                                 f'{len(gt)} ground-truth objects (they pair by position)')
            self.results.append((pred, gt))

    def compute_metrics(self, results: List) -> Dict[str, float]:
        """Errors overall and per bin, with the counts of left-out pairs."""
        pred = np.concatenate([r[0] for r in results]) if results else np.zeros(0)
        gt = np.concatenate([r[1] for r in results]) if results else np.zeros(0)
        return self.summarize(pred, gt)

    def summarize(self, pred: np.ndarray, gt: np.ndarray) -> Dict[str, float]:
        """The metric's keys (without prefix) for paired depths (n,) x (n,)."""
        pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
        valid_pred = np.isfinite(pred) & (pred > 0)
        valid_gt = np.isfinite(gt) & (gt > 0)
        in_range = valid_gt & (gt >= self.depth_range[0]) & (gt <= self.depth_range[1])
        used = valid_pred & in_range
        out = dict(num_objects=int(used.sum()), num_invalid_pred=int((~valid_pred).sum()),
                   num_invalid_gt=int((~valid_gt).sum()),
                   num_out_of_range=int((valid_gt & ~in_range).sum()))
        if out['num_invalid_pred'] or out['num_invalid_gt']:
            print_log(f"ObjectDepthMetric: left out {out['num_invalid_pred']} invalid "
                      f"prediction(s) and {out['num_invalid_gt']} invalid ground truth(s)",
                      logger='current', level=logging.WARNING)
        if used.any():
            out.update(depth_errors(pred[used], gt[used]))
        edges = self.distance_bins
        for i in range(len(edges) - 1):
            lo, hi = edges[i], edges[i + 1]
            upper = gt <= hi if i == len(edges) - 2 else gt < hi
            in_bin = used & (gt >= lo) & upper
            name = f'{lo:g}-{hi:g}m'
            out[f'{name}/num_objects'] = int(in_bin.sum())
            if in_bin.any():
                out.update({f'{name}/{k}': v
                            for k, v in depth_errors(pred[in_bin], gt[in_bin]).items()})
        return out
