"""The IPD3D virtual camera: exact pinhole identities, numpy and torch, batched."""
import numpy as np
import pytest
import torch

from mono3d_plugins.geometry import (
    CameraInputError,
    apply_affine,
    virtual_camera,
    warp_instances_2d,
)


def random_cameras(rng, batch, shape):
    """``batch`` random cameras as (3, 3), KITTI-like (3, 4) or (4, 4) matrices, fx != fy."""
    mats = np.zeros((batch,) + shape)
    mats[:, 0, 0] = rng.uniform(300, 2500, batch)
    mats[:, 1, 1] = mats[:, 0, 0] * rng.uniform(0.8, 1.25, batch)
    mats[:, 0, 2] = rng.uniform(200, 1000, batch)
    mats[:, 1, 2] = rng.uniform(100, 600, batch)
    mats[:, 2, 2] = 1.0
    if shape[1] == 4:
        mats[:, :3, 3] = rng.normal(0, [40, 1, 0.01], (batch, 3))
    if shape[0] == 4:
        mats[:, 3, 3] = 1.0
    return mats


def project(mat, points):
    """Pinhole projection (Eq. 1) of (B, N, 3) camera points with (B, 3|4, 3|4); (B, N, 2)."""
    if isinstance(mat, torch.Tensor):
        if mat.shape[-1] == 4:
            points = torch.cat([points, torch.ones_like(points[..., :1])], -1)
        img = points @ mat[..., :3, :].transpose(-1, -2)
    else:
        if mat.shape[-1] == 4:
            points = np.concatenate([points, np.ones_like(points[..., :1])], -1)
        img = points @ np.swapaxes(mat[..., :3, :], -1, -2)
    return img[..., :2] / img[..., 2:3]


@pytest.mark.parametrize('shape', [(3, 3), (3, 4), (4, 4)])
@pytest.mark.parametrize('center_mode', ['principal_point', 'image_center'])
def test_projection_identity_numpy_and_torch(shape, center_mode):
    rng = np.random.default_rng(7)
    mats = random_cameras(rng, 6, shape)
    points = np.stack([rng.uniform(-20, 20, (6, 50)), rng.uniform(-3, 3, (6, 50)),
                       rng.uniform(1, 80, (6, 50))], -1)
    center = None
    if center_mode == 'image_center':
        center = np.stack([rng.uniform(300, 900, 6), rng.uniform(150, 500, 6)], -1)
    phi = 1000.0
    affine, virtual = virtual_camera(mats, phi, center)
    assert affine.shape == (6, 3, 3) and virtual.shape == mats.shape
    assert isinstance(affine, np.ndarray) and affine.dtype == np.float64
    np.testing.assert_allclose(project(virtual, points),
                               apply_affine(affine, project(mats, points)), rtol=1e-10, atol=1e-8)
    # the virtual focal lengths are Phi in both axes (fx != fy here), depth row untouched
    np.testing.assert_allclose(virtual[:, 0, 0], phi)
    np.testing.assert_allclose(virtual[:, 1, 1], phi)
    np.testing.assert_array_equal(virtual[:, 2:], mats[:, 2:])
    if center is None:
        np.testing.assert_allclose(virtual[:, :2, 2], mats[:, :2, 2])

    mats_t = torch.tensor(mats, requires_grad=True)
    center_t = None if center is None else torch.tensor(center)
    affine_t, virtual_t = virtual_camera(mats_t, phi, center_t)
    assert isinstance(virtual_t, torch.Tensor) and virtual_t.dtype == torch.float64
    np.testing.assert_allclose(affine_t.detach().numpy(), affine, rtol=1e-12)
    np.testing.assert_allclose(virtual_t.detach().numpy(), virtual, rtol=1e-12)
    points_t = torch.tensor(points)
    np.testing.assert_allclose(
        project(virtual_t, points_t).detach().numpy(),
        apply_affine(affine_t, project(mats_t, points_t)).detach().numpy(), rtol=1e-10)


def test_scale_per_axis_and_affine_form():
    cam = np.array([[800.0, 0, 600], [0, 1250.0, 200], [0, 0, 1]])
    affine, virtual = virtual_camera(cam, 1000.0)
    np.testing.assert_allclose(np.diag(affine), [1000 / 800, 1000 / 1250, 1])
    # scaling about the principal point leaves it fixed
    np.testing.assert_allclose(apply_affine(affine, np.array([[600.0, 200.0]])), [[600, 200]])
    np.testing.assert_allclose(virtual, [[1000, 0, 600], [0, 1000, 200], [0, 0, 1]])
    # about the image centre: the centre is fixed, the principal point moves by s
    affine, virtual = virtual_camera(cam, 1000.0, center=(640.0, 180.0))
    np.testing.assert_allclose(apply_affine(affine, np.array([[640.0, 180.0]])), [[640, 180]])
    np.testing.assert_allclose(virtual[:2, 2], [640 + 1.25 * (600 - 640), 180 + 0.8 * 20])


def test_nested_lists_and_batch_dims():
    cam = [[721.5, 0, 609.6, 44.9], [0, 721.5, 172.9, 0.2], [0, 0, 1, 0.003], [0, 0, 0, 1]]
    affine, virtual = virtual_camera(cam)
    assert affine.shape == (3, 3) and virtual.shape == (4, 4)
    mats = random_cameras(np.random.default_rng(0), 6, (3, 3)).reshape(2, 3, 3, 3)
    affine, virtual = virtual_camera(mats, np.array([[900.0], [1100.0]]))
    assert affine.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(virtual[1, :, 0, 0], 1100.0)


def test_torch_is_differentiable():
    cam = torch.tensor([[700.0, 0, 620, 40], [0, 690, 180, 0.1], [0, 0, 1, 0.002]],
                       dtype=torch.float64, requires_grad=True)
    center = torch.tensor([621.0, 187.5], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda k, c: virtual_camera(k, 1000.0, c)[1], (cam, center))
    assert torch.autograd.gradcheck(lambda k: virtual_camera(k, 1000.0)[0], (cam,))


@pytest.mark.parametrize('backend', ['numpy', 'torch'])
def test_errors_name_the_sample(backend):
    mats = random_cameras(np.random.default_rng(1), 3, (3, 4))
    convert = torch.tensor if backend == 'torch' else np.asarray
    bad = mats.copy()
    bad[2, 0, 0] = np.nan
    with pytest.raises(CameraInputError, match=r'cams\[2\].*non-finite'):
        virtual_camera(convert(bad), where='cams')
    bad = mats.copy()
    bad[1, 1, 1] = -5.0
    with pytest.raises(CameraInputError, match=r'cams\[1\].*non-positive focal'):
        virtual_camera(convert(bad), where='cams')
    bad = mats.copy()
    bad[0, 0, 0] = 5000.0
    with pytest.raises(CameraInputError, match=r'cams\[0\].*0\.2.*outside scale_limits'):
        virtual_camera(convert(bad), 1000.0, scale_limits=(0.25, 4.0), where='cams')
    with pytest.raises(CameraInputError, match='3x3, 3x4 or 4x4|3\\|4'):
        virtual_camera(convert(np.eye(5)))
    with pytest.raises(ValueError, match='virtual_focal'):
        virtual_camera(convert(mats), 0.0)


def test_warp_instances_2d_moves_clips_and_drops():
    # zoom-in by 2 about (100, 50) on a 200 x 100 image
    affine = np.array([[2.0, 0, -100], [0, 2.0, -50], [0, 0, 1]])
    bboxes = np.array([[90.0, 40, 110, 60],     # stays, grows
                       [0.0, 0, 30, 20],         # leaves the image entirely
                       [120.0, 60, 199, 99],     # centre leaves, box partly inside
                       [0.0, 40, 70, 60]])       # truncated: centre outside already
    centers = np.array([[100.0, 50], [15, 10], [175, 80], [-10, 50]])
    new_b, new_c, keep = warp_instances_2d(affine, (100, 200, 3), bboxes, centers)
    np.testing.assert_allclose(new_b[0], [80, 30, 120, 70])
    np.testing.assert_allclose(new_c[0], [100, 50])
    np.testing.assert_allclose(new_b[2], [140, 70, 200, 100])  # clipped to [0, W] x [0, H]
    np.testing.assert_allclose(new_b[3], [0, 30, 40, 70])
    np.testing.assert_array_equal(keep, [True, False, False, True])
    # without centres only vanished boxes are dropped
    _, _, keep_boxes = warp_instances_2d(affine, (100, 200), bboxes, None)
    np.testing.assert_array_equal(keep_boxes, [True, False, True, True])
    # torch in, torch out
    new_b_t, new_c_t, keep_t = warp_instances_2d(affine, (100, 200), torch.tensor(bboxes),
                                                 torch.tensor(centers))
    np.testing.assert_allclose(new_b_t.numpy(), new_b)
    np.testing.assert_array_equal(keep_t.numpy(), keep)


def test_input_frame_maps_the_cam2img_frame_to_network_input_pixels():
    """AffineResize (1600 x 900 -> 640 x 360, stride 4): T_in = D_0^-1 trans_mat is its image
    affine, original pixel p -> 0.4 p, whatever the stride of the level-0 map."""
    from mono3d_plugins.geometry.virtual_camera import input_frame
    k = 0.4 / 4
    trans_mat = np.array([[k, 0, 0], [0, k, 0], [0, 0, 1]], dtype=np.float32)
    to_input = input_frame(trans_mat, (360, 640, 3), (90, 160))
    assert to_input.dtype == np.float64
    np.testing.assert_allclose(apply_affine(to_input, np.array([[1600.0, 900.0], [800, 450]])),
                               [[640.0, 360.0], [320, 180]], rtol=1e-6)
    # a per-level list: level 0 is the frame, the other levels do not matter
    stacked = np.stack([trans_mat, np.diag([k / 2, k / 2, 1]).astype(np.float32)])
    np.testing.assert_array_equal(input_frame(stacked, (360, 640), (90, 160)), to_input)
    # without trans_mat cam2img already is in input pixels
    np.testing.assert_array_equal(input_frame(None, (360, 640), (45, 80)), np.eye(3))
