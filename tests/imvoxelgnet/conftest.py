"""Fixtures of the ImVoxelGNet data tests: a few tiny synthetic rooms, converted once."""
import pytest

from mono3d_plugins.imvoxelgnet.scannet_converter import convert_scannet_multiview
from mono3d_plugins.synthetic.rooms import generate_rooms

ROOMS = dict(rooms=2, val_rooms=1, views=6, width=64, height=48, seed=3, invalid_poses=1)


@pytest.fixture(scope='session')
def rooms_root(tmp_path_factory):
    """``(root, counts)``: rooms in the posed_images layout and their multi-view infos
    ``multiview_infos_{train,val}.pkl``; ``counts[split]`` what the converter reported."""
    root = tmp_path_factory.mktemp('rooms')
    paths = generate_rooms(str(root), **ROOMS)
    counts = {split: convert_scannet_multiview(paths[split], str(root),
                                               str(root / f'multiview_infos_{split}.pkl'))
              for split in ('train', 'val')}
    return root, counts
