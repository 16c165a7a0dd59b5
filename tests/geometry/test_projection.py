"""The camera floor's projection: identities, the pixel-centre convention, batching."""
import numpy as np
import pytest
import torch

from mono3d_plugins.geometry import (
    CameraInputError,
    depth_to_points,
    pixel_centers,
    pixels_to_points,
    points_to_pixels,
    project_points,
    to_4x4,
)

# KITTI 000000 P2 (3x4): the last column is (f_x t_x, f_y t_y, t_z).
P2 = [[707.0493, 0.0, 604.0814, 45.75831],
      [0.0, 707.0493, 180.5066, -0.3454157],
      [0.0, 0.0, 1.0, 0.004981016]]
K = [[721.5377, 0.0, 609.5593], [0.0, 721.5377, 172.854], [0.0, 0.0, 1.0]]


def random_points(shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    xy = (torch.rand(*shape, 2, generator=g, dtype=torch.float64) - 0.5) * 20
    z = 2 + 60 * torch.rand(*shape, 1, generator=g, dtype=torch.float64)
    return torch.cat([xy, z], -1)


def random_depth(batch, height, width, seed=0):
    g = torch.Generator().manual_seed(seed)
    return 1 + 70 * torch.rand(batch, height, width, generator=g, dtype=torch.float64)


@pytest.mark.parametrize('cam', [K, P2, to_4x4(P2).tolist()], ids=['K', 'P2 3x4', 'P2 4x4'])
def test_depth_to_points_then_points_to_pixels_is_the_pixel_centre_grid(cam):
    depth = random_depth(2, 5, 7)
    points, valid = depth_to_points(depth, cam)
    assert points.shape == (2, 5, 7, 3) and valid.all()
    uv, w = points_to_pixels(points, cam)
    grid = pixel_centers(5, 7, dtype=torch.float64)
    torch.testing.assert_close(uv, grid.expand(2, 5, 7, 2), atol=1e-9, rtol=0)
    torch.testing.assert_close(w, depth, atol=1e-12, rtol=1e-12)


def test_pixel_centres_are_at_i_plus_half():
    """The 0.5 px case: the centre of pixel 0 is u = 0.5, so a camera whose principal point is
    (0.5, 0.5) sees the centre of pixel (0, 0) straight ahead, and the image of width W spans
    [0, W] (the principal point W / 2 is the border between the two middle columns)."""
    grid = pixel_centers(2, 3)
    assert grid[0, 0].tolist() == [0.5, 0.5] and grid[1, 2].tolist() == [2.5, 1.5]
    cam = [[100.0, 0.0, 0.5], [0.0, 100.0, 0.5], [0.0, 0.0, 1.0]]
    points, _ = depth_to_points(torch.full((1, 1), 8.0, dtype=torch.float64), cam)
    torch.testing.assert_close(points[0, 0], torch.tensor([0.0, 0.0, 8.0], dtype=torch.float64),
                               atol=1e-12, rtol=0)
    # width 4, principal point 2: columns 1 and 2 are mirror images about the optical axis
    cam = [[100.0, 0.0, 2.0], [0.0, 100.0, 0.5], [0.0, 0.0, 1.0]]
    points, _ = depth_to_points(torch.full((1, 4), 10.0, dtype=torch.float64), cam)
    torch.testing.assert_close(points[0, :, 0], torch.tensor([-0.15, -0.05, 0.05, 0.15],
                                                             dtype=torch.float64))


def test_flipped_map_with_flipped_camera_mirrors_the_points():
    """mmdet3d's flip maps c_x -> W - c_x; with centres at i + 0.5 the flipped map's column
    W - 1 - i is then exactly the mirror of column i (with integer centres it would be off
    by one pixel)."""
    depth = random_depth(1, 4, 9, seed=3)
    width = depth.shape[-1]
    flipped_cam = np.array(K)
    flipped_cam[0, 2] = width - flipped_cam[0, 2]
    points, _ = depth_to_points(depth, K)
    mirrored, _ = depth_to_points(depth.flip(-1), flipped_cam)
    expected = points.flip(2) * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(mirrored, expected, atol=1e-12, rtol=0)


@pytest.mark.parametrize('cam', [K, P2], ids=['K', 'P2'])
def test_pixels_to_points_inverts_points_to_pixels(cam):
    points = random_points((3, 11), seed=1)
    uv, w = points_to_pixels(points, cam)
    torch.testing.assert_close(pixels_to_points(uv, w, cam), points, atol=1e-10, rtol=0)
    # and the other way round
    g = torch.Generator().manual_seed(2)
    uv = torch.rand(3, 11, 2, generator=g, dtype=torch.float64) * torch.tensor([1242.0, 375.0])
    w = 1 + 50 * torch.rand(3, 11, generator=g, dtype=torch.float64)
    uv2, w2 = points_to_pixels(pixels_to_points(uv, w, cam), cam)
    torch.testing.assert_close(uv2, uv, atol=1e-9, rtol=0)
    torch.testing.assert_close(w2, w, atol=1e-12, rtol=0)


def test_3x3_3x4_4x4_forms_agree():
    points = random_points((4, 6), seed=4)
    forms = [K, [row + [0.0] for row in K], to_4x4(K), torch.tensor(K, dtype=torch.float64)]
    uvs = [points_to_pixels(points, cam) for cam in forms]
    for uv, w in uvs[1:]:
        assert torch.equal(uv, uvs[0][0]) and torch.equal(w, uvs[0][1])
    depth = random_depth(2, 3, 4, seed=5)
    backs = [depth_to_points(depth, cam)[0] for cam in forms]
    for back in backs[1:]:
        torch.testing.assert_close(back, backs[0], atol=1e-12, rtol=0)


def test_batched_cameras_equal_per_item():
    cams = torch.stack([torch.tensor(to_4x4(K)), torch.tensor(to_4x4(P2))])
    points = random_points((2, 5, 3), seed=6)
    uv, w = points_to_pixels(points, cams)
    depth = random_depth(2, 3, 4, seed=7)
    back, _ = depth_to_points(depth, cams)
    for i in range(2):
        uv_i, w_i = points_to_pixels(points[i], cams[i])
        assert torch.equal(uv[i], uv_i) and torch.equal(w[i], w_i)
        torch.testing.assert_close(back[i], depth_to_points(depth[i], cams[i])[0],
                                   atol=1e-12, rtol=0)
    # project_points is the (N, P, 3) form with one camera per row
    uv_n, w_n = project_points(points.reshape(2, 15, 3), cams)
    assert torch.equal(uv_n.reshape(uv.shape), uv) and torch.equal(w_n.reshape(w.shape), w)
    with pytest.raises(ValueError, match='2 cam2img matrices for points of shape'):
        points_to_pixels(points[:1], cams)


def test_invalid_depths_are_masked_with_finite_points():
    depth = torch.tensor([[[5.0, 0.0], [-1.0, float('nan')], [float('inf'), 2.0]]],
                         requires_grad=True)
    points, valid = depth_to_points(depth, K)
    assert valid.tolist() == [[[True, False], [False, False], [False, True]]]
    assert torch.isfinite(points).all() and (points[~valid] == 0).all()
    points.sum().backward()
    assert torch.isfinite(depth.grad).all() and (depth.grad[~valid] == 0).all()
    assert depth.grad[valid].ne(0).all()


def test_bad_camera_names_the_caller():
    with pytest.raises(CameraInputError, match='non-positive focal'):
        depth_to_points(torch.ones(1, 2, 2), [[0.0, 0, 1], [0, 1, 1], [0, 0, 1]])
    with pytest.raises(ValueError, match=r'depth must be \(B, H, W\)'):
        depth_to_points(torch.ones(2), K)
