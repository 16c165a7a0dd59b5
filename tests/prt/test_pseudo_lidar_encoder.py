"""PseudoLidarPatchEncoder: patches against the analytic back-projection (Eq. 3), masking."""
import math

import pytest
import torch

from mono3d_plugins.geometry import depth_to_points
from mono3d_plugins.prt.pseudo_lidar_encoder import (
    PseudoLidarPatchEncoder,
    masked_max_pool,
    sample_box_patches,
)

K = torch.tensor([[50.0, 0.0, 30.5], [0.0, 55.0, 20.3], [0.0, 0.0, 1.0]], dtype=torch.float64)
H, W = 40, 60


def plane_depth(normal, offset, height=H, width=W, cam2img=K):
    """Depth at the pixel centres of the plane ``normal . X = offset`` (camera frame)."""
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float64) + 0.5,
                          torch.arange(width, dtype=torch.float64) + 0.5, indexing='ij')
    rays = torch.stack([(u - cam2img[0, 2]) / cam2img[0, 0], (v - cam2img[1, 2]) / cam2img[1, 1],
                        torch.ones_like(u)], -1)
    return offset / (rays @ torch.as_tensor(normal, dtype=torch.float64))


def cell_centres(box, grid):
    gh, gw = grid
    u = box[0] + (torch.arange(gw, dtype=torch.float64) + 0.5) * (box[2] - box[0]) / gw
    v = box[1] + (torch.arange(gh, dtype=torch.float64) + 0.5) * (box[3] - box[1]) / gh
    return torch.meshgrid(v, u, indexing='ij')[::-1]


def encoder(**kwargs):
    torch.manual_seed(0)
    kwargs.setdefault('channels', (8, 16))
    kwargs.setdefault('grid_size', (8, 8))
    return PseudoLidarPatchEncoder(**kwargs).double().eval()


def test_fronto_parallel_plane_patch_is_the_analytic_back_projection():
    depth = torch.full((1, H, W), 12.5, dtype=torch.float64)
    box = torch.tensor([[10.2, 5.3, 30.7, 25.9]], dtype=torch.float64)
    patch = encoder(foreground_margin=None).patches(depth, K, box, torch.zeros(1, dtype=torch.long))
    u, v = cell_centres(box[0], (8, 8))
    expected = torch.stack([(u - K[0, 2]) * 12.5 / K[0, 0], (v - K[1, 2]) * 12.5 / K[1, 1],
                            torch.full_like(u, 12.5)])
    assert patch.valid.all() and patch.foreground.all()
    torch.testing.assert_close(patch.points[0], expected, rtol=0, atol=1e-9)


def test_tilted_plane_nearest_cells_are_exact_pixel_back_projections():
    normal, offset = torch.tensor([0.1, 0.9, 0.3], dtype=torch.float64), 3.0
    depth = plane_depth(normal, offset)[None]
    box = torch.tensor([[3.3, 24.1, 51.7, 39.2]], dtype=torch.float64)   # ground below horizon
    patch = encoder(sampling='nearest', foreground_margin=None).patches(
        depth, K, box, torch.zeros(1, dtype=torch.long))
    u, v = cell_centres(box[0], (8, 8))
    pu, pv = torch.floor(u) + 0.5, torch.floor(v) + 0.5                  # the pixel each reads
    z = depth[0, pv.long(), pu.long()]
    expected = torch.stack([(pu - K[0, 2]) * z / K[0, 0], (pv - K[1, 2]) * z / K[1, 1], z])
    assert patch.valid.all()
    torch.testing.assert_close(patch.points[0], expected, rtol=1e-12, atol=1e-12)
    on_plane = torch.einsum('c,chw->hw', normal, patch.points[0])
    torch.testing.assert_close(on_plane, torch.full_like(on_plane, offset))


def test_box_in_front_of_background_foreground_and_centroid():
    depth = torch.full((1, H, W), 30.0, dtype=torch.float64)
    depth[0, 10:30, 20:40] = 10.0                                       # a fronto-parallel box face
    box = torch.tensor([[15.0, 10.0, 45.0, 30.0]], dtype=torch.float64)
    enc = encoder(sampling='nearest', grid_size=(20, 30))
    patch = enc.patches(depth, K, box, torch.zeros(1, dtype=torch.long))
    # one cell per pixel: columns 5..24 are the face (z = 10), the rest background
    face = torch.zeros(20, 30, dtype=torch.bool)
    face[:, 5:25] = True
    assert torch.equal(patch.foreground[0], face)                       # mean 16.7 + 0.5 m
    u, v = cell_centres(box[0], (20, 30))
    centroid = torch.tensor([((u[face] - K[0, 2]) * 10 / K[0, 0]).mean(),
                             ((v[face] - K[1, 2]) * 10 / K[1, 1]).mean(), 10.0],
                            dtype=torch.float64)
    torch.testing.assert_close(patch.centroid()[0], centroid)


def test_masked_max_pool_ignores_masked_cells_exactly():
    torch.manual_seed(1)
    feats = torch.randn(3, 5, 4, 4, requires_grad=True)
    mask = torch.rand(3, 4, 4) > 0.5
    mask[2] = False
    poisoned = torch.where(mask[:, None], feats, torch.full_like(feats, 1e9))
    out = masked_max_pool(poisoned, mask)
    reference = torch.stack([feats[0].flatten(1)[:, mask[0].flatten()].amax(1),
                             feats[1].flatten(1)[:, mask[1].flatten()].amax(1),
                             torch.zeros(5)])
    assert torch.equal(out, reference)
    out.sum().backward()
    assert torch.all(feats.grad[~mask[:, None].expand_as(feats)] == 0)


@pytest.mark.parametrize('encoder_type', ['patch', 'point_set'])
def test_invalid_depth_values_never_change_the_feature(encoder_type):
    """NaN / inf / zero / negative depth are invalid: whatever the invalid value, the same
    feature, finite, and the same as a map whose invalid pixels hold garbage positives that
    the mask excludes."""
    base = plane_depth(torch.tensor([0.1, 0.0, 1.0], dtype=torch.float64), 15.0)
    hole = torch.zeros(H, W, dtype=torch.bool)
    hole[12:18, 14:26] = True
    box = torch.tensor([[8.0, 6.0, 40.0, 30.0]], dtype=torch.float64)
    enc = encoder(encoder_type=encoder_type, sampling='nearest')
    feats = []
    for bad in (float('nan'), float('inf'), -float('inf'), 0.0, -4.0):
        depth = torch.where(hole, torch.full_like(base, bad), base)[None]
        feat, patch = enc(depth, K, box, torch.zeros(1, dtype=torch.long))
        assert torch.isfinite(feat).all() and torch.isfinite(patch.points).all()
        assert not patch.valid.all() and patch.valid.any()
        feats.append(feat)
    for feat in feats[1:]:
        assert torch.equal(feat, feats[0])


def test_all_invalid_patch_is_empty_zero_and_keeps_finite_gradients():
    depth = torch.full((1, H, W), float('nan'), dtype=torch.float64, requires_grad=True)
    enc = encoder()
    feat, patch = enc(depth, K, torch.tensor([[5.0, 5.0, 25.0, 25.0]], dtype=torch.float64),
                      torch.zeros(1, dtype=torch.long))
    assert patch.empty.all() and torch.equal(feat, torch.zeros_like(feat))
    torch.testing.assert_close(patch.centroid(), torch.zeros(1, 3, dtype=torch.float64))
    feat.sum().backward()
    assert torch.isfinite(depth.grad).all()


def test_boxes_outside_the_image_zero_area_and_non_finite():
    depth = torch.full((2, H, W), 20.0, dtype=torch.float64)
    depth[1] = 40.0
    boxes = torch.tensor([[70.0, 5.0, 90.0, 25.0],          # fully right of the image
                          [10.0, 10.0, 10.0, 30.0],         # zero width
                          [float('nan'), 0.0, 5.0, 5.0],    # non-finite corner
                          [-20.0, 10.0, 20.0, 20.0],        # left half outside
                          [10.0, 10.0, 20.0, 20.0]], dtype=torch.float64)   # inside, image 1
    batch_idx = torch.tensor([0, 0, 0, 0, 1])
    feat, patch = encoder()(depth, K, boxes, batch_idx)
    assert torch.isfinite(feat).all()
    assert patch.empty[:3].all() and not patch.valid[:3].any()
    assert torch.equal(feat[:3], torch.zeros_like(feat[:3]))
    # half outside: the 4 left columns of 8 sample u < 0 and are invalid, the rest valid
    assert not patch.valid[3, :, :4].any() and patch.valid[3, :, 4:].all()
    # each box reads its own image
    assert torch.all(patch.points[4, 2] == 40.0) and torch.all(patch.points[3, 2][:, 4:] == 20.0)


def test_bilinear_cells_renormalise_over_valid_neighbours():
    """A cell straddling a hole edge averages only its valid neighbours (no pull to 0)."""
    depth = torch.full((4, 4), 8.0, dtype=torch.float64)
    depth[:, 2:] = float('nan')
    points, valid = depth_to_points(depth, K)
    # one cell centred at u = 1.8: 70 % of its bilinear weight on the valid column 1
    box = torch.tensor([[0.8, 1.0, 2.8, 3.0]], dtype=torch.float64)
    cells, cell_valid = sample_box_patches(points[None], valid[None], box,
                                           torch.zeros(1, dtype=torch.long), grid_size=(1, 1))
    assert cell_valid.all()
    assert math.isclose(cells[0, 2, 0, 0].item(), 8.0, rel_tol=1e-12)
    # at u = 2.2 only 30 % is valid: the cell is invalid (min_valid_weight 0.5)
    _, cell_valid = sample_box_patches(points[None], valid[None],
                                       torch.tensor([[1.2, 1.0, 3.2, 3.0]], dtype=torch.float64),
                                       torch.zeros(1, dtype=torch.long), grid_size=(1, 1))
    assert not cell_valid.any()


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match='encoder_type'):
        PseudoLidarPatchEncoder(encoder_type='voxel')
    with pytest.raises(ValueError, match='sampling'):
        PseudoLidarPatchEncoder(sampling='cubic')
    enc = encoder()
    depth = torch.ones(1, H, W, dtype=torch.float64)
    with pytest.raises(ValueError, match=r'boxes must be \(K, 4\)'):
        enc(depth, K, torch.ones(2, 5, dtype=torch.float64), torch.zeros(2, dtype=torch.long))
    with pytest.raises(ValueError, match='batch_idx must lie'):
        enc(depth, K, torch.ones(1, 4, dtype=torch.float64), torch.ones(1, dtype=torch.long))
