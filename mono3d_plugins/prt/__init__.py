"""PRT fusion (Jing et al., 2022): per-object depth from pseudo-LiDAR, RGB and tracklets.

This first part of the room holds the association and the evaluation the paper's pipeline
needs. Registered on import: :class:`Sort2DTracker` (SORT, the 2D tracker that builds the
tracklets, with a ground-truth association mode) and :class:`KalmanBox3DTracker`
(AB3DMOT-style 3D tracking-by-detection with ego-motion compensation) in TASK_UTILS;
:class:`ObjectDepthMetric` (per-object depth errors) in METRICS. :func:`mot_metrics`
computes MOTA / MOTP / IDS / IDF1 / HOTA through TrackEval.

Data (the sample contract is in :mod:`.tracklet_dataset`): :class:`TrackletDataset` in
DATASETS (frame t with frames t-n..t, poses, 2D boxes and track ids; KITTI tracking, Waymo and
synthetic ego-sequence sources); :class:`LoadTrackletDepth`, :class:`AddDepthNoise` and
:class:`PackTrackletInputs` in TRANSFORMS; :class:`MOTMetric` (METRICS: MOTA / MOTP / IDS /
HOTA of a sequence-aware test pass, optionally tracking-by-detection with a 3D tracker).

Refiner: :class:`PRTFusion` (MODELS) replaces the depth of any mono detector's stored boxes
with an estimator's per-object depth along each box's viewing ray (Sec. IV-C), run by
``tools/test.py`` with :class:`PRTFusionSequenceHook` (HOOKS).

The per-object depth model (MODELS): :class:`PseudoLidarPatchEncoder` (``F_p``, Eq. 3-4),
:class:`PRTFusionHead` (PR / T / PRT fusion, Eq. 5-8, with the RGB-only and PL-only
baselines of Table IV), :class:`DenseDepthSource` (the dense depth of Eq. 2: the samples' maps
or a depth network) and :class:`PRTDepthEstimator` (the model trained by ``tools/train.py``).
"""
from .box3d_tracker import KalmanBox3DTracker, Tracks3D
from .dense_depth import DenseDepthSource
from .depth_metric import ObjectDepthMetric
from .kalman import BatchedKalmanFilter
from .mot_metric import MOTMetric
from .mot_metrics import mot_metrics
from .prt_fusion import PRTFusion, PRTFusionSequenceHook
from .prt_fusion_head import PRTFusionHead, TrackletBatch
from .prt_model import PRTDepthEstimator
from .pseudo_lidar_encoder import PatchBatch, PseudoLidarPatchEncoder
from .sort_tracker import Sort2DTracker, Tracks2D, track_mot_detections
from .tracklet_dataset import TrackletDataset
from .tracklet_transforms import AddDepthNoise, LoadTrackletDepth, PackTrackletInputs

__all__ = ['AddDepthNoise', 'BatchedKalmanFilter', 'KalmanBox3DTracker', 'LoadTrackletDepth',
           'MOTMetric', 'ObjectDepthMetric', 'PRTFusion', 'PRTFusionSequenceHook',
           'PackTrackletInputs', 'Sort2DTracker', 'TrackletDataset', 'Tracks2D', 'Tracks3D',
           'mot_metrics', 'track_mot_detections']
__all__ += ['DenseDepthSource', 'PRTDepthEstimator', 'PRTFusionHead', 'PatchBatch',
            'PseudoLidarPatchEncoder', 'TrackletBatch']
