"""``TrackletDataset``: frame ``t`` of a sequence with its ``n`` previous frames (PRT, Sec. III-B).

PRT's T-fusion (Jing et al., 2022, eqs. 6-8) needs, for every object of frame ``t``, its
pseudo-LiDAR patches in frames ``t-n .. t`` and the camera-to-global poses ``H_{t-j}`` that
move them into frame ``t`` (``P' = H_t^-1 H_{t-j} P``, eq. 6). This dataset yields exactly
that; the sources (:mod:`.tracklet_sources`) are KITTI tracking (``label_02`` + ``oxts`` +
``calib``), mmdet3d's kitti-format Waymo infos and the synthetic ego sequences of
:mod:`mono3d_plugins.synthetic.ego_sequences`.

The sample contract
===================

Axis ``j`` ("lag") of size ``n + 1`` indexes frame ``t - j``: ``j = 0`` is the current frame
``t``, ``j = n`` the oldest (the paper's order ``P_t, P_{t-1}, ..., P_{t-n}``, eq. 7). ``n`` is
``num_prev_frames`` (the paper: 1 or 3). A frame is *valid* when it exists in the sequence
and has a pose; before the start of a sequence (and where a frame or its pose is missing) the
frame is invalid. ``K`` is the number of objects of frame ``t`` after the class filter.

After the pipeline ``LoadImageFromFileMono3D -> LoadAnnotations3D(with_bbox=True,
with_label=True, with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True) ->
LoadTrackletDepth -> [AddDepthNoise] -> PackTrackletInputs`` (:mod:`.tracklet_transforms`),
one packed sample is ``dict(inputs=..., data_samples=Det3DDataSample)`` with:

``inputs['img']``
    (3, H, W) uint8 image of frame ``t`` (BGR as loaded). ``Det3DDataPreprocessor`` turns the
    batch into ``inputs['imgs']`` (B, 3, H', W') float (``bgr_to_rgb``, mean / std, padding to
    ``pad_size_divisor``) and sets ``batch_input_shape`` / ``pad_shape`` in the metainfo. It
    forwards **only** ``imgs`` / ``points`` / ``voxels``: any other key put into ``inputs`` is
    dropped there, which is why the depth maps travel in the data sample.
``data_samples.depth_maps``
    (n + 1, H, W) float32 tensor, dense depth (metres, camera ``z``) of frames ``t - j``;
    0 = no depth (sky, a missing frame, a masked non-finite / non-positive value). A data field
    of the ``Det3DDataSample``, so ``cast_data`` moves it to the model's device with the
    sample. On the synthetic world it is the rendered depth (GT) with the noise of
    :class:`AddDepthNoise` (the noise-level knob); otherwise loaded from files
    (``images['CAM2']['depth_path']`` of every frame, e.g. a depth network's output).
``data_samples.metainfo``
    upstream's keys (``cam2img`` (4x4 list; the same camera for all frames of a sequence),
    ``img_shape``, ``ori_shape``, ``img_path``, ``box_type_3d``, ``sample_idx``, ...) plus
    ``sequence`` (str), ``frame_idx`` (int, frame number of ``t``), ``num_prev_frames`` (n),
    ``cam2global`` (n + 1, 4, 4) float64 ndarray, camera-to-global pose ``H_{t-j}`` of each
    frame (the identity where invalid), ``frame_valid`` (n + 1,) bool ndarray. Metainfo is
    not moved to a device: convert with ``torch.as_tensor(..., device=...)``.
``data_samples.gt_instances`` (InstanceData, K rows, tensors)
    ``bboxes`` (K, 4) float32 ``x1, y1, x2, y2`` at frame ``t``; ``labels`` (K,) int64;
    ``track_ids`` (K,) int64 (the association in use: ground truth, or SORT on the 2D boxes
    with ``association='sort'``); ``gt_track_ids`` (K,) int64 (the true ids where known, else
    -1); ``track_bboxes`` (K, n + 1, 4) float32, the object's 2D box in frame ``t - j`` (row
    ``j = 0`` equals ``bboxes``; zeros where invalid); ``track_valid`` (K, n + 1) bool, the
    object was seen in a valid frame ``t - j`` (``track_valid[:, 0]`` is all True; a track
    start has ``track_valid[k, 1:]`` all False).
``data_samples.gt_instances_3d`` (InstanceData, K rows)
    ``bboxes_3d`` ``CameraInstance3DBoxes`` (K, 7) ``x, y, z, l, h, w, ry`` in the camera
    frame of ``t`` (bottom centre, origin (0.5, 1.0, 0.5)); ``labels_3d`` (K,); ``depths`` (K,)
    float32, the depth of the box's gravity centre (PRT's per-object depth target);
    ``centers_2d`` (K, 2), its projection.
``data_samples.eval_ann_info``
    in ``test_mode`` the sample's ``ann_info`` (numpy, as upstream) for the metrics.

Geometric augmentations are not supported (they would have to move the track boxes and the
depth maps too); the paper uses none for the depth estimation.

Raw records (what a source gives, before the lag expansion), one per frame::

    sample_idx, sequence (str), frame (int), timestamp,
    images=dict(CAM2=dict(img_path, depth_path (or None), height, width, cam2img (3x3 / 3x4 /
                          4x4))),
    cam2global (4x4 camera -> global, or None: pose missing),
    instances=[dict(bbox, bbox_label, bbox_3d, bbox_label_3d, depth, center_2d,
                    track_id (or absent), ...)]

Bad input: frames listed out of order are sorted (counted in the log); a frame number twice in
a sequence is an error naming it; a frame without a usable pose is not a sample and is an
invalid previous frame (counted); objects whose tracklet has length one (seen in a single
frame) are kept with no history (counted); boxes of zero area or non-finite ones are left out
of the association and the history (counted).
"""
import logging
import os.path as osp
from collections import defaultdict
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from mmdet3d.datasets import Det3DDataset
from mmdet3d.registry import DATASETS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.logging import print_log

from ..checks import check_choice
from ..geometry import CameraInputError, check_pose, to_4x4
from .sort_tracker import Sort2DTracker
from .tracklet_sources import load_source_records

__all__ = ['ASSOCIATIONS', 'TrackletDataset', 'assemble_tracklet_records']

ASSOCIATIONS = ('gt', 'sort')


def _valid_box(bbox) -> bool:
    box = np.asarray(bbox, dtype=np.float64)
    return bool(box.shape == (4,) and np.isfinite(box).all() and box[2] > box[0]
                and box[3] > box[1])


def _sorted_sequences(records: List[dict], where: str, stats: Dict[str, int]
                      ) -> Dict[str, List[dict]]:
    by_seq: Dict[str, List[dict]] = defaultdict(list)
    for rec in records:
        for key in ('sequence', 'frame'):
            if key not in rec:
                raise KeyError(f'{where}: sample_idx={rec.get("sample_idx")}: key {key!r} is '
                               'missing (tracklet records need sequence and frame)')
        by_seq[str(rec['sequence'])].append(rec)
    for seq, recs in by_seq.items():
        frames = [int(r['frame']) for r in recs]
        if len(set(frames)) != len(frames):
            dupes = sorted({f for f in frames if frames.count(f) > 1})
            raise ValueError(f'{where}: sequence {seq!r} lists frame(s) {dupes} more than once')
        if frames != sorted(frames):
            stats['sequences_reordered'] += 1
            recs.sort(key=lambda r: int(r['frame']))
    return by_seq


def _checked_pose(rec: dict, where: str, stats: Dict[str, int]) -> Optional[np.ndarray]:
    pose = rec.get('cam2global')
    try:
        return np.asarray(check_pose(pose, f'{where}: sequence {rec["sequence"]!r} frame '
                                           f'{rec["frame"]}', 'cam2global'), np.float64)
    except CameraInputError as exc:
        stats['frames_without_pose'] += 1
        print_log(f'TrackletDataset: {exc}; the frame is skipped', logger='current',
                  level=logging.WARNING)
        return None


def _associate_sort(recs: List[dict], tracker_cfg: dict) -> None:
    """Give every instance of one sequence a ``track_id`` from SORT run on its 2D boxes."""
    tracker = Sort2DTracker(**{'min_hits': 0, **tracker_cfg})
    next_free = -1
    previous = None
    for rec in recs:
        frame = int(rec['frame'])
        if previous is not None:
            for _ in range(frame - previous - 1):   # missing frames: the tracks age
                tracker.update(np.zeros((0, 4)))
        previous = frame
        insts = rec['instances']
        boxes = np.array([i['bbox'] for i in insts], np.float64).reshape(-1, 4)
        tracks = tracker.update(boxes)
        ids = np.full(len(insts), 0, np.int64)
        ids[tracks.det_inds] = tracks.ids
        for inst, tid in zip(insts, ids):
            if tid == 0:    # a box SORT skipped (bad box): a track of its own
                tid, next_free = next_free, next_free - 1
            inst['gt_track_id'] = int(inst.get('track_id', -1))
            inst['track_id'] = int(tid)


def assemble_tracklet_records(records: List[dict], num_prev_frames: int,
                              association: str = 'gt', tracker_cfg: Optional[dict] = None,
                              where: str = 'tracklets') -> Tuple[List[dict], Dict[str, int]]:
    """Expand raw frame records (module docstring) into samples with their lags.

    Each returned record is the raw record of frame ``t`` (only frames with a pose), plus
    ``frame_idx``, ``num_prev_frames``, ``frames`` (n + 1 dicts ``frame, valid, cam2global,
    img_path, depth_path`` for lags ``j = 0..n``), ``cam2global`` (n + 1, 4, 4), ``frame_valid``
    (n + 1,) and, per instance, ``track_bboxes`` (n + 1, 4) and ``track_valid`` (n + 1,).

    Returns ``(samples, counts)``; ``counts`` holds the non-zero counts of the bad-input cases
    (``sequences_reordered``, ``frames_without_pose``, ``bad_boxes``,
    ``tracklets_of_length_one``), which are also logged.
    """
    check_choice('association', association, ASSOCIATIONS, where)
    if int(num_prev_frames) != num_prev_frames or num_prev_frames < 0:
        raise ValueError(f'{where}: num_prev_frames must be an integer >= 0, got '
                         f'{num_prev_frames!r}')
    n = int(num_prev_frames)
    stats: Dict[str, int] = defaultdict(int)
    out = []
    for seq, recs in _sorted_sequences(records, where, stats).items():
        for rec in recs:
            for inst in rec.get('instances', []):
                if not _valid_box(inst.get('bbox')):
                    stats['bad_boxes'] += 1
        if association == 'sort':
            _associate_sort(recs, tracker_cfg or {})
        else:
            for rec in recs:
                for inst in rec.get('instances', []):
                    if 'track_id' not in inst:
                        raise KeyError(
                            f'{where}: sequence {seq!r} frame {rec["frame"]}: an instance has '
                            "no key 'track_id'; use association='sort' for data without "
                            'track ids')
                    inst['gt_track_id'] = int(inst['track_id'])
        poses = {int(r['frame']): _checked_pose(r, where, stats) for r in recs}
        by_frame = {int(r['frame']): r for r in recs}
        boxes_of = {f: {int(i['track_id']): i['bbox'] for i in r.get('instances', [])
                        if _valid_box(i.get('bbox'))} for f, r in by_frame.items()}
        length: Dict[int, int] = defaultdict(int)
        for f in by_frame:
            for tid in boxes_of[f]:
                length[tid] += 1
        stats['tracklets_of_length_one'] += sum(v == 1 for v in length.values())
        for rec in recs:
            frame = int(rec['frame'])
            if poses[frame] is None:
                continue
            lags = []
            for j in range(n + 1):
                prev = by_frame.get(frame - j)
                valid = prev is not None and poses[frame - j] is not None
                cam = prev['images']['CAM2'] if valid else {}
                lags.append(dict(frame=frame - j, valid=valid,
                                 cam2global=poses[frame - j] if valid else np.eye(4),
                                 img_path=cam.get('img_path'), depth_path=cam.get('depth_path')))
            sample = dict(rec, frame_idx=frame, num_prev_frames=n, frames=lags,
                          cam2global=np.stack([lag['cam2global'] for lag in lags]),
                          frame_valid=np.array([lag['valid'] for lag in lags]))
            sample['instances'] = []
            for inst in rec.get('instances', []):
                tid = int(inst['track_id'])
                hist = np.zeros((n + 1, 4), np.float32)
                seen = np.zeros(n + 1, bool)
                for j, lag in enumerate(lags):
                    box = boxes_of.get(lag['frame'], {}).get(tid) if lag['valid'] else None
                    if box is not None:
                        hist[j], seen[j] = box, True
                if not _valid_box(inst.get('bbox')):
                    continue
                sample['instances'].append(dict(inst, track_bboxes=hist, track_valid=seen))
            out.append(sample)
    counts = {k: v for k, v in stats.items() if v}
    if counts:
        print_log(f'TrackletDataset ({where}): ' + ', '.join(f'{k}={v}' for k, v in
                                                             sorted(counts.items())),
                  logger='current', level=logging.WARNING)
    return out, counts


@DATASETS.register_module()
class TrackletDataset(Det3DDataset):
    """Sequence-aware monocular dataset: frame ``t`` with frames ``t-n .. t`` (module docstring).

    Args:
        data_root: root folder (joined with ``ann_file`` and ``data_prefix``).
        ann_file: ``source='infos'``: a tracklet info pickle (e.g. the synthetic
            ``tracklet_infos_train.pkl``); ``'kitti_tracking'``: the split folder
            (``training``) holding ``label_02`` / ``calib`` / ``oxts`` / ``image_02``;
            ``'waymo'``: mmdet3d's kitti-format ``waymo_infos_*.pkl``; ``'kitti_det'``:
            mmdet3d's ``kitti_infos_*.pkl`` (single images, ``num_prev_frames=0``).
        num_prev_frames: ``n``, the previous frames of every sample (paper: 1 or 3).
        source: ``'infos'``, ``'kitti_tracking'``, ``'waymo'`` or ``'kitti_det'``.
        association: ``'gt'`` (the annotated track ids; the paper's ground-truth association,
            Table IV) or ``'sort'`` (:class:`Sort2DTracker` on the 2D boxes, the paper's
            predicted association).
        tracker_cfg: arguments of the ``Sort2DTracker`` of ``association='sort'``
            (``min_hits`` defaults to 0 here: every box gets an id).
        sequences: optional list of sequence names to keep.
        depth_dir: folder of the dense depth maps, relative to ``data_prefix['img']``: KITTI
            tracking ``<depth_dir>/<seq>/<frame>.png`` (default ``'depth_02'``); Waymo / KITTI
            detection ``<depth_dir>/<image stem>.png`` (default: no depth files, e.g. a depth
            network in the model).
        camera: Waymo only: the camera key (``'CAM_FRONT'``).
        data_prefix: ``dict(img=...)``, the folder of the records' image and depth paths.
        **kwargs: :class:`~mmdet3d.datasets.Det3DDataset` arguments (``pipeline``,
            ``metainfo=dict(classes=[...])``, ``test_mode``, ``filter_empty_gt``, ...).

    Attributes:
        input_counts: the bad-input counts of :func:`assemble_tracklet_records`.
    """

    METAINFO = dict(classes=('Pedestrian', 'Cyclist', 'Car'))

    def __init__(self, data_root: str, ann_file: str, num_prev_frames: int = 1,
                 source: str = 'infos', association: str = 'gt',
                 tracker_cfg: Optional[dict] = None, sequences: Optional[Sequence[str]] = None,
                 depth_dir: Optional[str] = None, camera: str = 'CAM_FRONT',
                 data_prefix: Optional[dict] = None, box_type_3d: str = 'Camera',
                 modality: Optional[dict] = None, **kwargs) -> None:
        check_choice('association', association, ASSOCIATIONS, 'TrackletDataset')
        self.num_prev_frames = num_prev_frames
        self.source = source
        self.association = association
        self.tracker_cfg = dict(tracker_cfg or {})
        self.sequences = None if sequences is None else [str(s) for s in sequences]
        self.depth_dir = depth_dir
        self.camera = camera
        super().__init__(data_root=data_root, ann_file=ann_file,
                         data_prefix=dict(img='') if data_prefix is None else data_prefix,
                         box_type_3d=box_type_3d,
                         modality=modality or dict(use_lidar=False, use_camera=True), **kwargs)

    def load_data_list(self) -> List[dict]:
        """Raw records from the source, expanded with their lags, then ``parse_data_info``."""
        records = load_source_records(self.source, self.ann_file, depth_dir=self.depth_dir,
                                      camera=self.camera,
                                      classes=self.METAINFO['classes'])
        if self.sequences is not None:
            records = [r for r in records if str(r['sequence']) in self.sequences]
        samples, self.input_counts = assemble_tracklet_records(
            records, self.num_prev_frames, self.association, self.tracker_cfg,
            where=str(self.ann_file))
        for i, sample in enumerate(samples):
            sample['sample_idx'] = i
        return [self.parse_data_info(sample) for sample in samples]

    def parse_data_info(self, info: dict) -> dict:
        """Upstream's path joining for the image of ``t``, the same for every lag's image and
        depth map, ``cam2img`` as 4x4; ``ann_info`` in both modes (the 2D boxes and tracks are
        model inputs), ``eval_ann_info`` in test mode."""
        cam = info['images']['CAM2']
        cam['cam2img'] = to_4x4(np.asarray(cam['cam2img'], np.float64)).tolist()
        prefix = self.data_prefix.get('img', '')
        for lag in info['frames']:
            for key in ('img_path', 'depth_path'):
                if lag[key] is not None:
                    lag[key] = _join(prefix, lag[key])
        if cam.get('depth_path') is not None:
            cam['depth_path'] = _join(prefix, cam['depth_path'])
        info = super().parse_data_info(info)
        info['img_path'] = cam['img_path']
        info['cam2img'] = cam['cam2img']
        if 'ann_info' not in info:
            info['ann_info'] = self.parse_ann_info(info)
        return info

    def parse_ann_info(self, info: dict) -> dict:
        """Instances -> ``ann_info`` arrays (K rows, dontcare classes removed), with
        ``gt_bboxes_3d`` as ``CameraInstance3DBoxes`` and the track fields ``track_ids``,
        ``gt_track_ids``, ``track_bboxes`` (K, n + 1, 4), ``track_valid`` (K, n + 1)."""
        n = self.num_prev_frames
        keys = ('bbox', 'bbox_label', 'bbox_3d', 'bbox_label_3d', 'depth', 'center_2d',
                'track_id', 'gt_track_id', 'track_bboxes', 'track_valid')
        slim = dict(info, instances=[{k: inst[k] for k in keys} for inst in info['instances']])
        ann = super().parse_ann_info(slim)
        if ann is None:
            ann = dict(gt_bboxes=np.zeros((0, 4), np.float32),
                       gt_bboxes_labels=np.zeros(0, np.int64),
                       gt_bboxes_3d=np.zeros((0, 7), np.float32),
                       gt_labels_3d=np.zeros(0, np.int64), depths=np.zeros(0, np.float32),
                       centers_2d=np.zeros((0, 2), np.float32),
                       track_id=np.zeros(0, np.int64), gt_track_id=np.zeros(0, np.int64),
                       track_bboxes=np.zeros((0, n + 1, 4), np.float32),
                       track_valid=np.zeros((0, n + 1), bool))
        else:
            ann.pop('instances')
            ann = self._remove_dontcare(ann)
        ann['track_ids'] = ann.pop('track_id').astype(np.int64)
        ann['gt_track_ids'] = ann.pop('gt_track_id').astype(np.int64)
        ann['track_bboxes'] = ann['track_bboxes'].astype(np.float32).reshape(-1, n + 1, 4)
        ann['track_valid'] = ann['track_valid'].astype(bool).reshape(-1, n + 1)
        ann['gt_bboxes'] = ann['gt_bboxes'].astype(np.float32).reshape(-1, 4)
        ann['gt_bboxes_3d'] = CameraInstance3DBoxes(
            np.asarray(ann['gt_bboxes_3d'], np.float32).reshape(-1, 7))
        return ann


def _join(prefix: str, path: str) -> str:
    return osp.normpath(osp.join(prefix, path)) if prefix else path
