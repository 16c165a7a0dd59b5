import math

import numpy as np
import pytest
import torch

from mono3d_plugins.geometry.ground_plane import camera_height_from_extrinsics, ground_depth_per_row
from mono3d_plugins.geometry.intrinsics import CameraInputError
from mono3d_plugins.geometry.projection import project_points
from tests.support.cameras import KITTI_P2_000000, KITTI_P2_000007

P2 = KITTI_P2_000000
K = [row[:3] for row in KITTI_P2_000007[:3]]


def ground_points(height, n=40, seed=0):
    g = torch.Generator().manual_seed(seed)
    z = 2.0 + 70.0 * torch.rand(n, generator=g, dtype=torch.float64)
    x = (torch.rand(n, generator=g, dtype=torch.float64) - 0.5) * z
    return torch.stack([x, torch.full_like(z, height), z], -1)


@pytest.mark.parametrize('cam', [K, P2, P2 + [[0.0, 0.0, 0.0, 1.0]]])
def test_ground_depth_is_exact_on_the_plane(cam):
    pts = ground_points(1.65)
    uv, _ = project_points(pts[None], torch.tensor(cam, dtype=torch.float64))
    z = ground_depth_per_row(uv[0, :, 1], torch.tensor(cam, dtype=torch.float64), 1.65,
                             max_depth=100.0)
    torch.testing.assert_close(z, pts[:, 2], atol=1e-9, rtol=0)


def test_ground_depth_thesis_formula_without_p23():
    rows = torch.tensor([200.0, 250.0, 370.0], dtype=torch.float64)
    fy, cy, ty = P2[1][1], P2[1][2], P2[1][3]
    cam = [row[:] for row in P2]
    cam[2][3] = 0.0
    expected = (fy * 1.65 + ty) / (rows - cy)
    torch.testing.assert_close(ground_depth_per_row(rows, cam, 1.65), expected)


def test_ground_depth_clip_and_horizon_are_finite():
    cy = K[1][2]
    rows = torch.tensor([0.0, cy - 1.0, cy, cy + 1e-3, cy + 20.0, 1e6], dtype=torch.float64,
                        requires_grad=True)
    z = ground_depth_per_row(rows, K, 1.65, max_depth=75.0)
    assert torch.isfinite(z).all()
    assert z[:4].tolist() == [75.0, 75.0, 75.0, 75.0]  # above / at / just below the horizon
    assert z[4].item() == pytest.approx(K[1][1] * 1.65 / 20.0)
    assert 0.0 <= z[5].item() < 1e-2
    z.sum().backward()
    assert torch.isfinite(rows.grad).all() and rows.grad[:4].abs().sum() == 0
    # negative camera height (camera below the ground) clips at 0
    assert ground_depth_per_row(torch.tensor([300.0]), K, -1.0).item() == 0.0
    with pytest.raises(ValueError, match='max_depth'):
        ground_depth_per_row(torch.tensor([300.0]), K, 1.65, max_depth=0.0)


def test_ground_depth_nan_row_stays_nan():
    z = ground_depth_per_row(torch.tensor([float('nan'), 300.0]), K, 1.65)
    assert torch.isnan(z[0]) and torch.isfinite(z[1])


def test_ground_depth_per_image_cameras_and_heights():
    mats = torch.tensor([P2, P2], dtype=torch.float64)
    mats[1, 1, 1] = 900.0
    heights = torch.tensor([1.65, 1.5], dtype=torch.float64)
    rows = torch.tensor([[200.0, 300.0, 350.0], [190.0, 260.0, 370.0]], dtype=torch.float64)
    z = ground_depth_per_row(rows, mats, heights, max_depth=200.0)
    assert z.shape == (2, 3) and z.dtype == torch.float64
    for b in range(2):
        torch.testing.assert_close(
            z[b], ground_depth_per_row(rows[b], mats[b], heights[b].item(), max_depth=200.0))
    with pytest.raises(ValueError, match='do not match'):
        ground_depth_per_row(rows, torch.cat([mats, mats]), 1.65)


def cam_to_ego(height, pitch=0.0, x=1.5, y=0.2):
    """A front camera on a z-up ego frame: cam x = -ego y, cam y = -ego z, cam z = ego x."""
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # cols: cam axes
    c, s = math.cos(pitch), math.sin(pitch)
    pitch_cam = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # about the camera x axis
    out = np.eye(4)
    out[:3, :3] = base @ pitch_cam
    out[:3, 3] = [x, y, height]
    return out


def test_camera_height_hand_computed_cases():
    cam2ego = cam_to_ego(1.6)
    assert float(camera_height_from_extrinsics(cam2ego)) == pytest.approx(1.6)
    assert float(camera_height_from_extrinsics(cam2ego, 0.3)) == pytest.approx(1.9)
    ego2cam = np.linalg.inv(cam2ego)
    assert float(camera_height_from_extrinsics(frame2cam=ego2cam)) == pytest.approx(1.6)
    # the height is the camera centre's, independent of a small pitch
    pitched = cam_to_ego(1.7, pitch=0.1)
    assert float(camera_height_from_extrinsics(frame2cam=np.linalg.inv(pitched))) == \
        pytest.approx(1.7)
    # batched, tensor in -> tensor dtype out
    mats = torch.tensor(np.stack([cam2ego, pitched]), dtype=torch.float32)
    out = camera_height_from_extrinsics(mats, torch.tensor([0.0, 1.0]))
    assert out.dtype == torch.float32 and out.shape == (2, )
    torch.testing.assert_close(out, torch.tensor([1.6, 2.7]))


def test_camera_height_rejects_misuse():
    ego2cam = np.linalg.inv(cam_to_ego(1.6))
    with pytest.raises(CameraInputError, match='wrong way round'):
        camera_height_from_extrinsics(ego2cam)  # frame2cam given as cam2frame
    with pytest.raises(CameraInputError, match='exactly one'):
        camera_height_from_extrinsics()
    with pytest.raises(CameraInputError, match='exactly one'):
        camera_height_from_extrinsics(ego2cam, frame2cam=ego2cam)
    with pytest.raises(CameraInputError, match=r'must be \(4, 4\)'):
        camera_height_from_extrinsics(np.eye(3))
    bad = cam_to_ego(1.6)
    bad[0, 3] = np.inf
    with pytest.raises(CameraInputError, match='sample 12: .*non-finite'):
        camera_height_from_extrinsics(bad, where='sample 12')


def test_camera_height_kitti_lidar2cam(upstream_testdata):
    import mmengine
    path = upstream_testdata / 'kitti' / 'kitti_infos_train.pkl'
    if not path.exists():
        pytest.skip(f'{path} absent')
    info = mmengine.load(str(path))['data_list'][0]
    lidar2cam = np.asarray(info['images']['CAM2']['lidar2cam'])
    height = float(camera_height_from_extrinsics(frame2cam=lidar2cam,
                                                 ground_height_of_frame_origin=1.73))
    expected = 1.73 + np.linalg.inv(lidar2cam)[2, 3]  # camera centre z in the lidar frame
    assert height == pytest.approx(expected, abs=1e-9)
    assert 1.60 < height < 1.70  # KITTI: camera ~1.65 m, 8 cm below the Velodyne
