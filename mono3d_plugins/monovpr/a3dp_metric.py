r"""``A3DPMetric`` (METRICS): ApolloCar3D's A3DP-Abs / A3DP-Rel and MonoVPR's per-distance table.

The maths is :mod:`.a3dp` (criteria, matching, AP, the official summaries) and, for the
paper's shape similarity, :mod:`.silhouette_iou`; this class feeds them from mmengine's test
loop and logs the results as text tables.

**Two modes.**

- ``mode='paper'`` (default, MonoVPR): rotation criteria 30 -> 3 deg; shape similarity =
  mean silhouette IoU over ``num_views`` (100) rendered views of the predicted mesh
  (``pred_instances.vertices``) and the true one (the CAD model of the true ``car_id``,
  re-meshed to the common topology: ``model_vertices`` of the shape-basis file, whose
  ``faces`` both meshes use). Only pairs that pass the loosest rotation and (Abs or Rel)
  translation criterion are rendered: the others cannot be a true positive of any
  criterion, and their similarity is 0.
- ``mode='official'`` (ApolloScape's ``eval_car_instances.py``): rotation criteria 50 -> 5
  deg; shape similarity = ``sim_mat[pred car_id, true car_id]`` of the 79 x 79 model
  similarity matrix (``sim_mat_file``); predictions carry ``car_ids``. With the official
  test data this reproduces the official numbers (``tests/monovpr/test_a3dp.py``).
  ``rotation_thresholds`` overrides either mode's rotation criteria.

**Inputs** (per data sample, as dicts or data elements):
``pred_instances``: ``scores`` ``(N,)``, ``translations`` ``(N, 3)`` (m, camera frame),
``rotations`` ``(N, 3)`` Euler ``[roll, pitch, yaw]`` or ``(N, 4)`` quaternions ``(w, x, y,
z)``, ``vertices`` ``(N, V, 3)`` object frame (paper mode) or ``car_ids`` ``(N,)`` (official
mode), and ``masks`` ``(N, H, W)`` or ``bboxes`` ``(N, 4)`` in original-image pixels (mmdet's
``rescale=True``) for the areas. Ground truth either from ``gt_instances`` (``translations``,
``rotations`` Euler, ``car_ids``, ``masks`` or ``bboxes`` in the resized image: their areas are
divided by the product of ``scale_factor``; ``ignored_instances``, where mmdet's packing put
the converter's ``ignore_flag = 1`` cars, are ignored ground truth) or, with ``ann_file``,
from the converter's infos (``instances`` with ``translation``, ``rotation``, ``car_id``,
``area``, else ``mask`` RLE, else ``bbox``, and ``ignore_flag``), looked up by the image file
name.

**Outputs** (prefix ``A3DP``, percentages as the papers print them): ``Abs_mean``,
``Abs_c-l``, ``Abs_c-s``, ``Rel_mean``, ``Rel_c-l``, ``Rel_c-s`` (the official AP, AP_c0,
AP_c3 of Abs / Rel translation), every official summary as ``Abs_{name}`` / ``Rel_{name}``
(``AP_s``, ``AR_100``, ... and ``AP_c0`` .. ``AP_c9``), and the Table 5 rows over the Abs c0
true positives: ``RE_{row}`` (deg), ``TE_{row}`` (m), ``mIoU_{row}`` (percent),
``pairs_{row}`` for ``row`` in ``All``, ``S`` (> 50 m), ``M`` (20-50 m), ``L`` (< 20 m).
Undefined values (no ground truth in an area range, no pair in a distance bin) are left
out, never NaN.
"""
import os.path as osp
from typing import Dict, List, Optional, Sequence, Union

import numpy as np
import torch
from mmdet.structures.bbox import BaseBoxes, get_box_tensor
from mmdet3d.registry import METRICS
from mmengine import load
from mmengine.evaluator import BaseMetric
from mmengine.logging import print_log
from mmengine.structures import BaseDataElement
from pycocotools import mask as mask_utils

from ..checks import check_choice
from ..evaluation.metric_tables import text_table
from ..geometry.rotations import quaternion_to_euler
from .a3dp import (
    AREA_RANGES,
    DISTANCE_BINS,
    MAX_DETS,
    A3DPCriteria,
    a3dp_criteria,
    accumulate,
    car_id_shape_similarity,
    distance_table,
    image_entry,
    load_sim_mat,
    summarize,
)
from .silhouette_iou import SilhouetteViews, packed_iou

__all__ = ['A3DPMetric']

MODES = ('paper', 'official')


def _numpy(value, dtype=np.float64) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=dtype)


def _as_dict(value) -> dict:
    return value.to_dict() if isinstance(value, BaseDataElement) else value


def _mask_areas(masks) -> np.ndarray:
    """Pixel counts of ``(N, H, W)`` masks: tensors, arrays or mmdet's mask structures."""
    if hasattr(masks, 'areas'):
        return np.asarray(masks.areas, dtype=np.float64).reshape(-1)
    if isinstance(masks, torch.Tensor):  # counted where it lives (full-size masks, maybe GPU)
        return _numpy((masks > 0).flatten(1).sum(1)).reshape(-1)
    arr = np.asarray(masks)
    return (arr > 0).reshape(len(arr), -1).sum(1).astype(np.float64)


def _box_areas(boxes) -> np.ndarray:
    """Areas of ``(N, 4)`` xyxy boxes: tensors, arrays, lists or mmdet's box structures."""
    b = _numpy(get_box_tensor(boxes) if isinstance(boxes, BaseBoxes) else boxes).reshape(-1, 4)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


@METRICS.register_module()
class A3DPMetric(BaseMetric):
    """A3DP-Abs / A3DP-Rel (mean, c-l, c-s) and the per-distance RE / TE / mIoU (module doc).

    Args:
        mode (str): ``'paper'`` (silhouette IoU, rotation 30 -> 3 deg) or ``'official'``
            (car-id similarity matrix, rotation 50 -> 5 deg).
        shape_basis_file (str, optional): Paper mode: the shape-basis ``.npz`` (``faces``
            ``(F, 3)`` 0-indexed, ``model_vertices`` ``(M, V, 3)``, ``car_ids`` ``(M,)``).
        sim_mat_file (str, optional): Official mode: ``sim_mat.txt``.
        rotation_thresholds (str, optional): ``'paper'`` or ``'official'``; default: the mode's.
        relative_norm (str): Numerator of the Rel distance, ``'l1'`` or ``'l2'``
            (:func:`.a3dp.pose_distances`).
        num_views (int): Views of the silhouette IoU (the paper: 100).
        view_size (int): Silhouette resolution ``s x s``.
        view_seed (int): Seed of the views.
        ann_file (str, optional): Infos file to take the ground truth from instead of
            ``gt_instances``.
        area_ranges (dict, optional): Name -> ``(low, high)`` pixels (default the official
            ``all / small / medium / large``; must contain ``all``).
        distance_bins (dict, optional): Table 5 rows, name -> ``(low, high]`` metres.
        collect_device (str): See :class:`mmengine.evaluator.BaseMetric`.
        prefix (str, optional): Default ``'A3DP'``.
    """
    default_prefix = 'A3DP'

    def __init__(self, mode: str = 'paper', shape_basis_file: Optional[str] = None,
                 sim_mat_file: Optional[str] = None, rotation_thresholds: Optional[str] = None,
                 relative_norm: str = 'l1', num_views: int = 100, view_size: int = 128,
                 view_seed: int = 0, ann_file: Optional[str] = None,
                 area_ranges: Optional[Dict[str, Sequence[float]]] = None,
                 distance_bins: Optional[Dict[str, Sequence[float]]] = None,
                 collect_device: str = 'cpu', prefix: Optional[str] = None):
        super().__init__(collect_device=collect_device, prefix=prefix)
        check_choice('mode', mode, MODES, 'A3DPMetric')
        self.mode = mode
        rotation = rotation_thresholds or mode
        self.criteria: Dict[str, A3DPCriteria] = dict(
            Abs=a3dp_criteria(rotation, 'abs'), Rel=a3dp_criteria(rotation, 'rel'))
        self.relative_norm = relative_norm
        self.area_ranges = {k: tuple(v) for k, v in (area_ranges or AREA_RANGES).items()}
        if 'all' not in self.area_ranges:
            raise ValueError("A3DPMetric: area_ranges must contain 'all'")
        self.distance_bins = {k: tuple(v) for k, v in (distance_bins or DISTANCE_BINS).items()}
        if mode == 'official':
            if sim_mat_file is None:
                raise ValueError("A3DPMetric: mode='official' needs sim_mat_file (sim_mat.txt)")
            self.sim_mat = load_sim_mat(sim_mat_file)
        else:
            if shape_basis_file is None:
                raise ValueError("A3DPMetric: mode='paper' needs shape_basis_file (the .npz "
                                 'with faces, model_vertices and car_ids)')
            with np.load(shape_basis_file) as basis:
                missing = [k for k in ('faces', 'model_vertices', 'car_ids') if k not in basis]
                if missing:
                    raise KeyError(f'A3DPMetric: {shape_basis_file} has no {missing}')
                self.model_vertices = np.asarray(basis['model_vertices'], dtype=np.float64)
                self.model_row = {int(c): i for i, c in enumerate(basis['car_ids'])}
                faces = basis['faces']
            self.views = SilhouetteViews(faces, num_views, view_size, seed=view_seed)
            self._gt_renders: Dict[int, np.ndarray] = {}
        self.ann_file = ann_file
        self._infos: Optional[Dict[str, dict]] = None

    # ------------------------------------------------------------------ inputs

    def _infos_by_name(self) -> Dict[str, dict]:
        if self._infos is None:
            data = load(self.ann_file)
            items = data['data_list'] if isinstance(data, dict) else data
            self._infos = {}
            for item in items:
                name = osp.basename(item['img_path'])
                if name in self._infos:
                    raise ValueError(f'A3DPMetric: {self.ann_file} names {name!r} twice')
                self._infos[name] = item
        return self._infos

    @staticmethod
    def _info_area(instance: dict) -> float:
        """An infos instance's area: its ``area``, else its mask's, else its box's."""
        if 'area' in instance:
            return float(instance['area'])
        rle = instance.get('mask')
        if rle is not None:
            counts = rle['counts']
            return float(mask_utils.area(dict(rle, counts=counts.encode()
                                              if isinstance(counts, str) else counts)))
        return float(_box_areas(instance['bbox'])[0])

    @staticmethod
    def _packed_gt(instances: dict, scale: float, ignore: bool, name: str, key: str) -> dict:
        """Ground truth of packed ``gt_instances`` / ``ignored_instances``."""
        for field in ('translations', 'rotations', 'car_ids'):
            if field not in instances:
                raise KeyError(f'A3DPMetric: {name}: {key} has no {field!r}')
        poses = np.concatenate([_numpy(instances['rotations']).reshape(-1, 3),
                                _numpy(instances['translations']).reshape(-1, 3)], axis=1)
        if 'masks' in instances:
            areas = _mask_areas(instances['masks'])
        elif 'bboxes' in instances:
            areas = _box_areas(instances['bboxes'])
        else:
            raise KeyError(f'A3DPMetric: {name}: {key} needs masks or bboxes for the areas')
        return dict(poses=poses, areas=areas / scale,
                    car_ids=_numpy(instances['car_ids'], np.int64).reshape(-1),
                    ignore=np.full(len(poses), ignore, dtype=bool))

    def _ground_truth(self, sample: dict, name: str) -> dict:
        """``poses (G, 6)``, ``areas (G,)``, ``car_ids (G,)``, ``ignore (G,)`` of one image."""
        if self.ann_file is not None:
            info = self._infos_by_name().get(osp.basename(str(sample.get('img_path'))))
            if info is None:
                raise KeyError(f'A3DPMetric: {name} is not in {self.ann_file}')
            inst = info.get('instances', [])
            return dict(
                poses=np.array([list(i['rotation']) + list(i['translation']) for i in inst],
                               dtype=np.float64).reshape(-1, 6),
                areas=np.array([self._info_area(i) for i in inst], dtype=np.float64),
                car_ids=np.array([i['car_id'] for i in inst], dtype=np.int64),
                ignore=np.array([bool(i.get('ignore_flag', 0)) for i in inst], dtype=bool))
        if 'gt_instances' not in sample:
            raise KeyError(f'A3DPMetric: {name} has no gt_instances; keep the annotations in '
                           'the test pipeline or pass ann_file')
        scale = np.asarray(sample.get('scale_factor', (1.0, 1.0)), dtype=np.float64).reshape(-1)
        scale = float(np.prod(scale[:2])) if scale.size >= 2 else 1.0
        parts = [self._packed_gt(_as_dict(sample['gt_instances']), scale, False, name,
                                 'gt_instances')]
        ignored = _as_dict(sample.get('ignored_instances'))
        if ignored is not None and len(ignored.get('translations', ())):
            parts.append(self._packed_gt(ignored, scale, True, name, 'ignored_instances'))
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def _predictions(self, pred: dict, name: str) -> dict:
        for key in ('scores', 'translations', 'rotations'):
            if key not in pred:
                raise KeyError(f'A3DPMetric: {name}: pred_instances has no {key!r}')
        rotations = _numpy(pred['rotations'])
        num = len(_numpy(pred['scores']).reshape(-1))
        if rotations.ndim == 2 and rotations.shape[1] == 4:
            rotations = quaternion_to_euler(torch.from_numpy(rotations)).numpy()
        if rotations.shape != (num, 3):
            raise ValueError(f'A3DPMetric: {name}: pred_instances.rotations must be (N, 3) Euler '
                             f'or (N, 4) quaternions, got {rotations.shape}')
        if 'masks' in pred and len(pred['masks']) == num:
            areas = _mask_areas(pred['masks'])
        elif 'bboxes' in pred:
            areas = _box_areas(pred['bboxes'])
        else:
            raise KeyError(f'A3DPMetric: {name}: pred_instances needs masks or bboxes for areas')
        out = dict(scores=_numpy(pred['scores']).reshape(-1), areas=areas,
                   poses=np.concatenate([rotations.reshape(num, 3),
                                         _numpy(pred['translations']).reshape(num, 3)], axis=1))
        key = 'car_ids' if self.mode == 'official' else 'vertices'
        if key not in pred:
            raise KeyError(f'A3DPMetric: {name}: pred_instances has no {key!r} (needed in '
                           f'mode={self.mode!r})')
        out[key] = pred[key]
        return out

    # ------------------------------------------------------------------ shape similarity

    def _gt_render(self, car_id: int, name: str) -> np.ndarray:
        if car_id not in self._gt_renders:
            row = self.model_row.get(car_id)
            if row is None:
                raise KeyError(f'A3DPMetric: {name}: true car_id {car_id} is not in the shape '
                               'basis file')
            self._gt_renders[car_id] = self.views.render(self.model_vertices[row])
        return self._gt_renders[car_id]

    def _silhouette_similarity(self, vertices, gt_car_ids: np.ndarray, name: str):
        """``(keep, distances) -> (D', G)`` silhouette IoU of the pairs that can match."""
        abs_c0, rel_c0 = self.criteria['Abs'], self.criteria['Rel']

        def similarity(keep: np.ndarray, dist: dict) -> np.ndarray:
            passes_abs = ((dist['trans_abs'] <= abs_c0.translation[0])
                          & (dist['rot_deg'] <= abs_c0.rotation_deg[0]))
            passes_rel = ((dist['trans_rel'] <= rel_c0.translation[0])
                          & (dist['rot_deg'] <= rel_c0.rotation_deg[0]))
            can_match = passes_abs | passes_rel
            sim = np.zeros(can_match.shape)
            for d in np.flatnonzero(can_match.any(1)):
                pred_render = self.views.render(_numpy(vertices[keep[d]]))
                for g in np.flatnonzero(can_match[d]):
                    sim[d, g] = packed_iou(pred_render,
                                           self._gt_render(int(gt_car_ids[g]), name))
            return sim

        return similarity

    # ------------------------------------------------------------------ metric API

    def process(self, data_batch: dict, data_samples: Sequence[Union[dict, BaseDataElement]]
                ) -> None:
        """Reduce each image to its :func:`.a3dp.image_entry` (distances and similarities).

        Args:
            data_batch (dict): Unused.
            data_samples: Model outputs with ``pred_instances`` and the ground truth (module
                docstring).
        """
        for sample in data_samples:
            sample = _as_dict(sample)
            name = f'sample {sample.get("sample_idx")!r} ({sample.get("img_path")!r})'
            if 'pred_instances' not in sample:
                raise KeyError(f'A3DPMetric: {name} has no pred_instances')
            pred = self._predictions(_as_dict(sample['pred_instances']), name)
            gt = self._ground_truth(sample, name)
            if self.mode == 'official':
                shape_sim = car_id_shape_similarity(self.sim_mat, _numpy(pred['car_ids'], np.int64),
                                                    gt['car_ids'])
            else:
                shape_sim = self._silhouette_similarity(pred['vertices'], gt['car_ids'], name)
            try:
                entry = image_entry(pred['poses'], pred['scores'], pred['areas'], gt['poses'],
                                    gt['areas'], shape_sim, gt_ignore=gt['ignore'],
                                    max_dets=MAX_DETS[-1], relative_norm=self.relative_norm)
            except ValueError as err:
                raise ValueError(f'A3DPMetric: {name}: {err}') from err
            self.results.append(entry)

    def compute_metrics(self, results: List[dict]) -> Dict[str, float]:
        """A3DP of Abs and Rel translation and the per-distance table (module doc)."""
        metrics: Dict[str, float] = {}
        rows = []
        for kind, criteria in self.criteria.items():
            summary = summarize(accumulate(results, criteria, self.area_ranges, MAX_DETS))
            for key, value in summary.items():
                if value > -1:
                    metrics[f'{kind}_{key}'] = 100.0 * value
            for short, key in (('mean', 'AP'), ('c-l', 'AP_c0'), ('c-s', 'AP_c3')):
                if summary[key] > -1:
                    metrics[f'{kind}_{short}'] = 100.0 * summary[key]
            rows.append([f'A3DP-{kind}'] + [self._cell(metrics, f'{kind}_{k}') for k in (
                'mean', 'c-l', 'c-s', 'AP_s', 'AP_m', 'AP_l', 'AR_100')])
        table = distance_table(results, self.criteria['Abs'], 0, self.distance_bins)
        dist_rows = []
        for row, values in table.items():
            metrics[f'pairs_{row}'] = values['num']
            if values['num']:
                metrics[f'RE_{row}'] = values['RE']
                metrics[f'TE_{row}'] = values['TE']
                metrics[f'mIoU_{row}'] = 100.0 * values['mIoU']
            dist_rows.append([row] + [self._cell(metrics, f'{k}_{row}') for k in (
                'RE', 'TE', 'mIoU')] + [str(values['num'])])
        rot = self.criteria['Abs'].rotation_deg
        print_log(
            f'A3DP ({self.mode} mode, rotation {rot[0]:g} -> {rot[-1]:g} deg, percent):\n'
            + text_table(['', 'mean', 'c-l', 'c-s', 'AP_s', 'AP_m', 'AP_l', 'AR_100'], rows)
            + '\nPer distance (Abs c0 true positives; S > 50 m, M 20-50 m, L < 20 m):\n'
            + text_table(['', 'RE (deg)', 'TE (m)', 'mIoU', 'pairs'], dist_rows),
            logger='current')
        return metrics

    @staticmethod
    def _cell(metrics: Dict[str, float], key: str) -> str:
        return f'{metrics[key]:.2f}' if key in metrics else '-'
