"""PRTDepthEstimator learns: an overfit of a few objects (fails at lr = 0) and a run of the CPU
config through mmdet3d's own tools/train.py and tools/test.py on TrackletDataset samples."""
import copy

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmengine.config import Config
from mmengine.dataset import pseudo_collate

from mono3d_plugins.cli.mm_tools import package_config
from mono3d_plugins.prt import ObjectDepthMetric
from mono3d_plugins.synthetic.ego_sequences import generate_sequences
from tests.support.overfit import memorise
from tests.support.tool_runs import run_test, run_train, write_config

CPU_CONFIG = 'PRTFusion/prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq'
FRAMES = 3          # one sequence: 3 samples, ~20 cars


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp('prt_train_world')
    generate_sequences(str(root), sequences=1, val_sequences=0, num_frames=FRAMES, seed=3)
    return root


def load(world, monkeypatch):
    monkeypatch.setenv('MONO3D_PRT_SYNTH_ROOT', f'{world}/')
    return Config.fromfile(str(package_config(CPU_CONFIG + '.py')))


def depth_scores(model, cfg) -> dict:
    """ObjectDepthMetric of ``model`` on the training frames (test pipeline, test mode)."""
    data = copy.deepcopy(cfg.train_dataloader.dataset)
    data.test_mode = True
    dataset = DATASETS.build(data)
    batch = model.data_preprocessor(pseudo_collate([dataset[i] for i in range(len(dataset))]),
                                    training=False)
    with torch.no_grad():
        results = model.eval().predict(batch['inputs'], batch['data_samples'])
    metric = ObjectDepthMetric()
    metric.process({}, [r.to_dict() for r in results])
    return metric.compute_metrics(metric.results)


@pytest.mark.slow
def test_prt_overfits_a_few_objects_and_not_at_lr_zero(world, monkeypatch):
    cfg = load(world, monkeypatch)
    torch.manual_seed(0)
    untrained = MODELS.build(cfg.model)
    untrained.init_weights()
    before = depth_scores(untrained, cfg)
    assert before['num_objects'] >= 15 and before['abs_rel'] > 0.15   # the noisy centroids
    # lr 3e-3 oscillated (last losses 0.6 -> 7.6 with 2 threads); 1e-3 is stable with 1 and 2
    model, losses = memorise(cfg, iterations=50, lr=1e-3)
    after = depth_scores(model, cfg)
    assert np.mean(losses[-5:]) < 0.5 * losses[0]
    assert after['abs_rel'] < 0.4 * before['abs_rel']   # 0.228 -> 0.039 / 0.040 (1 / 2 threads)
    assert after['delta1'] > before['delta1']
    frozen, _ = memorise(cfg, iterations=50, lr=0.0)
    assert depth_scores(frozen, cfg)['abs_rel'] == pytest.approx(before['abs_rel'], rel=1e-6)


@pytest.mark.slow
def test_tools_train_and_test_run_the_cpu_config(world, tmp_path, monkeypatch):
    """tools/train.py (one epoch of the 3 frames repeated 20 times) then tools/test.py with
    ObjectDepthMetric: finite losses, a checkpoint, a depth error clearly below the untrained
    model's."""
    cfg = load(world, monkeypatch)
    torch.manual_seed(0)
    untrained = MODELS.build(cfg.model)
    untrained.init_weights()
    before = depth_scores(untrained, cfg)
    data = dict(data_root=f'{world}/', ann_file='tracklet_infos_train.pkl')
    path = write_config(tmp_path / 'prt_tiny.py', CPU_CONFIG,
                        "optim_wrapper = dict(optimizer=dict(lr=3e-3))\n", batch=FRAMES,
                        data=data)
    path.write_text(path.read_text() + f"""
train_dataloader = dict(
    batch_size={FRAMES}, num_workers=0, persistent_workers=False,
    dataset=dict(_delete_=True, type='RepeatDataset', times=20,
                 dataset=dict(_base_.train_dataloader.dataset, **{data!r})))
""")
    env = {'MONO3D_PRT_SYNTH_ROOT': f'{world}/'}
    checkpoint = run_train(path, tmp_path / 'train', env=env)
    metrics = run_test(path, checkpoint, tmp_path / 'test', env=env)
    assert metrics['depth/num_objects'] == before['num_objects']
    assert metrics['depth/abs_rel'] < 0.6 * before['abs_rel']
