"""The official ApolloCar3D evaluator's public test data (``shared/apollocar3d_eval``).

The folder holds ``det3d_gt/`` and ``det3d_res/`` (57 ground-truth / result json files),
``sim_mat.txt`` (the 79 x 79 CAD-model similarity matrix) and ``expected_official.txt`` (the
twelve numbers ApolloScape's ``eval_car_instances.py`` prints for them). It is read in place,
never copied; found beside the checkout or one of its parents, or at ``$MONO3D_APOLLOCAR3D_EVAL``.
"""
from pathlib import Path
from typing import Dict, Optional

from .upstream_samples import find_shared_folder

ENV_VAR = 'MONO3D_APOLLOCAR3D_EVAL'


def find_apollocar3d_eval() -> Optional[Path]:
    """The folder, or None: ``$MONO3D_APOLLOCAR3D_EVAL``, else ``shared/apollocar3d_eval``
    beside the checkout or beside any of its parents."""
    return find_shared_folder('apollocar3d_eval', ENV_VAR)


def read_expected(root: Path) -> Dict[str, float]:
    """``expected_official.txt``: one ``name value`` per line."""
    lines = (root / 'expected_official.txt').read_text().split('\n')
    return {name: float(value) for name, value in (line.split() for line in lines if line.strip())}
