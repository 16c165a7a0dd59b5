import math

import numpy as np
import pytest
import torch
from mmdet3d.structures import CameraInstance3DBoxes

from mono3d_plugins.geometry.angles import alpha_to_yaw, wrap_to_pi, yaw_to_alpha
from mono3d_plugins.geometry.intrinsics import CameraInputError, cam2img_4x4
from mono3d_plugins.geometry.keypoint_solver import (
    DegenerateKeypointsError,
    solve_center_from_keypoints,
)
from mono3d_plugins.geometry.keypoints import box3d_keypoints, keypoint_offsets
from mono3d_plugins.geometry.projection import project_points
from tests.support.cameras import KITTI_P2_000000, KITTI_P2_000007

# KITTI 000000 P2 (3x4): the last column is (f_x t_x, f_y t_y, t_z); K of 000007.
P2 = KITTI_P2_000000
K = [row[:3] for row in KITTI_P2_000007[:3]]


def random_boxes(n, seed=0, dtype=torch.float64, z_range=(5.0, 60.0)):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.rand(*s, generator=g, dtype=dtype)
    z = z_range[0] + (z_range[1] - z_range[0]) * r(n)
    x = (r(n) - 0.5) * 0.8 * z
    y = 1.0 + r(n)
    dims = torch.stack([0.5 + 4 * r(n), 0.8 + 1.5 * r(n), 0.4 + 1.8 * r(n)], 1)
    yaw = (r(n) - 0.5) * 2 * math.pi
    return torch.cat([torch.stack([x, y, z], 1), dims, yaw[:, None]], 1)


def pad4(mat):
    out = np.eye(4)
    mat = np.asarray(mat, dtype=np.float64)
    out[:mat.shape[0], :mat.shape[1]] = mat
    return out


# ---------------------------------------------------------------- keypoints / projection
def test_box3d_keypoints_match_camera_instance_boxes():
    boxes = random_boxes(64, z_range=(2.0, 8.0)).float()
    ref = CameraInstance3DBoxes(boxes)
    kp = box3d_keypoints(boxes)
    assert kp.shape == (64, 10, 3) and kp.dtype == torch.float32
    torch.testing.assert_close(kp[:, :8], ref.corners, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(kp[:, 8], ref.gravity_center, atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(kp[:, 9], ref.bottom_center, atol=0, rtol=0)
    # the CameraInstance3DBoxes object itself and extra (velocity) columns are accepted
    torch.testing.assert_close(box3d_keypoints(ref), kp)
    torch.testing.assert_close(box3d_keypoints(torch.cat([boxes, boxes[:, :2]], 1)), kp)


def test_box3d_keypoints_contact_point_at_camera_height():
    boxes = random_boxes(5)
    kp = box3d_keypoints(boxes, camera_height=1.65)
    assert torch.equal(kp[:, 9, [0, 2]], boxes[:, [0, 2]])
    assert torch.all(kp[:, 9, 1] == 1.65)
    heights = torch.linspace(1.5, 1.9, 5, dtype=torch.float64)
    assert torch.equal(box3d_keypoints(boxes, camera_height=heights)[:, 9, 1], heights)


def test_keypoint_offsets_are_rigid():
    boxes = random_boxes(8)
    off = keypoint_offsets(boxes[:, 3:6], boxes[:, 6])
    assert torch.equal(off[:, 8], torch.zeros_like(off[:, 8]))
    # opposite corners through the centre: the box diagonal has length |(l, h, w)|
    torch.testing.assert_close((off[:, 0] - off[:, 6]).norm(dim=-1), boxes[:, 3:6].norm(dim=-1))


@pytest.mark.parametrize('cam', [K, P2, pad4(P2).tolist()])
def test_project_points_matches_numpy(cam):
    boxes = random_boxes(6)
    pts = box3d_keypoints(boxes)
    uv, depth = project_points(pts, torch.tensor(cam, dtype=torch.float64))
    proj = pad4(cam)[:3]
    hom = np.concatenate([pts.numpy(), np.ones((6, 10, 1))], -1) @ proj.T
    np.testing.assert_allclose(uv.numpy(), hom[..., :2] / hom[..., 2:], rtol=1e-12)
    np.testing.assert_allclose(depth.numpy(), hom[..., 2], rtol=1e-12)


def test_project_points_per_object_matrices_and_dtype():
    pts = box3d_keypoints(random_boxes(3)).float()
    mats = torch.stack([torch.tensor(pad4(K)), torch.tensor(pad4(P2)), torch.tensor(pad4(K))])
    uv, depth = project_points(pts, mats)
    assert uv.dtype == torch.float32 and uv.shape == (3, 10, 2) and depth.shape == (3, 10)
    uv1, _ = project_points(pts[1:2], P2)
    torch.testing.assert_close(uv[1:2], uv1)
    with pytest.raises(ValueError, match='2 cam2img matrices for 3 objects'):
        project_points(pts, mats[:2])


def test_project_points_on_camera_plane_is_finite():
    pts = torch.tensor([[[1.0, 1.0, 0.0], [1.0, 1.0, -2.0]]])
    uv, depth = project_points(pts, K)
    assert torch.isfinite(uv).all()
    assert depth.tolist() == [[0.0, -2.0]]


@pytest.mark.parametrize('bad, message', [
    (torch.zeros(2, 2), 'must be'),
    (torch.tensor([[0.0, 0, 1], [0, 700, 1], [0, 0, 1]]), 'non-positive focal'),
    (torch.tensor([[np.nan, 0, 1], [0, 700, 1], [0, 0, 1]]), 'non-finite'),
    ([[700.0, 0, 1], [0, -700, 1], [0, 0, 1]], 'non-positive focal'),
])
def test_cam2img_4x4_rejects_bad_matrices(bad, message):
    with pytest.raises(CameraInputError, match=message):
        cam2img_4x4(bad)


def test_cam2img_4x4_pads_like_mmdet3d():
    for cam in (K, P2, pad4(P2)):
        out = cam2img_4x4(torch.tensor(cam, dtype=torch.float64))
        np.testing.assert_array_equal(out[0].numpy(), pad4(cam))
        np.testing.assert_array_equal(cam2img_4x4(cam, 3)[2].numpy(), pad4(cam).astype(np.float32))


# ---------------------------------------------------------------- least-squares centre
@pytest.mark.parametrize('cam', ['K', 'P2_3x4', 'P2_4x4', 'per_object'])
def test_solve_recovers_exact_box(cam):
    boxes = random_boxes(40, seed=1)
    mats = {'K': torch.tensor(K, dtype=torch.float64),
            'P2_3x4': torch.tensor(P2, dtype=torch.float64),
            'P2_4x4': torch.tensor(pad4(P2)),
            'per_object': torch.tensor(pad4(P2))[None].repeat(40, 1, 1)}[cam]
    if cam == 'per_object':
        mats[::2, 0, 0] *= 1.3
        mats[1::3, 1, 3] = 2.0
    pts = box3d_keypoints(boxes)
    uv, _ = project_points(pts, mats)
    center = solve_center_from_keypoints(uv[:, :9], boxes[:, 3:6], boxes[:, 6], mats)
    assert center.dtype == torch.float64
    torch.testing.assert_close(center, pts[:, 8], atol=1e-5, rtol=0)
    # the 10-keypoint layout (with the contact point) is accepted; the 10th is ignored
    torch.testing.assert_close(
        solve_center_from_keypoints(uv, boxes[:, 3:6], boxes[:, 6], mats), center)


def test_solve_float32_keeps_dtype():
    boxes = random_boxes(10, seed=2).float()
    pts = box3d_keypoints(boxes)
    uv, _ = project_points(pts, P2)
    center = solve_center_from_keypoints(uv, boxes[:, 3:6], boxes[:, 6], torch.tensor(P2))
    assert center.dtype == torch.float32
    torch.testing.assert_close(center, pts[:, 8], atol=2e-3, rtol=0)


def numpy_reference(uv, dims, yaw, cam, weights=None, prior=None):
    """Per object: stacked lstsq of the 18 normalised rows (+ sqrt(lambda) prior rows)."""
    proj = pad4(cam)[:3]
    out = []
    for i in range(len(uv)):
        c, s = np.cos(yaw[i]), np.sin(yaw[i])
        rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        length, h, w = dims[i]
        offsets = [rot @ (0.5 * np.array([sx * length, sy * h, sz * w]))
                   for sx, sy, sz in [(-1, -1, -1), (-1, -1, 1), (-1, 1, 1), (-1, 1, -1),
                                      (1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1)]]
        offsets.append(np.zeros(3))
        rows, rhs, row_w = [], [], []
        for j, off in enumerate(offsets):
            oh = np.append(off, 1.0)
            for axis in (0, 1):
                m = uv[i, j, axis]
                rows.append((m * proj[2, :3] - proj[axis, :3]) / proj[axis, axis])
                rhs.append((proj[axis] @ oh - m * proj[2] @ oh) / proj[axis, axis])
                row_w.append(1.0 if weights is None else weights[i, j])
        sw = np.sqrt(np.array(row_w))
        a, b = np.array(rows) * sw[:, None], np.array(rhs) * sw
        if prior is not None:  # lambda_k (C_k - mu_k)^2 as extra rows
            lam, mu = prior[0][i], prior[1][i]
            a = np.concatenate([a, np.diag(np.sqrt(lam))])
            b = np.concatenate([b, np.sqrt(lam) * mu])
        out.append(np.linalg.lstsq(a, b, rcond=None)[0])
    return np.array(out)


def test_solve_with_noise_weights_and_ridge_matches_numpy_lstsq():
    boxes = random_boxes(12, seed=3)
    pts = box3d_keypoints(boxes)
    uv, _ = project_points(pts, P2)
    g = torch.Generator().manual_seed(4)
    uv = uv[:, :9] + 3.0 * torch.randn(uv[:, :9].shape, generator=g, dtype=torch.float64)
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    cam = torch.tensor(P2, dtype=torch.float64)

    center = solve_center_from_keypoints(uv, dims, yaw, cam)
    ref = numpy_reference(uv.numpy(), dims.numpy(), yaw.numpy(), P2)
    np.testing.assert_allclose(center.numpy(), ref, atol=1e-8)
    assert (center - pts[:, 8]).norm(dim=-1).max() > 1e-3  # the noise did something

    weights = 0.1 + torch.rand(12, 9, generator=g, dtype=torch.float64)
    center = solve_center_from_keypoints(uv, dims, yaw, cam, weights=weights)
    ref = numpy_reference(uv.numpy(), dims.numpy(), yaw.numpy(), P2, weights=weights.numpy())
    np.testing.assert_allclose(center.numpy(), ref, atol=1e-8)

    lam = torch.rand(12, 3, generator=g, dtype=torch.float64) + 0.05
    mu = pts[:, 8] + 0.5
    for lam_arg in (lam, torch.diag_embed(lam)):
        center = solve_center_from_keypoints(uv, dims, yaw, cam, ridge=(lam_arg, lam * mu))
        ref = numpy_reference(uv.numpy(), dims.numpy(), yaw.numpy(), P2,
                              prior=(lam.numpy(), mu.numpy()))
        np.testing.assert_allclose(center.numpy(), ref, atol=1e-8)


def test_ridge_diagonals_of_three_objects_are_not_one_matrix():
    # (N, 3) diagonals with N = 3 have the shape of a 3x3 matrix: told apart by ndim
    boxes = random_boxes(3, seed=10)
    uv, _ = project_points(box3d_keypoints(boxes), P2)
    uv = uv[:, :9] + 1.0
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    lam = torch.tensor([[0.0, 0.5, 0.01], [0.1, 0.2, 0.0], [0.0, 0.0, 0.3]], dtype=torch.float64)
    theta = torch.tensor([[0.0, 0.8, 0.2], [0.3, 0.2, 0.0], [0.0, 0.0, 6.0]], dtype=torch.float64)
    out = solve_center_from_keypoints(uv, dims, yaw, P2, ridge=(lam, theta))
    torch.testing.assert_close(
        out, solve_center_from_keypoints(uv, dims, yaw, P2, ridge=(torch.diag_embed(lam), theta)))
    for i in range(3):
        one = solve_center_from_keypoints(uv[i:i + 1], dims[i:i + 1], yaw[i:i + 1], P2,
                                          ridge=(lam[i], theta[i]))
        torch.testing.assert_close(out[i:i + 1], one)
    shared = solve_center_from_keypoints(uv, dims, yaw, P2, ridge=(torch.eye(3)[None], None))
    torch.testing.assert_close(
        shared, solve_center_from_keypoints(uv, dims, yaw, P2, ridge=(torch.ones(3), None)))
    with pytest.raises(ValueError, match='ridge Lambda must be'):
        solve_center_from_keypoints(uv, dims, yaw, P2, ridge=(torch.ones(3, 2), None))


def test_solve_rows_are_normalised_image_coordinates():
    from mono3d_plugins.geometry.keypoint_solver import keypoint_system
    boxes = random_boxes(2, seed=5)
    uv, _ = project_points(box3d_keypoints(boxes), K)
    a, _ = keypoint_system(uv[:, :9], boxes[:, 3:6], boxes[:, 6], K)
    fx, cx, fy, cy = K[0][0], K[0][2], K[1][1], K[1][2]
    expected_u = torch.stack([-torch.ones(2, 9), torch.zeros(2, 9), (uv[:, :9, 0] - cx) / fx], -1)
    expected_v = torch.stack([torch.zeros(2, 9), -torch.ones(2, 9), (uv[:, :9, 1] - cy) / fy], -1)
    torch.testing.assert_close(a[:, 0::2], expected_u.double())
    torch.testing.assert_close(a[:, 1::2], expected_v.double())


def test_solve_gradcheck():
    boxes = random_boxes(2, seed=6)
    uv, _ = project_points(box3d_keypoints(boxes), P2)
    uv = (uv[:, :9] + 0.5).requires_grad_()
    dims = boxes[:, 3:6].clone().requires_grad_()
    yaw = boxes[:, 6].clone().requires_grad_()
    theta = torch.tensor([[0.0, 0.3, 0.1], [0.0, 0.2, 0.05]], dtype=torch.float64,
                         requires_grad=True)
    lam = torch.tensor([[0.0, 0.5, 0.01], [0.0, 0.2, 0.002]], dtype=torch.float64)
    fn = lambda a, b, c, t: solve_center_from_keypoints(a, b, c, P2, ridge=(lam, t))
    assert torch.autograd.gradcheck(fn, (uv, dims, yaw, theta))


def test_solve_degenerate_input_raises_or_gives_explicit_nan():
    boxes = random_boxes(3, seed=7)
    uv, _ = project_points(box3d_keypoints(boxes), P2)
    uv = uv[:, :9].clone()
    uv[1] = torch.tensor([700.0, 250.0], dtype=torch.float64)  # all 9 keypoints at one pixel
    dims, yaw = boxes[:, 3:6], boxes[:, 6]
    with pytest.raises(DegenerateKeypointsError, match=r'1 of 3 objects .* indices \[1\]'):
        solve_center_from_keypoints(uv, dims, yaw, P2)
    center = solve_center_from_keypoints(uv, dims, yaw, P2, on_degenerate='nan')
    assert torch.isnan(center[1]).all() and torch.isfinite(center[[0, 2]]).all()
    good = solve_center_from_keypoints(uv[[0, 2]], dims[[0, 2]], yaw[[0, 2]], P2)
    torch.testing.assert_close(center[[0, 2]], good)
    # zero weights and non-finite keypoints
    weights = torch.ones(3, 9, dtype=torch.float64)
    weights[2] = 0
    with pytest.raises(DegenerateKeypointsError, match=r'indices \[1, 2\]'):
        solve_center_from_keypoints(uv, dims, yaw, P2, weights=weights)
    uv[0, 3, 0] = float('nan')
    with pytest.raises(DegenerateKeypointsError, match=r'non-finite input: \[0\]'):
        solve_center_from_keypoints(uv, dims, yaw, P2)
    # the 'nan' rows carry no gradient into the others
    uv.requires_grad_()
    out = solve_center_from_keypoints(uv, dims, yaw, P2, on_degenerate='nan')
    out[2].sum().backward()
    assert torch.isfinite(uv.grad).all()


def test_solve_box_behind_camera_is_returned_not_nan():
    # documented: the linear system does not see the sign of the depth
    boxes = torch.tensor([[2.0, 1.5, -12.0, 3.9, 1.5, 1.6, 0.4]], dtype=torch.float64)
    pts = box3d_keypoints(boxes)
    uv, depth = project_points(pts, P2)
    assert (depth < 0).all()
    center = solve_center_from_keypoints(uv, boxes[:, 3:6], boxes[:, 6], P2)
    torch.testing.assert_close(center, pts[:, 8], atol=1e-5, rtol=0)


def test_solve_shape_errors():
    uv = torch.zeros(2, 9, 2)
    with pytest.raises(ValueError, match=r'2 objects of keypoints but dims \(3, 3\)'):
        solve_center_from_keypoints(uv, torch.ones(3, 3), torch.zeros(2), K)
    with pytest.raises(ValueError, match=r'keypoints_2d must be \(N, 9, 2\)'):
        solve_center_from_keypoints(torch.zeros(2, 8, 2), torch.ones(2, 3), torch.zeros(2), K)
    with pytest.raises(ValueError, match=r'weights must be \(2, 9\)'):
        solve_center_from_keypoints(uv, torch.ones(2, 3), torch.zeros(2), K,
                                    weights=torch.ones(2, 18))
    assert solve_center_from_keypoints(torch.zeros(0, 9, 2), torch.ones(0, 3), torch.zeros(0),
                                       K).shape == (0, 3)


# ---------------------------------------------------------------- rotation
def test_alpha_to_yaw_is_exact_ray_angle_without_translation():
    boxes = random_boxes(50, seed=8)
    center = box3d_keypoints(boxes)[:, 8]
    uv, _ = project_points(center[:, None], K)
    alpha = (torch.rand(50, dtype=torch.float64) - 0.5) * 2 * math.pi
    yaw = alpha_to_yaw(alpha, uv[:, 0, 0], K)
    ray = torch.atan2(center[:, 0], center[:, 2])
    torch.testing.assert_close(yaw, wrap_to_pi(alpha + ray), atol=1e-9, rtol=0)
    torch.testing.assert_close(yaw_to_alpha(yaw, uv[:, 0, 0], K), alpha, atol=1e-9, rtol=0)


def test_alpha_to_yaw_with_translation_column():
    boxes = random_boxes(50, seed=9, z_range=(2.0, 60.0))
    center = box3d_keypoints(boxes)[:, 8]
    uv, _ = project_points(center[:, None], P2)
    alpha = torch.zeros(50, dtype=torch.float64)
    ray = torch.atan2(center[:, 0], center[:, 2])
    approx = alpha_to_yaw(alpha, uv[:, 0, 0], P2)
    # the column moves the ray origin to (-d, ., -P23), d = (P03 - c_x P23) / f_x ~ 6 cm
    # (KITTI P2): |error| <= |(x + d) / (z + P23) - x / z| <= (|d| + |x / z| P23) / (z + P23)
    d, e = (P2[0][3] - P2[0][2] * P2[2][3]) / P2[0][0], P2[2][3]
    x, z = center[:, 0], center[:, 2]
    assert ((approx - ray).abs() <= (abs(d) + (x / z).abs() * e) / (z + e) + 1e-12).all()
    assert (approx - ray).abs().max() > 1e-4
    exact = alpha_to_yaw(alpha, uv[:, 0, 0], P2, depth=center[:, 2])
    torch.testing.assert_close(exact, ray, atol=1e-9, rtol=0)
    per_object = torch.tensor(pad4(P2))[None].expand(50, 4, 4)
    torch.testing.assert_close(alpha_to_yaw(alpha, uv[:, 0, 0], per_object), approx)


def test_wrap_to_pi_range():
    angles = torch.tensor([-math.pi, math.pi, 3 * math.pi, -3 * math.pi - 1e-3, 0.5, 7.0])
    out = wrap_to_pi(angles)
    assert ((out >= -math.pi) & (out < math.pi)).all()
    torch.testing.assert_close(torch.cos(out), torch.cos(angles))
    assert out[1].item() == pytest.approx(-math.pi)


def test_kitti_label_alpha_matches_ray_of_reference_frame(upstream_testdata):
    import mmengine
    path = upstream_testdata / 'kitti' / 'kitti_infos_train.pkl'
    if not path.exists():
        pytest.skip(f'{path} absent')
    info = mmengine.load(str(path))['data_list'][0]
    inst = info['instances'][0]
    box = torch.tensor([inst['bbox_3d']], dtype=torch.float64)
    center = box3d_keypoints(box)[:, 8]
    cam = info['images']['CAM2']['cam2img']
    u = project_points(center[:, None], cam)[0][:, 0, 0]
    alpha = yaw_to_alpha(box[:, 6], u, cam, depth=center[:, 2])
    assert alpha.item() == pytest.approx(inst['alpha'], abs=0.01)  # labels have 2 decimals


def test_gravity_and_bottom_centre_are_one_shift_matching_mmdet3d():
    from mono3d_plugins.geometry.keypoints import (
        CENTER_INDEX,
        bottom_to_gravity_center,
        gravity_to_bottom_center,
    )
    boxes = random_boxes(6, seed=11, dtype=torch.float32)  # mmdet3d boxes are float32
    gravity = bottom_to_gravity_center(boxes[:, :3], boxes[:, 3:6])
    assert torch.equal(gravity, CameraInstance3DBoxes(boxes).gravity_center)
    torch.testing.assert_close(box3d_keypoints(boxes)[:, CENTER_INDEX], gravity)
    torch.testing.assert_close(gravity_to_bottom_center(gravity, boxes[:, 3:6]), boxes[:, :3])
