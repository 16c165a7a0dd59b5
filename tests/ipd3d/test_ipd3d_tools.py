"""IPD3D configs through mmdet3d's own tools/train.py and tools/test.py (slow: minutes on a CPU).

Small configs in ``tmp_path`` inherit the shipped ones by ``mono3d_plugins::IPD3D/...`` and
change only the data (tiny synthetic worlds, the real KITTI / nuScenes samples), the budget
(1 epoch, batch <= 2, smaller inputs through ``--cfg-options``), DCN (off on the CPU) and the
pretrained-weight download (off).
"""
import json

import pytest
from mmengine.config import Config

from mono3d_plugins import synthetic
from mono3d_plugins.cli.mm_tools import package_config
from tests.support.tool_runs import input_size, run_test, run_train, write_config
from tests.support.upstream_samples import write_kitti_mono3d_infos, write_nuscenes_mono3d_infos

pytestmark = pytest.mark.slow

SCALE = 0.2  # synthetic nuScenes cameras at 320 x 180, which is also the network input here
NO_DOWNLOAD_NO_DCN = 'model = dict(backbone=dict(init_cfg=None), neck=dict(use_dcn=False))\n'


@pytest.fixture(scope='module')
def synth_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('ipd3d_synth')
    cameras = tuple(synthetic.PRESETS[name].scaled(SCALE) for name in ('nus_front', 'nus_rear'))
    synthetic.generate(root, frames=4, val_frames=2, cameras=cameras, seed=7, progress=False)
    return root


@pytest.mark.parametrize('base, body', [
    ('smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d', ''),
    # Phi in pixels of these scaled images: the same s = Phi / f as 1000 px at full size
    ('ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d',
     f'model = dict(ipd_neck=dict(virtual_focal={1000.0 * SCALE}))\n'),
], ids=['smoke', 'ipd'])
def test_cpu_pair_trains_on_the_front_camera_and_tests_on_both(synth_root, tmp_path, base, body):
    cfg = write_config(tmp_path / 'cfg.py', f'IPD3D/{base}', body)
    env = {'MONO3D_SYNTH_ROOT': f'{synth_root}/'}
    options = input_size(cfg, (320, 180), 'train_dataloader.dataset.pipeline',
                         'test_dataloader.dataset.datasets.0.pipeline',
                         'test_dataloader.dataset.datasets.1.pipeline')
    checkpoint = run_train(cfg, tmp_path / 'train', env, options)
    metrics = run_test(cfg, checkpoint, tmp_path / 'test', env, options)
    for camera in ('front', 'rear'):
        assert metrics[f'CameraGroup/{camera}/num_images'] == 2
        assert metrics[f'CameraGroup/{camera}/num_gts'] > 0
        assert 0.0 <= metrics[f'CameraGroup/{camera}/mAP'] <= 1.0


def kitti_data(tmp_path, upstream_testdata) -> dict:
    """The two real KITTI frames (KittiMetric-ready: positional sample_idx, GT scores)."""
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    return dict(data_root=spec['data_root'], ann_file=spec['ann_file'],
                data_prefix=spec['data_prefix'])


def test_kitti_config_on_the_real_kitti_frames(upstream_testdata, tmp_path):
    data = kitti_data(tmp_path, upstream_testdata)
    body = NO_DOWNLOAD_NO_DCN + f"test_evaluator = dict(ann_file={data['ann_file']!r})\n"
    cfg = write_config(tmp_path / 'cfg.py', 'IPD3D/ipd3d_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d',
                       body, data=data)
    options = input_size(cfg, (640, 192), 'train_dataloader.dataset.pipeline',
                         'test_dataloader.dataset.pipeline')
    metrics = run_test(cfg, run_train(cfg, tmp_path / 'train', options=options),
                       tmp_path / 'test', options=options)
    prefix = 'Kitti metric/pred_instances_3d/KITTI/'
    for name in ('Car_BEV_AP40_moderate_strict', 'Car_3D_AP40_moderate_strict',
                 'Pedestrian_3D_AP40_moderate_strict'):
        assert 0.0 <= metrics[prefix + name] <= 100.0


def test_nuscenes_training_and_zero_shot_kitti_test(upstream_testdata, tmp_path, monkeypatch):
    """DLA-34 variant on the real CAM_BACK_LEFT sample, then its checkpoint zero-shot on KITTI."""
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    # the nuScenes configs parse only with a priors file; the one sample lacks most classes,
    # so these are plausible round numbers for a one-epoch run, not statistics
    priors = tmp_path / 'priors.json'
    classes = ['car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
               'motorcycle', 'pedestrian', 'traffic_cone', 'barrier']
    priors.write_text(json.dumps(dict(classes=classes, base_depth=[30.0, 20.0],
                                      base_dims=[[4.6, 1.7, 1.9]] * 10)))
    monkeypatch.setenv('IPD3D_NUS_PRIORS', str(priors))  # also seen by the tool subprocesses
    data = dict(data_root=spec['data_root'], ann_file=spec['ann_file'],
                data_prefix=spec['data_prefix'])
    # NuScenesMetric needs the devkit's tables, absent here: CameraGroupMetric only
    body = NO_DOWNLOAD_NO_DCN + "test_evaluator = [dict(type='CameraGroupMetric')]\n"
    cfg = write_config(tmp_path / 'nus.py', 'IPD3D/ipd3d_dla34_dlaneck_gn-all_8xb4-24e_nus-mono3d',
                       body, batch=1, data=data)
    options = input_size(cfg, (448, 256), 'train_dataloader.dataset.pipeline',
                         'test_dataloader.dataset.pipeline')
    checkpoint = run_train(cfg, tmp_path / 'train', options=options)
    metrics = run_test(cfg, checkpoint, tmp_path / 'test', options=options)
    assert metrics['CameraGroup/front_side/num_images'] == 1
    assert metrics['CameraGroup/front_side/num_gts'] == 5

    # the zero-shot config with this checkpoint's (DLA-34, DCN off) network
    dla = Config.fromfile(str(package_config(
        'IPD3D/ipd3d_dla34_dlaneck_gn-all_8xb4-24e_nus-mono3d.py'))).model
    backbone = dict(dla.backbone.to_dict(), _delete_=True, init_cfg=None)
    neck = dict(dla.neck.to_dict(), _delete_=True, use_dcn=False)
    kitti = kitti_data(tmp_path, upstream_testdata)
    body = (f'model = dict(data_preprocessor=dict(pad_size_divisor=32), backbone={backbone!r},\n'
            f'             neck={neck!r}, bbox_head=dict(in_channels=64, feat_channels=64))\n'
            f"test_evaluator = [dict(type='KittiMetric', ann_file={kitti['ann_file']!r},\n"
            "                       metric='bbox')]\n")
    zero_shot = write_config(tmp_path / 'zero_shot.py',
                             'IPD3D/ipd3d_hourglass104_8xb4-24e_nus-to-kitti-mono3d', body, batch=1,
                             data=kitti)
    # half of both configs' inputs: the same network-input virtual focal (Phi unchanged)
    metrics = run_test(zero_shot, checkpoint, tmp_path / 'zero_shot',
                       options=input_size(zero_shot, (640, 192),
                                          'test_dataloader.dataset.pipeline'))
    prefix = 'Kitti metric/pred_instances_3d/KITTI/'
    for name in ('Car_BEV_AP40_easy_strict', 'Car_BEV_AP40_moderate_strict',
                 'Car_BEV_AP40_hard_strict', 'Car_3D_AP40_moderate_strict'):
        assert 0.0 <= metrics[prefix + name] <= 100.0
