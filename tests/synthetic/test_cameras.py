"""Camera presets, frames and bad input."""
import math

import numpy as np
import pytest

from mono3d_plugins.synthetic import PRESETS, CameraSpec, get_camera
from mono3d_plugins.synthetic.cameras import LIDAR_HEIGHT


def test_presets_have_the_documented_intrinsics():
    kitti = PRESETS['kitti']
    assert (kitti.fx, kitti.width, kitti.height, kitti.cx, kitti.cy) == (
        721.5377, 1242, 375, 609.5593, 172.854)
    assert kitti.mount_height == 1.65 and kitti.info_key == 'CAM2'
    front, rear = PRESETS['nus_front'], PRESETS['nus_rear']
    assert (front.width, front.height, rear.width, rear.height) == (1600, 900, 1600, 900)
    assert front.fx == pytest.approx(1266.4, abs=0.1) and rear.fx == pytest.approx(809.2, abs=0.1)
    assert (front.yaw_deg, rear.yaw_deg) == (0.0, 180.0)
    assert (front.info_key, rear.info_key) == ('CAM_FRONT', 'CAM_BACK')


def test_unknown_preset_names_it_and_lists_valid_ones():
    with pytest.raises(ValueError, match=r"'nus_side'.*kitti, nus_front.*nus_rear"):
        get_camera('nus_side')


@pytest.mark.parametrize('field, value', [('fx', 0.0), ('fy', -1.0), ('width', 0),
                                          ('mount_height', 0.0), ('cx', math.nan),
                                          ('name', 'a/b'), ('name', 'mv')])
def test_bad_spec_fields_are_rejected(field, value):
    kwargs = PRESETS['kitti'].to_dict()
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        CameraSpec(**kwargs)


@pytest.mark.parametrize('name', sorted(PRESETS))
def test_extrinsics_are_rigid_and_consistent(name):
    cam = PRESETS[name]
    rot = cam.cam2ego[:3, :3]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(cam.ego2cam @ cam.cam2ego, np.eye(4), atol=1e-12)
    # the lidar origin sits LIDAR_HEIGHT above the ground, below nothing else
    origin_in_cam = cam.lidar2cam @ [0, 0, 0, 1]
    np.testing.assert_allclose(origin_in_cam, cam.ego2cam @ [0, 0, LIDAR_HEIGHT, 1])
    np.testing.assert_allclose(cam.lidar2img, cam.cam2img @ cam.lidar2cam)


def test_yaw_points_the_camera_and_the_horizon_is_at_cy():
    for name, ahead in (('nus_front', (1.0, 0.0)), ('nus_rear', (-1.0, 0.0)),
                        ('nus_front_left', (math.cos(math.radians(55.2)),
                                            math.sin(math.radians(55.2))))):
        cam = PRESETS[name]
        far = cam.ego2cam @ [1e6 * ahead[0], 1e6 * ahead[1], cam.mount_height, 1.0]
        assert far[2] > 0
        u, v = (cam.intrinsics @ far[:3])[:2] / far[2]
        assert u == pytest.approx(cam.cx, abs=1e-3) and v == pytest.approx(cam.cy, abs=1e-3)
    # a point on the ground straight ahead: z = fy * h / (v - cy)
    cam = PRESETS['kitti']
    p = cam.ego2cam @ [10.0, 0.0, 0.0, 1.0]
    v = cam.fy * p[1] / p[2] + cam.cy
    assert p[2] == pytest.approx(cam.fy * cam.mount_height / (v - cam.cy))


def test_pitch_moves_the_horizon_up():
    cam = CameraSpec('pitched', 500, 500, 160, 60, 320, 120, 1.5, pitch_deg=5.0)
    far = cam.ego2cam @ [1e6, 0.0, cam.mount_height, 1.0]
    v = cam.fy * far[1] / far[2] + cam.cy
    assert v == pytest.approx(cam.cy - cam.fy * math.tan(math.radians(5.0)), abs=1e-3)


def test_scaled_keeps_the_field_of_view():
    cam = PRESETS['kitti']
    small = cam.scaled(0.25, name='kitti_small')
    assert (small.name, small.width, small.height) == ('kitti_small', 310, 94)
    for x, y, z in ((3.0, 1.0, 20.0), (-5.0, 1.6, 8.0)):
        u, v = cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy
        us, vs = small.fx * x / z + small.cx, small.fy * y / z + small.cy
        assert (us + 0.5) == pytest.approx((u + 0.5) * 0.25)
        assert (vs + 0.5) == pytest.approx((v + 0.5) * 0.25)
