"""Shared fixtures: the real upstream samples (skipped when absent) and the registry scope."""
import pytest

import mono3d_plugins  # noqa: F401  (registers everything, applies compat fixes)
from mono3d_plugins.datasets import find_upstream_testdata


@pytest.fixture(scope='session', autouse=True)
def _mmdet3d_scope():
    from mmdet3d.utils import register_all_modules
    register_all_modules(init_default_scope=True)


@pytest.fixture(scope='session')
def upstream_testdata():
    root = find_upstream_testdata()
    if root is None:
        pytest.skip('real samples absent: ../shared/upstream_testdata not found and '
                    'MONO3D_UPSTREAM_TESTDATA not set')
    return root
