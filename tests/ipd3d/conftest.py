"""Fixtures of the IPD3D tests."""
from pathlib import Path

import mmdet3d
import pytest
from mmengine.config import Config


@pytest.fixture(scope='module')
def smoke_cfg():
    """Upstream SMOKE's head config (mmdet3d::_base_/models/smoke.py, KITTI 3 classes)."""
    path = Path(mmdet3d.__file__).parent / '.mim' / 'configs' / '_base_' / 'models' / 'smoke.py'
    return Config.fromfile(path).model.bbox_head.to_dict()
