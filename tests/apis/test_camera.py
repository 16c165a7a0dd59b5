"""mono3d_plugins.apis.camera: cameras from four numbers, KITTI calib files and nuScenes
calibrated_sensor records; every bad input is one Mono3DInputError line."""
import json
import pickle

import numpy as np
import pytest

from mono3d_plugins.apis import (
    Mono3DInputError,
    parse_intrinsics,
    read_kitti_calib,
    read_nuscenes_calib,
)

P2 = np.array([[707.0493, 0.0, 604.0814, 45.75831], [0.0, 707.0493, 180.5066, -0.3454157],
               [0.0, 0.0, 1.0, 0.004981016]])
R0 = np.array([[0.9999, 0.0098, -0.0074], [-0.0099, 0.9999, -0.0043], [0.0074, 0.0044, 1.0]])
TR = np.array([[7.5e-03, -1.0, -6.2e-04, -4.1e-03], [1.5e-02, 7.3e-04, -1.0, -7.6e-02],
               [1.0, 7.5e-03, 1.5e-02, -2.7e-01]])


def _kitti_txt(path, p2=P2):
    rows = {'P0': P2, 'P1': P2, 'P2': p2, 'P3': P2, 'R0_rect': R0, 'Tr_velo_to_cam': TR,
            'Tr_imu_to_velo': TR}
    path.write_text(''.join(f'{k}: {" ".join(f"{v:.12e}" for v in np.ravel(m))}\n'
                            for k, m in rows.items()))
    return path


def test_intrinsics_become_the_kitti_style_4x4():
    calib = parse_intrinsics('1266.4, 1266.4,816.3,491.5')
    expected = np.eye(4)
    expected[:3, :3] = [[1266.4, 0, 816.3], [0, 1266.4, 491.5], [0, 0, 1]]
    np.testing.assert_array_equal(calib.cam2img, expected)
    assert calib.lidar2cam is None


@pytest.mark.parametrize('text', ['700,700,600', '700,700,600,180,1', 'a,b,c,d', '700,,600,180',
                                  '-700,700,600,180', '0,700,600,180', '700,700,600,-1',
                                  'nan,700,600,180', '700,inf,600,180'])
def test_intrinsics_that_are_not_four_positive_finite_numbers_fail(text):
    with pytest.raises(Mono3DInputError, match='four positive finite numbers') as err:
        parse_intrinsics(text)
    assert '\n' not in str(err.value)


def test_kitti_calib_txt_gives_p2_and_lidar2cam(tmp_path):
    calib = read_kitti_calib(_kitti_txt(tmp_path / '000000.txt'))
    np.testing.assert_allclose(calib.cam2img[:3], P2)
    np.testing.assert_array_equal(calib.cam2img[3], [0, 0, 0, 1])
    r0 = np.eye(4)
    r0[:3, :3] = R0
    tr = np.eye(4)
    tr[:3] = TR
    np.testing.assert_allclose(calib.lidar2cam, r0 @ tr)


def test_mmdet3d_calib_pickle_is_read_without_running_code(tmp_path):
    path = tmp_path / 'calib.pkl'
    with open(path, 'wb') as f:
        pickle.dump(dict(cam2img=P2.tolist(), lidar2cam=np.eye(4).tolist()), f)
    calib = read_kitti_calib(path)
    np.testing.assert_allclose(calib.cam2img[:3], P2)
    # a pickle that names any class (here numpy's array reconstruction) is refused
    with open(path, 'wb') as f:
        pickle.dump(dict(cam2img=P2), f)
    with pytest.raises(Mono3DInputError, match='unreadable'):
        read_kitti_calib(path)


@pytest.mark.parametrize('content, message', [
    ('not a calib file\n', 'no "P2:" line'),
    ('P2: 1 2 3\n', 'no "P2:" line'),
    ('P2: 0 0 0 0 0 0 0 0 0 0 1 0\n', 'non-positive focal length'),
])
def test_wrong_kitti_calib_text_fails(tmp_path, content, message):
    path = tmp_path / 'calib.txt'
    path.write_text(content)
    with pytest.raises(Mono3DInputError, match=message):
        read_kitti_calib(path)


def test_wrong_calib_files_fail(tmp_path):
    with pytest.raises(Mono3DInputError, match='no such file'):
        read_kitti_calib(tmp_path / 'missing.txt')
    path = tmp_path / 'calib.json'
    path.write_text(json.dumps({'P2': P2.tolist()}))
    with pytest.raises(Mono3DInputError, match='"cam2img"'):
        read_kitti_calib(path)
    path.write_text(json.dumps({'cam2img': [[1, 2], [3, 4]]}))
    with pytest.raises(Mono3DInputError, match='3x3, 3x4 or 4x4'):
        read_kitti_calib(path)


def test_nuscenes_record_and_table(tmp_path):
    intrinsic = [[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]]
    record = dict(token='t', sensor_token='s', translation=[1.7, 0.0, 1.5],
                  rotation=[0.5, -0.5, 0.5, -0.5], camera_intrinsic=intrinsic)
    path = tmp_path / 'calibrated_sensor.json'
    path.write_text(json.dumps(record))
    np.testing.assert_allclose(read_nuscenes_calib(path).cam2img[:3, :3], intrinsic)
    lidar = dict(record, camera_intrinsic=[])
    path.write_text(json.dumps([lidar, record]))  # a table with one camera
    np.testing.assert_allclose(read_nuscenes_calib(path).cam2img[:3, :3], intrinsic)
    path.write_text(json.dumps([record, record]))
    with pytest.raises(Mono3DInputError, match='found 2'):
        read_nuscenes_calib(path)
    path.write_text(json.dumps(lidar))
    with pytest.raises(Mono3DInputError, match='found 0'):
        read_nuscenes_calib(path)
    path.write_text('P2: 1 2 3')
    with pytest.raises(Mono3DInputError, match='not JSON'):
        read_nuscenes_calib(path)
