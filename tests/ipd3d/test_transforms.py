"""VirtualCameraTransform: image-level IPD in upstream mono 3D pipelines."""
import copy

import numpy as np
import pytest
import torch
from mmcv.transforms import Compose
from mmdet3d.registry import TRANSFORMS
from mmdet3d.structures import CameraInstance3DBoxes

import mono3d_plugins.ipd3d  # noqa: F401  (registers VirtualCameraTransform)
from mono3d_plugins.geometry import CameraInputError, apply_affine
from mono3d_plugins.ipd3d import IPD_META_KEYS
from tests.support.upstream_samples import LOAD, PACK_KEYS, kitti_dataset


def project(cam2img, points):
    """Project (N, 3) camera points with a (3|4, 3|4) matrix; (N, 2) pixels."""
    cam2img = np.asarray(cam2img, dtype=np.float64)
    hom = np.concatenate([points, np.ones((len(points), 1))], 1)[:, :cam2img.shape[1]]
    img = hom @ cam2img[:3].T
    return img[:, :2] / img[:, 2:3]


def gaussian(height, width, center, sigma, amplitude=1.0):
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    return amplitude * np.exp(-((xs - center[0]) ** 2 + (ys - center[1]) ** 2)
                              / (2 * sigma ** 2))


def centroid(image):
    height, width = image.shape
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    return np.array([(image * xs).sum(), (image * ys).sum()]) / image.sum()


def build(**kwargs):
    return TRANSFORMS.build(dict(type='VirtualCameraTransform', **kwargs))


def synthetic_results(cam2img, second_x=-6.0, height=120, width=200):
    """A 200 x 120 image with three objects (KITTI camera boxes) as LoadAnnotations3D gives."""
    boxes = CameraInstance3DBoxes(torch.tensor(
        [[0.5, 1.0, 10.0, 4.0, 1.5, 1.6, 0.0], [second_x, 1.0, 9.0, 4.0, 1.5, 1.6, 0.0],
         [1.0, 0.5, 25.0, 0.8, 1.7, 0.6, 0.0]]))
    centres = project(cam2img, boxes.gravity_center.double().numpy()).astype(np.float32)
    return dict(img=np.zeros((height, width, 3), np.float32), cam2img=copy.deepcopy(cam2img),
                img_path='synthetic.png', gt_bboxes_3d=boxes,
                gt_labels_3d=np.array([2, 2, 0]), gt_bboxes_labels=np.array([2, 2, 0]),
                centers_2d=centres, depths=boxes.gravity_center[:, 2].numpy(),
                gt_bboxes=np.concatenate([centres - 8, centres + 8], 1))


@pytest.mark.parametrize('focal, center', [(50.0, 'principal_point'), (50.0, 'image_center'),
                                           (200.0, 'principal_point')])
def test_image_content_moves_as_the_affine_predicts(focal, center):
    cam = [[focal, 0, 90.0], [0, focal * 1.1, 70.0], [0, 0, 1]]
    res = synthetic_results(cam)
    point = (120.3, 61.7)
    res['img'][...] = gaussian(120, 200, point, 3.0)[..., None]
    out = build(virtual_focal=100.0, center=center)(res)
    affine = out['ipd_affine']
    if center == 'image_center':
        np.testing.assert_allclose(apply_affine(affine, np.array([[100.0, 60.0]])), [[100, 60]])
    assert out['img'].shape == (120, 200, 3)
    expected = apply_affine(affine, np.array([point]))[0]
    # cv2 quantises sub-pixel positions to 1/32 px
    np.testing.assert_allclose(centroid(out['img'][..., 0]), expected, atol=0.03)
    np.testing.assert_allclose(np.diag(out['cam2img'])[:2], 100.0)
    assert isinstance(out['cam2img'], list) and out['ori_cam2img'] == cam


def test_zoom_out_pads_zeros_and_instances_follow():
    cam = [[200.0, 0, 90.0], [0, 200.0, 70.0], [0, 0, 1]]  # s = 0.5
    res = synthetic_results(cam)
    res['img'][...] = 1.0
    before = copy.deepcopy(res)
    out = build(virtual_focal=100.0)(res)
    img = out['img'][..., 0]
    # content shrinks into [45, 145] x [35, 95] about the principal point (90, 70)
    assert (img[:, :44] == 0).all() and (img[:, 146:] == 0).all()
    assert (img[:34] == 0).all() and (img[96:] == 0).all()
    np.testing.assert_allclose(img[36:94, 46:144], 1.0, atol=1e-6)
    affine = out['ipd_affine']
    np.testing.assert_allclose(out['centers_2d'], apply_affine(affine, before['centers_2d']),
                               rtol=1e-6)
    np.testing.assert_allclose(out['gt_bboxes'][:, 2:] - out['gt_bboxes'][:, :2], 8.0,
                               rtol=1e-6)
    # nothing leaves the image when zooming out; 3D boxes and depths untouched
    assert len(out['gt_bboxes_3d']) == 3
    torch.testing.assert_close(out['gt_bboxes_3d'].tensor, before['gt_bboxes_3d'].tensor)
    np.testing.assert_array_equal(out['depths'], before['depths'])
    np.testing.assert_allclose(project(out['cam2img'], out['gt_bboxes_3d'].gravity_center
                                       .double().numpy()), out['centers_2d'], atol=1e-3)


def inside(centres, width, height):
    return ((centres[:, 0] > 0) & (centres[:, 0] < width) &
            (centres[:, 1] > 0) & (centres[:, 1] < height))


def test_zoom_in_drops_instances_that_leave_the_image_from_every_key():
    cam = [[50.0, 0, 90.0], [0, 50.0, 70.0], [0, 0, 1]]  # s = 2
    before = synthetic_results(cam, second_x=-12.0)
    out = build(virtual_focal=100.0)(copy.deepcopy(before))
    # the second car projects to u = 23.3 and leaves the image at 2 (23.3 - 90) + 90 < 0
    moved = apply_affine(out['ipd_affine'], before['centers_2d'])
    keep = ~(inside(before['centers_2d'], 200, 120) & ~inside(moved, 200, 120))
    np.testing.assert_array_equal(keep, [True, False, True])
    for key in ('gt_bboxes', 'centers_2d', 'depths', 'gt_labels_3d', 'gt_bboxes_labels'):
        assert len(out[key]) == 2, key
    torch.testing.assert_close(out['gt_bboxes_3d'].tensor,
                               before['gt_bboxes_3d'].tensor[torch.from_numpy(keep)])
    np.testing.assert_array_equal(out['depths'], before['depths'][keep])
    assert (out['gt_bboxes'][:, [0, 2]] <= 200).all() and (out['gt_bboxes'] >= 0).all()


def test_second_application_is_the_identity_and_records_compose():
    cam = np.array([[80.0, 0, 90.0], [0, 80.0, 70.0], [0, 0, 1]], dtype=np.float32)
    res = synthetic_results(cam)
    res['img'][...] = gaussian(120, 200, (100, 50), 4.0)[..., None]
    res['homography_matrix'] = np.eye(3, dtype=np.float32)
    transform = build(virtual_focal=100.0)
    once = transform(res)
    first = copy.deepcopy(once)
    twice = transform(once)
    np.testing.assert_allclose(twice['img'], first['img'], atol=1e-5)
    np.testing.assert_allclose(twice['ipd_affine'], first['ipd_affine'], atol=1e-12)
    np.testing.assert_array_equal(twice['ori_cam2img'], cam)
    assert twice['cam2img'].dtype == np.float32
    np.testing.assert_allclose(twice['homography_matrix'], first['ipd_affine'], rtol=1e-6)


def test_bad_inputs_raise_naming_the_image():
    cam = [[80.0, 0, 90.0], [0, 80.0, 70.0], [0, 0, 1]]
    res = synthetic_results(cam)
    del res['cam2img']
    with pytest.raises(CameraInputError, match='synthetic.png.*no cam2img'):
        build()(res)
    res = synthetic_results([[0.0, 0, 90.0], [0, 80.0, 70.0], [0, 0, 1]])
    with pytest.raises(CameraInputError, match='synthetic.png.*non-positive focal'):
        build()(res)
    res = synthetic_results([[float('inf'), 0, 90.0], [0, 80.0, 70.0], [0, 0, 1]])
    with pytest.raises(CameraInputError, match='synthetic.png.*non-finite'):
        build()(res)
    with pytest.raises(CameraInputError, match='synthetic.png.*outside scale_limits'):
        build(virtual_focal=1000.0)(synthetic_results(cam))  # s = 12.5
    build(virtual_focal=1000.0, scale_limits=None)(synthetic_results(cam))
    res = synthetic_results(cam)
    res['img'] = [res['img'], res['img']]
    with pytest.raises(TypeError, match='monocular'):
        build()(res)
    with pytest.raises(ValueError):
        build(center='top_left')


@pytest.mark.parametrize('center', ['principal_point', 'image_center'])
def test_real_kitti_frames(upstream_testdata, tmp_path, center):
    dataset = kitti_dataset(upstream_testdata, tmp_path,
                            [dict(LOAD[0], to_float32=True), LOAD[1]])
    transform = build(center=center)
    for i in range(len(dataset)):
        before = dataset[i]
        res = transform(copy.deepcopy(before))
        affine = res['ipd_affine']
        height, width = before['img'].shape[:2]
        assert res['img'].shape == before['img'].shape
        centres_old = project(before['cam2img'], before['gt_bboxes_3d'].gravity_center.numpy())
        moved = apply_affine(affine, before['centers_2d'])
        keep = ~(inside(before['centers_2d'], width, height) & ~inside(moved, width, height))
        assert len(res['depths']) == keep.sum() >= 1
        centres_new = project(res['cam2img'], res['gt_bboxes_3d'].gravity_center.numpy())
        # the pinhole identity on the real boxes: K_virtual P == A (K P)
        np.testing.assert_allclose(centres_new, apply_affine(affine, centres_old[keep]),
                                   atol=1e-6)
        # and the stored centres moved with them (the infos' centres are the gravity centre's
        # projection to within their own rounding, scaled here by s)
        np.testing.assert_allclose(res['centers_2d'],
                                   apply_affine(affine, before['centers_2d'][keep]), atol=1e-3)
        data_error = np.abs(centres_old - before['centers_2d']).max()
        assert np.abs(centres_new - res['centers_2d']).max() <= affine[0, 0] * data_error + 1e-3
        np.testing.assert_array_equal(res['depths'], before['depths'][keep])
        # lidar2img stays cam2img @ lidar2cam
        np.testing.assert_allclose(res['lidar2img'], np.asarray(
            res['cam2img']) @ np.asarray(res['lidar2cam']), rtol=1e-6, atol=1e-6)
        # a blob painted at a known pixel moves to A p (background cancels: the warp is linear)
        point = (0.37 * width, 0.61 * height)
        painted = copy.deepcopy(before)
        painted['img'] = painted['img'] + gaussian(height, width, point, 3.0, 500.0)[..., None]
        diff = transform(painted)['img'][..., 0] - res['img'][..., 0]
        np.testing.assert_allclose(centroid(diff), apply_affine(affine, np.array([point]))[0],
                                   atol=0.03)


def test_full_smoke_train_pipeline(upstream_testdata, tmp_path):
    def pipeline(flip):
        return LOAD + [
            dict(type='VirtualCameraTransform', virtual_focal=1000.0),
            dict(type='RandomFlip3D', flip_ratio_bev_horizontal=flip),
            dict(type='AffineResize', img_scale=(1280, 384), down_ratio=4),
            dict(type='Pack3DDetInputs', keys=PACK_KEYS, meta_keys=IPD_META_KEYS)]

    plain = kitti_dataset(upstream_testdata, tmp_path / 'plain', pipeline(0.0))
    flipped = kitti_dataset(upstream_testdata, tmp_path / 'flipped', pipeline(1.0))
    loaded = kitti_dataset(upstream_testdata, tmp_path / 'loaded', LOAD)
    for i in range(len(plain)):
        ref = loaded[i]
        packed = plain[i]
        assert tuple(packed['inputs']['img'].shape) == (3, 384, 1280)
        sample = packed['data_samples']
        meta = sample.metainfo
        for key in ('cam2img', 'ori_cam2img', 'ipd_affine', 'trans_mat', 'affine_aug'):
            assert key in meta, key
        cam2img = np.asarray(meta['cam2img'])
        np.testing.assert_allclose(np.diag(cam2img)[:2], 1000.0)
        # network-input centres: AffineResize (4 trans_mat) after A; the projection with the
        # virtual cam2img agrees to within the infos' own centre error, scaled
        gt = sample.gt_instances_3d
        assert len(sample.gt_instances) == len(gt) == len(ref['centers_2d'])
        to_input = np.diag([4.0, 4.0, 1.0]) @ np.asarray(meta['trans_mat'], np.float64)
        input_affine = to_input @ meta['ipd_affine']
        np.testing.assert_allclose(gt.centers_2d.numpy(),
                                   apply_affine(input_affine, ref['centers_2d']), atol=1e-3)
        proj = apply_affine(to_input, project(cam2img, gt.bboxes_3d.gravity_center.numpy()))
        data_error = np.abs(project(ref['cam2img'], ref['gt_bboxes_3d'].gravity_center.numpy())
                            - ref['centers_2d']).max()
        assert np.abs(proj - gt.centers_2d.numpy()).max() <= input_affine[0, 0] * data_error + 1e-3
        # RandomFlip3D after IPD: mirrored centres, same IPD record
        mirror = flipped[i]['data_samples']
        assert mirror.metainfo['flip'] and not meta['flip']
        np.testing.assert_allclose(mirror.metainfo['ipd_affine'], meta['ipd_affine'])
        np.testing.assert_allclose(mirror.gt_instances_3d.centers_2d[:, 0].numpy(),
                                   1280 - gt.centers_2d[:, 0].numpy(), atol=1e-3)


def test_fcos3d_style_pipeline_with_resize3d(upstream_testdata, tmp_path):
    pipeline = LOAD + [
        dict(type='VirtualCameraTransform', virtual_focal=1000.0, center='image_center'),
        dict(type='Resize3D', scale=(621, 188), keep_ratio=True),
        dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
        dict(type='Pack3DDetInputs', keys=PACK_KEYS, meta_keys=IPD_META_KEYS)]
    packed = Compose(pipeline)(kitti_dataset(upstream_testdata, tmp_path, [])[1])
    meta = packed['data_samples'].metainfo
    np.testing.assert_allclose(np.diag(np.asarray(meta['cam2img']))[:2], 500.0, rtol=1e-2)
    assert meta['ipd_affine'].shape == (3, 3)
