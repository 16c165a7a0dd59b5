"""GAC3D configs through mmdet3d's own tools/train.py and tools/test.py (slow: minutes on a
CPU): the CPU pair on a tiny synthetic world (rendered depth maps as the external guidance),
and the KITTI configs on the real KITTI frames."""
import pytest

from mono3d_plugins import synthetic
from tests.support.tool_runs import input_size, run_test, run_train, write_config
from tests.support.upstream_samples import write_kitti_mono3d_infos

pytestmark = pytest.mark.slow

KITTI_PREFIX = 'Kitti metric/pred_instances_3d/KITTI/'
SMALL = 'model = dict(backbone=dict(init_cfg=None))\n'


@pytest.fixture(scope='module')
def synth_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('gac3d_synth')
    synthetic.generate(root, frames=4, val_frames=2, cameras=('kitti', ), seed=11,
                       progress=False)
    return root


@pytest.mark.parametrize('base', ['gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d',
                                  'gac3d-baseline_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d'],
                         ids=['gac3d', 'baseline'])
def test_cpu_pair_trains_and_tests_on_the_synthetic_world(synth_root, tmp_path, base):
    cfg = write_config(tmp_path / 'cfg.py', f'GAC3D/{base}', '')
    env = {'MONO3D_SYNTH_ROOT': f'{synth_root}/'}
    checkpoint = run_train(cfg, tmp_path / 'train', env)
    metrics = run_test(cfg, checkpoint, tmp_path / 'test', env)
    assert metrics['CameraGroup/kitti/num_images'] == 2
    assert metrics['CameraGroup/kitti/num_gts'] > 0
    assert 0.0 <= metrics[KITTI_PREFIX + 'Car_3D_AP40_moderate_strict'] <= 100.0


def test_kitti_configs_on_the_real_kitti_frames(upstream_testdata, tmp_path):
    """The baseline and the LiDAR-supervised e2e config (frame 000000 has the Velodyne scan:
    the e2e training set is that frame; both test on the two frames with KittiMetric)."""
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    data = dict(data_root=spec['data_root'], ann_file=spec['ann_file'],
                data_prefix=spec['data_prefix'])
    evaluator = f"test_evaluator = dict(ann_file={spec['ann_file']!r})\n"
    baseline = write_config(tmp_path / 'baseline.py',
                            'GAC3D/gac3d-baseline_res18-ctneck_1xb8-70e_kitti-mono3d',
                            SMALL + evaluator, data=data)
    options = input_size(baseline, (640, 192), 'train_dataloader.dataset.pipeline',
                         'test_dataloader.dataset.pipeline')
    metrics = run_test(baseline, run_train(baseline, tmp_path / 'baseline_train',
                                           options=options),
                       tmp_path / 'baseline_test', options=options)
    assert 0.0 <= metrics[KITTI_PREFIX + 'Car_3D_AP40_moderate_strict'] <= 100.0

    e2e_train = dict(data, data_prefix=dict(spec['data_prefix'], pts='training/velodyne'),
                     indices=[0])
    e2e = write_config(tmp_path / 'e2e.py', 'GAC3D/gac3d-e2e_res18-ctneck_1xb8-70e_kitti-mono3d',
                       SMALL + evaluator, batch=1, data=data, train_data=e2e_train)
    options = input_size(e2e, (640, 192), 'train_dataloader.dataset.pipeline',
                         'test_dataloader.dataset.pipeline')
    metrics = run_test(e2e, run_train(e2e, tmp_path / 'e2e_train', options=options),
                       tmp_path / 'e2e_test', options=options)
    assert 0.0 <= metrics[KITTI_PREFIX + 'Car_3D_AP40_moderate_strict'] <= 100.0
