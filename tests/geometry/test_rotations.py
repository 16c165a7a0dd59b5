"""ApolloCar3D rotations: the official Euler convention, quaternion round trips, distances."""
import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from mono3d_plugins.geometry.rotations import (
    euler_to_matrix,
    euler_to_quaternion,
    matrix_to_euler,
    matrix_to_quaternion,
    pose_vertices,
    quaternion_to_euler,
    quaternion_to_matrix,
    rotation_distance_deg,
)


def random_euler(n, seed=0):
    """(n, 3) float64 [roll, pitch, yaw]: roll, yaw in (-pi, pi), pitch in (-pi/2, pi/2)."""
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1
    return u * torch.tensor([math.pi, math.pi / 2 * 0.999, math.pi], dtype=torch.float64)


def elementary(axis, a):
    c, s = math.cos(a), math.sin(a)
    return {'x': np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            'y': np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            'z': np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def test_euler_to_matrix_is_rz_ry_rx():
    euler = random_euler(20)
    got = euler_to_matrix(euler).numpy()
    for e, r in zip(euler.tolist(), got):
        want = elementary('z', e[2]) @ elementary('y', e[1]) @ elementary('x', e[0])
        np.testing.assert_allclose(r, want, atol=1e-14)


def test_known_rotations_move_axes():
    half = math.pi / 2
    x, y, z = torch.eye(3, dtype=torch.float64)
    cases = [((0, 0, half), x, y), ((0, half, 0), z, x), ((half, 0, 0), y, z),
             ((0, 0, math.pi), x, -x)]
    for euler, v, want in cases:
        r = euler_to_matrix(torch.tensor(euler, dtype=torch.float64))
        torch.testing.assert_close(r @ v, want, atol=1e-15, rtol=0)


def test_matrix_orthonormal_and_batched():
    euler = random_euler(24).reshape(2, 3, 4, 3)
    r = euler_to_matrix(euler)
    assert r.shape == (2, 3, 4, 3, 3)
    eye = torch.eye(3, dtype=torch.float64).expand_as(r)
    torch.testing.assert_close(r.transpose(-1, -2) @ r, eye, atol=1e-14, rtol=0)
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(2, 3, 4, dtype=torch.float64))


def test_euler_round_trip():
    euler = random_euler(200, seed=1)
    torch.testing.assert_close(matrix_to_euler(euler_to_matrix(euler)), euler,
                               atol=1e-12, rtol=0)


def test_gimbal_lock_gives_zero_yaw_and_same_matrix():
    euler = torch.tensor([[0.3, math.pi / 2, 0.7], [-1.2, -math.pi / 2, 2.0]],
                         dtype=torch.float64)
    r = euler_to_matrix(euler)
    back = matrix_to_euler(r)
    assert torch.all(back[:, 2] == 0)
    torch.testing.assert_close(euler_to_matrix(back), r, atol=1e-12, rtol=0)


def test_quaternion_matches_scipy_intrinsic_zyx():
    euler = random_euler(50, seed=2)
    want = Rotation.from_euler('ZYX', euler.numpy()[:, ::-1]).as_quat()[:, [3, 0, 1, 2]]
    got = euler_to_quaternion(euler).numpy()
    # q and -q are one rotation
    sign = np.sign((got * want).sum(-1, keepdims=True))
    np.testing.assert_allclose(got, sign * want, atol=1e-14)
    np.testing.assert_allclose(euler_to_matrix(euler).numpy(),
                               Rotation.from_quat(want[:, [1, 2, 3, 0]]).as_matrix(), atol=1e-14)


def test_quaternion_matrix_round_trips():
    euler = random_euler(100, seed=3)
    q = euler_to_quaternion(euler)
    r = euler_to_matrix(euler)
    torch.testing.assert_close(quaternion_to_matrix(q), r, atol=1e-14, rtol=0)
    q_back = matrix_to_quaternion(r)
    assert torch.all(q_back[:, 0] >= 0)
    torch.testing.assert_close(q_back, q * torch.sign(q[:, :1]), atol=1e-13, rtol=0)
    torch.testing.assert_close(quaternion_to_euler(q), euler, atol=1e-12, rtol=0)
    # any non-zero norm gives the same matrix
    torch.testing.assert_close(quaternion_to_matrix(-3.0 * q), r, atol=1e-14, rtol=0)


@pytest.mark.parametrize('diag', [(1, -1, -1), (-1, 1, -1), (-1, -1, 1)])
def test_matrix_to_quaternion_half_turns(diag):
    """180 deg rotations (w = 0) are where the naive trace formula breaks."""
    r = torch.diag(torch.tensor(diag, dtype=torch.float64))
    q = matrix_to_quaternion(r)
    want = torch.zeros(4, dtype=torch.float64)
    want[1 + diag.index(1)] = 1.0
    torch.testing.assert_close(q.abs(), want, atol=1e-15, rtol=0)
    torch.testing.assert_close(quaternion_to_matrix(q), r, atol=1e-15, rtol=0)


def test_rotation_distance_is_relative_angle():
    e1, e2 = random_euler(30, seed=4), random_euler(30, seed=5)
    r1, r2 = euler_to_matrix(e1), euler_to_matrix(e2)
    rel = r1.transpose(-1, -2) @ r2
    cos = ((rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    want = torch.rad2deg(torch.acos(cos))
    got = rotation_distance_deg(euler_to_quaternion(e1), euler_to_quaternion(e2))
    torch.testing.assert_close(got, want, atol=1e-9, rtol=0)


def test_rotation_distance_known_cases():
    q = euler_to_quaternion(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, math.radians(30)],
                                          [math.radians(50), 0.0, 0.0]], dtype=torch.float64))
    d = rotation_distance_deg(q[:, None], q[None])
    assert d.shape == (3, 3)
    want = torch.tensor([[0.0, 30.0, 50.0], [30.0, 0.0, 0.0], [50.0, 0.0, 0.0]],
                        dtype=torch.float64)
    # roll 50 vs yaw 30: the angle of R_x(50)^T R_z(30)
    rel = euler_to_matrix(torch.tensor([-math.radians(50), 0, 0], dtype=torch.float64)) @ \
        euler_to_matrix(torch.tensor([0, 0, math.radians(30)], dtype=torch.float64))
    want[1, 2] = want[2, 1] = math.degrees(math.acos((rel.trace().item() - 1) / 2))
    torch.testing.assert_close(d, want, atol=1e-6, rtol=0)
    # q and -q, and an unnormalised quaternion, are the same rotation (exactly 0, never NaN)
    assert rotation_distance_deg(q[1], -2.0 * q[1]).item() == 0.0
    assert rotation_distance_deg(q[1].float(), q[1].float()).item() == 0.0


def test_rotation_distance_matches_official_formula_float32():
    """The official evaluator's float32 path: 2 acos(|1 - |q1 - q2|^2 / 2|) * 180 / pi."""
    e1 = random_euler(40, seed=6).float()
    e2 = (e1 + 0.05 * random_euler(40, seed=7).float())
    q1, q2 = euler_to_quaternion(e1).numpy(), euler_to_quaternion(e2).numpy()
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    q2 = q2 / np.linalg.norm(q2, axis=1, keepdims=True)
    want = 2 * np.arccos(np.abs(1 - np.square(q1 - q2).sum(1) / 2)) * 180 / np.pi
    got = rotation_distance_deg(torch.from_numpy(q1), torch.from_numpy(q2)).numpy()
    np.testing.assert_allclose(got, want, atol=1e-3)


def test_gradcheck():
    e = random_euler(4, seed=8).requires_grad_()
    assert torch.autograd.gradcheck(euler_to_matrix, (e,))
    assert torch.autograd.gradcheck(euler_to_quaternion, (e,))
    rot = euler_to_matrix(e).detach().requires_grad_()
    assert torch.autograd.gradcheck(matrix_to_euler, (rot,))
    q = euler_to_quaternion(e).detach().requires_grad_()
    assert torch.autograd.gradcheck(quaternion_to_matrix, (q,))
    assert torch.autograd.gradcheck(matrix_to_quaternion, (rot,))
    q2 = euler_to_quaternion(random_euler(4, seed=9)).requires_grad_()
    assert torch.autograd.gradcheck(rotation_distance_deg, (q, q2))


def test_rotation_gradient_reaches_euler_angles():
    """The 3D spatial loss needs d(R v)/d(euler) != 0 (BAAM's R carried no gradient)."""
    e = torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64, requires_grad=True)
    v = torch.tensor([[1.0, 2.0, 0.5]], dtype=torch.float64)
    (v @ euler_to_matrix(e).T).sum().backward()
    assert e.grad is not None and torch.all(e.grad.abs() > 1e-3)


def test_shape_errors_name_the_function():
    with pytest.raises(ValueError, match='euler_to_matrix'):
        euler_to_matrix(torch.zeros(2, 4))
    with pytest.raises(ValueError, match='matrix_to_quaternion'):
        matrix_to_quaternion(torch.zeros(3, 4))
    with pytest.raises(ValueError, match='rotation_distance_deg'):
        rotation_distance_deg(torch.zeros(3), torch.zeros(4))


def test_pose_vertices_batched_matches_loop():
    euler = random_euler(3, seed=10)
    t = torch.tensor([[1.0, 2.0, 10.0], [0.0, 1.5, 20.0], [-3.0, 1.0, 5.0]], dtype=torch.float64)
    v = torch.randn(3, 7, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    got = pose_vertices(v, euler, t)
    for i in range(3):
        torch.testing.assert_close(got[i], (euler_to_matrix(euler[i]) @ v[i].T).T + t[i])
