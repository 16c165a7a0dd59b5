"""Shared fixtures: a seeded start for every test, the registry scope, and the real upstream
samples (skipped when absent). Helpers shared by several test modules live in tests/support."""
import random

import numpy as np
import pytest
import torch

import mono3d_plugins  # noqa: F401  (registers everything, applies compat fixes)
from tests.support import apollocar3d_eval as _apollocar3d_eval
from tests.support.upstream_samples import ENV_VAR, find_upstream_testdata

#: The seed of torch's, numpy's and Python's global generators at the start of every test.
TEST_SEED = 0


@pytest.fixture(autouse=True)
def _seeded_random_state():
    """Every test starts from the same global random state, whatever ran before it (model
    initialisation and unseeded ``torch.randn`` calls draw from these generators)."""
    random.seed(TEST_SEED)
    np.random.seed(TEST_SEED)  # noqa: NPY002  (the legacy global state is what is seeded)
    torch.manual_seed(TEST_SEED)


@pytest.fixture(scope='session', autouse=True)
def _mmdet3d_scope():
    from mmdet3d.utils import register_all_modules
    register_all_modules(init_default_scope=True)


def _shared_or_skip(root, what: str, folder: str, env_var: str):
    if root is None:
        pytest.skip(f'{what} absent: no shared/{folder} beside the checkout or its parents, '
                    f'and {env_var} not set')
    return root


@pytest.fixture(scope='session')
def upstream_testdata():
    return _shared_or_skip(find_upstream_testdata(), 'real samples', 'upstream_testdata',
                           ENV_VAR)


@pytest.fixture(scope='session')
def apollocar3d_eval():
    """The official ApolloCar3D evaluator's test data (tests/support/apollocar3d_eval)."""
    return _shared_or_skip(_apollocar3d_eval.find_apollocar3d_eval(),
                           'official ApolloCar3D test data', 'apollocar3d_eval',
                           _apollocar3d_eval.ENV_VAR)
