"""ops.backproject_views against a per-voxel loop, and per view against upstream's single-view
path (mmdet3d ``point_sample`` as ``ImVoxelNet.extract_feat`` calls it)."""
import math

import numpy as np
import pytest
import torch
from mmdet3d.models.layers.fusion_layers.point_fusion import point_sample

from mono3d_plugins.geometry import CameraInputError
from mono3d_plugins.ops import (
    backproject_views,
    check_projections,
    check_view_shapes,
    per_view,
)
from tests.support.imvoxelgnet_models import depth_camera

PAD = (24, 32)  # (H, W) of the input images
FEAT = (6, 8)  # stride-4 feature maps
CAMERA = dict(fx=20.0, fy=20.0, cx=16.0, cy=12.0)


def tiny_volume():
    """5 x 4 x 3 voxel centres around 1-3 m ahead of the first camera (depth frame)."""
    xs, ys, zs = torch.linspace(-1.13, 1.27, 5), torch.linspace(0.23, 2.61, 4), torch.linspace(
        -0.57, 0.61, 3)
    grid = torch.stack(torch.meshgrid(xs, ys, zs, indexing='ij'), -1)
    return grid.reshape(-1, 3)


def three_views():
    """A front view, a turned one, and one looking back (most voxels behind it)."""
    mats = [depth_camera(**CAMERA), depth_camera(**CAMERA, yaw=0.5, position=(0.5, -0.2, 0.1)),
            depth_camera(**CAMERA, yaw=math.pi, position=(0.0, 1.0, 0.0))]
    return torch.tensor(np.stack(mats), dtype=torch.float32)


def reference_loop(features, points, projections, scale=None, crop=None, flip=None,
                   img_shape=PAD, mode='nearest', mask_behind_camera=True):
    """Voxel by voxel, view by view, in float64: project, mask, sample, average.

    Returns (volume (C, P), count (P,), ambiguous (P,) bool: a nearest-mode coordinate within
    1e-3 of a rounding boundary in some view, where float32 may round the other way)."""
    num_views, channels, h, w = features.shape
    feats = features.double()
    volume = torch.zeros(channels, len(points), dtype=torch.float64)
    count = torch.zeros(len(points), dtype=torch.float64)
    ambiguous = torch.zeros(len(points), dtype=torch.bool)
    for p, point in enumerate(points.double()):
        total = torch.zeros(channels, dtype=torch.float64)
        for t in range(num_views):
            q = projections[t].double() @ torch.cat([point, point.new_ones(1)])
            depth = float(q[2])
            if mask_behind_camera and depth <= 0:
                continue
            u, v = float(q[0]) / depth, float(q[1]) / depth
            if scale is not None:
                u, v = u * float(scale[t][0]), v * float(scale[t][1])
            if crop is not None:
                u, v = u - float(crop[t][0]), v - float(crop[t][1])
            if flip is not None and flip[t]:
                u = img_shape[1] - u
            ix, iy = u / PAD[1] * (w - 1), v / PAD[0] * (h - 1)  # align_corners=True
            if mode == 'nearest':
                if min(abs(ix - math.floor(ix) - 0.5), abs(iy - math.floor(iy) - 0.5)) < 1e-3:
                    ambiguous[p] = True
                jx, jy = round(ix), round(iy)
                if 0 <= jx < w and 0 <= jy < h:
                    total += feats[t, :, jy, jx]
                    count[p] += 1
                continue
            x0, y0 = math.floor(ix), math.floor(iy)
            sample, weight_in = torch.zeros(channels, dtype=torch.float64), 0.0
            for yy, wy in ((y0, y0 + 1 - iy), (y0 + 1, iy - y0)):
                for xx, wx in ((x0, x0 + 1 - ix), (x0 + 1, ix - x0)):
                    if 0 <= xx < w and 0 <= yy < h and wx * wy > 0:
                        sample += wx * wy * feats[t, :, yy, xx]
                        weight_in += wx * wy
            if weight_in > 0:
                total += sample
                count[p] += 1
        volume[:, p] = total / max(count[p], 1.0)
    return volume, count, ambiguous


def augmentation():
    scale = torch.tensor([[1.0, 1.0], [0.9, 1.1], [1.2, 0.8]])
    crop = torch.tensor([[0.0, 0.0], [2.0, -1.0], [-3.0, 1.5]])
    flip = torch.tensor([False, True, False])
    return scale, crop, flip


@pytest.mark.parametrize('mode', ['nearest', 'bilinear'])
def test_equals_a_per_voxel_loop(mode):
    features = torch.randn(3, 4, *FEAT)
    points, projections = tiny_volume(), three_views()
    scale, crop, flip = augmentation()
    volume, count = backproject_views(features, points, projections, PAD, img_shape=PAD,
                                      scale_factors=scale, crop_offsets=crop, flips=flip,
                                      mode=mode)
    ref, ref_count, ambiguous = reference_loop(features, points, projections, scale, crop, flip,
                                               mode=mode)
    keep = ~ambiguous
    assert keep.sum() >= 0.9 * len(points)
    # every case occurs: voxels seen by 0, 1, 2 and 3 views
    assert set(ref_count[keep].long().tolist()) == {0, 1, 2, 3}
    assert torch.equal(count[keep].double(), ref_count[keep])
    torch.testing.assert_close(volume[:, keep].double(), ref[:, keep], rtol=1e-5, atol=1e-5)


def upstream_single_view(features, points, projection, scale, crop, flip):
    """mmdet3d's point_sample exactly as ImVoxelNet.extract_feat calls it: (C, P)."""
    meta = dict(img_shape=PAD)
    return point_sample(meta, img_features=features[None], points=points, proj_mat=projection,
                        coord_type='DEPTH', img_scale_factor=scale, img_crop_offset=crop,
                        img_flip=flip, img_pad_shape=PAD, img_shape=PAD, aligned=False).t()


def test_each_view_equals_upstream_single_view_path_bit_for_bit():
    features = torch.randn(3, 5, *FEAT)
    points, projections = tiny_volume(), three_views()
    scale, crop, flip = augmentation()
    for t in range(3):
        upstream = upstream_single_view(features[t], points, projections[t], scale[t], crop[t],
                                        bool(flip[t]))
        volume, count = backproject_views(
            features[t:t + 1], points, projections[t:t + 1], PAD, img_shape=PAD,
            scale_factors=scale[t:t + 1], crop_offsets=crop[t:t + 1], flips=flip[t:t + 1],
            mask_behind_camera=False)
        assert torch.equal(volume, upstream)
        assert torch.equal(count > 0, ~(upstream == 0).all(0))  # upstream's valid_preds
        # the frustum mask differs exactly where a voxel behind the camera lands in the image
        masked, _ = backproject_views(
            features[t:t + 1], points, projections[t:t + 1], PAD, img_shape=PAD,
            scale_factors=scale[t:t + 1], crop_offsets=crop[t:t + 1], flips=flip[t:t + 1])
        behind = (projections[t] @ torch.cat([points, torch.ones(len(points), 1)], 1).t())[2] <= 0
        assert torch.equal(masked[:, ~behind], upstream[:, ~behind])
        assert (masked[:, behind] == 0).all()
    # the backward view sees voxels behind it in the mirror: upstream samples them
    behind = (projections[2] @ torch.cat([points, torch.ones(len(points), 1)], 1).t())[2] <= 0
    mirrored = upstream_single_view(features[2], points, projections[2], scale[2], crop[2], False)
    assert (mirrored[:, behind] != 0).any(0).sum() > 0


@pytest.mark.parametrize('copies', [2, 3, 4])
def test_copies_of_one_view_average_to_that_view(copies):
    features = torch.randn(1, 4, *FEAT)
    points, projections = tiny_volume(), three_views()[:1]
    single, single_count = backproject_views(features, points, projections, PAD)
    volume, count = backproject_views(features.expand(copies, -1, -1, -1), points,
                                      projections.expand(copies, 4, 4), PAD)
    assert torch.equal(count, single_count * copies)
    if copies in (2, 4):  # x + x (+ x + x) and / 2, / 4 are exact
        assert torch.equal(volume, single)
    torch.testing.assert_close(volume, single, rtol=1e-6, atol=1e-7)


def test_chunks_give_the_same_mean_for_many_views():
    """50 views in chunks of 1 (the memory-aware path) = all at once."""
    generator = torch.Generator().manual_seed(1)
    features = torch.randn(50, 4, *FEAT, generator=generator)
    yaws = torch.linspace(-0.8, 0.8, 50)
    projections = torch.tensor(np.stack([depth_camera(**CAMERA, yaw=float(y)) for y in yaws]),
                               dtype=torch.float32)
    points = tiny_volume()
    whole, whole_count = backproject_views(features, points, projections, PAD,
                                           max_chunk_numel=10**9)
    chunked, chunked_count = backproject_views(features, points, projections, PAD,
                                               max_chunk_numel=1)
    assert torch.equal(whole_count, chunked_count) and whole_count.max() > 10
    torch.testing.assert_close(chunked, whole, rtol=1e-5, atol=1e-6)


def test_views_that_miss_the_volume_give_zeros_not_nan():
    features = torch.randn(2, 4, *FEAT, requires_grad=True)
    points = tiny_volume()
    away = torch.tensor(np.stack([depth_camera(**CAMERA, yaw=math.pi, position=(0, -1, 0))] * 2),
                        dtype=torch.float32)
    volume, count = backproject_views(features, points, away, PAD)
    assert (count == 0).all() and (volume == 0).all()
    # a voxel exactly on a camera's plane (depth 0): masked, no inf / NaN anywhere
    on_plane = torch.tensor([[0.3, -0.5, 0.0]])  # the camera sits at y = -0.5
    front = torch.tensor(depth_camera(**CAMERA), dtype=torch.float32)[None]
    for mask in (True, False):
        volume, count = backproject_views(features[:1], on_plane, front, PAD,
                                          mask_behind_camera=mask)
        assert torch.isfinite(volume).all() and count.item() == 0
    volume, _ = backproject_views(features, points, three_views()[:2], PAD)
    volume.sum().backward()
    assert torch.isfinite(features.grad).all() and features.grad.abs().sum() > 0


def test_projection_checks_name_the_sample_and_view():
    good = depth_camera(**CAMERA)
    assert check_projections(good[:3, :3], 1).shape == (1, 4, 4)  # a 3x3 is padded
    assert check_projections([good, good], 2).shape == (2, 4, 4)
    with pytest.raises(CameraInputError, match='s7: key depth2img is missing'):
        check_projections(None, 2, 's7')
    with pytest.raises(CameraInputError, match=r'missing for views \[1\]'):
        check_projections([good, None], 2, 's7')
    with pytest.raises(CameraInputError, match='has 2 matrices for 3 views'):
        check_projections([good, good], 3, 's7')
    singular = good.copy()
    singular[:3, 2] = 0
    with pytest.raises(CameraInputError, match=r'depth2img\[1\] has a singular 3x3 block'):
        check_projections([good, singular], 2, 's7')
    nan = good.copy()
    nan[0, 0] = np.nan
    with pytest.raises(CameraInputError, match=r'lidar2img\[0\] has non-finite'):
        check_projections([nan], 1, 's7', key='lidar2img')
    assert check_view_shapes([(480, 640, 3), (480, 640)]) == (480, 640)
    with pytest.raises(CameraInputError, match='different sizes'):
        check_view_shapes([(480, 640), (240, 320)], 's7')


def test_per_view_values():
    assert per_view(None, 3, 2, 's', 'k') is None
    np.testing.assert_array_equal(per_view((0.5, 0.25, 0.5, 0.25), 3, 2, 's', 'k'),
                                  [[0.5, 0.25]] * 3)
    np.testing.assert_array_equal(per_view([True, False], 2, 1, 's', 'flip'), [[1.0], [0.0]])
    with pytest.raises(CameraInputError, match='scale_factor has 2 entries for 3 views'):
        per_view([(1, 1), (2, 2)], 3, 2, 's', 'scale_factor')


def test_a_per_view_transform_runs_inside_the_chunks():
    """transform=f per chunk = f applied to all maps first (the detector's expansion)."""
    features = torch.randn(6, 4, *FEAT)
    projections = torch.tensor(np.stack([depth_camera(**CAMERA, yaw=y)
                                         for y in np.linspace(-0.5, 0.5, 6)]),
                               dtype=torch.float32)
    points = tiny_volume()
    calls = []

    def smooth(chunk):
        calls.append(len(chunk))
        return torch.nn.functional.avg_pool2d(chunk, 3, stride=1, padding=1)

    inside, count = backproject_views(features, points, projections, PAD, transform=smooth,
                                      max_chunk_numel=2 * 4 * len(points))
    first, first_count = backproject_views(smooth(features), points, projections, PAD)
    assert calls == [2, 2, 2, 6] and torch.equal(count, first_count)
    torch.testing.assert_close(inside, first, rtol=1e-6, atol=1e-6)
