"""mono3d_plugins: MMDetection3D 1.4 plugins for camera-based 3D perception.

Importing the package (``custom_imports=dict(imports=['mono3d_plugins'])`` in a
config) checks the mm stack's versions, applies the small compatibility fixes
of :mod:`mono3d_plugins.compat` (the only place that changes upstream behaviour;
``mono3d_plugins.compat.status()`` lists them) and registers every plugin module into the
``mmdet3d`` registries.
"""
from importlib import metadata as _metadata

from packaging.version import Version as _Version

from .version import REQUIRED_MM_STACK, __version__


def check_mm_stack():
    """Raise ``ImportError`` naming what to install if the mm stack is unusable.

    Checks the installed distributions of mmengine / mmcv / mmdet / mmdet3d
    against :data:`~mono3d_plugins.version.REQUIRED_MM_STACK` and that mmcv
    carries its compiled ops (mmcv-lite cannot run mmdet3d).
    """
    problems = []
    for dist, low, high, how in REQUIRED_MM_STACK:
        try:
            found = _metadata.version(dist)
        except _metadata.PackageNotFoundError:
            problems.append(f'{dist} is not installed; install it with: {how}')
            continue
        if not _Version(low) <= _Version(found) < _Version(high):
            problems.append(f'{dist}=={found} is installed but mono3d_plugins needs '
                            f'{low} <= {dist} < {high}; install it with: {how}')
    if not problems:
        try:
            import mmcv.ops  # noqa: F401
        except Exception as exc:  # ImportError or a missing compiled extension
            problems.append(f'mmcv is installed without its compiled ops ({exc}); '
                            'mmdet3d needs them: ' + REQUIRED_MM_STACK[1][3])
    if problems:
        raise ImportError('mono3d_plugins cannot run on this mm stack:\n  - ' +
                          '\n  - '.join(problems))


check_mm_stack()

from . import (  # noqa: E402,F401
    compat,  # every change to upstream behaviour; must precede model building
    datasets,
    evaluation,
    gac3d,  # the paper rooms import the floors they use (geometry, ops) themselves
    geometry,
    imvoxelgnet,
    ipd3d,
    monovpr,
    ops,
    prt,
    registry,
    synthetic,
)

__all__ = ['__version__', 'check_mm_stack', 'compat', 'datasets', 'evaluation',
           'gac3d', 'geometry', 'imvoxelgnet', 'ipd3d', 'monovpr', 'ops', 'prt', 'registry',
           'synthetic']
