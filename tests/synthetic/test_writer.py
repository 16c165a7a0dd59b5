"""Written worlds: determinism, file layout, info contents, upstream loading, CLI."""
import os
import pickle

import cv2
import numpy as np
import pytest

from mono3d_plugins.cli.synth import main as synth_main
from mono3d_plugins.synthetic import (
    PRESETS,
    dataset_cfg,
    generate,
    load_manifest,
    render,
    sample_scene,
)

MONO_PIPELINE = [
    dict(type='LoadImageFromFileMono3D'),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=True,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    dict(type='Pack3DDetInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'attr_labels', 'gt_bboxes_3d',
               'gt_labels_3d', 'centers_2d', 'depths']),
]


def _cameras():
    return [PRESETS['kitti'].scaled(0.25), PRESETS['nus_front'].scaled(0.2),
            PRESETS['nus_rear'].scaled(0.2)]


def _load(path):
    with open(path, 'rb') as f:
        return pickle.load(f)


def _files(root):
    out = {}
    for folder, _, names in os.walk(root):
        for name in names:
            path = os.path.join(folder, name)
            with open(path, 'rb') as f:
                out[os.path.relpath(path, root)] = f.read()
    return out


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    """3 train + 2 val frames of seed 3 seen by three small cameras (KITTI taxonomy)."""
    out = tmp_path_factory.mktemp('world')
    cams = _cameras()
    return out, cams, generate(out, 3, cameras=cams, seed=3, val_frames=2, progress=False)


@pytest.fixture(scope='module')
def nus_world(tmp_path_factory):
    """2 train + 1 val frames of seed 5, nuScenes taxonomy, front and rear cameras."""
    out = tmp_path_factory.mktemp('nus_world')
    cams = _cameras()[1:]
    generate(out, 2, cameras=cams, seed=5, val_frames=1, taxonomy='nuscenes', progress=False)
    return out, cams


def test_same_seed_gives_identical_bytes_other_seed_differs(tmp_path):
    cam = PRESETS['kitti'].scaled(0.2)
    for name, seed in (('a', 1), ('b', 1), ('c', 2)):
        generate(tmp_path / name, 2, cameras=[cam], seed=seed, val_frames=1, progress=False)
    a, b, c = (_files(tmp_path / n) for n in 'abc')
    assert len(a) == 3 + 3 + 2 + 1  # images, depth maps, infos, manifest
    assert a == b
    assert a.keys() == c.keys()
    assert a['images/kitti/000000.png'] != c['images/kitti/000000.png']
    assert a['kitti_infos_train.pkl'] != c['kitti_infos_train.pkl']


def test_layout_and_kitti_style_infos(world):
    out, cams, paths = world
    assert sorted(paths) == sorted([f'{c.name}_infos_{s}' for c in cams for s in ('train', 'val')]
                                   + ['mv_infos_train', 'mv_infos_val', 'manifest'])
    manifest = load_manifest(out)
    assert (manifest['frames'], manifest['val_frames'], manifest['seed']) == (3, 2, 3)
    for cam in cams:
        for split, frames in (('train', [0, 1, 2]), ('val', [3, 4])):
            infos = _load(paths[f'{cam.name}_infos_{split}'])
            assert infos['metainfo']['categories'] == {'Pedestrian': 0, 'Cyclist': 1, 'Car': 2}
            assert infos['metainfo']['dataset'] == 'kitti'
            assert infos['metainfo']['info_version'] == '1.1'
            assert [d['sample_idx'] for d in infos['data_list']] == list(range(len(frames)))
            for info, frame in zip(infos['data_list'], frames):
                img = info['images']['CAM2']
                assert img['img_path'] == f'{frame:06d}.png' == info['token'] + '.png'
                assert os.path.isfile(out / 'images' / cam.name / img['img_path'])
                assert os.path.isfile(out / 'depth' / cam.name / img['depth_map'])
                assert (img['height'], img['width']) == (cam.height, cam.width)
                np.testing.assert_allclose(img['cam2img'], cam.cam2img)
                np.testing.assert_allclose(img['lidar2cam'], cam.lidar2cam)
                np.testing.assert_allclose(img['lidar2img'], cam.cam2img @ cam.lidar2cam)
                np.testing.assert_allclose(info['images']['R0_rect'], np.eye(4))
                cam_inst = info['cam_instances']['CAM2']
                assert [dict(i, score=0.0) for i in cam_inst] == info['instances']
                assert all('score' not in i for i in cam_inst)


def test_infos_and_files_are_what_the_renderer_produced(world):
    out, cams, paths = world
    cam = cams[0]
    info = _load(paths['kitti_infos_val'])['data_list'][1]  # frame 4
    res = render(sample_scene(3, 4, 'kitti'), cam)
    image = cv2.imread(str(out / 'images' / 'kitti' / '000004.png'))
    np.testing.assert_array_equal(image, res.image)
    depth = cv2.imread(str(out / 'depth' / 'kitti' / '000004.png'), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16
    near = res.depth < 200
    np.testing.assert_allclose(depth[near] / 256.0, res.depth[near], atol=0.5 / 256 + 1e-6)
    visible = [v for v in res.views if v.visible]
    insts = info['cam_instances']['CAM2']
    assert len(insts) == len(visible) > 0
    for inst, v in zip(insts, visible):
        assert inst['index'] == v.index
        np.testing.assert_allclose(inst['bbox_3d'], v.bbox_3d)
        np.testing.assert_allclose(inst['bbox'], v.bbox)
        np.testing.assert_allclose(inst['center_2d'], v.center_2d)
        assert inst['depth'] == pytest.approx(v.depth)
        assert (inst['occluded'], inst['truncated']) == (v.occluded, pytest.approx(v.truncated))
        assert inst['alpha'] == pytest.approx(v.alpha)
        assert inst['difficulty'] in (-1, 0, 1, 2)


def test_multi_view_infos(world):
    import torch
    from mmdet3d.structures import Box3DMode, LiDARInstance3DBoxes

    out, cams, paths = world
    mv = _load(paths['mv_infos_train'])
    per_cam = {c.info_key: _load(paths[f'{c.name}_infos_train']) for c in cams}
    for idx, info in enumerate(mv['data_list']):
        assert list(info['images']) == [c.info_key for c in cams]
        assert info['sample_idx'] == idx and 'token' in info
        np.testing.assert_allclose(info['ego2global'], np.eye(4))
        seen = set()
        for cam in cams:
            img = info['images'][cam.info_key]
            np.testing.assert_allclose(img['cam2img'], cam.intrinsics)
            np.testing.assert_allclose(img['cam2ego'], cam.cam2ego)
            np.testing.assert_allclose(np.linalg.inv(img['lidar2cam']) @ [0, 0, 0, 1],
                                       np.linalg.inv(info['lidar_points']['lidar2ego'])
                                       @ cam.cam2ego @ [0, 0, 0, 1])
            kitti_style = per_cam[cam.info_key]['data_list'][idx]['cam_instances']['CAM2']
            mv_inst = info['cam_instances'][cam.info_key]
            assert len(mv_inst) == len(kitti_style)
            for a, b in zip(mv_inst, kitti_style):
                gravity = np.array(b['bbox_3d'])
                gravity[1] -= gravity[4] / 2
                np.testing.assert_allclose(a['bbox_3d'], gravity, atol=1e-12)
                assert a['velocity'] == [0.0, 0.0] and a['bbox_3d_isvalid'] is True
                seen.add(a['index'])
            # frame-level LiDAR boxes convert to this camera's boxes (correct_yaw:
            # the default yaw formula assumes a camera looking along lidar +x)
            lidar = {i['index']: i['bbox_3d'] for i in info['instances']}
            for b in kitti_style:
                box = LiDARInstance3DBoxes(torch.tensor([lidar[b['index']]]),
                                           origin=(0.5, 0.5, 0.5))
                cam_box = box.convert_to(Box3DMode.CAM, torch.tensor(img['lidar2cam']),
                                         correct_yaw=True)
                np.testing.assert_allclose(cam_box.tensor[0, :6].numpy(), b['bbox_3d'][:6],
                                           atol=1e-5)
                assert np.cos(cam_box.tensor[0, 6].item() - b['bbox_3d'][6]) == pytest.approx(1)
        assert {i['index'] for i in info['instances']} == seen


def test_kitti_dataset_loads_the_written_boxes(world):
    from mmdet3d.registry import DATASETS

    out, _, paths = world
    infos = _load(paths['kitti_infos_train'])['data_list']
    ds = DATASETS.build(dataset_cfg(out, 'kitti', 'train', MONO_PIPELINE))
    assert len(ds) == 3
    for i, info in enumerate(infos):
        inst = info['cam_instances']['CAM2']
        assert inst  # every frame of this world shows objects to this camera
        sample = ds[i]
        gt3d = sample['data_samples'].gt_instances_3d
        gt2d = sample['data_samples'].gt_instances
        np.testing.assert_allclose(gt3d.bboxes_3d.tensor.numpy(),
                                   np.array([x['bbox_3d'] for x in inst]), rtol=1e-6, atol=1e-5)
        np.testing.assert_array_equal(gt3d.labels_3d.numpy(), [x['bbox_label_3d'] for x in inst])
        np.testing.assert_allclose(gt2d.bboxes.numpy(), [x['bbox'] for x in inst], atol=1e-4)
        np.testing.assert_allclose(gt3d.centers_2d.numpy(), [x['center_2d'] for x in inst],
                                   atol=1e-4)
        np.testing.assert_allclose(gt3d.depths.numpy(), [x['depth'] for x in inst], rtol=1e-6)
        assert tuple(sample['inputs']['img'].shape[1:]) == (info['images']['CAM2']['height'],
                                                            info['images']['CAM2']['width'])
        np.testing.assert_allclose(sample['data_samples'].metainfo['cam2img'],
                                   info['images']['CAM2']['cam2img'])
    val = DATASETS.build(dataset_cfg(out, 'kitti', 'val', MONO_PIPELINE))
    assert val.test_mode and len(val) == 2


def test_nuscenes_dataset_loads_the_written_boxes(nus_world):
    from mmdet3d.registry import DATASETS

    out, cams = nus_world
    ds = DATASETS.build(dataset_cfg(out, 'mv', 'train', MONO_PIPELINE))
    assert len(ds) == 2 * len(cams)  # one sample per frame and camera
    checked = 0
    for i in range(len(ds)):
        frame, cam = divmod(i, len(cams))
        inst = _load(out / f'{cams[cam].name}_infos_train.pkl')['data_list'][frame][
            'cam_instances']['CAM2']
        assert len(ds.get_data_info(i)['ann_info']['gt_labels_3d']) == len(inst)
        if not inst:  # upstream packing fails on empty samples; training filters them
            continue
        checked += 1
        sample = ds[i]
        gt3d = sample['data_samples'].gt_instances_3d
        # loaded from gravity centres with origin (0.5, 0.5, 0.5): bottom centres again
        boxes = gt3d.bboxes_3d.tensor.numpy()
        assert boxes.shape[1] == 9  # + velocity
        np.testing.assert_allclose(boxes[:, :7], [x['bbox_3d'] for x in inst], atol=1e-5)
        np.testing.assert_allclose(boxes[:, 7:], 0)
        np.testing.assert_array_equal(gt3d.labels_3d.numpy(), [x['bbox_label_3d'] for x in inst])
        np.testing.assert_array_equal(gt3d.attr_labels.numpy(), [x['attr_label'] for x in inst])
        assert tuple(sample['inputs']['img'].shape[1:]) == (cams[cam].height, cams[cam].width)
    assert checked >= 2


def test_kitti_metric_reads_the_ground_truth(world):
    from mmdet3d.evaluation import KittiMetric
    from mmengine import load

    _, _, paths = world
    infos = load(paths['kitti_infos_val'])
    annos = KittiMetric(ann_file=paths['kitti_infos_val']).convert_annos_to_kitti_annos(infos)
    for info in annos:
        kitti = info['kitti_annos']
        assert len(kitti['name']) == len(info['instances'])
        assert set(kitti['name']) <= {'Car', 'Pedestrian', 'Cyclist'}
        assert kitti['location'].shape == (len(kitti['name']), 3)


def test_dataset_cfg_conventions_and_errors(world, nus_world):
    out, _, _ = world
    cfg = dataset_cfg(out, 'nus_rear', 'val', [])
    assert cfg['type'] == 'KittiDataset' and cfg['ann_file'] == 'nus_rear_infos_val.pkl'
    assert cfg['data_prefix'] == dict(img='images/nus_rear') and cfg['test_mode']
    mv = dataset_cfg(nus_world[0], 'mv', 'train', [])
    assert mv['data_prefix'] == dict(CAM_FRONT='images/nus_front', CAM_BACK='images/nus_rear')
    assert mv['metainfo']['classes'][0] == 'car' and mv['use_valid_flag']
    with pytest.raises(ValueError, match='NuScenesDataset cannot name'):
        dataset_cfg(out, 'mv', 'train', [])
    with pytest.raises(ValueError, match='KittiDataset cannot name'):
        dataset_cfg(nus_world[0], 'nus_front', 'train', [])
    with pytest.raises(ValueError, match="'nus_left'.*kitti, mv, nus_front, nus_rear"):
        dataset_cfg(out, 'nus_left', 'train', [])
    with pytest.raises(ValueError, match='split'):
        dataset_cfg(out, 'kitti', 'test', [])
    with pytest.raises(FileNotFoundError, match='no synthetic world'):
        dataset_cfg(out / 'images', 'kitti', 'train', [])


@pytest.mark.parametrize('kwargs, match', [
    (dict(frames=0), 'frames must be an integer >= 1'),
    (dict(frames=-2), 'frames must be an integer >= 1'),
    (dict(frames=2.5), 'frames must be an integer >= 1'),
    (dict(frames=1, val_frames=-1), 'val_frames'),
    (dict(frames=1, cameras=('kitti', 'fisheye')), r"'fisheye'.*valid presets: kitti"),
    (dict(frames=1, cameras=('kitti', 'kitti')), 'distinct names'),
    (dict(frames=1, cameras=()), 'at least one camera'),
    (dict(frames=1, taxonomy='coco'), "'coco'"),
])
def test_bad_input_is_rejected_before_writing(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        generate(tmp_path / 'w', progress=False, **kwargs)
    assert not (tmp_path / 'w').exists()


def test_cli_writes_a_world_and_reports_bad_input(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(PRESETS, 'tiny', PRESETS['kitti'].scaled(0.15, name='tiny'))
    assert synth_main(['--out', str(tmp_path / 'w'), '--frames', '2', '--cameras', 'tiny',
                       '--seed', '4', '--val-frames', '0', '--no-progress']) == 0
    assert 'tiny_infos_train' in capsys.readouterr().out
    assert len(_load(tmp_path / 'w' / 'tiny_infos_train.pkl')['data_list']) == 2
    assert _load(tmp_path / 'w' / 'tiny_infos_val.pkl')['data_list'] == []
    for argv, match in ((['--frames', '0'], 'frames must be'),
                        (['--frames', '1', '--cameras', 'kitti,nus_side'], "'nus_side'")):
        with pytest.raises(SystemExit) as exc:
            synth_main(['--out', str(tmp_path / 'bad')] + argv)
        assert exc.value.code == 2 and match in capsys.readouterr().err


def test_the_scene_does_not_depend_on_the_camera_set(tmp_path):
    cams = _cameras()
    generate(tmp_path / 'one', 2, cameras=cams[:1], seed=9, val_frames=0, progress=False)
    generate(tmp_path / 'all', 2, cameras=cams, seed=9, val_frames=0, progress=False)
    one, both = _files(tmp_path / 'one'), _files(tmp_path / 'all')
    for key in ('images/kitti/000001.png', 'depth/kitti/000001.png', 'kitti_infos_train.pkl'):
        assert one[key] == both[key]
