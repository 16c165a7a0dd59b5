"""Synthetic world v1: the package's embedded default data.

Seeded scenes of upright 3D boxes (KITTI or nuScenes classes, class-typical
sizes, random yaw, non-overlapping footprints 5-60 m around the ego) on a
textured ground plane, rendered with OpenCV by any set of pinhole cameras and
written as mmdet3d v2 info files that ``KittiDataset`` / ``NuScenesDataset``
and ``KittiMetric`` load unchanged.

Quick use::

    from mono3d_plugins import synthetic
    paths = synthetic.generate('data/synth', frames=200, cameras=('kitti', 'nus_front'))
    train = synthetic.dataset_cfg('data/synth', 'kitti', 'train', pipeline=[...])

or from a shell: ``mono3d-synth --out data/synth --frames 200 --cameras kitti``.

Modules: :mod:`.cameras` (``CameraSpec``, presets, frames), :mod:`.scene`
(taxonomies, scene sampling), :mod:`.render` (rasteriser, per-camera
annotations), :mod:`.writer` (files and info layout, ``dataset_cfg``).
Importing this package needs numpy and OpenCV only, not mmdet3d. :mod:`.mesh_world` (car
meshes of one topology in ApolloCar3D's raw layout, ``mono3d-synth-mesh``) is imported on
its own: it needs torch and trimesh.
"""
from .cameras import LIDAR_HEIGHT, PRESETS, CameraSpec, get_camera
from .render import ObjectView, RenderResult, render
from .scene import TAXONOMIES, Object3D, Scene, get_taxonomy, sample_scene, scene_from_objects
from .writer import dataset_cfg, generate, load_manifest

__all__ = [
    'CameraSpec', 'LIDAR_HEIGHT', 'Object3D', 'ObjectView', 'PRESETS', 'RenderResult', 'Scene',
    'TAXONOMIES', 'dataset_cfg', 'generate', 'get_camera', 'get_taxonomy', 'load_manifest',
    'render', 'sample_scene', 'scene_from_objects'
]
