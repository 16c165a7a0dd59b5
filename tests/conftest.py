"""Shared fixtures: a seeded start for every test, the registry scope, and the real upstream
samples (skipped when absent). Helpers shared by several test modules live in tests/support."""
import random

import numpy as np
import pytest
import torch

import mono3d_plugins  # noqa: F401  (registers everything, applies compat fixes)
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


@pytest.fixture(scope='session')
def upstream_testdata():
    root = find_upstream_testdata()
    if root is None:
        pytest.skip(f'real samples absent: no shared/upstream_testdata beside the checkout or '
                    f'its parents, and {ENV_VAR} not set')
    return root
