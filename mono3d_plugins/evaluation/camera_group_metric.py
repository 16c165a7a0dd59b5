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

The matching, AP, TP-error and depth-error definitions (nuScenes detection benchmark,
transposed to the camera frame) are those of :mod:`mono3d_plugins.evaluation.nuscenes_matching`;
the tables logged are written by :mod:`mono3d_plugins.evaluation.metric_tables`.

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
from typing import Callable, Dict, List, Optional, Sequence, Union

import numpy as np
import torch
from mmdet3d.registry import METRICS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log
from mmengine.structures import BaseDataElement

from .metric_tables import format_camera_group_tables
from .nuscenes_matching import BOX_COLS, TP_ERROR_NAMES, accumulate_class

__all__ = ['DEFAULT_CAMERA_GROUPS', 'DEFAULT_ORIENTATION_PERIOD', 'NUSCENES_CLASS_RANGE',
           'CameraGroupMetric', 'camera_from_path']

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

    Definitions: :mod:`~mono3d_plugins.evaluation.nuscenes_matching`; departures from the
    nuScenes devkit and the treatment of undefined values: the module docstring. Each sample
    is one camera image; its camera name comes from ``camera_key_fn(sample)`` if given, else
    from ``sample['img_path']`` (the metainfo key ``Pack3DDetInputs`` fills) by
    :func:`camera_from_path` against the names in ``camera_groups``. A camera may belong to
    several groups; ``'all'`` holds every image.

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
            for err in TP_ERROR_NAMES:
                if res[err] is not None:
                    out[f'{cls}_{err}'] = res[err]
        depth_abs = np.concatenate([np.zeros(0)] + depth_abs)
        out['num_tp'] = len(depth_abs)
        if per_class:
            out['mAP'] = float(np.mean([r['AP'] for r in per_class.values()]))
            for err in TP_ERROR_NAMES:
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
        print_log(format_camera_group_tables(metrics, list(groups), classes,
                                             self.tp_dist_threshold, self.tp_error_mode),
                  logger='current')
        return metrics
