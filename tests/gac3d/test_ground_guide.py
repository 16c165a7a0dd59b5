import math
import warnings

import numpy as np
import pytest
import torch
from mmdet3d.registry import TASK_UTILS

from mono3d_plugins.gac3d.ground_guide import GroundGuide, gravity_to_bottom_center
from mono3d_plugins.geometry.intrinsics import CameraInputError
from mono3d_plugins.geometry.keypoint_solver import solve_center_from_keypoints
from mono3d_plugins.geometry.keypoints import box3d_keypoints
from mono3d_plugins.geometry.projection import project_points
from tests.support.cameras import KITTI_P2_000000

# KITTI-like synthetic camera: P2 of KITTI 000000 (translation column included).
P2 = torch.tensor(KITTI_P2_000000, dtype=torch.float64)
H_CAM = 1.65


def cars_on_ground(n=16, seed=0, height=H_CAM):
    """Boxes standing on the ground plane y = height, their 10 projected keypoints."""
    g = torch.Generator().manual_seed(seed)
    r = lambda: torch.rand(n, generator=g, dtype=torch.float64)
    z = 8.0 + 50.0 * r()
    x = (r() - 0.5) * 0.6 * z
    dims = torch.stack([3.5 + r(), 1.4 + 0.2 * r(), 1.5 + 0.2 * r()], 1)
    yaw = (r() - 0.5) * 2 * math.pi
    boxes = torch.cat([torch.stack([x, torch.full_like(z, height), z], 1), dims, yaw[:, None]], 1)
    points = box3d_keypoints(boxes, camera_height=height)
    uv, _ = project_points(points, P2)
    return boxes, points, uv


def test_registered_in_task_utils():
    guide = TASK_UTILS.build(dict(type='GroundGuide', camera_height=1.5, height_source='fixed'))
    assert isinstance(guide, GroundGuide) and guide.camera_height == 1.5


# (a) exact keypoints of objects on the ground: the prior agrees with the data
def test_exact_keypoints_on_ground_recover_truth():
    boxes, points, uv = cars_on_ground()
    centers, z_suggest = GroundGuide().refine(uv, boxes[:, 3:6], boxes[:, 6], P2, H_CAM)
    torch.testing.assert_close(z_suggest, boxes[:, 2], atol=1e-9, rtol=0)
    torch.testing.assert_close(centers, points[:, 8], atol=1e-6, rtol=0)
    torch.testing.assert_close(gravity_to_bottom_center(centers, boxes[:, 3:6]), boxes[:, :3],
                               atol=1e-6, rtol=0)
    assert GroundGuide.to_bottom_center is gravity_to_bottom_center


# (b) depth-biased keypoints: the ground guide pulls the centre towards the truth
@pytest.mark.parametrize('shrink_contact', [True, False])
def test_ground_guide_reduces_depth_bias(shrink_contact):
    boxes, points, uv = cars_on_ground(seed=1)
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    center_px = uv[:, 8:9]
    last = 10 if shrink_contact else 9
    noisy = uv.clone()
    noisy[:, :last] = center_px + 0.8 * (uv[:, :last] - center_px)  # looks 1/0.8 farther
    plain = solve_center_from_keypoints(noisy[:, :9], dims, yaw, P2)
    guided, _ = GroundGuide().refine(noisy, dims, yaw, P2, H_CAM)
    err_plain = (plain - points[:, 8]).norm(dim=-1)
    err_guided = (guided - points[:, 8]).norm(dim=-1)
    assert (err_plain > 1.0).all()  # the bias is real: ~z / 4
    assert (err_guided < err_plain).all()
    assert err_guided.mean() < 0.95 * err_plain.mean()


def test_lambda_zero_is_the_plain_solver_exactly():
    boxes, _, uv = cars_on_ground(seed=2)
    g = torch.Generator().manual_seed(3)
    noisy = uv + 2.0 * torch.randn(uv.shape, generator=g, dtype=torch.float64)
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    plain = solve_center_from_keypoints(noisy[:, :9], dims, yaw, P2)
    for guide in (GroundGuide(enabled=False), GroundGuide(lambda_scale=0.0)):
        centers, _ = guide.refine(noisy, dims, yaw, P2, H_CAM)
        assert torch.equal(centers, plain)


# (c) the weight and the ridge terms, by hand
def test_ridge_weights_by_hand():
    guide = GroundGuide()
    v = torch.tensor([0.0, 170.0, 275.0, 380.0, 1000.0], dtype=torch.float64)
    expected = [0.5, 0.5, 0.5 * math.exp(-105 / 210), 0.5 * math.exp(-1.0), 0.5 * math.exp(-1.0)]
    np.testing.assert_allclose(guide.ridge_weights(v).numpy(), expected, rtol=1e-12)
    custom = GroundGuide(lambda_scale=2.0, v_min=100, v_max=200, v_range=50)
    assert custom.ridge_weights(torch.tensor([150.0])).item() == pytest.approx(2 * math.exp(-1))
    assert GroundGuide(enabled=False).ridge_weights(v).abs().sum() == 0


def test_refine_is_the_stated_ridge_problem():
    boxes, _, uv = cars_on_ground(n=4, seed=4)
    g = torch.Generator().manual_seed(5)
    noisy = uv + 3.0 * torch.randn(uv.shape, generator=g, dtype=torch.float64)
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    centers, z_suggest = GroundGuide().refine(noisy, dims, yaw, P2, H_CAM)
    v = noisy[:, 9, 1]
    (fy, cy, ty), p23 = KITTI_P2_000000[1][1:], KITTI_P2_000000[2][3]
    torch.testing.assert_close(z_suggest, ((fy * H_CAM + ty - v * p23) / (v - cy)).clamp(0, 75))
    lam = 0.5 * torch.exp(-(v.clamp(170, 380) - 170) / 210)
    lam_mat = torch.diag_embed(torch.stack([0 * lam, lam, 0.0025 * lam], -1))
    theta = torch.stack([0 * lam, (H_CAM - dims[:, 1] / 2) * lam, 0.0025 * lam * z_suggest], -1)
    expected = solve_center_from_keypoints(noisy[:, :9], dims, yaw, P2, ridge=(lam_mat, theta))
    torch.testing.assert_close(centers, expected)


def test_refine_float32_per_object_cameras_and_gradient():
    boxes, points, uv = cars_on_ground(n=6, seed=6)
    uv = uv.float().requires_grad_()
    cams = P2.float()[None].repeat(6, 1, 1)
    heights = torch.full((6, ), H_CAM)
    centers, z_suggest = GroundGuide().refine(uv, boxes[:, 3:6].float(), boxes[:, 6].float(),
                                              cams, heights)
    assert centers.dtype == torch.float32 and centers.shape == (6, 3)
    torch.testing.assert_close(centers, points[:, 8].float(), atol=2e-3, rtol=0)
    centers.sum().backward()
    assert torch.isfinite(uv.grad).all() and uv.grad.abs().sum() > 0


# (d) bad input
def test_contact_point_above_horizon_is_finite():
    boxes, _, uv = cars_on_ground(n=3, seed=7)
    uv = uv.clone()
    uv[0, 9, 1] = 100.0  # above the horizon (c_y = 180.5)
    uv[1, 9, 1] = 180.5066  # on it
    centers, z_suggest = GroundGuide(max_depth=75.0).refine(uv, boxes[:, 3:6], boxes[:, 6], P2,
                                                            H_CAM)
    assert torch.isfinite(centers).all()
    assert z_suggest[:2].tolist() == [75.0, 75.0]


def test_bad_shapes_raise():
    boxes, _, uv = cars_on_ground(n=3, seed=8)
    guide = GroundGuide()
    with pytest.raises(ValueError, match=r'3 detections of keypoints but dims \(2, 3\)'):
        guide.refine(uv, boxes[:2, 3:6], boxes[:, 6], P2, H_CAM)
    with pytest.raises(ValueError, match=r'yaw \(4,\)'):
        guide.refine(uv, boxes[:, 3:6], torch.zeros(4, dtype=torch.float64), P2, H_CAM)
    with pytest.raises(ValueError, match=r'\(N, 10, 2\)'):
        guide.refine(uv[:, :9], boxes[:, 3:6], boxes[:, 6], P2, H_CAM)
    with pytest.raises(ValueError, match='camera_height must be'):
        guide.refine(uv, boxes[:, 3:6], boxes[:, 6], P2, torch.ones(2))
    with pytest.raises(ValueError, match='2 cam2img matrices'):
        guide.refine(uv, boxes[:, 3:6], boxes[:, 6], P2[None].repeat(2, 1, 1), H_CAM)
    for bad in (dict(height_source='lidar'), dict(camera_height=0.0), dict(v_range=0.0),
                dict(v_min=400.0), dict(on_degenerate='skip')):
        with pytest.raises(ValueError):
            GroundGuide(**bad)


def kitti_like_lidar2cam(lidar_above_camera=0.08):
    """Velodyne (x fwd, y left, z up) -> camera; the camera ``lidar_above_camera`` lower."""
    rot = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = -rot @ np.array([0.27, 0.0, -lidar_above_camera])  # camera centre in lidar
    return out


def test_camera_height_for_sources():
    meta = dict(sample_idx=7, lidar2cam=kitti_like_lidar2cam(0.08).tolist())
    guide = GroundGuide()
    assert guide.camera_height_for(meta) == pytest.approx(1.73 - 0.08)
    cam2ego = np.linalg.inv(kitti_like_lidar2cam(0.0))
    cam2ego[2, 3] = 1.5  # the ego origin is on the ground
    meta['cam2ego'] = torch.tensor(cam2ego)  # preferred over lidar2cam
    assert guide.camera_height_for(meta) == pytest.approx(1.5)
    assert GroundGuide(height_source='fixed', camera_height=1.2).camera_height_for(meta) == 1.2
    assert GroundGuide(lidar_height_above_ground=2.0).camera_height_for(
        dict(lidar2cam=kitti_like_lidar2cam(0.1))) == pytest.approx(1.9)


def test_camera_height_missing_extrinsics():
    meta = dict(sample_idx='000123', cam2img=P2.tolist())
    with pytest.raises(CameraInputError, match='sample_idx=000123 has neither cam2ego nor'):
        GroundGuide(strict=True).camera_height_for(meta)
    guide = GroundGuide(camera_height=1.6)
    with pytest.warns(UserWarning, match='sample_idx=000123 .* fixed camera_height 1.6'):
        assert guide.camera_height_for(meta) == 1.6
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # warned once per GroundGuide
        assert guide.camera_height_for(meta) == 1.6
    # a wrong-way-round transform names the sample
    with pytest.raises(CameraInputError, match='sample_idx=000123 cam2ego.*wrong way round'):
        guide.camera_height_for(dict(meta, cam2ego=kitti_like_lidar2cam()))


def test_refine_from_meta():
    boxes, points, uv = cars_on_ground(n=3, seed=9, height=1.73 - 0.08)
    meta = dict(sample_idx=1, cam2img=P2.tolist(), lidar2cam=kitti_like_lidar2cam(0.08))
    centers, _ = GroundGuide().refine_from_meta(uv, boxes[:, 3:6], boxes[:, 6], meta)
    torch.testing.assert_close(centers, points[:, 8], atol=1e-6, rtol=0)
    with pytest.raises(CameraInputError, match='has no cam2img'):
        GroundGuide().refine_from_meta(uv, boxes[:, 3:6], boxes[:, 6], dict(sample_idx=1))


def test_empty_detections():
    centers, z = GroundGuide().refine(torch.zeros(0, 10, 2), torch.zeros(0, 3), torch.zeros(0),
                                      P2.float(), 1.65)
    assert centers.shape == (0, 3) and z.shape == (0, )
