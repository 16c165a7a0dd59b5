r"""A3DP, the instance 3D average precision of ApolloCar3D (Song et al., CVPR 2019), as maths.

MonoVPR (Sec. "Dataset and Metric", Tables 1-5) reports A3DP-Abs and A3DP-Rel: mean, c-l and
c-s. This module is the metric without any mm machinery; :class:`~.a3dp_metric.A3DPMetric`
feeds it from a test loop.

**Criteria.** Ten criteria ``c0`` (loose) .. ``c9`` (strict); a detection is a true positive
for ``c_k`` when all three hold against its ground truth:

- shape similarity ``>= s_k``, ``s = 0.50, 0.55, .., 0.95``;
- translation distance ``<= t_k``: Abs ``||t_dt - t_gt||_2``, ``t = 2.8, 2.5, .., 0.1`` m;
  Rel (``relative=True``) ``|t_dt - t_gt| / ||t_gt||_2``, ``t = 0.10, 0.09, .., 0.01``,
  with the numerator's norm L1 (``relative_norm='l1'``, the reference implementations'
  choice as ``REFERENCE_NOTES.md`` records it) or L2 (an option);
- rotation distance ``<= r_k`` degrees, ``r = 2 acos |q_dt . q_gt|`` of the unit quaternions
  of the Euler angles (:func:`mono3d_plugins.geometry.rotations.rotation_distance_deg`):
  the paper's ``30, 27, .., 3`` or the official dataset-api's ``50, 45, .., 5``.

**Shape similarity.** The official evaluator looks it up in the 79 x 79 similarity matrix of
the CAD models (``sim_mat.txt``, rows = predicted car id, columns = true car id,
:func:`car_id_shape_similarity`); the paper's mode renders both meshes and averages the
silhouette IoU over N views (:mod:`.silhouette_iou`). Either arrives here as a ``(D, G)``
matrix.

**Matching and AP** (the official ``eval_car_instances.py``, COCO style), per image and per
criterion: detections sorted by score (stable), at most 100 per image; ground truth outside
the area range is ignored and sorted last. Each detection in turn takes, among the unmatched
ground truths that satisfy the criterion, the last one of the chain in which each candidate
is at least as good as the previous in all three quantities (shape ``>=``, translation and
rotation ``<=``: the official "best match so far", which replaces the thresholds by the
current match's values and resets them for every detection); it stops at the ignored ground
truth once it holds a regular one. A detection matched to an ignored ground truth, or
unmatched with an area outside the range, is ignored. Over all images: precision at the 101
recall points ``0, 0.01, .., 1`` of the monotone (right-to-left maximum) precision envelope,
0 beyond the last recall reached; recall is the final one; an (area, max-dets) setting
without ground truth is undefined (``-1``) and left out of the means.

**Summaries** (the official ``summarize``, fractions in ``[0, 1]``): ``AP`` = mean over the
ten criteria (area all, 100 detections), ``AP_c0``, ``AP_c3``, ``AP_s / AP_m / AP_l`` (areas
``< 64^2``, ``64^2 .. 192^2``, ``> 192^2`` pixels), ``AR_1 / AR_10 / AR_100`` (recall at 1 /
10 / 100 detections per image, mean over the criteria), ``AR_s / AR_m / AR_l``. The
papers' *mean*, *c-l* and *c-s* are ``AP``, ``AP_c0`` and ``AP_c3``: the official evaluator
prints c0 and c3 as its loose and strict criteria, and the published c-s values (e.g.
MonoVPR 24.42 beside a mean of 25.60) sit near the mean, where c9 (0.1 m, 3 deg) could not.

**Per-distance errors** (MonoVPR Table 5): over the pairs matched at the loosest criterion
c0 (area all, 100 detections), the mean rotation error RE (deg), translation error TE (m)
and shape similarity mIoU, for all pairs and by the true distance ``d = ||t_gt||_2``: S
``d > 50`` m, M ``20 < d <= 50`` m, L ``d <= 20`` m (the paper gives the bins, not the
pairing: ours is a choice).
"""
import json
import os
import os.path as osp
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch

from ..checks import check_choice
from ..geometry.rotations import euler_to_quaternion, rotation_distance_deg

__all__ = ['AREA_RANGES', 'DISTANCE_BINS', 'MAX_DETS', 'OFFICIAL_SUMMARY_NAMES',
           'RECALL_THRESHOLDS', 'A3DPCriteria', 'a3dp_criteria', 'accumulate',
           'car_id_shape_similarity', 'distance_table', 'evaluate_apollo_folders',
           'image_entry', 'load_sim_mat', 'match_image', 'pose_distances', 'summarize']

NUM_CRITERIA = 10
#: Official area ranges (pixels at ApolloCar3D's 3384 x 2710), ``(low, high)``, inclusive.
AREA_RANGES: Dict[str, Tuple[float, float]] = dict(
    all=(0.0, 1e5 ** 2), small=(0.0, 64.0 ** 2), medium=(64.0 ** 2, 192.0 ** 2),
    large=(192.0 ** 2, 1e5 ** 2))
#: Official maximum numbers of detections per image.
MAX_DETS: Tuple[int, ...] = (1, 10, 100)
#: The 101 recall points.
RECALL_THRESHOLDS = np.linspace(0.0, 1.0, 101)
#: The twelve numbers the official evaluator prints, in its order.
OFFICIAL_SUMMARY_NAMES = ('AP', 'AP_c0', 'AP_c3', 'AP_s', 'AP_m', 'AP_l', 'AR_1', 'AR_10',
                          'AR_100', 'AR_s', 'AR_m', 'AR_l')
#: MonoVPR Table 5 distance bins on ``||t_gt||_2`` (m): ``(low, high]``.
DISTANCE_BINS: Dict[str, Tuple[float, float]] = dict(
    S=(50.0, float('inf')), M=(20.0, 50.0), L=(0.0, 20.0))


@dataclass(frozen=True)
class A3DPCriteria:
    """Ten criteria (module docstring), loose to strict.

    Attributes:
        shape_sim (tuple[float]): Minimum shape similarity per criterion.
        translation (tuple[float]): Maximum translation distance (m, or relative).
        rotation_deg (tuple[float]): Maximum rotation distance (degrees).
        relative (bool): Whether ``translation`` bounds the relative distance.
    """
    shape_sim: Tuple[float, ...]
    translation: Tuple[float, ...]
    rotation_deg: Tuple[float, ...]
    relative: bool = False

    def __post_init__(self):
        sizes = {len(self.shape_sim), len(self.translation), len(self.rotation_deg)}
        if len(sizes) != 1:
            raise ValueError(f'A3DPCriteria: shape_sim, translation and rotation_deg need one '
                             f'threshold per criterion, got lengths {sorted(sizes)}')

    def __len__(self) -> int:
        return len(self.shape_sim)


def _steps(start: float, stop: float) -> Tuple[float, ...]:
    # linspace, not arange: the official evaluator's thresholds, bit for bit
    return tuple(np.linspace(start, stop, NUM_CRITERIA).tolist())


def a3dp_criteria(rotation: str = 'paper', translation: str = 'abs') -> A3DPCriteria:
    """The ten criteria of A3DP-Abs or A3DP-Rel.

    Args:
        rotation (str): ``'paper'`` (MonoVPR: 30 -> 3 deg) or ``'official'`` (the
            dataset-api evaluator: 50 -> 5 deg).
        translation (str): ``'abs'`` (2.8 -> 0.1 m) or ``'rel'`` (0.10 -> 0.01).

    Returns:
        A3DPCriteria
    """
    rotations = dict(paper=(30.0, 3.0), official=(50.0, 5.0))
    translations = dict(abs=(2.8, 0.1), rel=(0.10, 0.01))
    check_choice('rotation', rotation, rotations, 'a3dp_criteria')
    check_choice('translation', translation, translations, 'a3dp_criteria')
    return A3DPCriteria(shape_sim=_steps(0.5, 0.95), translation=_steps(*translations[translation]),
                        rotation_deg=_steps(*rotations[rotation]),
                        relative=translation == 'rel')


def load_sim_mat(path: Union[str, os.PathLike]) -> np.ndarray:
    """The official ``sim_mat.txt``: a square matrix of CAD-model shape similarities."""
    sim = np.loadtxt(path, dtype=np.float64, ndmin=2)
    if sim.shape[0] != sim.shape[1]:
        raise ValueError(f'load_sim_mat: {path} must hold a square matrix, got {sim.shape}')
    return sim


def car_id_shape_similarity(sim_mat: np.ndarray, dt_car_ids: Sequence[int],
                            gt_car_ids: Sequence[int]) -> np.ndarray:
    """Official shape similarity ``sim_mat[dt_car_id, gt_car_id]``.

    Args:
        sim_mat (np.ndarray): ``(C, C)``.
        dt_car_ids: ``(D,)`` predicted car ids.
        gt_car_ids: ``(G,)`` true car ids.

    Returns:
        np.ndarray: ``(D, G)``.
    """
    dt = np.asarray(dt_car_ids, dtype=np.int64).reshape(-1)
    gt = np.asarray(gt_car_ids, dtype=np.int64).reshape(-1)
    num = sim_mat.shape[0]
    for name, ids in (('predicted', dt), ('true', gt)):
        bad = ids[(ids < 0) | (ids >= num)]
        if bad.size:
            raise ValueError(f'car_id_shape_similarity: {name} car ids {sorted(set(bad.tolist()))} '
                             f'outside the {num} x {num} similarity matrix')
    return sim_mat[dt[:, None], gt[None, :]]


def pose_distances(dt_poses: np.ndarray, gt_poses: np.ndarray,
                   relative_norm: str = 'l1') -> Dict[str, np.ndarray]:
    """Translation and rotation distances of every (detection, ground truth) pair.

    Args:
        dt_poses (np.ndarray): ``(D, 6)`` ``[roll, pitch, yaw, x, y, z]`` (rad, m, camera frame).
        gt_poses (np.ndarray): ``(G, 6)``.
        relative_norm (str): Numerator of the relative distance ``|t_dt - t_gt| / ||t_gt||_2``:
            ``'l1'`` (the reference implementations' choice) or ``'l2'``.

    Returns:
        dict: ``trans_abs`` ``(D, G)`` Euclidean distance (m), ``trans_rel`` ``(D, G)``,
        ``rot_deg`` ``(D, G)`` degrees in ``[0, 180]``.
    """
    if relative_norm not in ('l1', 'l2'):
        raise ValueError(f"pose_distances: relative_norm must be 'l1' or 'l2', "
                         f"got {relative_norm!r}")
    dt = np.asarray(dt_poses, dtype=np.float64).reshape(-1, 6)
    gt = np.asarray(gt_poses, dtype=np.float64).reshape(-1, 6)
    diff = dt[:, None, 3:] - gt[None, :, 3:]
    trans_abs = np.linalg.norm(diff, axis=-1)
    numerator = trans_abs if relative_norm == 'l2' else np.abs(diff).sum(-1)
    gt_norm = np.linalg.norm(gt[:, 3:], axis=-1)
    if np.any(gt_norm <= 0):
        raise ValueError('pose_distances: a ground truth at the camera centre (|t_gt| = 0) has '
                         'no relative translation distance')
    q_dt = euler_to_quaternion(torch.from_numpy(dt[:, :3]))
    q_gt = euler_to_quaternion(torch.from_numpy(gt[:, :3]))
    rot = rotation_distance_deg(q_dt[:, None], q_gt[None]).numpy()
    return dict(trans_abs=trans_abs, trans_rel=numerator / gt_norm[None], rot_deg=rot.reshape(
        len(dt), len(gt)))


def image_entry(dt_poses: np.ndarray, dt_scores: np.ndarray, dt_areas: np.ndarray,
                gt_poses: np.ndarray, gt_areas: np.ndarray,
                shape_sim: Union[np.ndarray, Callable[[np.ndarray], np.ndarray]],
                gt_ignore: Optional[np.ndarray] = None, max_dets: int = MAX_DETS[-1],
                relative_norm: str = 'l1') -> dict:
    """Everything the matching needs from one image, detections sorted and truncated.

    Detections are sorted by score, highest first (stable, as the official mergesort), and
    only the first ``max_dets`` are kept.

    Args:
        dt_poses: ``(D, 6)`` predicted ``[roll, pitch, yaw, x, y, z]``.
        dt_scores: ``(D,)``.
        dt_areas: ``(D,)`` predicted areas (pixels) for the area ranges.
        gt_poses: ``(G, 6)``.
        gt_areas: ``(G,)`` true areas (pixels).
        shape_sim: ``(D, G)`` shape similarities in the input order of the detections, or a
            callable ``(keep, distances) -> (D', G)`` of the kept detection indices
            ``(D',)`` and their :func:`pose_distances` (so that only the pairs that can
            match need a render).
        gt_ignore: ``(G,)`` bool, ground truth to ignore whatever its area (default none).
        max_dets (int): Detections kept per image.
        relative_norm (str): See :func:`pose_distances`.

    Returns:
        dict of numpy arrays: ``dt_scores`` ``(D',)``, ``dt_areas``, ``gt_areas``,
        ``gt_ignore`` ``(G,)``, ``gt_distance`` ``(G,)`` = ``||t_gt||_2``, ``shape_sim``,
        ``trans_abs``, ``trans_rel``, ``rot_deg`` ``(D', G)``.
    """
    dt_scores = np.asarray(dt_scores, dtype=np.float64).reshape(-1)
    dt_poses = np.asarray(dt_poses, dtype=np.float64).reshape(-1, 6)
    dt_areas = np.asarray(dt_areas, dtype=np.float64).reshape(-1)
    gt_poses = np.asarray(gt_poses, dtype=np.float64).reshape(-1, 6)
    gt_areas = np.asarray(gt_areas, dtype=np.float64).reshape(-1)
    num_dt, num_gt = len(dt_scores), len(gt_poses)
    if len(dt_poses) != num_dt or len(dt_areas) != num_dt:
        raise ValueError(f'image_entry: {num_dt} scores but {len(dt_poses)} poses and '
                         f'{len(dt_areas)} areas')
    if len(gt_areas) != num_gt:
        raise ValueError(f'image_entry: {num_gt} true poses but {len(gt_areas)} areas')
    for name, arr in (('dt_poses', dt_poses), ('dt_scores', dt_scores), ('gt_poses', gt_poses)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f'image_entry: {name} holds non-finite values')
    keep = np.argsort(-dt_scores, kind='mergesort')[:max_dets]
    dist = pose_distances(dt_poses[keep], gt_poses, relative_norm)
    if callable(shape_sim):
        sim = np.asarray(shape_sim(keep, dist), dtype=np.float64).reshape(len(keep), num_gt)
    else:
        sim = np.asarray(shape_sim, dtype=np.float64).reshape(num_dt, num_gt)[keep]
    ignore = (np.zeros(num_gt, dtype=bool) if gt_ignore is None
              else np.asarray(gt_ignore, dtype=bool).reshape(num_gt))
    return dict(dt_scores=dt_scores[keep], dt_areas=dt_areas[keep], gt_areas=gt_areas,
                gt_ignore=ignore, gt_distance=np.linalg.norm(gt_poses[:, 3:], axis=-1),
                shape_sim=sim, **dist)


def match_image(entry: dict, criteria: A3DPCriteria,
                area_range: Tuple[float, float] = AREA_RANGES['all']) -> Optional[dict]:
    """Greedy matching of one image for every criterion (module docstring).

    Args:
        entry (dict): From :func:`image_entry`.
        criteria (A3DPCriteria): The ten criteria.
        area_range (tuple): ``(low, high)`` pixels; ground truth outside is ignored.

    Returns:
        dict or None: ``None`` for an image without detections and ground truth, else
        ``dt_gt`` ``(T, D)`` index of the matched ground truth (``-1`` unmatched, in the
        input order), ``dt_ignore`` ``(T, D)`` bool, ``gt_ignore`` ``(G,)`` bool and
        ``dt_scores`` ``(D,)``.
    """
    num_dt, num_gt = len(entry['dt_scores']), len(entry['gt_areas'])
    if num_dt == 0 and num_gt == 0:
        return None
    low, high = area_range
    gt_areas = entry['gt_areas']
    gt_ignore = entry['gt_ignore'] | (gt_areas < low) | (gt_areas > high)
    order = np.argsort(gt_ignore, kind='mergesort')  # regular ground truth first
    trans = entry['trans_rel'] if criteria.relative else entry['trans_abs']
    sims = np.stack([entry['shape_sim'], trans, entry['rot_deg']], axis=-1)[:, order]
    ign = gt_ignore[order].tolist()
    dt_gt = np.full((len(criteria), num_dt), -1, dtype=np.int64)
    dt_ignore = np.zeros((len(criteria), num_dt), dtype=bool)
    for t, thresholds in enumerate(zip(criteria.shape_sim, criteria.translation,
                                       criteria.rotation_deg)):
        taken = [False] * num_gt
        for d in range(num_dt):
            best_shape, best_trans, best_rot = thresholds
            match = -1
            for g in range(num_gt):
                if taken[g]:
                    continue
                if match > -1 and not ign[match] and ign[g]:
                    break
                shape, dist, rot = sims[d, g]
                if shape >= best_shape and dist <= best_trans and rot <= best_rot:
                    best_shape, best_trans, best_rot = shape, dist, rot
                    match = g
            if match > -1:
                taken[match] = True
                dt_gt[t, d] = order[match]
                dt_ignore[t, d] = ign[match]
    dt_areas = entry['dt_areas']
    outside = (dt_areas < low) | (dt_areas > high)
    dt_ignore |= (dt_gt < 0) & outside[None]
    return dict(dt_gt=dt_gt, dt_ignore=dt_ignore, gt_ignore=gt_ignore,
                dt_scores=entry['dt_scores'])


def _precision_recall(matches: List[dict], max_det: int,
                      num_criteria: int) -> Tuple[np.ndarray, np.ndarray]:
    """Precision ``(T, R)`` and recall ``(T,)`` over images; ``-1`` without ground truth."""
    precision = -np.ones((num_criteria, len(RECALL_THRESHOLDS)))
    recall = -np.ones(num_criteria)
    if not matches:
        return precision, recall
    num_regular = sum(int((~m['gt_ignore']).sum()) for m in matches)
    if num_regular == 0:
        return precision, recall
    scores = np.concatenate([m['dt_scores'][:max_det] for m in matches])
    order = np.argsort(-scores, kind='mergesort')
    matched = np.concatenate([m['dt_gt'][:, :max_det] for m in matches], axis=1)[:, order] >= 0
    ignored = np.concatenate([m['dt_ignore'][:, :max_det] for m in matches], axis=1)[:, order]
    tp = np.cumsum(matched & ~ignored, axis=1, dtype=np.float64)
    fp = np.cumsum(~matched & ~ignored, axis=1, dtype=np.float64)
    num = tp.shape[1]
    precision[:] = 0.0
    for t in range(num_criteria):
        if num == 0:
            recall[t] = 0.0
            continue
        rc = tp[t] / num_regular
        pr = tp[t] / (tp[t] + fp[t] + np.spacing(1))
        recall[t] = rc[-1]
        envelope = np.maximum.accumulate(pr[::-1])[::-1]
        idx = np.searchsorted(rc, RECALL_THRESHOLDS, side='left')
        reached = idx < num
        precision[t, reached] = envelope[idx[reached]]
    return precision, recall


def accumulate(entries: Sequence[dict], criteria: A3DPCriteria,
               area_ranges: Dict[str, Tuple[float, float]] = AREA_RANGES,
               max_dets: Sequence[int] = MAX_DETS) -> dict:
    """Precision and recall of every (area range, max detections) setting.

    Args:
        entries: One :func:`image_entry` per image, in image order (the order breaks score
            ties, as in the official evaluator).
        criteria (A3DPCriteria): The ten criteria.
        area_ranges (dict): Name -> ``(low, high)``.
        max_dets (Sequence[int]): Detections per image, ascending.

    Returns:
        dict: ``precision`` ``(T, R, A, M)``, ``recall`` ``(T, A, M)`` (``-1``: undefined),
        ``areas`` (names, in order), ``max_dets``.
    """
    names = list(area_ranges)
    precision = -np.ones((len(criteria), len(RECALL_THRESHOLDS), len(names), len(max_dets)))
    recall = -np.ones((len(criteria), len(names), len(max_dets)))
    for a, name in enumerate(names):
        matches = [match_image(e, criteria, area_ranges[name]) for e in entries]
        matches = [m for m in matches if m is not None]
        for m, max_det in enumerate(max_dets):
            precision[:, :, a, m], recall[:, a, m] = _precision_recall(matches, max_det,
                                                                       len(criteria))
    return dict(precision=precision, recall=recall, areas=names, max_dets=list(max_dets))


def _mean_defined(values: np.ndarray) -> float:
    defined = values[values > -1]
    return float(defined.mean()) if defined.size else -1.0


def summarize(acc: dict) -> Dict[str, float]:
    """The official twelve numbers (fractions; ``-1`` where undefined), module docstring.

    Args:
        acc (dict): From :func:`accumulate` with the official area names and ``max_dets``
            ``(1, 10, 100)``.

    Returns:
        dict: :data:`OFFICIAL_SUMMARY_NAMES` -> value, plus ``AP_c{k}`` for every criterion.
    """
    areas, dets = acc['areas'], acc['max_dets']
    prec, rec = acc['precision'], acc['recall']
    a_all, m_top = areas.index('all'), len(dets) - 1

    def ap(area='all', crit=None):
        p = prec[:, :, areas.index(area), m_top]
        return _mean_defined(p if crit is None else p[crit])

    def ar(area='all', m=m_top):
        return _mean_defined(rec[:, areas.index(area), m])

    out = dict(AP=ap(), AP_c0=ap(crit=0), AP_c3=ap(crit=3))
    for short, area in (('s', 'small'), ('m', 'medium'), ('l', 'large')):
        out[f'AP_{short}'] = ap(area) if area in areas else -1.0
    for m, det in enumerate(dets):
        out[f'AR_{det}'] = ar(m=m)
    for short, area in (('s', 'small'), ('m', 'medium'), ('l', 'large')):
        out[f'AR_{short}'] = ar(area) if area in areas else -1.0
    for k in range(prec.shape[0]):
        out[f'AP_c{k}'] = _mean_defined(prec[k, :, a_all, m_top])
    return out


def distance_table(entries: Sequence[dict], criteria: A3DPCriteria, criterion: int = 0,
                   bins: Dict[str, Tuple[float, float]] = DISTANCE_BINS) -> Dict[str, dict]:
    """MonoVPR Table 5: mean RE (deg), TE (m), mIoU (shape similarity) of matched pairs.

    The pairs are the true positives of ``criterion`` (default c0, the loosest) of
    ``criteria`` at area ``'all'`` and 100 detections per image.

    Args:
        entries: One :func:`image_entry` per image.
        criteria (A3DPCriteria): The criteria of the matching.
        criterion (int): Index of the criterion whose true positives are the pairs.
        bins (dict): Name -> ``(low, high]`` on ``||t_gt||_2``.

    Returns:
        dict: ``'All'`` and every bin name -> ``dict(RE, TE, mIoU, num)``; a row without
        pairs has ``num = 0`` and no error keys.
    """
    rows = []
    for entry in entries:
        match = match_image(entry, criteria)
        if match is None:
            continue
        dt_gt = match['dt_gt'][criterion]
        for d in np.flatnonzero((dt_gt >= 0) & ~match['dt_ignore'][criterion]):
            g = dt_gt[d]
            rows.append((entry['rot_deg'][d, g], entry['trans_abs'][d, g],
                         entry['shape_sim'][d, g], entry['gt_distance'][g]))
    data = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    selections = dict(All=np.ones(len(data), dtype=bool))
    for name, (low, high) in bins.items():
        selections[name] = (data[:, 3] > low) & (data[:, 3] <= high)
    table = {}
    for name, sel in selections.items():
        row = dict(num=int(sel.sum()))
        if row['num']:
            row.update(RE=float(data[sel, 0].mean()), TE=float(data[sel, 1].mean()),
                       mIoU=float(data[sel, 2].mean()))
        table[name] = row
    return table


def _read_cars(path: str, need_score: bool) -> List[dict]:
    with open(path) as f:
        cars = json.load(f)
    if not isinstance(cars, list):
        raise ValueError(f'{path}: expected a list of cars, got {type(cars).__name__}')
    keys = ('car_id', 'pose', 'area') + (('score',) if need_score else ())
    for i, car in enumerate(cars):
        missing = [k for k in keys if k not in car]
        if missing:
            raise ValueError(f'{path}: car {i} lacks {missing}')
        if len(car['pose']) != 6:
            raise ValueError(f'{path}: car {i} pose must be [roll, pitch, yaw, x, y, z]')
    return cars


def evaluate_apollo_folders(gt_dir: Union[str, os.PathLike], res_dir: Union[str, os.PathLike],
                            sim_mat: Union[str, os.PathLike, np.ndarray]) -> Dict[str, float]:
    """The official evaluation of a folder of result files against a folder of ground truth.

    Both folders hold one ApolloCar3D json per image (``[{car_id, pose: [roll, pitch, yaw, x,
    y, z], area, ...}]``, results with a ``score``), the same file names; images are taken in
    sorted name order, as the official ``eval_car_instances.py``, with its criteria (rotation
    50 -> 5 deg, Abs translation) and the car-id shape similarity.

    Returns:
        dict: :func:`summarize`'s numbers (fractions).
    """
    gt_names = sorted(os.listdir(gt_dir))
    res_names = sorted(os.listdir(res_dir))
    if gt_names != res_names:
        missing = sorted(set(gt_names) ^ set(res_names))
        raise ValueError(f'evaluate_apollo_folders: {gt_dir} and {res_dir} must hold the same '
                         f'files; differing: {missing[:5]}')
    sim = load_sim_mat(sim_mat) if not isinstance(sim_mat, np.ndarray) else sim_mat
    entries = []
    for name in gt_names:
        gts = _read_cars(osp.join(gt_dir, name), need_score=False)
        dts = _read_cars(osp.join(res_dir, name), need_score=True)
        entries.append(image_entry(
            dt_poses=np.array([d['pose'] for d in dts]).reshape(-1, 6),
            dt_scores=np.array([d['score'] for d in dts]),
            dt_areas=np.array([d['area'] for d in dts]),
            gt_poses=np.array([g['pose'] for g in gts]).reshape(-1, 6),
            gt_areas=np.array([g['area'] for g in gts]),
            shape_sim=car_id_shape_similarity(sim, [d['car_id'] for d in dts],
                                              [g['car_id'] for g in gts])))
    return summarize(accumulate(entries, a3dp_criteria(rotation='official', translation='abs')))
