"""PRTFusionHead: ego-motion compensation (Eq. 6), masked missing frames, gradients per mode."""
import math

import pytest
import torch

from mono3d_plugins.geometry import invert_pose, transform_points
from mono3d_plugins.prt.prt_fusion_head import (
    MODES,
    PRTFusionHead,
    TrackletBatch,
    ego_motion_compensation,
)

K = torch.tensor([[60.0, 0.0, 40.3], [0.0, 60.0, 24.6], [0.0, 0.0, 1.0]], dtype=torch.float64)
H, W = 48, 80
STRIDE = 8
ROI = dict(type='mmdet.SingleRoIExtractor',
           roi_layer=dict(type='RoIAlign', output_size=3, sampling_ratio=2, aligned=True),
           out_channels=4, featmap_strides=[STRIDE])


def yaw_pose(yaw: float, forward: float, lateral: float = 0.0) -> torch.Tensor:
    """Camera-to-global pose of a camera turned by ``yaw`` about its y axis, at
    ``(lateral, 0, forward)`` in the global (= first camera) frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return torch.tensor([[c, 0, s, lateral], [0, 1, 0, 0], [-s, 0, c, forward], [0, 0, 0, 1]],
                        dtype=torch.float64)


def plane_depth(normal, offset, cam2img=K, height=H, width=W):
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float64) + 0.5,
                          torch.arange(width, dtype=torch.float64) + 0.5, indexing='ij')
    rays = torch.stack([(u - cam2img[0, 2]) / cam2img[0, 0], (v - cam2img[1, 2]) / cam2img[1, 1],
                        torch.ones_like(u)], -1)
    return offset / (rays @ normal)


def head(mode='prt', n=1, **kwargs):
    torch.manual_seed(0)
    encoder = dict(type='PseudoLidarPatchEncoder', grid_size=(6, 6), channels=(8, 16))
    encoder.update(kwargs.pop('encoder', {}))
    module = PRTFusionHead(mode=mode, num_prev_frames=n, pl_encoder=encoder, roi_extractor=ROI,
                           rgb_channels=16, temporal_channels=16, fused_channels=16, **kwargs)
    module.init_weights()
    return module.double()


def random_tracklets(k=3, t=4, batch=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    depth = 5 + 20 * torch.rand(batch, t, H, W, generator=g, dtype=torch.float64)
    poses = torch.stack([torch.stack([yaw_pose(0.05 * j * (b + 1), -1.5 * j) for j in range(t)])
                         for b in range(batch)])
    corner = torch.rand(k, t, 2, generator=g, dtype=torch.float64) * torch.tensor([50.0, 25.0])
    size = 8 + 12 * torch.rand(k, t, 2, generator=g, dtype=torch.float64)
    return TrackletBatch(depth=depth, cam2img=K.expand(batch, t, 3, 3).clone(),
                         cam2global=poses, boxes=torch.cat([corner, corner + size], -1),
                         box_valid=torch.ones(k, t, dtype=torch.bool),
                         batch_idx=torch.arange(k) % batch)


def feats_for(batch=2, seed=1):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(batch, 4, H // STRIDE, W // STRIDE, generator=g, dtype=torch.float64,
                        requires_grad=True)]


def test_compensation_maps_static_points_of_a_moving_camera_onto_the_current_frame():
    """A hand-made camera moving forward and turning: the static world points seen in
    frame t-j and moved by H_t^-1 H_{t-j} coincide with the same points seen at t."""
    poses = torch.stack([yaw_pose(0.0, 0.0), yaw_pose(-0.04, -1.2, 0.1),
                         yaw_pose(-0.1, -2.5, 0.3)])[None]          # frames t, t-1, t-2
    world = torch.tensor([[2.0, 0.5, 15.0], [-3.0, 1.0, 22.0], [0.5, -0.4, 9.0]],
                         dtype=torch.float64)
    seen = transform_points(invert_pose(poses[0])[:, None], world[None])    # (T, N, 3)
    moved = transform_points(ego_motion_compensation(poses)[0][:, None], seen)
    for j in range(3):
        torch.testing.assert_close(moved[j], seen[0], rtol=0, atol=1e-12)
    torch.testing.assert_close(ego_motion_compensation(poses)[0, 0],
                               torch.eye(4, dtype=torch.float64))


def test_compensated_patches_of_a_static_wall_lie_on_the_current_wall():
    """End to end through the depth maps: a static wall rendered by the moving camera in three
    frames; every compensated patch point lies on the wall as seen from frame t."""
    normal_w, offset_w = torch.tensor([0.2, 0.0, 1.0], dtype=torch.float64), 20.0   # global
    poses = torch.stack([yaw_pose(0.0, 0.0), yaw_pose(0.05, -2.0, 0.4),
                         yaw_pose(0.12, -4.0, 0.9)])
    depths = []
    for pose in poses:      # the plane n.X = c in each camera: n_c = R^T n, c_c = c - n . t
        rot, trans = pose[:3, :3], pose[:3, 3]
        depths.append(plane_depth(rot.T @ normal_w, offset_w - normal_w @ trans))
    tracklets = TrackletBatch(depth=torch.stack(depths)[None], cam2img=K.expand(1, 3, 3, 3),
                              cam2global=poses[None],
                              boxes=torch.tensor([[[20.0, 10.0, 50.0, 40.0]] * 3],
                                                 dtype=torch.float64),
                              box_valid=torch.ones(1, 3, dtype=torch.bool),
                              batch_idx=torch.zeros(1, dtype=torch.long))
    patch, present = head('t', 2, encoder=dict(sampling='nearest', foreground_margin=None)
                          ).compensated_patches(tracklets)
    assert present.all() and patch.valid.all()
    points = patch.points.flatten(2).transpose(1, 2)                # (T, G, 3) in frame t
    on_wall = points @ normal_w                                     # frame t = global here
    torch.testing.assert_close(on_wall, torch.full_like(on_wall, offset_w), rtol=0, atol=1e-9)
    # without compensation the earlier frames' points are off the wall
    raw = head('t', 2, encoder=dict(sampling='nearest', foreground_margin=None)).pl_encoder
    raw_patch = raw.patches(tracklets.depth[0], K, tracklets.boxes[0], torch.arange(3))
    off = raw_patch.points[1:].flatten(2).transpose(1, 2) @ normal_w - offset_w
    assert off.abs().min() > 0.5


@pytest.mark.parametrize('mode', ['t', 'prt'])
@pytest.mark.parametrize('training', [False, True])
def test_missing_previous_frames_change_nothing_against_the_current_frame_alone(mode, training):
    module = head(mode, 3).train(training)
    nn_init = torch.nn.init
    nn_init.normal_(module.output.weight, std=0.5)
    nn_init.normal_(module.frame_embedding.weight, std=0.5)
    full = random_tracklets(t=4)
    feats = feats_for()
    current = full.frames(1)                                       # n = 0 input
    missing = TrackletBatch(full.depth, full.cam2img, full.cam2global, full.boxes,
                            torch.tensor([[True, False, False, False]] * 3), full.batch_idx)
    out_current = module(feats, current)
    out_missing = module(feats, missing)
    assert torch.equal(out_current['depth'], out_missing['depth'])
    assert torch.equal(out_current['log_sigma'], out_missing['log_sigma'])
    # ... and a present previous frame does change the result (the test can fail)
    out_full = module(feats, full)
    assert not torch.allclose(out_full['depth'], out_current['depth'])


def test_track_start_with_an_empty_current_patch_uses_the_previous_frame_reference():
    module = head('t', 1)
    tracklets = random_tracklets(k=1, t=2, batch=1)
    tracklets.depth[0, 0] = float('nan')                            # no depth at frame t
    out = module(None, tracklets)
    assert out['has_patch'].all() and torch.isfinite(out['depth']).all()
    tracklets.depth[0, 1] = 0.0                                     # none at all: the prior
    out = module(None, tracklets)
    assert not out['has_patch'].any()
    torch.testing.assert_close(out['depth'], torch.full_like(out['depth'], 28.01))


def test_initial_depth_is_the_reference_centroid_or_the_prior():
    tracklets = random_tracklets(k=3, t=1)
    pl = head('pl', 0)
    patch = pl.pl_encoder.patches(tracklets.depth[:, 0], K, tracklets.boxes[:, 0],
                                  tracklets.batch_idx)
    torch.testing.assert_close(pl(None, tracklets)['depth'], patch.centroid()[:, 2])
    rgb = head('rgb', 0)
    torch.testing.assert_close(rgb(feats_for(), tracklets)['depth'],
                               torch.full((3, ), 28.01, dtype=torch.float64))


@pytest.mark.parametrize('mode', MODES)
def test_gradients_reach_every_branch(mode):
    n = 2 if mode in ('t', 'prt') else 0
    module = head(mode, n, box_geometry=mode == 'rgb')
    torch.nn.init.normal_(module.output.weight, std=0.5)
    feats = feats_for()
    losses = module.loss(feats, random_tracklets(t=n + 1),
                         torch.tensor([10.0, 20.0, 15.0], dtype=torch.float64))
    assert torch.isfinite(losses['loss_depth'])
    losses['loss_depth'].backward()
    for name, param in module.named_parameters():
        if name.endswith('num_batches_tracked'):
            continue
        assert param.grad is not None and param.grad.abs().sum() > 0, name
    if mode in ('rgb', 'pr', 'prt'):
        assert feats[0].grad.abs().sum() > 0
    if mode in ('t', 'prt'):                            # every frame's embedding is used
        assert (module.frame_embedding.weight.grad.abs().sum(1) > 0).all()


def test_loss_leaves_out_invalid_ground_truth():
    module = head('pl', 0)
    tracklets = random_tracklets(t=1)
    gt = torch.tensor([10.0, float('nan'), -1.0], dtype=torch.float64)
    losses = module.loss(None, tracklets, gt)
    depth = module(None, tracklets)['depth']
    torch.testing.assert_close(losses['loss_depth'], (depth[0] - 10.0).abs())   # sigma = 1
    assert losses['num_objects'] == 1


def test_bad_configs_raise():
    with pytest.raises(ValueError, match='num_prev_frames'):
        head('t', 0)
    with pytest.raises(ValueError, match='num_prev_frames'):
        head('pr', 1)
    with pytest.raises(ValueError, match='mode'):
        head('rgbd', 0)
    with pytest.raises(ValueError, match='needs image features'):
        head('pr', 0)(None, random_tracklets(t=1))
    with pytest.raises(ValueError, match='boxes must be'):
        bad = random_tracklets(t=2)
        bad.boxes = bad.boxes[:, :1]
        head('t', 1)(None, bad)


def test_compensation_does_not_depend_on_where_the_global_origin_is():
    """H_t^-1 H_{t-j} cancels the global translation (Waymo's poses are ~1e4 m from the
    origin): the model keeps the poses in float64 for this."""
    poses = torch.stack([yaw_pose(0.0, 0.0), yaw_pose(-0.04, -1.2, 0.1)])[None]
    far = poses.clone()
    far[..., :3, 3] += torch.tensor([5e4, 12.0, -3e4], dtype=torch.float64)
    torch.testing.assert_close(ego_motion_compensation(far), ego_motion_compensation(poses),
                               rtol=0, atol=1e-9)
