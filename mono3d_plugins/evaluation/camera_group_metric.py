"""Per-camera-group nuScenes-style detection metric (IPD3D, Table III).

IPD3D reports ATE / ASE / AOE separately for the nuScenes cameras with the dominant focal
length ("Front & Side", f ~ 1266 px: ``CAM_FRONT``, ``CAM_FRONT_LEFT``, ``CAM_FRONT_RIGHT``,
``CAM_BACK_LEFT``, ``CAM_BACK_RIGHT``) and the outlier one ("Rear", f ~ 800 px: ``CAM_BACK``).
:class:`CameraGroupMetric` computes the nuScenes detection metrics (AP and TP errors) per such
camera group, plus the mean depth errors the IPD3D experiments need, from a monocular
detector's per-image outputs.

Input: one sample per camera image (``NuScenesDataset(load_type='mv_image_based')``,
``KittiDataset(load_type='fov_image_based')``, the synthetic datasets), with
``pred_instances_3d`` (``bboxes_3d`` :class:`CameraInstance3DBoxes`, ``scores_3d``,
``labels_3d``) and ``eval_ann_info`` (``gt_bboxes_3d`` :class:`CameraInstance3DBoxes`,
``gt_labels_3d``; the datasets fill it in ``test_mode`` with ``load_eval_anns=True``).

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

Departures from the devkit, all consequences of per-image evaluation: matching is within one
camera image (the devkit matches per frame in the ego frame after merging the cameras), the
optional range filter (``class_range``, both GT and predictions, as the devkit's
``class_range``) measures the centre's ground-plane distance from the *camera*, not the ego,
and class means run over the classes with at least one ground truth in the group (the devkit
averages over its fixed 10 classes; on nuScenes val every class is present in both groups,
so the two agree there). Velocity and attribute errors (AVE, AAE) are not computed, hence no
NDS. Ground truth labelled ``-1`` (ignored classes) and predictions with labels outside the
classes are dropped.

Undefined values are omitted rather than reported as NaN: per-class keys of a class without
ground truth in a group, ``{cls}_AOE`` when its period is ``None``, the group means when no
class of the group has ground truth, the depth errors when the group has no TP at 2 m. A
class with ground truth but no TP has AP 0 and TP errors 1.0, as in nuScenes.
"""
import importlib
import logging
import math
import re
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from mmdet3d.registry import METRICS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log
from mmengine.structures import BaseDataElement

__all__ = [
    'DEFAULT_CAMERA_GROUPS', 'DEFAULT_ORIENTATION_PERIOD', 'NUSCENES_CLASS_RANGE',
    'CameraGroupMetric', 'accumulate_class', 'camera_from_path', 'center_distance',
    'scale_error', 'yaw_difference'
]

#: IPD3D Table III: the cameras with f ~ 1266 px ("Front & Side") and the rear one (f ~ 800).
DEFAULT_CAMERA_GROUPS: Dict[str, List[str]] = dict(
    front_side=['CAM_FRONT', 'CAM_FRONT_LEFT', 'CAM_FRONT_RIGHT', 'CAM_BACK_LEFT',
                'CAM_BACK_RIGHT'],
    rear=['CAM_BACK'])

#: Yaw periods (radians) that differ from ``2 pi``; ``None``: orientation not evaluated.
DEFAULT_ORIENTATION_PERIOD: Dict[str, Optional[float]] = dict(barrier=math.pi,
                                                              traffic_cone=None)

#: The devkit's detection ranges (metres; ego frame there, camera frame here).
NUSCENES_CLASS_RANGE: Dict[str, float] = dict(
    car=50., truck=50., bus=50., trailer=50., construction_vehicle=50., pedestrian=40.,
    motorcycle=40., bicycle=40., traffic_cone=30., barrier=30.)

#: Box array layout used internally: gravity centre (x, y, z) in the camera frame (m),
#: dims as in mmdet3d (l, h, w) (m), yaw about the camera's y axis (rad).
BOX_COLS = 7

_ERROR_NAMES = ('ATE', 'ASE', 'AOE')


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


def camera_from_path(path: str, names: Sequence[str]) -> Optional[str]:
    """The camera name among ``names`` that an image path refers to.

    A name counts where it occurs in ``path`` as a whole token: not preceded by a letter or
    digit or by ``<letter or digit>_``, and not followed by a letter or digit or by
    ``_<letter or digit>``. So ``CAM_BACK`` is found in ``samples/CAM_BACK/x__CAM_BACK__1.jpg``
    but not in ``samples/CAM_BACK_LEFT/x__CAM_BACK_LEFT__1.jpg``, and ``image_2`` in
    ``training/image_2/000001.png``. Of several names, the one occurring last (innermost) wins.

    Args:
        path (str): Image path.
        names (Sequence[str]): Candidate camera names.

    Returns:
        str or None: The matched name, ``None`` if no name occurs in ``path``.
    """
    best, best_end = None, -1
    for name in names:
        pattern = (r'(?<![A-Za-z0-9])(?<![A-Za-z0-9]_)' + re.escape(name) +
                   r'(?![A-Za-z0-9])(?!_[A-Za-z0-9])')
        ends = [m.end() for m in re.finditer(pattern, path)]
        if ends and ends[-1] > best_end:
            best, best_end = name, ends[-1]
    return best


def _resolve_callable(fn: Union[None, str, Callable]) -> Optional[Callable]:
    """Return ``fn``, importing it first if it is a dotted path ``'package.module.function'``."""
    if fn is None or callable(fn):
        return fn
    module, _, attr = str(fn).rpartition('.')
    if not module:
        raise ValueError(f'camera_key_fn={fn!r} is neither callable nor a dotted import path')
    return getattr(importlib.import_module(module), attr)


def _to_numpy(value) -> np.ndarray:
    """Tensor / array / list -> ``np.ndarray`` on the CPU."""
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy()
    return np.asarray(value)


@METRICS.register_module()
class CameraGroupMetric(BaseMetric):
    """nuScenes-style AP, ATE / ASE / AOE and depth errors per camera group.

    Definitions, departures from the nuScenes devkit and the treatment of undefined values:
    see the module docstring. Each sample is one camera image; its camera name comes from
    ``camera_key_fn(sample)`` if given, else from ``sample['img_path']`` (the metainfo key
    ``Pack3DDetInputs`` fills) by :func:`camera_from_path` against the names in
    ``camera_groups``. A camera may belong to several groups; ``'all'`` holds every image.

    Output keys (before mmengine adds ``prefix + '/'``), per group ``g``:
    ``g/mAP``, ``g/mATE``, ``g/mASE``, ``g/mAOE``, ``g/mean_depth_err``,
    ``g/mean_depth_abs_rel``, ``g/num_images``, ``g/num_gts`` and ``g/num_preds`` (boxes of
    the classes after the range filter), ``g/num_tp`` (TPs at ``tp_dist_threshold``), and per
    class ``c``: ``g/c_AP``, ``g/c_AP_dist_{d}`` (``d`` as ``0.5``, ``1.0``, ...), ``g/c_ATE``,
    ``g/c_ASE``, ``g/c_AOE``. AP in ``[0, 1]``, ATE and depth errors in metres, AOE in radians.
    A table is logged with ``print_log``.

    Args:
        camera_groups (dict, optional): Group name -> camera names, found in ``img_path`` as
            tokens by :func:`camera_from_path` (so also folder names such as ``'image_2'`` for
            KITTI). Defaults to :data:`DEFAULT_CAMERA_GROUPS` (Table III).
        with_all (bool): Add the group ``'all'`` of every image. Defaults to True.
        camera_key_fn (callable or str, optional): ``fn(sample: dict) -> str`` giving the
            camera name of a sample (metainfo keys are top-level keys of ``sample``), or its
            dotted import path. Defaults to None (read ``img_path``).
        dist_thresholds (Sequence[float]): AP matching thresholds (m).
            Defaults to (0.5, 1.0, 2.0, 4.0).
        tp_dist_threshold (float): Matching threshold of TP and depth errors (m).
            Defaults to 2.0.
        min_recall (float): Defaults to 0.1.
        min_precision (float): Defaults to 0.1.
        tp_error_mode (str): ``'nuscenes'`` or ``'mean'`` (module docstring).
            Defaults to ``'nuscenes'``.
        orientation_period (dict, optional): Class name -> yaw period (rad) or ``None`` (no
            AOE), updating :data:`DEFAULT_ORIENTATION_PERIOD`; other classes use ``2 pi``.
        class_range (dict, optional): Class name -> maximum ground-plane distance (m) of a box
            centre from the camera; farther GT and predictions are dropped (classes not
            listed are kept). E.g. :data:`NUSCENES_CLASS_RANGE`. Defaults to None (no filter).
        collect_device (str): Defaults to ``'cpu'``.
        prefix (str, optional): Defaults to :attr:`default_prefix` (``'CameraGroup'``).
        collect_dir (str, optional): Defaults to None.
    """

    default_prefix = 'CameraGroup'

    def __init__(self,
                 camera_groups: Optional[Dict[str, Sequence[str]]] = None,
                 with_all: bool = True,
                 camera_key_fn: Union[None, str, Callable[[dict], str]] = None,
                 dist_thresholds: Sequence[float] = (0.5, 1.0, 2.0, 4.0),
                 tp_dist_threshold: float = 2.0,
                 min_recall: float = 0.1,
                 min_precision: float = 0.1,
                 tp_error_mode: str = 'nuscenes',
                 orientation_period: Optional[Dict[str, Optional[float]]] = None,
                 class_range: Optional[Dict[str, float]] = None,
                 collect_device: str = 'cpu',
                 prefix: Optional[str] = None,
                 collect_dir: Optional[str] = None) -> None:
        super().__init__(collect_device=collect_device, prefix=prefix, collect_dir=collect_dir)
        groups = DEFAULT_CAMERA_GROUPS if camera_groups is None else camera_groups
        if not groups and not with_all:
            raise ValueError('CameraGroupMetric needs at least one camera group or with_all')
        if 'all' in groups:
            raise ValueError("camera group name 'all' is reserved for with_all=True")
        self.camera_groups = {name: [str(c) for c in cams] for name, cams in groups.items()}
        for name, cams in self.camera_groups.items():
            if not cams:
                raise ValueError(f'camera group {name!r} lists no camera')
        self.with_all = with_all
        self.camera_key_fn = _resolve_callable(camera_key_fn)
        if tp_error_mode not in ('nuscenes', 'mean'):
            raise ValueError(f"tp_error_mode must be 'nuscenes' or 'mean', got {tp_error_mode!r}")
        if not 0 <= min_precision < 1 or not 0 <= min_recall <= 1:
            raise ValueError('need 0 <= min_precision < 1 and 0 <= min_recall <= 1, got '
                             f'{min_precision}, {min_recall}')
        self.dist_thresholds = tuple(float(d) for d in dist_thresholds)
        if not self.dist_thresholds or min(self.dist_thresholds) <= 0 or tp_dist_threshold <= 0:
            raise ValueError('distance thresholds must be positive and dist_thresholds non-empty, '
                             f'got {dist_thresholds} and {tp_dist_threshold}')
        self.tp_dist_threshold = float(tp_dist_threshold)
        self.min_recall = float(min_recall)
        self.min_precision = float(min_precision)
        self.tp_error_mode = tp_error_mode
        self.orientation_period = dict(DEFAULT_ORIENTATION_PERIOD)
        self.orientation_period.update(orientation_period or {})
        bad = {c: t for c, t in self.orientation_period.items() if t is not None and not t > 0}
        if bad:
            raise ValueError(f'orientation periods must be positive or None, got {bad}')
        self.class_range = dict(class_range or {})
        self._camera_names = sorted({c for cams in self.camera_groups.values() for c in cams})

    # ------------------------------------------------------------------ process

    def _camera_name(self, sample: dict) -> Optional[str]:
        """Camera name of one sample (class docstring); ``None`` if it names no listed camera.

        Raises:
            ValueError: No ``camera_key_fn`` and no single-image ``img_path`` in the sample.
        """
        if self.camera_key_fn is not None:
            return str(self.camera_key_fn(sample))
        path = sample.get('img_path')
        if not isinstance(path, str):
            raise ValueError(
                f'CameraGroupMetric: sample {sample.get("sample_idx")!r} has no single-image '
                f"'img_path' in its metainfo (got {path!r}); evaluate per-image samples or set "
                'camera_key_fn')
        return camera_from_path(path, self._camera_names)

    @staticmethod
    def _boxes(boxes, where: str) -> np.ndarray:
        """``CameraInstance3DBoxes`` -> ``(N, 7)`` float64 array (layout :data:`BOX_COLS`)."""
        if not isinstance(boxes, CameraInstance3DBoxes):
            raise TypeError(f'CameraGroupMetric: {where} must be CameraInstance3DBoxes (camera '
                            f'frame), got {type(boxes).__name__}; use box_type_3d="Camera"')
        tensor = boxes.tensor.detach().cpu()
        out = torch.cat([boxes.gravity_center.detach().cpu(), tensor[:, 3:7]], dim=1)
        return out.double().numpy().reshape(-1, BOX_COLS)

    def process(self, data_batch: dict, data_samples: Sequence[Union[dict, BaseDataElement]]
                ) -> None:
        """Store each image's camera, predictions and ground truth as numpy arrays.

        Args:
            data_batch (dict): Unused (the ground truth comes with the samples).
            data_samples (Sequence[dict | Det3DDataSample]): Outputs of the model, as dicts
                (what mmengine's ``Evaluator`` passes) or data samples, each with
                ``pred_instances_3d`` and ``eval_ann_info`` (module docstring).

        Raises:
            KeyError: A sample lacks ``pred_instances_3d`` or ``eval_ann_info``.
            TypeError: Boxes that are not ``CameraInstance3DBoxes``.
            ValueError: Non-finite boxes or scores, unknown camera, mismatched lengths.
        """
        for sample in data_samples:
            if isinstance(sample, BaseDataElement):
                sample = sample.to_dict()
            name = f'sample {sample.get("sample_idx")!r} ({sample.get("img_path")!r})'
            pred, gt = sample.get('pred_instances_3d'), sample.get('eval_ann_info')
            if pred is None:
                raise KeyError(f'CameraGroupMetric: {name} has no pred_instances_3d')
            if gt is None:
                raise KeyError(f'CameraGroupMetric: {name} has no eval_ann_info; build the '
                               'dataset with test_mode=True and load_eval_anns=True')
            if isinstance(pred, BaseDataElement):
                pred = pred.to_dict()
            record = dict(
                camera=self._camera_name(sample),
                pred_boxes=self._boxes(pred['bboxes_3d'], f'{name}: pred_instances_3d.bboxes_3d'),
                pred_scores=_to_numpy(pred['scores_3d']).astype(np.float64).reshape(-1),
                pred_labels=_to_numpy(pred['labels_3d']).astype(np.int64).reshape(-1),
                gt_boxes=self._boxes(gt['gt_bboxes_3d'], f'{name}: eval_ann_info.gt_bboxes_3d'),
                gt_labels=_to_numpy(gt['gt_labels_3d']).astype(np.int64).reshape(-1))
            for key, ref in (('pred_scores', 'pred_boxes'), ('pred_labels', 'pred_boxes'),
                             ('gt_labels', 'gt_boxes')):
                if len(record[key]) != len(record[ref]):
                    raise ValueError(f'CameraGroupMetric: {name}: {len(record[key])} {key} for '
                                     f'{len(record[ref])} {ref}')
            for key in ('pred_boxes', 'pred_scores', 'gt_boxes'):
                if not np.isfinite(record[key]).all():
                    raise ValueError(f'CameraGroupMetric: {name}: non-finite values in {key}')
            self.results.append(record)

    # ------------------------------------------------------------------ compute

    def _class_arrays(self, results: List[dict], label: int, cls: str):
        """Per-image GT boxes, predicted boxes and scores of one class, range-filtered."""
        max_range = self.class_range.get(cls)
        gts, preds, scores = [], [], []
        for r in results:
            gt = r['gt_boxes'][r['gt_labels'] == label]
            keep = r['pred_labels'] == label
            pred, score = r['pred_boxes'][keep], r['pred_scores'][keep]
            if max_range is not None:
                gt = gt[np.hypot(gt[:, 0], gt[:, 2]) <= max_range]
                near = np.hypot(pred[:, 0], pred[:, 2]) <= max_range
                pred, score = pred[near], score[near]
            gts.append(gt)
            preds.append(pred)
            scores.append(score)
        return gts, preds, scores

    def _evaluate_group(self, results: List[dict], classes: Sequence[str]) -> dict:
        """Metrics of one group (keys without the group name) from its images' records."""
        out = dict(num_images=len(results), num_gts=0, num_preds=0)
        per_class, depth_abs, depth_rel = {}, [], []
        for label, cls in enumerate(classes):
            gts, preds, scores = self._class_arrays(results, label, cls)
            out['num_gts'] += sum(len(g) for g in gts)
            out['num_preds'] += sum(len(p) for p in preds)
            if not any(len(g) for g in gts):
                continue
            res = accumulate_class(
                gts, preds, scores, self.dist_thresholds, self.tp_dist_threshold,
                self.orientation_period.get(cls, 2 * math.pi), self.min_recall,
                self.min_precision, self.tp_error_mode)
            per_class[cls] = res
            depth_abs.append(res['depth_abs'])
            depth_rel.append(res['depth_rel'])
            for th, ap in res['AP_dist'].items():
                out[f'{cls}_AP_dist_{th!r}'] = ap
            out[f'{cls}_AP'] = res['AP']
            for err in _ERROR_NAMES:
                if res[err] is not None:
                    out[f'{cls}_{err}'] = res[err]
        depth_abs = np.concatenate([np.zeros(0)] + depth_abs)
        out['num_tp'] = len(depth_abs)
        if per_class:
            out['mAP'] = float(np.mean([r['AP'] for r in per_class.values()]))
            for err in _ERROR_NAMES:
                values = [r[err] for r in per_class.values() if r[err] is not None]
                if values:
                    out[f'm{err}'] = float(np.mean(values))
        if len(depth_abs):
            out['mean_depth_err'] = float(np.mean(depth_abs))
            out['mean_depth_abs_rel'] = float(np.mean(np.concatenate(depth_rel)))
        return out

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        """Compute every group's metrics (class docstring) and log them as tables.

        Args:
            results (list[dict]): The records of :meth:`process`, from all ranks.

        Returns:
            dict[str, float]: ``'{group}/{key}'`` -> value.
        """
        if not self.dataset_meta or 'classes' not in self.dataset_meta:
            raise KeyError("CameraGroupMetric: dataset_meta['classes'] is not set")
        classes = list(self.dataset_meta['classes'])
        groups = {name: [r for r in results if r['camera'] in cams]
                  for name, cams in self.camera_groups.items()}
        if self.with_all:
            groups['all'] = list(results)
        unassigned = sum(not any(r['camera'] in cams for cams in self.camera_groups.values())
                         for r in results)
        if unassigned:
            fate = "count only in 'all'" if self.with_all else 'are not evaluated'
            print_log(f'CameraGroupMetric: {unassigned} of {len(results)} images name none of '
                      f'the cameras {self._camera_names}; they {fate}',
                      logger='current', level=logging.WARNING)
        metrics = {}
        for group, records in groups.items():
            for key, value in self._evaluate_group(records, classes).items():
                metrics[f'{group}/{key}'] = value
        print_log(self._format_tables(metrics, list(groups), classes), logger='current')
        return metrics

    def _format_tables(self, metrics: dict, groups: List[str], classes: List[str]) -> str:
        """Summary table (one row per group) and per-class table; ``-`` marks undefined."""
        def cell(key, fmt='.4f'):
            value = metrics.get(key)
            return '-' if value is None else format(value, fmt)

        def table(header, rows):
            widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
            line = lambda row: '  '.join(str(x).rjust(w) for x, w in zip(row, widths))
            return '\n'.join([line(header), '  '.join('-' * w for w in widths)] +
                             [line(r) for r in rows])

        summary_keys = ('mAP', 'mATE', 'mASE', 'mAOE', 'mean_depth_err', 'mean_depth_abs_rel')
        count_keys = ('num_images', 'num_gts', 'num_preds', 'num_tp')
        summary = table(['group', *summary_keys, *count_keys],
                        [[g] + [cell(f'{g}/{k}') for k in summary_keys] +
                         [cell(f'{g}/{k}', 'd') for k in count_keys] for g in groups])
        per_class = table(['group', 'class', 'AP', 'ATE', 'ASE', 'AOE'],
                          [[g, c] + [cell(f'{g}/{c}_{k}') for k in ('AP', *_ERROR_NAMES)]
                           for g in groups for c in classes if f'{g}/{c}_AP' in metrics])
        return (f'CameraGroupMetric (AP in [0, 1], errors at {self.tp_dist_threshold} m, '
                f'TP errors: {self.tp_error_mode}):\n{summary}\n{per_class}')
