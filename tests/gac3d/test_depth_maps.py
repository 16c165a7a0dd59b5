"""GAC3D depth maps in the mono 3D pipeline: loading, LiDAR projection, alignment, packing."""
import copy
import os.path as osp
import pickle
import random

import cv2
import numpy as np
import pytest
import torch
from mmcv.transforms import Compose
from mmdet3d.registry import DATASETS, MODELS, TRANSFORMS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.dataset import pseudo_collate

import mono3d_plugins.gac3d.depth_maps  # noqa: F401  (registers the transforms)
from mono3d_plugins.geometry.depth_raster import points_to_depth_map, warp_depth
from mono3d_plugins.synthetic import PRESETS, dataset_cfg, generate
from tests.support.upstream_samples import write_kitti_mono3d_infos

ANNS = dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_bbox_3d=True,
            with_label_3d=True, with_bbox_depth=True)
PACK_KEYS = ['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d',
             'centers_2d', 'depths']
PREPROCESSOR = dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                    std=[58.395, 57.12, 57.375], bgr_to_rgb=True, pad_size_divisor=32)


def train_pipeline(*loaders, flip=1.0, shift=1.0):
    """The SMOKE train pipeline with the depth-aware transforms (flip / shift forced)."""
    return [dict(type='LoadImageFromFileMono3D'), *loaders, ANNS,
            dict(type='RandomFlip3DWithDepth', flip_ratio_bev_horizontal=flip),
            dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=shift),
            dict(type='AffineResizeWithDepth', img_scale=(1280, 384), down_ratio=4),
            dict(type='PackGAC3DInputs', keys=PACK_KEYS)]


@pytest.fixture(scope='module')
def synth_kitti(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('synth_kitti'))
    generate(out, frames=2, val_frames=0, cameras=('kitti',), seed=3, progress=False)
    return out


@pytest.fixture(scope='module')
def synth_mv(tmp_path_factory):
    out = str(tmp_path_factory.mktemp('synth_mv'))
    cams = [PRESETS['nus_front'].scaled(0.25), PRESETS['nus_rear'].scaled(0.25)]
    generate(out, frames=1, val_frames=0, cameras=cams, taxonomy='nuscenes', progress=False)
    return out


def png_depth(path):
    return cv2.imread(path, cv2.IMREAD_UNCHANGED).astype(np.float64) / 256.0


def kitti_dataset(upstream_testdata, tmp_path, pipeline, use_lidar=True):
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    return DATASETS.build(dict(
        type='KittiDataset', data_root=spec['data_root'], ann_file=spec['ann_file'],
        data_prefix=dict(spec['data_prefix'], pts='training/velodyne'), pipeline=pipeline,
        load_type='fov_image_based', modality=dict(use_lidar=use_lidar, use_camera=True),
        box_type_3d='Camera', metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car']),
        test_mode=False, filter_empty_gt=False))


def hand_results(tmp_path, img_shape=(6, 8), **img_info):
    """A results dict as Det3DDataset + LoadImageFromFileMono3D give it (one camera)."""
    info = dict(img_path=str(tmp_path / 'images' / 'cam_a' / '000003.png'), **img_info)
    return dict(sample_idx=3, img_path=info['img_path'], images={'CAM_X': info},
                img=np.zeros((*img_shape, 3), np.uint8))


def project_transform(**kwargs):
    return TRANSFORMS.build(dict(type='ProjectLidarDepth', **kwargs))


def write_png(path, depth_m):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.round(np.asarray(depth_m) * 256).astype(np.uint16))


# --------------------------------------------------------------------------- LoadDepthMap

def test_load_depth_map_through_kitti_dataset_synthetic_layout(synth_kitti):
    dataset = DATASETS.build(dataset_cfg(synth_kitti, 'kitti', 'train', pipeline=[
        dict(type='LoadImageFromFileMono3D'), dict(type='LoadDepthMap')]))
    for i in range(len(dataset)):
        res = dataset.pipeline(dataset.get_data_info(i))
        expected_path = osp.join(synth_kitti, 'depth', 'kitti', f'{i:06d}.png')
        assert res['depth_map_path'] == expected_path
        assert res['depth_map'].dtype == np.float32
        assert res['depth_map'].shape == res['img'].shape[:2] == (375, 1242)
        np.testing.assert_array_equal(res['depth_map'], png_depth(expected_path).astype(np.float32))
        assert 0.2 < (res['depth_map'] > 0).mean() < 1.0  # ground and objects, no sky


def test_load_depth_map_through_nuscenes_dataset_each_camera(synth_mv):
    dataset = DATASETS.build(dataset_cfg(synth_mv, 'mv', 'train', pipeline=[
        dict(type='LoadImageFromFileMono3D'), dict(type='LoadDepthMap')]))
    seen = set()
    for i in range(len(dataset)):
        res = dataset.pipeline(dataset.get_data_info(i))
        (cam, info), = res['images'].items()
        camera = osp.basename(osp.dirname(info['img_path']))
        assert res['depth_map_path'] == osp.join(synth_mv, 'depth', camera, '000000.png')
        assert res['depth_map'].shape == res['img'].shape[:2] == (225, 400)
        np.testing.assert_array_equal(res['depth_map'], png_depth(res['depth_map_path']))
        seen.add(cam)
    assert seen == {'CAM_FRONT', 'CAM_BACK'}


def test_depth_prefix_forms(tmp_path):
    depth = np.full((6, 8), 12.5)
    write_png(tmp_path / 'maps' / 'cam_a' / 'd3.png', depth)
    write_png(tmp_path / 'by_key' / 'CAM_X' / 'd3.png', depth)
    write_png(tmp_path / 'flat' / '000003.png', depth)
    cases = [
        (dict(depth_prefix='maps/{camera}', data_root=str(tmp_path)), 'd3.png',
         tmp_path / 'maps' / 'cam_a' / 'd3.png'),
        (dict(depth_prefix=str(tmp_path / 'by_key' / '{cam_key}')), 'd3.png',
         tmp_path / 'by_key' / 'CAM_X' / 'd3.png'),
        (dict(depth_prefix={'CAM_X': 'maps/cam_a'}, data_root=str(tmp_path)), 'd3.png',
         tmp_path / 'maps' / 'cam_a' / 'd3.png'),
        # no depth_map in the info (or None, as upstream converters write): image stem + .png
        (dict(depth_prefix=str(tmp_path / 'flat')), None, tmp_path / 'flat' / '000003.png'),
        # an absolute depth_map is used as is
        (dict(), str(tmp_path / 'flat' / '000003.png'), tmp_path / 'flat' / '000003.png'),
    ]
    for kwargs, name, expected in cases:
        res = TRANSFORMS.build(dict(type='LoadDepthMap', **kwargs))(
            hand_results(tmp_path, depth_map=name))
        assert res['depth_map_path'] == str(expected), kwargs
        np.testing.assert_array_equal(res['depth_map'], depth)
    with pytest.raises(KeyError, match="no folder for camera 'CAM_X'"):
        TRANSFORMS.build(dict(type='LoadDepthMap', depth_prefix={'CAM2': 'x'}))(
            hand_results(tmp_path, depth_map='d3.png'))


def test_load_depth_map_errors_name_sample_and_file(tmp_path):
    load = TRANSFORMS.build(dict(type='LoadDepthMap'))
    missing = tmp_path / 'depth' / 'cam_a' / 'nope.png'
    with pytest.raises(FileNotFoundError,
                       match=r"sample_idx=3, img_path='.*000003\.png'.*nope\.png"):
        load(hand_results(tmp_path, depth_map='nope.png'))
    assert not missing.exists()

    write_png(tmp_path / 'depth' / 'cam_a' / 'small.png', np.ones((5, 8)))
    with pytest.raises(ValueError, match=r'small\.png is 5x8 \(HxW\) but the image is 6x8'):
        load(hand_results(tmp_path, depth_map='small.png'))

    cv2.imwrite(str(tmp_path / 'depth' / 'cam_a' / 'rgb.png'), np.ones((6, 8, 3), np.uint8))
    with pytest.raises(ValueError, match='rgb.png: depth map must have one channel'):
        load(hand_results(tmp_path, depth_map='rgb.png'))

    res = hand_results(tmp_path, depth_map='small.png')
    del res['img']
    with pytest.raises(KeyError, match='after LoadImageFromFileMono3D'):
        load(res)


def test_non_finite_and_negative_depth_masked_with_warning(tmp_path):
    depth = np.full((6, 8), 7.0, np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2] = np.nan, np.inf, -3.0
    path = tmp_path / 'depth' / 'cam_a' / 'bad.npy'
    path.parent.mkdir(parents=True)
    np.save(path, depth)
    load = TRANSFORMS.build(dict(type='LoadDepthMap'))
    with pytest.warns(UserWarning, match=r'bad\.npy: 3 non-finite or negative'):
        res = load(hand_results(tmp_path, depth_map='bad.npy'))
    assert np.isfinite(res['depth_map']).all()
    assert (res['depth_map'] == 0).sum() == 3 and (res['depth_map'] == 7.0).sum() == 45


# ---------------------------------------------------------------------- ProjectLidarDepth

def test_project_lidar_depth_real_kitti_frame(upstream_testdata, tmp_path):
    dataset = kitti_dataset(upstream_testdata, tmp_path, [
        dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4),
        dict(type='LoadImageFromFileMono3D'),
        dict(type='ProjectLidarDepth', keep_points=True)])
    res = dataset.pipeline(dataset.get_data_info(0))
    sparse = res['gt_depth_map']
    assert sparse.dtype == np.float32 and sparse.shape == res['img'].shape[:2] == (370, 1224)
    # hand projection from the raw calibration: P2 @ R0_rect @ Tr_velo_to_cam
    with open(upstream_testdata / 'kitti' / 'kitti_infos_train.pkl', 'rb') as f:
        raw = pickle.load(f)['data_list'][0]
    proj = (np.asarray(raw['images']['CAM2']['cam2img']) @ np.asarray(raw['images']['R0_rect'])
            @ np.asarray(raw['lidar_points']['Tr_velo_to_cam']))
    pts = np.fromfile(upstream_testdata / 'kitti' / 'training' / 'velodyne' / '000000.bin',
                      np.float32).reshape(-1, 4)[:, :3].astype(np.float64)
    uvw = np.concatenate([pts, np.ones((len(pts), 1))], 1) @ proj[:3].T
    z = uvw[:, 2]
    col, row = np.round(uvw[:, 0] / z).astype(int), np.round(uvw[:, 1] / z).astype(int)
    inside = (z > 0.1) & (col >= 0) & (col < 1224) & (row >= 0) & (row < 370)
    pixels = set(zip(row[inside], col[inside]))
    valid = sparse > 0
    assert 700 < valid.sum() == len(pixels) <= 800        # 798 of 800 points, one collision
    assert (sparse[valid] > 1.0).all() and sparse.max() < 80.0
    assert set(zip(*np.nonzero(valid))) == pixels
    for r, c in pixels:                                    # nearest point wins each pixel
        here = inside & (row == r) & (col == c)
        np.testing.assert_allclose(sparse[r, c], z[here].min(), rtol=1e-5)
    collided = [(r, c) for r, c in pixels if (inside & (row == r) & (col == c)).sum() > 1]
    assert len(collided) == 1
    # one point by hand
    i = int(np.flatnonzero(inside)[10])
    np.testing.assert_allclose(sparse[row[i], col[i]], z[i], rtol=1e-5)
    assert 'points' in res
    dropping = Compose(dataset.pipeline.transforms[:2] + [project_transform()])
    assert 'points' not in dropping(dataset.get_data_info(0))


def test_project_points_matrix_fallbacks_and_filters():
    cam2img = np.array([[100.0, 0, 40, 0], [0, 100, 30, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    lidar2cam = np.array([[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    # lidar x forward: camera z = x; points: in view, behind, too far, out of the image
    points = np.array([[10.0, 0, 0], [10.0, 0.5, 0.2], [-5.0, 0, 0], [90.0, 0, 0],
                       [10.0, 8.0, 0], [10.0, 0.001, 0.0]])
    transform = project_transform(max_depth=80.0)
    base = dict(img=np.zeros((60, 80, 3), np.uint8), points=points.copy(),
                images={'CAM2': dict(img_path='x.png')})
    for extra in (dict(lidar2img=cam2img @ lidar2cam),
                  dict(cam2img=cam2img[:3, :3], lidar2cam=lidar2cam)):
        out = transform(dict(copy.deepcopy(base), **extra))['gt_depth_map']
        assert out[30, 40] == 10.0                 # (0, 0): two points, equal depth
        assert out[28, 35] == 10.0                 # u = 40 - 100*0.5/10, v = 30 - 100*0.2/10
        assert (out > 0).sum() == 2
    with pytest.raises(RuntimeError, match='before the geometric transforms'):
        transform(dict(copy.deepcopy(base), lidar2img=cam2img @ lidar2cam, trans_mat=np.eye(3)))
    with pytest.raises(KeyError, match='LoadPointsFromFile'):
        transform(dict(img=base['img'], images=base['images'], lidar2img=cam2img))
    depth, pixels = points_to_depth_map(points, cam2img @ lidar2cam, 60, 80)
    assert len(pixels) == 4 and depth[30, 40] == 10.0   # no max_depth: the 90 m point is
    assert (depth > 0).sum() == 2                        # kept, and loses to the 10 m one


# -------------------------------------------------------------------------- alignment

H, W = 375, 1242


def encoded_results(rng):
    """An image whose channels are its own (col, row, 1) and maps encoding the pixel index."""
    rows, cols = np.mgrid[0:H, 0:W].astype(np.float32)
    img = np.stack([cols, rows, np.ones_like(cols)], -1)
    code = (1 + cols + W * rows).astype(np.float32)      # exact in float32 (< 2**24)
    sparse = np.where(rng.random((H, W)) < 0.03, code, 0).astype(np.float32)
    cam2img = [[721.5, 0.0, 609.6, 44.9], [0.0, 721.5, 172.9, 0.2], [0.0, 0.0, 1.0, 0.003],
               [0.0, 0.0, 0.0, 1.0]]
    return dict(img=img, img_shape=(H, W), ori_shape=(H, W), cam2img=cam2img,
                depth_map=code.copy(), gt_depth_map=sparse,
                gt_bboxes_3d=CameraInstance3DBoxes(torch.tensor([[1.0, 1.5, 20.0, 4, 1.5, 1.6,
                                                                  0.3]])),
                gt_labels_3d=np.array([2]), gt_bboxes=np.array([[500.0, 150, 700, 250]],
                                                               np.float32),
                gt_bboxes_labels=np.array([2]), centers_2d=np.array([[600.0, 200.0]],
                                                                   np.float32),
                depths=np.array([20.0], np.float32))


def decode(code):
    idx = code.astype(np.int64) - 1
    return idx % W, idx // W


def flip_affine(depth_aware_flip=True):
    return Compose([
        dict(type='RandomFlip3DWithDepth' if depth_aware_flip else 'RandomFlip3D',
             flip_ratio_bev_horizontal=1.0),
        dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=1.0),
        dict(type='AffineResizeWithDepth', img_scale=(1280, 384), down_ratio=4)])


def dense_misalignment(out):
    """Largest |source pixel of the depth map - source position of the image| (px)."""
    img, code = out['img'], out['depth_map']
    inner = (img[..., 2] > 1 - 1e-6) & (code > 0)
    col, row = decode(code[inner])
    return (max(np.abs(col - img[..., 0][inner]).max(), np.abs(row - img[..., 1][inner]).max()),
            inner.mean())


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_depth_maps_stay_aligned_through_flip_shift_scale_affine(seed):
    random.seed(seed)
    rng = np.random.default_rng(seed)
    res = encoded_results(rng)
    flipped_sparse = res['gt_depth_map'][:, ::-1].copy()   # what AffineResize receives
    in_codes = res['gt_depth_map'][res['gt_depth_map'] > 0]
    out = flip_affine()(res)
    assert out['flip'] and out['affine_aug'] and out['img'].shape == (384, 1280, 3)
    assert out['depth_map'].shape == out['gt_depth_map'].shape == (384, 1280)
    # dense: nearest neighbour of the image's own (bilinear) sampling position
    worst, coverage = dense_misalignment(out)
    assert coverage > 0.3
    assert worst <= 0.5 + 1 / 16            # NN rounding + OpenCV's 1/32 px bilinear grid
    # the image was mirrored: its left columns come from the right of the source
    matrix = out['img_affine']
    assert matrix[0, 0] > 0                 # AffineResize never mirrors; the flip did
    src_col_of_left_edge = out['img'][:, :5, 0][out['img'][:, :5, 2] > 0.999]
    if src_col_of_left_edge.size:
        assert src_col_of_left_edge.min() > W / 2
    # sparse: each point moved once to the rounded image of its centre, never interpolated
    sparse = out['gt_depth_map']
    hit = sparse > 0
    assert np.isin(sparse[hit], in_codes).all()
    inner = hit & (out['img'][..., 2] > 1 - 1e-6)       # not blended with the zero border
    assert inner.sum() > 0.9 * hit.sum()
    col, row = decode(sparse[inner])
    tol = 0.5 / matrix[0, 0] + 1 / 16
    assert np.abs(col - out['img'][..., 0][inner]).max() <= tol
    assert np.abs(row - out['img'][..., 1][inner]).max() <= tol
    src = np.stack(np.nonzero(flipped_sparse > 0)[::-1], 1)
    dst = np.round(np.c_[src, np.ones(len(src))] @ matrix[:2].T)
    landing = ((dst >= 0) & (dst < [1280, 384])).all(1).sum()
    assert 0.9 * landing <= hit.sum() <= landing        # collisions only


def test_alignment_check_catches_a_missing_flip_and_a_half_pixel_shift():
    random.seed(0)
    out = flip_affine(depth_aware_flip=False)(encoded_results(np.random.default_rng(0)))
    assert dense_misalignment(out)[0] > 100
    # the depth warped in the pixel-centre-at-(i + 0.5) convention: off by 0.5 (s - 1) / s px
    random.seed(1)
    res = encoded_results(np.random.default_rng(1))
    flipped = res['depth_map'][:, ::-1].copy()
    out = flip_affine()(res)
    shift = np.array([[1.0, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])
    assert out['img_affine'][0, 0] > 1.4
    out['depth_map'] = warp_depth(flipped, np.linalg.inv(shift) @ out['img_affine'] @ shift,
                                  (1280, 384), sparse=False)
    assert dense_misalignment(out)[0] > 0.5 + 1 / 16


def test_synthetic_pipeline_depth_map_at_object_centres(synth_kitti):
    """Real dataset + the SMOKE pipeline (flip + shift-scale forced): the packed depth map
    at each packed projected centre reads the object's surface just before its centre."""
    random.seed(1)
    dataset = DATASETS.build(dataset_cfg(synth_kitti, 'kitti', 'train', filter_empty_gt=False,
                                         pipeline=train_pipeline(dict(type='LoadDepthMap'))))
    errors, mirrored = [], []
    for i in range(len(dataset)):
        sample = dataset[i]['data_samples']
        assert sample.metainfo['flip'] and sample.metainfo['affine_aug']
        depth = sample.depth_map[0].numpy()
        assert depth.shape == (384, 1280)
        for (u, v), z in zip(sample.gt_instances_3d.centers_2d.numpy(),
                             sample.gt_instances_3d.depths.numpy()):
            r, c = int(round(v)), int(round(u))
            errors.append(abs(depth[r, c] - z))
            mirrored.append(abs(depth[r, 1279 - c] - z))
    assert len(errors) >= 3
    assert np.median(errors) < 2.0
    assert np.median(mirrored) > np.median(errors)


def test_geometric_transform_unaware_of_maps_is_an_error(synth_kitti):
    dataset = DATASETS.build(dataset_cfg(synth_kitti, 'kitti', 'train', pipeline=[
        dict(type='LoadImageFromFileMono3D'), dict(type='LoadDepthMap'),
        dict(type='AffineResize', img_scale=(320, 96), down_ratio=4),
        dict(type='PackGAC3DInputs', keys=['img'])]))
    with pytest.raises(ValueError, match=r"results\['depth_map'\] is \(375, 1242\) but the "
                                         r'image is \(96, 320\) at PackGAC3DInputs'):
        dataset[0]


# ----------------------------------------------------------------------------- packing

def through_preprocessor(samples):
    preprocessor = MODELS.build(PREPROCESSOR)
    return preprocessor(pseudo_collate(samples), training=True)


def test_packed_maps_reach_the_model_real_kitti(upstream_testdata, tmp_path):
    # a dense map for frame 000000 in a folder of ours (KITTI infos name no depth_map)
    dense = np.linspace(5.0, 60.0, 1224)[None].repeat(370, 0)
    write_png(tmp_path / 'dense' / '000000.png', dense)
    pipeline = train_pipeline(dict(type='LoadDepthMap', depth_prefix=str(tmp_path / 'dense')),
                              dict(type='ProjectLidarDepth'), flip=0.0, shift=0.0)
    pipeline.insert(0, dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4,
                            use_dim=4))
    dataset = kitti_dataset(upstream_testdata, tmp_path, pipeline)
    packed = dataset[0]
    assert 'depth_map' not in packed['inputs'] and 'points' not in packed['inputs']
    batch = through_preprocessor([packed])
    sample = batch['data_samples'][0]
    assert batch['inputs']['imgs'].shape == (1, 3, 384, 1280)
    assert sample.metainfo['batch_input_shape'] == (384, 1280)
    for key in ('depth_map', 'gt_depth_map'):
        value = getattr(sample, key)
        assert isinstance(value, torch.Tensor) and value.dtype == torch.float32
        assert value.shape == (1, 384, 1280) and torch.isfinite(value).all()
    # 1224 -> 1280 wide, left to right 5 .. 60 m; LiDAR points survive the resize
    row = sample.depth_map[0, 200]
    assert 4.9 < row[row > 0].min() < 6 and 59 < row.max() < 60.1
    assert 600 < (sample.gt_depth_map > 0).sum() <= 798


def test_packed_maps_reach_the_model_synthetic_batch(synth_kitti):
    from mono3d_plugins.gac3d.depth_guidance import DepthGuidance
    random.seed(0)
    dataset = DATASETS.build(dataset_cfg(
        synth_kitti, 'kitti', 'train', filter_empty_gt=False, pipeline=train_pipeline(
            dict(type='LoadDepthMap'), dict(type='LoadDepthMap', key='gt_depth_map'))))
    packed = [dataset[i] for i in range(len(dataset))]
    expected = [p['data_samples'].depth_map.clone() for p in packed]
    batch = through_preprocessor(packed)
    assert len(batch['data_samples']) == 2
    for sample, exp in zip(batch['data_samples'], expected):
        torch.testing.assert_close(sample.depth_map, exp)
        assert sample.gt_depth_map.shape == (1, 384, 1280)
    guidance = DepthGuidance(mode='raw', use_depth_net=False)
    out = guidance(torch.zeros(2, 64, 96, 320), batch['data_samples'])
    assert out['guidance'].shape == (2, 1, 96, 320) and out['valid'].float().mean() > 0.2
