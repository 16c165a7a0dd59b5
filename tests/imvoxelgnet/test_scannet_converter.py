"""posed_images + ScanNet infos -> multi-view infos: the axis-align matrix, dropped views."""
import pickle

import numpy as np
import pytest

from mono3d_plugins.cli.convert import main as convert_main
from mono3d_plugins.geometry import CameraInputError
from mono3d_plugins.imvoxelgnet.scannet_converter import convert_scannet_multiview
from mono3d_plugins.synthetic.rooms import render_room, room_intrinsics, sample_room, sample_views

from .conftest import ROOMS


def _load(path):
    with open(path, 'rb') as f:
        return pickle.load(f)


def _write_scene(root, scene, poses, k=None):
    folder = root / 'posed_images' / scene
    folder.mkdir(parents=True)
    np.savetxt(folder / 'intrinsic.txt', np.eye(4) if k is None else k)
    for i, pose in enumerate(poses):
        (folder / f'{i:05d}.jpg').write_bytes(b'')
        if pose is not None:
            np.savetxt(folder / f'{i:05d}.txt', pose)
    return folder


def _infos(root, scenes):
    path = root / 'infos.pkl'
    with open(path, 'wb') as f:
        pickle.dump(dict(metainfo=dict(dataset='scannet'), data_list=[
            dict(sample_idx=s, axis_align_matrix=np.eye(4).tolist(), instances=[])
            for s in scenes]), f)
    return path


def test_synthetic_rooms_convert_with_the_axis_align_matrix(rooms_root):
    """Rendered depth, back-projected with the converted depth2img, lands on the surfaces
    of the GT boxes of the info (which live in the axis-aligned frame)."""
    root, counts = rooms_root
    assert counts['train'] == {'scenes': 2, 'views': 2 * (ROOMS['views'] - 1),
                               'scenes without views': 0, 'missing pose file': 0,
                               'non-finite pose': 2, 'non-rigid pose': 0}
    data = _load(root / 'multiview_infos_train.pkl')
    assert data['metainfo']['multiview']['views_dropped'] == {'non-finite pose': 2}
    k = room_intrinsics(ROOMS['width'], ROOMS['height'])
    for info in data['data_list']:
        room = sample_room(ROOMS['seed'], int(info['sample_idx'][5:9]))
        poses = sample_views(room, ROOMS['views'], ROOMS['seed'])
        assert len(info['images']) == ROOMS['views'] - 1
        for view_id, view in info['images'].items():
            assert view['img_path'] == f'posed_images/{info["sample_idx"]}/{view_id}.jpg'
            rendered = render_room(room, poses[int(view_id)], k, ROOMS['width'],
                                   ROOMS['height'])
            rows, cols = np.nonzero(rendered.mask > 0)
            d = rendered.depth[rows, cols]
            pix = np.stack([(cols + 0.5) * d, (rows + 0.5) * d, d, np.ones_like(d)], 1)
            points = (pix @ np.linalg.inv(view['depth2img']).T)[:, :3]
            for index, instance in enumerate(info['instances']):
                sel = points[rendered.mask[rows, cols] == index + 1]
                centre, size = np.split(np.array(instance['bbox_3d']), 2)
                lo, hi = centre - size / 2, centre + size / 2
                assert np.all(sel > lo - 1e-4) and np.all(sel < hi + 1e-4)
            np.testing.assert_allclose(np.asarray(view['depth2img']),
                                       np.asarray(view['cam2img']) @ view['lidar2cam'],
                                       atol=1e-9)


def test_bad_views_are_dropped_and_counted(tmp_path):
    good = np.eye(4)
    good[:3, 3] = [1.0, 2.0, 1.5]
    scaled = good.copy()
    scaled[:3, :3] *= 2.0  # not a rotation
    _write_scene(tmp_path, 'scene0001_00', [good, np.full((4, 4), -np.inf), None, scaled,
                                            np.zeros((4, 4)), good])
    _write_scene(tmp_path, 'scene0002_00', [np.full((4, 4), -np.inf)])
    out = tmp_path / 'mv.pkl'
    counts = convert_scannet_multiview(str(_infos(tmp_path, ['scene0001_00', 'scene0002_00'])),
                                       str(tmp_path), str(out))
    assert counts == {'scenes': 1, 'views': 2, 'scenes without views': 1,
                      'missing pose file': 1, 'non-finite pose': 2, 'non-rigid pose': 2}
    data = _load(out)
    assert list(data['data_list'][0]['images']) == ['00000', '00005']
    assert data['metainfo']['multiview']['scenes_without_views'] == ['scene0002_00']
    assert data['metainfo']['categories']['cabinet'] == 0


def test_max_views_keeps_evenly_spaced_views(tmp_path):
    _write_scene(tmp_path, 'scene0003_00', [np.eye(4)] * 10)
    out = tmp_path / 'mv.pkl'
    convert_scannet_multiview(str(_infos(tmp_path, ['scene0003_00'])), str(tmp_path), str(out),
                              max_views=4)
    assert list(_load(out)['data_list'][0]['images']) == ['00000', '00002', '00005', '00007']


def test_missing_scene_and_bad_intrinsics_raise_naming_the_scene(tmp_path):
    with pytest.raises(CameraInputError, match='scene0009_00: posed_images folder'):
        convert_scannet_multiview(str(_infos(tmp_path, ['scene0009_00'])), str(tmp_path),
                                  str(tmp_path / 'mv.pkl'))
    _write_scene(tmp_path, 'scene0004_00', [np.eye(4)], k=np.diag([0.0, 500.0, 1.0, 1.0]))
    with pytest.raises(CameraInputError, match='scene0004_00/intrinsic.txt'):
        convert_scannet_multiview(str(_infos(tmp_path, ['scene0004_00'])), str(tmp_path),
                                  str(tmp_path / 'mv.pkl'))


def test_real_scannet_info(upstream_testdata, tmp_path):
    """mmdet3d's real ScanNet info (scene0000_00, no sample_idx: the scene comes from the
    lidar path) keeps its instances; views get depth2img = K (A P)^-1 with its real A."""
    real = upstream_testdata / 'scannet' / 'scannet_infos.pkl'
    info = _load(real)['data_list'][0]
    align = np.asarray(info['axis_align_matrix'])
    k = np.eye(4)
    k[:3, :3] = [[1170.2, 0.0, 647.8], [0.0, 1170.2, 483.8], [0.0, 0.0, 1.0]]
    pose = np.eye(4)
    pose[:3, :3] = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]  # looks along +x
    pose[:3, 3] = [3.0, 2.5, 1.4]
    _write_scene(tmp_path, 'scene0000_00', [pose, np.full((4, 4), -np.inf)], k=k)
    out = tmp_path / 'mv.pkl'
    assert convert_main(['scannet-multiview', '--data-root', str(tmp_path), '--infos', str(real),
                         '--out', str(out)]) == 0
    converted = _load(out)['data_list'][0]
    assert converted['sample_idx'] == 'scene0000_00'
    assert converted['instances'] == info['instances']
    np.testing.assert_allclose(converted['images']['00000']['depth2img'],
                               k @ np.linalg.inv(align @ pose), rtol=1e-12)
    assert list(converted['images']) == ['00000']
