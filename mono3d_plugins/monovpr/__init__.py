"""MonoVPR (Li et al.): monocular vehicle pose and shape, HDCA and BIMR, on ApolloCar3D.

Modules (registered on import): :class:`A3DPMetric` (METRICS), ApolloCar3D's instance 3D AP
(A3DP-Abs / A3DP-Rel) in the paper's mode (silhouette IoU over rendered views) and the
official one (ApolloScape's evaluator, car-id similarity matrix), with MonoVPR's
per-distance table. Its maths: :mod:`.a3dp` (criteria, matching, AP, summaries) and
:mod:`.silhouette_iou` (mean silhouette IoU of two meshes over N views).
"""
from .a3dp_metric import A3DPMetric

__all__ = ['A3DPMetric']
