"""IPDNeck: the feature-level virtual camera (IPD3D Eq. 3) and its metas / targets."""
import copy

import numpy as np
import pytest
import torch
from mmdet3d.registry import MODELS, TASK_UTILS
from mmdet3d.structures import CameraInstance3DBoxes, Det3DDataSample
from mmengine.structures import InstanceData

from mono3d_plugins.geometry import CameraInputError, apply_affine
from mono3d_plugins.ipd3d import IPD_META_KEYS
from tests.support.upstream_samples import LOAD, PACK_KEYS, kitti_dataset

IMG_SCALE = (1280, 384)  # SMOKE's AffineResize output (W, H); stride-4 map 320 x 96
KITTI_P2 = [[721.54, 0, 609.56, 44.86], [0, 721.54, 172.85, 0.22], [0, 0, 1, 0.0027],
            [0, 0, 0, 1]]
NUS_FRONT = [[1266.42, 0, 816.27], [0, 1266.42, 491.51], [0, 0, 1]]
NUS_BACK = [[809.22, 0, 829.22], [0, 809.22, 481.78], [0, 0, 1]]


def smoke_trans_mat(width, height, down_ratio=4):
    """AffineResize's original image -> feature map affine (no shift/scale augmentation)."""
    out_w = IMG_SCALE[0] / down_ratio
    out_h = IMG_SCALE[1] / down_ratio
    k = out_w / width
    return np.array([[k, 0, out_w / 2 - k * width / 2], [0, k, out_h / 2 - k * height / 2],
                     [0, 0, 1]], dtype=np.float32)


def sample(cam2img, ori_size=(1242, 375), trans_mat=True, **meta):
    """A data sample as SMOKE's pipeline packs it (img 1280 x 384, trans_mat to stride 4)."""
    ds = Det3DDataSample()
    info = dict(cam2img=copy.deepcopy(cam2img), img_shape=IMG_SCALE[::-1],
                pad_shape=IMG_SCALE[::-1], batch_input_shape=IMG_SCALE[::-1],
                img_path=f'cam_{len(cam2img)}x{ori_size[0]}.png', affine_aug=False)
    if trans_mat is True:
        info['trans_mat'] = smoke_trans_mat(*ori_size)
    elif trans_mat is not False:
        info['trans_mat'] = trans_mat
    info.update(meta)
    ds.set_metainfo(info)
    return ds


def feature_map(level_sizes, batch=1, channels=1, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return tuple(torch.randn(batch, channels, h, w, generator=gen) for h, w in level_sizes)


def neck(**kwargs):
    return MODELS.build(dict(type='IPDNeck', **kwargs))


def blob(height, width, center, sigma):
    """Gaussian blob centred at continuous feature coordinates ``center`` (x, y)."""
    ys = torch.arange(height, dtype=torch.float64) + 0.5
    xs = torch.arange(width, dtype=torch.float64) + 0.5
    d2 = (xs[None, :] - center[0]) ** 2 + (ys[:, None] - center[1]) ** 2
    return torch.exp(-d2 / (2 * sigma ** 2))


def moments(image):
    """Centroid (x, y) and standard deviation (x) of a non-negative 2D map."""
    height, width = image.shape
    ys = torch.arange(height, dtype=image.dtype) + 0.5
    xs = torch.arange(width, dtype=image.dtype) + 0.5
    mass = image.sum()
    cx = (image.sum(0) * xs).sum() / mass
    cy = (image.sum(1) * ys).sum() / mass
    sx = ((image.sum(0) * (xs - cx) ** 2).sum() / mass).sqrt()
    return float(cx), float(cy), float(sx)


def test_focal_equal_to_phi_is_the_identity():
    cam = [[1000.0, 0, 600, 40], [0, 1000.0, 180, 0.2], [0, 0, 1, 0.003]]
    feats = feature_map([(96, 320), (48, 160)], batch=2, channels=3)
    samples = [sample(cam), sample(cam, ori_size=(1600, 900))]
    out = neck()(feats, samples)
    for f, o in zip(feats, out.feats):
        assert o.shape == f.shape
        torch.testing.assert_close(o, f, atol=1e-6, rtol=0)
    for s in out.batch_data_samples:
        np.testing.assert_allclose(s.metainfo['ipd_affine'], np.eye(3), atol=1e-12)
        np.testing.assert_allclose(s.metainfo['cam2img'], cam)


def test_near_identity_goes_through_the_sampler_exactly():
    """s = 1 - 1e-9 takes the grid_sample path: pixel centres must map onto themselves."""
    cam = [[1000.0 * (1 + 1e-9), 0, 600], [0, 1000.0, 180], [0, 0, 1]]
    feats = tuple(f.double() for f in feature_map([(96, 320), (48, 160)], channels=2))
    out = neck()(feats, [sample(cam)]).feats
    for f, o in zip(feats, out):
        torch.testing.assert_close(o, f, atol=1e-6, rtol=0)


@pytest.mark.parametrize('cam, scale, offset', [
    (KITTI_P2, 1000 / 721.54, (380.0, 60.0)),                                  # zoom-in
    (NUS_FRONT, 1000 / 1266.42, (-700.0, -200.0)),                             # zoom-out
    # principal points far off the map centre, where a wrong pixel convention (e.g.
    # align_corners=True) would shift the result by (1/s - 1)(c - W/2) / W: 0.3 / 0.1 px
    ([[2000.0, 0, 300], [0, 2000.0, 450], [0, 0, 1]], 0.5, (600.0, 150.0)),
    ([[500.0, 0, 1200], [0, 500.0, 450], [0, 0, 1]], 2.0, (-150.0, 30.0))])
@pytest.mark.parametrize('center', ['principal_point', 'image_center'])
def test_blob_moves_where_the_affine_predicts(cam, scale, offset, center):
    ori_size = (1242, 375) if len(cam) == 4 else (1600, 900)
    trans = smoke_trans_mat(*ori_size).astype(np.float64)
    sigma = 4.0
    sizes = [(96, 320), (48, 160)]
    # one image point, seen on both levels (level 1 = level 0 scaled by 1/2)
    point = np.array([cam[0][2] + offset[0], cam[1][2] + offset[1], 1.0])
    level_maps = [np.diag([w / 320, h / 96, 1.0]) @ trans for h, w in sizes]
    feats = tuple(blob(h, w, (t @ point)[:2], sigma * w / 320)[None, None]
                  for (h, w), t in zip(sizes, level_maps))
    out, (s, ) = neck(center=center)(feats, [sample(cam, ori_size=ori_size)])
    affine = s.metainfo['ipd_affine']
    np.testing.assert_allclose(np.diag(affine)[:2], scale, rtol=1e-12)
    for (_, w), t, o in zip(sizes, level_maps, out):
        expected = t @ affine @ point  # M_l (T_l p) = T_l A p
        cx, cy, sx = moments(o[0, 0])
        level_scale = w / 320
        assert abs(cx - expected[0]) < 0.03 and abs(cy - expected[1]) < 0.03, \
            (cx, cy, expected)
        # the blob is scaled by s: zoom-in enlarges, zoom-out shrinks
        assert abs(sx - scale * sigma * level_scale) < 0.1 * scale * sigma * level_scale


def test_zoom_out_pads_zeros_and_zoom_in_crops():
    height, width = 96, 320
    ones = (torch.ones(1, 2, height, width),)
    trans = smoke_trans_mat(1600, 900).astype(np.float64)
    cam = [[2000.0, 0, 700], [0, 2000.0, 500], [0, 0, 1]]  # s = 0.5
    out, (s, ) = neck()(ones, [sample(cam, ori_size=(1600, 900))])
    out = out[0][0, 0]
    m_inv = np.linalg.inv(trans @ s.metainfo['ipd_affine'] @ np.linalg.inv(trans))
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    src = apply_affine(m_inv, np.stack([xs.ravel(), ys.ravel()], -1)).reshape(height, width, 2)
    outside = ((src[..., 0] < -0.5) | (src[..., 0] > width + 0.5) |
               (src[..., 1] < -0.5) | (src[..., 1] > height + 0.5))
    inside = ((src[..., 0] > 0.5) & (src[..., 0] < width - 0.5) &
              (src[..., 1] > 0.5) & (src[..., 1] < height - 0.5))
    assert outside.sum() > 0.5 * outside.size  # s = 0.5: three quarters are padding
    assert (out.numpy()[outside] == 0).all()
    np.testing.assert_allclose(out.numpy()[inside], 1.0, atol=1e-6)
    # zoom-in: every output cell samples the inside of the map, nothing is padded
    cam = [[500.0, 0, 700], [0, 500.0, 500], [0, 0, 1]]  # s = 2
    out = neck()(ones, [sample(cam, ori_size=(1600, 900))]).feats[0][0, 0]
    assert out.min() > 0.99 - 1e-6


def test_gradcheck_float64():
    cams = [[[800.0, 0, 20], [0, 760.0, 11], [0, 0, 1]],   # zoom-in
            [[1500.0, 0, 15], [0, 1500.0, 9], [0, 0, 1]]]  # zoom-out

    def run(feat):
        samples = [sample(c, ori_size=(24, 16), trans_mat=False, img_shape=(16, 24),
                          pad_shape=(16, 24), batch_input_shape=(16, 24)) for c in cams]
        return neck()((feat,), samples).feats[0]

    feat = torch.randn(2, 2, 4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(run, (feat,))


def test_mixed_camera_batch_each_sample_its_own_affine():
    sizes = [(96, 320), (48, 160)]
    cams = [KITTI_P2, NUS_FRONT, NUS_BACK]
    ori_sizes = [(1242, 375), (1600, 900), (1600, 900)]
    feats = feature_map(sizes, batch=3, channels=4, seed=3)
    samples = [sample(c, ori_size=o) for c, o in zip(cams, ori_sizes)]
    out, virtual_samples = neck()(feats, samples)
    for i, (cam, ori) in enumerate(zip(cams, ori_sizes)):
        alone = neck()(tuple(f[i:i + 1] for f in feats), [sample(cam, ori_size=ori)]).feats
        for level in range(2):
            torch.testing.assert_close(out[level][i:i + 1], alone[level], atol=1e-6, rtol=0)
            assert not torch.allclose(out[level][i], feats[level][i], atol=1e-2)
        meta = virtual_samples[i].metainfo
        np.testing.assert_allclose(np.diag(meta['ipd_affine'])[:2], 1000 / np.diag(cam)[:2])
        np.testing.assert_allclose(meta['ori_cam2img'], cam)
        virtual = np.asarray(meta['cam2img'])
        np.testing.assert_allclose(np.diag(virtual)[:2], 1000.0)
        assert isinstance(meta['cam2img'], list) and len(virtual) == len(cam)
        np.testing.assert_array_equal(meta['trans_mat'], smoke_trans_mat(*ori))


def test_per_level_trans_mat_list_matches_the_derived_levels():
    cam = NUS_BACK
    feats = feature_map([(96, 320), (48, 160)], channels=2, seed=5)
    derived = neck()(feats, [sample(cam, ori_size=(1600, 900))]).feats
    trans = smoke_trans_mat(1600, 900)
    listed = sample(cam, trans_mat=[trans, np.diag([0.5, 0.5, 1]).astype(np.float32) @ trans])
    given = neck()(feats, [listed]).feats
    for a, b in zip(derived, given):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match='2 trans_mat for 1 feature levels'):
        neck()(feats[:1], [copy.deepcopy(listed)])


def test_without_trans_mat_cam2img_is_in_input_pixels():
    """FCOS3D-style pipelines: cam2img already scaled to the network input, stride from shapes."""
    cam = [[500.0, 0, 330], [0, 500.0, 100], [0, 0, 1]]  # s = 2 in input pixels
    s = sample(cam, trans_mat=False, img_shape=(192, 640), pad_shape=(192, 640),
               batch_input_shape=(192, 640))
    point = np.array([400.0, 100.0, 1.0])  # an input pixel, seen at point / 8 on stride 8
    feats = (blob(24, 80, point[:2] / 8, 1.5)[None, None],)
    out, (s, ) = neck()(feats, [s])
    expected = (s.metainfo['ipd_affine'] @ point)[:2] / 8
    cx, cy, _ = moments(out[0][0, 0])
    assert abs(cx - expected[0]) < 0.03 and abs(cy - expected[1]) < 0.03
    assert 'trans_mat' not in s.metainfo


def test_smoke_decoding_through_virtual_metas_recovers_the_box():
    coder = TASK_UTILS.build(dict(
        type='SMOKECoder', base_depth=(28.01, 16.32),
        base_dims=((0.88, 1.73, 0.67), (1.78, 1.70, 0.58), (3.88, 1.63, 1.53)), code_size=7))
    # KITTI camera boxes (bottom centre), gravity centres project to centers_2d
    boxes = CameraInstance3DBoxes(torch.tensor(
        [[2.5, 1.6, 14.0, 3.9, 1.6, 1.6, 0.3], [-4.0, 1.7, 30.0, 4.1, 1.5, 1.7, -1.2],
         [0.8, 1.5, 8.0, 0.9, 1.8, 0.7, 2.0]]))
    centres = boxes.gravity_center.double()
    labels = torch.tensor([[2, 2, 0]])
    cam = np.asarray(KITTI_P2)
    _, (s, ) = neck()((torch.zeros(1, 1, 96, 320),), [sample(KITTI_P2)])
    meta = s.metainfo

    def decode(cam2img, trans_mat):
        hom = torch.cat([centres, torch.ones(3, 1, dtype=torch.float64)], 1) @ \
            torch.as_tensor(cam2img, dtype=torch.float64)[:3].T
        depth = hom[:, 2]
        feat_pt = apply_affine(torch.as_tensor(trans_mat, dtype=torch.float64),
                               hom[:, :2] / depth[:, None])
        points = feat_pt.floor()
        reg = torch.zeros(3, 8, dtype=torch.float64)
        reg[:, 0] = (depth - 28.01) / 16.32
        reg[:, 1:3] = feat_pt - points
        reg[:, 7] = 1.0
        loc, _, _ = coder.decode(reg, points, labels,
                                 torch.as_tensor(np.asarray(meta['cam2img']))[None],
                                 torch.as_tensor(np.asarray(meta['trans_mat']),
                                                 dtype=torch.float64)[None])
        return feat_pt, loc

    trans = np.asarray(meta['trans_mat'], dtype=np.float64)
    affine = meta['ipd_affine']
    # the virtual feature point of each centre: T A (K P) == T (K_virtual P)
    feat_virtual, loc = decode(meta['cam2img'], trans)
    feat_composed, _ = decode(cam, trans @ affine)
    torch.testing.assert_close(feat_virtual, feat_composed)
    torch.testing.assert_close(loc, centres, atol=1e-6, rtol=0)
    # the pitfall: composing trans_mat with A *and* using the virtual cam2img applies A twice
    wrong = coder._decode_location(
        feat_virtual.floor(), feat_virtual - feat_virtual.floor(), centres[:, 2],
        torch.as_tensor(np.asarray(meta['cam2img']))[None],
        torch.as_tensor(trans @ affine)[None])
    assert (wrong - centres).abs().max() > 0.1


#: AffineResize's original KITTI image (1242 x 375) -> network input (1280 x 384)
KITTI_TO_INPUT = np.diag([4.0, 4.0, 1.0]) @ smoke_trans_mat(1242, 375).astype(np.float64)


def two_car_sample(**meta):
    """A KITTI sample with two cars; the second (x = -9 m at 12 m) leaves a zoomed-in image."""
    boxes = CameraInstance3DBoxes(torch.tensor(
        [[1.0, 1.6, 20.0, 3.9, 1.6, 1.6, 0.0], [-9.0, 1.6, 12.0, 3.9, 1.6, 1.6, 0.0]]))
    centres_img = apply_affine(KITTI_TO_INPUT, _project(np.asarray(KITTI_P2),
                                                        boxes.gravity_center.double().numpy()))
    s = sample(KITTI_P2, ori_size=(1242, 375), **meta)
    s.gt_instances_3d = InstanceData(bboxes_3d=boxes, labels_3d=torch.tensor([2, 2]),
                                     centers_2d=torch.tensor(centres_img, dtype=torch.float32),
                                     depths=boxes.gravity_center[:, 2])
    s.gt_instances = InstanceData(
        bboxes=torch.tensor(np.concatenate([centres_img - 30, centres_img + 30], 1),
                            dtype=torch.float32), labels=torch.tensor([2, 2]))
    return s, boxes


def test_ground_truth_moves_to_the_virtual_input_frame():
    to_input = KITTI_TO_INPUT
    s, boxes = two_car_sample()
    _, (s, ) = neck()((torch.zeros(1, 1, 96, 320),), [s])
    meta = s.metainfo
    # the second car (x = -9 m at 12 m) leaves the zoomed-in image: dropped from both
    assert len(s.gt_instances_3d) == 1 and len(s.gt_instances) == 1
    virtual_centres = apply_affine(to_input, _project(np.asarray(meta['cam2img']),
                                                      boxes.gravity_center.double().numpy()))
    np.testing.assert_allclose(s.gt_instances_3d.centers_2d.numpy(), virtual_centres[:1],
                               atol=1e-3)
    scale = meta['ipd_affine'][0, 0]
    box = s.gt_instances.bboxes[0].numpy()
    np.testing.assert_allclose(box[2:] - box[:2], 60 * scale, rtol=1e-5)
    torch.testing.assert_close(s.gt_instances_3d.depths, boxes.gravity_center[:1, 2])
    torch.testing.assert_close(s.gt_instances_3d.bboxes_3d.tensor, boxes.tensor[:1])


def _project(cam2img, points):
    hom = np.concatenate([points, np.ones((len(points), 1))], 1)[:, :cam2img.shape[1]]
    img = hom @ cam2img[:3].T
    return img[:, :2] / img[:, 2:3]


def test_applying_twice_is_the_identity_and_composes_the_record():
    feats = feature_map([(96, 320)], seed=2)
    once = neck()(feats, [sample(NUS_BACK, ori_size=(1600, 900))])
    affine = once.batch_data_samples[0].metainfo['ipd_affine'].copy()
    twice = neck()(*once)
    torch.testing.assert_close(twice.feats[0], once.feats[0], atol=0, rtol=0)
    s = twice.batch_data_samples[0]
    np.testing.assert_allclose(s.metainfo['ipd_affine'], affine, atol=1e-12)
    np.testing.assert_allclose(s.metainfo['ori_cam2img'], NUS_BACK)


def snapshot(s):
    """Deep copies of a data sample's metainfo and ground-truth fields."""
    return dict(meta=copy.deepcopy(s.metainfo),
                gt={key: {k: copy.deepcopy(v) for k, v in getattr(s, key).items()}
                    for key in ('gt_instances_3d', 'gt_instances') if key in s})


def assert_same(got, want, where='sample'):
    """Exact equality of nested dicts / lists of arrays, tensors, 3D boxes and plain values."""
    if isinstance(want, dict):
        assert got.keys() == want.keys(), where
        for key in want:
            assert_same(got[key], want[key], f'{where}.{key}')
    elif isinstance(want, (list, tuple)):
        assert type(got) is type(want) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same(g, w, f'{where}[{i}]')
    elif isinstance(want, torch.Tensor):
        assert got.dtype == want.dtype and torch.equal(got, want), where
    elif isinstance(want, np.ndarray):
        assert got.dtype == want.dtype, where
        np.testing.assert_array_equal(got, want, err_msg=where)
    elif isinstance(want, CameraInstance3DBoxes):
        assert_same(got.tensor, want.tensor, where)
    else:
        assert got == want, where


@pytest.mark.parametrize('ipd_record', [False, True])
def test_the_neck_changes_neither_its_samples_nor_its_features(ipd_record):
    """Pure: metainfo and ground truth of the inputs deep-equal before / after forward."""
    # with an earlier IPD's record (ori_cam2img, ipd_affine) the output composes it
    meta = dict(ipd_affine=np.diag([0.9, 0.9, 1.0]), ori_cam2img=NUS_FRONT) if ipd_record else {}
    cars, _ = two_car_sample(**meta)
    samples = [cars, sample(NUS_BACK, ori_size=(1600, 900))]
    feats = feature_map([(96, 320), (48, 160)], batch=2, channels=2, seed=7)
    before = [snapshot(s) for s in samples]
    feats_before = [f.clone() for f in feats]
    gt_objects = [(s.get('gt_instances_3d'), s.get('gt_instances')) for s in samples]
    out, virtual = neck()(feats, samples)
    for s, b, objects in zip(samples, before, gt_objects):
        assert_same(snapshot(s), b)
        assert s.get('gt_instances_3d') is objects[0] and s.get('gt_instances') is objects[1]
    for f, b in zip(feats, feats_before):
        assert torch.equal(f, b)
    # the output is what changed: a dropped car, moved centres, the virtual camera
    assert len(cars.gt_instances_3d) == 2 and len(virtual[0].gt_instances_3d) == 1
    assert not torch.equal(virtual[0].gt_instances_3d.centers_2d,
                           cars.gt_instances_3d.centers_2d[:1])
    for s, v in zip(samples, virtual):
        assert v is not s and 'ipd_affine' in v.metainfo
        assert not np.allclose(v.metainfo['cam2img'], s.metainfo['cam2img'])
    assert not any(torch.equal(o, f) for o, f in zip(out, feats))


def test_bad_inputs_raise_naming_the_sample():
    feats = feature_map([(96, 320)], batch=2)
    with pytest.raises(ValueError, match='1 data samples for a batch of 2'):
        neck()(feats, [sample(NUS_BACK)])
    bad = sample(NUS_BACK)
    bad.set_metainfo(dict(cam2img=None))
    with pytest.raises(CameraInputError, match='batch sample 1 .*no cam2img'):
        neck()(feats, [sample(NUS_BACK), bad])
    nan = copy.deepcopy(NUS_BACK)
    nan[0][0] = float('nan')
    with pytest.raises(CameraInputError, match='batch sample 0 .*non-finite'):
        neck()(feats, [sample(nan), sample(NUS_BACK)])
    zero = copy.deepcopy(NUS_BACK)
    zero[1][1] = 0.0
    with pytest.raises(CameraInputError, match='batch sample 1 .*non-positive focal'):
        neck()(feats, [sample(NUS_BACK), sample(zero)])
    tele = [[6000.0, 0, 800], [0, 6000.0, 450], [0, 0, 1]]
    with pytest.raises(CameraInputError, match='batch sample 1 .*outside scale_limits'):
        neck()(feats, [sample(NUS_BACK), sample(tele)])
    neck(scale_limits=(0.1, 4.0))(feats, [sample(NUS_BACK), sample(tele)])  # configurable
    singular = sample(NUS_BACK, trans_mat=np.zeros((3, 3)))
    with pytest.raises(CameraInputError, match='batch sample 1 .*trans_mat'):
        neck()(feats, [sample(NUS_BACK), singular])
    with pytest.raises(ValueError, match='level 0 must be a'):
        neck()((feats[0][0],), [sample(NUS_BACK)])
    first, mismatched = sample(NUS_BACK), sample(NUS_BACK)
    mismatched.gt_instances = InstanceData(bboxes=torch.zeros(2, 4), labels=torch.zeros(2))
    mismatched.gt_instances_3d = InstanceData(centers_2d=torch.zeros(3, 2))
    with pytest.raises(ValueError, match='batch sample 1 .*disagree on the number'):
        neck()(feats, [first, mismatched])
    assert 'ipd_affine' not in first.metainfo  # the inputs are never changed
    with pytest.raises(ValueError, match='batch size'):
        neck()((feats[0], feats[0][:1]), [sample(NUS_BACK), sample(NUS_BACK)])
    for kwargs in (dict(center='middle'), dict(virtual_focal=-1.0),
                   dict(scale_limits=(2.0, 1.0))):
        with pytest.raises(ValueError):
            neck(**kwargs)


def test_feature_level_equals_image_level_then_affine_resize(upstream_testdata, tmp_path):
    tail = [dict(type='AffineResize', img_scale=IMG_SCALE, down_ratio=4),
            dict(type='Pack3DDetInputs', keys=PACK_KEYS, meta_keys=IPD_META_KEYS)]
    image_level = kitti_dataset(upstream_testdata, tmp_path / 'image',
                              LOAD + [dict(type='VirtualCameraTransform')] + tail)
    feature_level = kitti_dataset(upstream_testdata, tmp_path / 'feature', LOAD + tail)
    for i in range(len(image_level)):
        want = image_level[i]['data_samples']
        _, (got, ) = neck()((torch.zeros(1, 1, 96, 320),), [feature_level[i]['data_samples']])
        for key in ('cam2img', 'ori_cam2img', 'ipd_affine', 'trans_mat'):
            np.testing.assert_allclose(np.asarray(got.metainfo[key], np.float64),
                                       np.asarray(want.metainfo[key], np.float64),
                                       rtol=1e-5, atol=1e-4, err_msg=key)
        assert len(got.gt_instances_3d) == len(want.gt_instances_3d)
        torch.testing.assert_close(got.gt_instances_3d.centers_2d,
                                   want.gt_instances_3d.centers_2d, atol=1e-2, rtol=0)
        torch.testing.assert_close(got.gt_instances_3d.depths, want.gt_instances_3d.depths)


def test_upstream_smoke_head_trains_and_predicts_on_ipd_features(upstream_testdata, tmp_path):
    import os.path as osp

    import mmdet3d
    from mmengine.config import Config
    cfg = Config.fromfile(osp.join(osp.dirname(mmdet3d.__file__),
                                   '.mim/configs/_base_/models/smoke.py'))
    head_cfg = cfg.model.bbox_head.copy()
    head_cfg.update(in_channels=32, feat_channels=32, cls_branch=(32,), reg_branch=((32,),))
    head = MODELS.build(head_cfg)
    pipeline = LOAD + [dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
                       dict(type='AffineResize', img_scale=IMG_SCALE, down_ratio=4),
                       dict(type='Pack3DDetInputs', keys=PACK_KEYS)]
    dataset = kitti_dataset(upstream_testdata, tmp_path, pipeline)
    torch.manual_seed(0)
    samples = [dataset[i]['data_samples'] for i in range(len(dataset))]
    feats, samples = neck(virtual_focal=900.0)(feature_map([(96, 320)], batch=2, channels=32),
                                               samples)
    losses = head.loss(feats, samples)
    total = sum(v for k, v in losses.items() if 'loss' in k)
    assert torch.isfinite(total) and total > 0
    total.backward()
    head.eval()
    with torch.no_grad():
        results = head.predict(feats, samples)
    assert len(results) == 2 and all(torch.isfinite(r.bboxes_3d.tensor).all() for r in results)
