"""The camera floor's extrinsics: compose / invert identities, batching, named errors."""
import numpy as np
import pytest
import torch

from mono3d_plugins.geometry import (
    CameraInputError,
    check_pose,
    compose_poses,
    invert_pose,
    transform_points,
)
from mono3d_plugins.synthetic import get_camera


def random_poses(n, seed=0):
    """(n, 4, 4) float64 rigid transforms: QR rotations with det +1, translations in metres."""
    rng = np.random.default_rng(seed)
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = q
    out[:, :3, 3] = rng.normal(scale=5.0, size=(n, 3))
    return out


@pytest.mark.parametrize('lib', ['numpy', 'torch'])
def test_compose_with_inverse_is_identity(lib):
    poses = random_poses(5)
    if lib == 'torch':
        poses = torch.from_numpy(poses)
    eye = np.broadcast_to(np.eye(4), (5, 4, 4))
    for pair in ((poses, invert_pose(poses)), (invert_pose(poses), poses)):
        np.testing.assert_allclose(np.asarray(compose_poses(*pair)), eye, atol=1e-12)
    np.testing.assert_allclose(np.asarray(invert_pose(invert_pose(poses))), np.asarray(poses),
                               atol=1e-12)
    np.testing.assert_allclose(np.asarray(invert_pose(poses)),
                               np.linalg.inv(np.asarray(poses)), atol=1e-12)
    assert type(invert_pose(poses)) is type(poses)


def test_batched_equals_per_item_and_composition_chains_frames():
    a, b = random_poses(4, seed=1), random_poses(4, seed=2)
    points = np.random.default_rng(3).normal(size=(4, 7, 3))
    chained = transform_points(compose_poses(a, b), points)
    np.testing.assert_allclose(chained, transform_points(a, transform_points(b, points)),
                               atol=1e-12)
    for i in range(4):
        np.testing.assert_array_equal(invert_pose(a)[i], invert_pose(a[i]))
        np.testing.assert_allclose(chained[i], points[i] @ (a[i] @ b[i])[:3, :3].T
                                   + (a[i] @ b[i])[:3, 3], atol=1e-12)
    torch_out = transform_points(torch.from_numpy(a), torch.from_numpy(points))
    np.testing.assert_allclose(torch_out.numpy(), transform_points(a, points), atol=1e-12)


def test_invert_pose_is_differentiable():
    pose = torch.from_numpy(random_poses(1, seed=4)[0]).requires_grad_()
    invert_pose(pose)[:3, 3].sum().backward()
    assert torch.isfinite(pose.grad).all() and pose.grad[:3, :3].abs().sum() > 0


def test_synthetic_rig_chain():
    """cam2ego of a synthetic camera: its inverse is ego2cam, and cam2img @ lidar2cam is
    lidar2img (the chain the synthetic writer stores)."""
    camera = get_camera('nus_front_left')
    np.testing.assert_allclose(invert_pose(camera.cam2ego), camera.ego2cam, atol=1e-15)
    np.testing.assert_array_equal(compose_poses(camera.cam2img, camera.lidar2cam),
                                  camera.lidar2img)
    check_pose(camera.cam2ego, where='kitti', key='cam2ego')


def test_check_pose_names_sample_and_key():
    poses = random_poses(3, seed=5)
    assert check_pose(poses[:, :3], 'infos.pkl sample 4', 'lidar2cam').shape == (3, 4, 4)
    bad = poses.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(CameraInputError, match=r'infos.pkl sample 4\[1\]: lidar2cam has '
                                               'non-finite'):
        check_pose(bad, 'infos.pkl sample 4', 'lidar2cam')
    bad = poses.copy()
    bad[2, :3, :3] *= 2.0
    with pytest.raises(CameraInputError, match=r'\[2\]: cam2ego is not a rigid transform'):
        check_pose(torch.from_numpy(bad), 'cams', 'cam2ego')
    bad = poses[0].copy()
    bad[3, 0] = 1.0
    with pytest.raises(CameraInputError, match=r'^s: cam2ego last row must be \(0, 0, 0, 1\)'):
        check_pose(bad, 's', 'cam2ego')
    with pytest.raises(CameraInputError, match='s: key cam2ego is missing'):
        check_pose(None, 's', 'cam2ego')
    with pytest.raises(CameraInputError, match=r'must be \(\.\.\., 4, 4\)'):
        check_pose(np.eye(3), 's', 'cam2ego')
