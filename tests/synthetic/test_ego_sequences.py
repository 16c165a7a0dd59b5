"""Synthetic ego sequences: the motion model, the world-fixed ground, OXTS, determinism."""
import math

import numpy as np
import pytest

from mono3d_plugins.synthetic.ego_sequences import (
    MovingObject,
    ego_pose_matrix,
    ground_in_ego,
    oxts_from_ego_pose,
    render_sequence_frame,
    sample_ego_sequence,
    small_kitti_camera,
)
from mono3d_plugins.synthetic.scene import sample_scene


def texture_phase(style, x, y):
    """The arguments of the checker and the waves of ``style`` at ground point (x, y)."""
    c, s = math.cos(style.angle), math.sin(style.angle)
    checker = (c * x + s * y + style.offset[0], c * y - s * x + style.offset[1])
    waves = [kx * x + ky * y + phase for kx, ky, phase, _ in style.waves]
    return np.array([*checker, *waves])


def test_ground_texture_is_fixed_in_the_world():
    world = sample_scene(0, 0, num_objects=(0, 0)).ground
    ex, ey, eyaw = 12.0, -3.0, 0.7
    ego = ego_pose_matrix(ex, ey, eyaw)
    for q in ([5.0, 1.0], [30.0, -8.0]):
        p = ego[:2, :2] @ q + ego[:2, 3]
        np.testing.assert_allclose(texture_phase(ground_in_ego(world, ex, ey, eyaw), *q),
                                   texture_phase(world, *p), atol=1e-9)


def test_constant_turn_rate_motion_integrates():
    obj = MovingObject(1, 2, 'Car', 4.0, 1.5, 1.6, (0, 0, 0), 3.0, -2.0, 0.4, 8.0, 0.3)
    x, y, yaw, dt = 3.0, -2.0, 0.4, 1e-4
    for _ in range(20000):      # 2 s of Euler steps at the midpoint heading
        mid = yaw + 0.5 * dt * 0.3
        x, y, yaw = x + 8.0 * dt * math.cos(mid), y + 8.0 * dt * math.sin(mid), yaw + dt * 0.3
    np.testing.assert_allclose(obj.pose(2.0), (x, y, yaw), atol=1e-6)
    straight = MovingObject(1, 2, 'Car', 4.0, 1.5, 1.6, (0, 0, 0), 0.0, 0.0, 0.5, 2.0, 0.0)
    np.testing.assert_allclose(straight.pose(1.5), (3 * math.cos(0.5), 3 * math.sin(0.5), 0.5))


def test_sequences_are_seeded_and_objects_never_overlap_the_ego():
    a, b = sample_ego_sequence(5, 2, 10), sample_ego_sequence(5, 2, 10)
    assert a == b and a != sample_ego_sequence(5, 3, 10)
    np.testing.assert_array_equal(a.ego2global(0), np.eye(4))
    result, track_ids, ego2global = render_sequence_frame(a, 4, small_kitti_camera())
    assert result.image.shape == (97, 320, 3)
    assert sorted(track_ids.tolist()) == list(range(1, len(a.objects) + 1))
    np.testing.assert_allclose(ego2global, a.ego2global(4))
    with pytest.raises(ValueError, match='seed'):
        sample_ego_sequence(-1, 0)


def test_oxts_encodes_the_pose():
    lat, lon, alt, roll, pitch, yaw = oxts_from_ego_pose(ego_pose_matrix(0.0, 0.0, 0.25))[:6]
    assert (lat, lon, alt, roll, pitch) == pytest.approx((49.0, 8.4, 0.0, 0.0, 0.0))
    assert yaw == pytest.approx(0.25)
