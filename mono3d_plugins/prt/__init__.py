"""PRT fusion (Jing et al., 2022): per-object depth from pseudo-LiDAR, RGB and tracklets.

This first part of the room holds the association and the evaluation the paper's pipeline
needs. Registered on import: :class:`Sort2DTracker` (SORT, the 2D tracker that builds the
tracklets, with a ground-truth association mode) and :class:`KalmanBox3DTracker`
(AB3DMOT-style 3D tracking-by-detection with ego-motion compensation) in TASK_UTILS;
:class:`ObjectDepthMetric` (per-object depth errors) in METRICS. :func:`mot_metrics`
computes MOTA / MOTP / IDS / IDF1 / HOTA through TrackEval.

The per-object depth model (MODELS): :class:`PseudoLidarPatchEncoder` (``F_p``, Eq. 3-4) and
:class:`PRTFusionHead` (PR / T / PRT fusion, Eq. 5-8, with the RGB-only and PL-only
baselines of Table IV).
"""
from .box3d_tracker import KalmanBox3DTracker, Tracks3D
from .depth_metric import ObjectDepthMetric
from .kalman import BatchedKalmanFilter
from .mot_metrics import mot_metrics
from .prt_fusion_head import PRTFusionHead, TrackletBatch
from .pseudo_lidar_encoder import PatchBatch, PseudoLidarPatchEncoder
from .sort_tracker import Sort2DTracker, Tracks2D, track_mot_detections

__all__ = ['BatchedKalmanFilter', 'KalmanBox3DTracker', 'ObjectDepthMetric', 'Sort2DTracker',
           'Tracks2D', 'Tracks3D', 'mot_metrics', 'track_mot_detections']
__all__ += ['PRTFusionHead', 'PatchBatch', 'PseudoLidarPatchEncoder', 'TrackletBatch']
