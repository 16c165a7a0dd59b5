"""A small synthetic mesh world in ApolloCar3D's raw layout, converted to infos (MonoVPR tests).

``converted_world(folder)`` writes a seeded world with :func:`generate_mesh_world` and runs
``convert_apollocar3d`` on it; the returned dict holds the generator's ground truth
(``world['cars'][name]``: car ids, poses and camera-frame vertices), the conversion summary
and the paths. ``pipeline(...)`` is the training pipeline of the ApolloCar3D dataset
(load image, 3D annotations, optional ``ResizeWithCam2Img``, pack).
"""
import os.path as osp
from typing import Dict, List, Optional, Tuple

from mono3d_plugins.monovpr.apollocar3d_convert import convert_apollocar3d
from mono3d_plugins.synthetic.mesh_world import generate_mesh_world


def converted_world(folder: str, train: int = 4, val: int = 2, seed: int = 0,
                    **world_kwargs) -> Dict[str, object]:
    """World under ``<folder>/raw``, infos under ``<folder>/infos`` (module doc)."""
    raw = osp.join(folder, 'raw')
    world = generate_mesh_world(raw, train=train, val=val, seed=seed, progress=False,
                                **world_kwargs)
    summary = convert_apollocar3d(raw, osp.join(folder, 'infos'), progress=False)
    return dict(world=world, summary=summary, raw=raw, infos=summary['paths'])


def pipeline(scale: Optional[Tuple[int, int]] = None) -> List[dict]:
    """LoadImageFromFile, LoadApolloCar3DAnnotations, [ResizeWithCam2Img], PackMonoVPRInputs."""
    steps = [dict(type='LoadImageFromFile'), dict(type='LoadApolloCar3DAnnotations')]
    if scale is not None:
        steps.append(dict(type='ResizeWithCam2Img', scale=scale, keep_ratio=False))
    return steps + [dict(type='PackMonoVPRInputs')]
