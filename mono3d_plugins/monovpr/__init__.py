"""MonoVPR (Li et al.): monocular vehicle pose and shape reconstruction on ApolloCar3D.

Interface notes (data side, against ``MONOVPR_INTERFACE.md``): resizing is
:class:`ResizeWithCam2Img` (upstream ``Resize3D`` derives from mmcv's ``Resize`` and resizes
neither mmdet's boxes nor masks); ``gt_instances.bboxes`` are mmdet ``HorizontalBoxes``; cars
with no visible pixel have ``ignore_flag = 1`` and are packed into ``ignored_instances``;
info instances also carry ``area`` (visible pixels) and ``visible_rate``; ``img_path`` is
relative to ``data_prefix['img']`` (default ``'images/'``); the basis ``.npz`` also holds
``explained_variance`` and ``surface_distance``, its ``basis`` rows are principal
directions times their standard deviation; :class:`~mono3d_plugins.geometry.MeshRaster`
also gives each mesh's silhouette pixel count (``coverage``).

Data side (registered on import): :class:`ApolloCar3DDataset` (DATASETS);
:class:`LoadApolloCar3DAnnotations`, :class:`ResizeWithCam2Img`, :class:`PackMonoVPRInputs`
(TRANSFORMS). Tools (not registered): :func:`convert_apollocar3d`
(``mono3d-convert apollocar3d``: raw layout -> infos with rendered masks) and
:func:`build_shape_basis` (``mono3d-convert apollocar3d-shape-basis``: CAD models
re-meshed to one topology, PCA -> template and basis). The rotations and the mesh
rasteriser are shared maths: :mod:`mono3d_plugins.geometry.rotations`,
:mod:`mono3d_plugins.geometry.mesh_raster`; the raw layout IO
:mod:`mono3d_plugins.datasets.apollocar3d_raw`.

Metric (registered on import): :class:`A3DPMetric` (METRICS), ApolloCar3D's instance 3D AP
(A3DP-Abs / A3DP-Rel) in the paper's mode (silhouette IoU over rendered views) and the
official one (ApolloScape's evaluator, car-id similarity matrix), with MonoVPR's
per-distance table. Its maths: :mod:`.a3dp` (criteria, matching, AP, summaries) and
:mod:`.silhouette_iou` (mean silhouette IoU of two meshes over N views).
"""
from .a3dp_metric import A3DPMetric
from .apollocar3d_convert import convert_apollocar3d
from .apollocar3d_dataset import ApolloCar3DDataset
from .apollocar3d_transforms import (
    LoadApolloCar3DAnnotations,
    PackMonoVPRInputs,
    ResizeWithCam2Img,
)
from .shape_basis import build_shape_basis

__all__ = ['A3DPMetric', 'ApolloCar3DDataset', 'LoadApolloCar3DAnnotations',
           'PackMonoVPRInputs', 'ResizeWithCam2Img', 'build_shape_basis',
           'convert_apollocar3d']
