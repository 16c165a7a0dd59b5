"""Renderer geometry checked against an independent ray caster and closed forms."""
import dataclasses
import math

import numpy as np
import pytest

from mono3d_plugins.synthetic import CameraSpec, Object3D, render, sample_scene, scene_from_objects
from mono3d_plugins.synthetic.render import OCCLUSION_BINS
from mono3d_plugins.synthetic.scene import front_color


def raycast(scene, camera, rows, cols):
    """Camera z of the nearest box hit and its id (0: none) for pixel centres ``(rows, cols)``.

    Slab test of every pixel ray against every box in the box's local frame,
    independent of the rasteriser.
    """
    rays = np.stack([(cols - camera.cx) / camera.fx, (rows - camera.cy) / camera.fy,
                     np.ones(len(rows))], axis=1) @ camera.cam2ego[:3, :3].T
    origin = camera.cam2ego[:3, 3]
    best = np.full(len(rows), np.inf)
    ids = np.zeros(len(rows), np.int64)
    for i, obj in enumerate(scene.objects):
        if ((camera.ego2cam[:3, :3] @ obj.corners().T)[2] + camera.ego2cam[2, 3] <= 0).all():
            continue  # behind the camera
        c, s = math.cos(obj.yaw), math.sin(obj.yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        o = rot.T @ (origin - [obj.x, obj.y, 0.0])
        d = rays @ rot
        lo = np.array([-obj.l / 2, -obj.w / 2, 0.0])
        hi = np.array([obj.l / 2, obj.w / 2, obj.h])
        with np.errstate(divide='ignore', invalid='ignore'):
            t1, t2 = (lo - o) / d, (hi - o) / d
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < best)
        best[hit], ids[hit] = t_near[hit], i + 1
    return best, ids


@pytest.fixture(scope='module')
def rendered(scenes, small_cameras):
    """``[(scene, camera, RenderResult)]`` for 4 frames x 3 small cameras."""
    return [(scene, cam, render(scene, cam, return_masks=True))
            for scene in scenes for cam in small_cameras.values()]


def _annotated(rendered):
    return [(scene, cam, res, v) for scene, cam, res in rendered for v in res.views if v.visible]


def test_enough_objects_are_seen(rendered):
    views = [v for *_, v in _annotated(rendered)]
    assert len(views) >= 30
    assert sum(v.occlusion == 0 and v.truncated == 0 for v in views) >= 10
    assert {0, 1, 2} <= {v.occluded for v in views}


def _on_boundary(mask, rows, cols):
    """Whether each pixel ``(rows, cols)`` has an 8-neighbour with another id."""
    pad = np.pad(mask, 1, mode='edge')
    h, w = mask.shape
    edge = np.zeros(mask.shape, dtype=bool)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            edge |= pad[dr:dr + h, dc:dc + w] != mask
    return edge[rows, cols]


def test_image_depth_and_mask_agree_with_ray_casting(rendered):
    for scene, cam, res in rendered:
        # every object pixel and every 3rd other one
        rows, cols = np.nonzero((res.mask > 0) | (np.arange(res.mask.size) % 3 == 0).reshape(
            res.mask.shape))
        z, ids = raycast(scene, cam, rows, cols)
        agree = ids == res.mask[rows, cols]
        # cv2.fillConvexPoly also paints pixels its edges touch: disagreements
        # are confined to silhouette boundaries
        assert agree.mean() > 0.97, (scene.frame, cam.name)
        assert _on_boundary(res.mask, rows[~agree], cols[~agree]).all(), (scene.frame, cam.name)
        obj = agree & (ids > 0)
        assert obj.sum() > 100
        np.testing.assert_allclose(res.depth[rows[obj], cols[obj]], z[obj], rtol=1e-4)
        assert res.image.shape == (cam.height, cam.width, 3) and res.image.dtype == np.uint8


def test_ground_depth_is_the_ground_plane_formula(rendered):
    for _, cam, res in rendered:
        rows, cols = np.nonzero(res.mask == 0)
        ground = rows > cam.cy
        expected = cam.fy * cam.mount_height / (rows[ground] - cam.cy)
        np.testing.assert_allclose(res.depth[rows[ground], cols[ground]], expected, rtol=1e-5)
        assert np.all(res.depth[rows[~ground], cols[~ground]] == 0)  # sky


def test_center_2d_lies_in_the_box_and_on_the_object(rendered):
    for _, cam, res, v in _annotated(rendered):
        x1, y1, x2, y2 = v.bbox
        u, vv = v.center_2d
        ux1, uy1, ux2, uy2 = v.bbox_unclipped
        assert ux1 <= u <= ux2 and uy1 <= vv <= uy2
        if 0 <= u <= cam.width - 1 and 0 <= vv <= cam.height - 1:
            assert x1 <= u <= x2 and y1 <= vv <= y2
        if v.occlusion == 0 and v.truncated == 0:
            assert res.mask[int(round(vv)), int(round(u))] == v.index + 1


def test_bbox_is_the_mask_extent_for_unoccluded_objects(rendered):
    checked = 0
    for _, _, res, v in _annotated(rendered):
        if v.occlusion > 0:
            continue
        rows, cols = np.nonzero(res.mask == v.index + 1)
        np.testing.assert_allclose(v.bbox, [cols.min(), rows.min(), cols.max(), rows.max()],
                                   atol=1.5)
        checked += 1
    assert checked >= 10


def test_occlusion_and_truncation_are_the_documented_fractions(rendered):
    for _, cam, res, v in _annotated(rendered):
        assert v.visible_px == int((res.mask == v.index + 1).sum())
        assert v.occlusion == pytest.approx(1 - v.visible_px / v.silhouette_px)
        assert v.occluded == int(np.searchsorted(OCCLUSION_BINS, v.occlusion, side='right'))
        raw = v.bbox_unclipped
        inside = (np.clip(raw[2], 0, cam.width - 1) - np.clip(raw[0], 0, cam.width - 1)) * (
            np.clip(raw[3], 0, cam.height - 1) - np.clip(raw[1], 0, cam.height - 1))
        assert v.truncated == pytest.approx(1 - inside / ((raw[2] - raw[0]) * (raw[3] - raw[1])))


def test_objects_behind_hidden_or_tiny_are_not_annotated(rendered):
    behind = hidden = 0
    for scene, cam, res in rendered:
        for v in res.views:
            corners = scene.objects[v.index].corners() @ cam.ego2cam[:3, :3].T
            if (corners[:, 2] + cam.ego2cam[2, 3] < 0).all():
                behind += 1
                assert not v.visible and v.visible_px == 0
            if v.silhouette_px > 0 and v.visible_px == 0:
                hidden += 1
                assert not v.visible
            if v.visible:
                assert v.depth > 0 and v.visible_px >= 4
                assert min(v.bbox[2] - v.bbox[0], v.bbox[3] - v.bbox[1]) >= 4
    assert behind > 0 and hidden > 0


def test_corners_of_the_camera_box_bound_the_2d_box(rendered):
    import torch
    from mmdet3d.structures import CameraInstance3DBoxes, points_cam2img

    for _, cam, _, v in _annotated(rendered):
        if v.truncated > 0:
            continue
        boxes = CameraInstance3DBoxes(torch.tensor([v.bbox_3d], dtype=torch.float32))
        pix = points_cam2img(boxes.corners[0],
                             torch.tensor(cam.cam2img, dtype=torch.float32)).numpy()
        np.testing.assert_allclose(v.bbox, [*pix.min(0), *pix.max(0)], atol=2e-3)
        gravity = boxes.gravity_center[0].numpy()
        np.testing.assert_allclose(gravity, v.center_3d, atol=1e-5)
        assert v.depth == pytest.approx(gravity[2])


def test_two_cameras_see_the_same_box(scenes, small_cameras):
    kitti, front, rear = (small_cameras[k] for k in ('kitti', 'nus_front', 'nus_rear'))
    shared = 0
    for scene in scenes:
        a, b, r = (render(scene, c).views for c in (kitti, front, rear))
        for va, vb, vr in zip(a, b, r):
            # same 3D box, the camera heights shift y by their difference
            np.testing.assert_allclose(vb.bbox_3d[[0, 2, 3, 4, 5, 6]],
                                       va.bbox_3d[[0, 2, 3, 4, 5, 6]], atol=1e-9)
            assert vb.bbox_3d[1] - va.bbox_3d[1] == pytest.approx(
                front.mount_height - kitti.mount_height)
            shared += va.visible and vb.visible
            # the rear camera looks the other way: x and z flip, ry turns by pi
            np.testing.assert_allclose(vr.bbox_3d[[0, 2]], -va.bbox_3d[[0, 2]], atol=1e-9)
            assert math.cos(vr.bbox_3d[6] - va.bbox_3d[6]) == pytest.approx(-1)
    assert shared >= 5


def test_boxes_across_the_near_plane_render_sanely():
    cam = CameraSpec('tiny', 160, 160, 160, 48, 320, 96, 1.5)
    # a bus beside the camera reaching from 3 m behind to 9 m ahead, and a car in front
    bus = Object3D(3, 'bus', 3.0, 3.0, 12.0, 3.4, 2.6, 0.0, (240, 210, 40))
    car = Object3D(0, 'car', 12.0, -1.0, 4.5, 1.6, 1.9, 0.3, (200, 40, 40))
    behind = Object3D(0, 'car', -10.0, 0.0, 4.5, 1.6, 1.9, 0.0, (200, 40, 40))
    scene = scene_from_objects([bus, car, behind], taxonomy='nuscenes')
    res = render(scene, cam, return_masks=True)
    vbus, vcar, vbehind = res.views
    assert vbus.visible and vcar.visible and not vbehind.visible
    assert np.isfinite(res.depth).all() and (res.depth >= 0).all()
    # the bus is on the ego's left and runs out of the image's left edge
    assert vbus.truncated > 0.5 and vbus.bbox[0] == 0 and vbus.bbox[2] < cam.cx
    rows, cols = np.nonzero(res.mask >= 0)
    z, ids = raycast(scene, cam, rows, cols)
    agree = ids == res.mask[rows, cols]
    assert _on_boundary(res.mask, rows[~agree], cols[~agree]).all()
    obj = agree & (ids > 0)
    np.testing.assert_allclose(res.depth[rows[obj], cols[obj]], z[obj], rtol=1e-4)


def test_nearer_object_hides_the_farther_one():
    cam = CameraSpec('tiny', 160, 160, 160, 48, 320, 96, 1.5)
    near = Object3D(0, 'car', 8.0, 0.0, 4.0, 1.6, 1.8, 0.0, (200, 40, 40))
    behind = Object3D(0, 'car', 20.0, 0.0, 4.0, 1.5, 1.8, 0.0, (200, 40, 40))
    half = Object3D(0, 'car', 20.0, 3.0, 4.0, 1.5, 1.8, 0.0, (200, 40, 40))
    v_near, v_behind = render(scene_from_objects([near, behind]), cam).views
    assert v_near.occluded == 0 and not v_behind.visible  # fully hidden
    v_near, v_half = render(scene_from_objects([near, half]), cam).views
    assert v_half.visible and v_half.occluded in (1, 2) and 0 < v_half.occlusion < 1


def test_pitched_camera_ground_and_boxes(scenes):
    cam = CameraSpec('pitched', 200, 200, 160, 48, 320, 96, 1.6, yaw_deg=20.0, pitch_deg=4.0)
    scene = scenes[1]
    res = render(scene, cam, return_masks=True)
    rows, cols = np.nonzero(res.mask >= 0)
    z, ids = raycast(scene, cam, rows, cols)
    agree = ids == res.mask[rows, cols]
    assert _on_boundary(res.mask, rows[~agree], cols[~agree]).all()
    obj = agree & (ids > 0)
    np.testing.assert_allclose(res.depth[rows[obj], cols[obj]], z[obj], rtol=1e-4)
    # ground: camera z of the ray's hit with z = 0, horizon tan(pitch) * fy above cy
    ground = agree & (ids == 0)
    rays = np.stack([(cols - cam.cx) / cam.fx, (rows - cam.cy) / cam.fy,
                     np.ones(len(rows))], axis=1) @ cam.cam2ego[:3, :3].T
    down = rows > cam.cy - cam.fy * math.tan(math.radians(cam.pitch_deg))
    np.testing.assert_array_equal(rays[:, 2] < 0, down)
    g = ground & down
    np.testing.assert_allclose(res.depth[rows[g], cols[g]], cam.mount_height / -rays[g, 2],
                               rtol=1e-5)
    assert np.all(res.depth[rows[ground & ~down], cols[ground & ~down]] == 0)


def test_box_convention_is_the_upstream_kitti_one(upstream_testdata, scenes, small_cameras):
    """Upstream: ``bbox_3d`` is bottom centre, (l, h, w), ry; ``center_2d`` the gravity centre."""
    import pickle

    import torch
    from mmdet3d.structures import CameraInstance3DBoxes, points_cam2img

    with open(upstream_testdata / 'kitti' / 'kitti_infos_train.pkl', 'rb') as f:
        info = pickle.load(f)['data_list'][0]
    inst, cam2img = info['instances'][0], torch.tensor(info['images']['CAM2']['cam2img'])
    boxes = CameraInstance3DBoxes(torch.tensor([inst['bbox_3d']]))
    uvz = points_cam2img(boxes.gravity_center, cam2img, with_depth=True)[0].numpy()
    np.testing.assert_allclose(uvz, [*inst['center_2d'], inst['depth']], rtol=1e-4)
    pix = points_cam2img(boxes.corners[0], cam2img).numpy()   # a hand-drawn box: a few px
    np.testing.assert_allclose([*pix.min(0), *pix.max(0)], inst['bbox'], atol=12)
    assert inst['bbox_3d'][4] == max(inst['bbox_3d'][3:6])    # a pedestrian: h is index 4
    # ours: the same reading gives our gravity centre, projection and height
    cam = small_cameras['kitti']
    views = [v for v in render(scenes[0], cam).views if v.visible]
    ours = CameraInstance3DBoxes(torch.tensor(np.stack([v.bbox_3d for v in views]),
                                              dtype=torch.float32))
    uvz = points_cam2img(ours.gravity_center, torch.tensor(cam.cam2img, dtype=torch.float32),
                         with_depth=True).numpy()
    np.testing.assert_allclose(uvz[:, :2], [v.center_2d for v in views], atol=1e-3)
    np.testing.assert_allclose(uvz[:, 2], [v.depth for v in views], rtol=1e-5)
    np.testing.assert_allclose(ours.height.numpy(), [scenes[0].objects[v.index].h for v in views],
                               rtol=1e-6)


def _turned(obj: Object3D, yaw: float, front=None) -> Object3D:
    return Object3D(obj.label, obj.name, obj.x, obj.y, obj.l, obj.h, obj.w, yaw, obj.color,
                    front)


def test_marked_fronts_make_the_heading_visible():
    """A box looks the same at yaw and yaw + pi (the faces' set is the same), so without a
    marked front only the heading modulo pi is visible; with ``front_color`` the face the
    heading points through (here towards the camera, at yaw = pi) takes that colour, shaded
    like the face it replaces, and the two images differ there and nowhere else."""
    cam = CameraSpec('tiny', 160, 160, 160, 48, 320, 96, 1.5)
    car = Object3D(0, 'car', 12.0, 0.0, 4.5, 1.6, 1.9, 0.0, (200, 40, 40))
    away, towards = render(scene_from_objects([car]), cam), render(
        scene_from_objects([_turned(car, math.pi)]), cam)
    np.testing.assert_array_equal(away.image, towards.image)
    front = front_color(car.color)
    np.testing.assert_allclose(front, (0.4 * 200 + 153, 0.4 * 40 + 153, 0.4 * 40 + 153))
    marked_away = render(scene_from_objects([_turned(car, 0.0, front)]), cam, return_masks=True)
    marked_towards = render(scene_from_objects([_turned(car, math.pi, front)]), cam)
    # facing away, the front is hidden: the image is the unmarked one
    np.testing.assert_array_equal(marked_away.image, away.image)
    changed = np.any(marked_towards.image != away.image, axis=2)
    assert changed.sum() > 100 and (marked_away.mask[changed] == 1).all()  # the car's pixels
    # the camera-facing face keeps its shade: marked / unmarked = front / body colour (BGR)
    ratio = (marked_towards.image[changed].astype(float) + 0.5) / (away.image[changed] + 0.5)
    expected = np.asarray(front)[::-1] / np.asarray(car.color)[::-1]
    np.testing.assert_allclose(np.median(ratio, axis=0), expected, rtol=0.05)


def test_marked_fronts_keep_the_scene_draws():
    plain = sample_scene(3, 7)
    marked = sample_scene(3, 7, marked_fronts=True)
    assert len(plain.objects) == len(marked.objects) > 0
    for a, b in zip(plain.objects, marked.objects):
        assert a == dataclasses.replace(b, front_color=None)
        assert a.front_color is None and b.front_color == front_color(b.color)
