"""Fixtures of the evaluation tests: the KITTI-like scene of :mod:`.kitti_scene`."""
import numpy as np
import pytest

from .kitti_scene import kitti_annos, make_scene


@pytest.fixture(scope='session')
def kitti_scene():
    """``(frames, scores)`` of :func:`.kitti_scene.make_scene`."""
    return make_scene()


@pytest.fixture(scope='session')
def gt_annos(kitti_scene):
    """KITTI ground-truth annotations of the scene (48 Cars over 16 frames)."""
    frames, _ = kitti_scene
    return [kitti_annos(boxes, np.zeros(len(boxes))) for boxes in frames]
