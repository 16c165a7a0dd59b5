"""The official ApolloCar3D evaluator's public test data (``shared/apollocar3d_eval``).

The folder holds ``det3d_gt/`` and ``det3d_res/`` (57 ground-truth / result json files),
``sim_mat.txt`` (the 79 x 79 CAD-model similarity matrix) and ``expected_official.txt`` (the
twelve numbers ApolloScape's ``eval_car_instances.py`` prints for them). It is read in place,
never copied; found beside the checkout or one of its parents, or at ``$MONO3D_APOLLOCAR3D_EVAL``.
"""
import os
from pathlib import Path
from typing import Dict, Optional

ENV_VAR = 'MONO3D_APOLLOCAR3D_EVAL'


def find_apollocar3d_eval() -> Optional[Path]:
    """The folder, or None: ``$MONO3D_APOLLOCAR3D_EVAL``, else ``shared/apollocar3d_eval``
    beside the checkout or beside any of its parents."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env) if Path(env).is_dir() else None
    checkout = Path(__file__).resolve().parents[2]
    for parent in checkout.parents:
        candidate = parent / 'shared' / 'apollocar3d_eval'
        if candidate.is_dir():
            return candidate
    return None


def read_expected(root: Path) -> Dict[str, float]:
    """``expected_official.txt``: one ``name value`` per line."""
    lines = (root / 'expected_official.txt').read_text().split('\n')
    return {name: float(value) for name, value in (line.split() for line in lines if line.strip())}
