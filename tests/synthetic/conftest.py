"""Fixtures of the synthetic-world tests: small cameras and a few seeded scenes."""
import pytest

from mono3d_plugins.synthetic import PRESETS, sample_scene


@pytest.fixture(scope='session')
def small_cameras():
    """Presets shrunk to ~1/4 size (same field of view, horizon and mounting)."""
    return {name: PRESETS[name].scaled(0.25) for name in ('kitti', 'nus_front', 'nus_rear')}


@pytest.fixture(scope='session')
def scenes():
    """Frames 0..3 of world seed 7 (KITTI taxonomy)."""
    return [sample_scene(7, f, 'kitti') for f in range(4)]
