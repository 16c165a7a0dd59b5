"""The PRTFusion configs: the paper's settings parse, build and are listed; the refiner config
runs as a tools/test.py evaluation pass over stored predictions."""
import pickle
import re
from pathlib import Path

import pytest
import torch
import yaml
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.config import Config

from mono3d_plugins.synthetic.ego_sequences import generate_sequences
from tests.support.tool_runs import run_test

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'projects/PRTFusion/configs'
CONFIGS = sorted(CONFIG_DIR.glob('*.py'))
PAPER = {'prt-fusion-n1_r50_1xb8-20e_waymo': ('prt', 1, 'waymo'),
         'prt-fusion-n3_r50_1xb8-20e_waymo': ('prt', 3, 'waymo'),
         'prt-fusion-n1_r50_1xb8-20e_kitti-mot': ('prt', 1, 'kitti_tracking'),
         'prt-fusion-n3_r50_1xb8-20e_kitti-mot': ('prt', 3, 'kitti_tracking'),
         'prt-fusion-pr_r50_1xb8-20e_kitti-det': ('pr', 0, 'kitti_det')}
CPU = {'prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq',
       'prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq'}
REFINER = 'prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq'


def load(stem):
    return Config.fromfile(str(CONFIG_DIR / f'{stem}.py'))


def test_the_expected_configs_are_there_and_listed():
    assert {p.stem for p in CONFIGS} == set(PAPER) | CPU
    meta = yaml.safe_load((CONFIG_DIR / 'metafile.yml').read_text())
    assert {m['Name'] for m in meta['Models']} == set(PAPER) | CPU
    for m in meta['Models']:
        assert m['Config'] == f"configs/PRTFusion/{m['Name']}.py"
    index = yaml.safe_load((CONFIG_DIR.parents[2] / 'model-index.yml').read_text())
    assert 'configs/PRTFusion/metafile.yml' in index['Import']


@pytest.mark.parametrize('stem', sorted(PAPER))
def test_paper_settings(stem):
    mode, n, source = PAPER[stem]
    cfg = load(stem)
    assert cfg.custom_imports == dict(imports=['mono3d_plugins'], allow_failed_imports=False)
    assert cfg.model.backbone.depth == 50 and cfg.model.backbone.type == 'mmdet.ResNet'
    assert (cfg.model.head.mode, cfg.model.head.num_prev_frames) == (mode, n)
    for loader in (cfg.train_dataloader, cfg.val_dataloader, cfg.test_dataloader):
        assert loader.dataset.source == source and loader.dataset.num_prev_frames == n
        assert loader.dataset.metainfo == dict(classes=['Car'])
    model = MODELS.build(cfg.model)
    assert type(model).__name__ == 'PRTDepthEstimator'
    assert model.head.num_prev_frames == n


def test_refiner_config_builds_without_its_files():
    cfg = load(REFINER)
    model = MODELS.build(cfg.model)
    assert type(model).__name__ == 'PRTFusion'
    assert type(model.depth_estimator).__name__ == 'PRTDepthEstimator'
    assert cfg.custom_hooks == [dict(type='PRTFusionSequenceHook')]
    assert cfg.test_evaluator.type == 'MOTMetric'


@pytest.mark.slow
def test_refiner_runs_in_tools_test(tmp_path):
    """tools/test.py on stored 'detections' (the ground-truth boxes): the refiner without an
    estimator passes them through and MOTMetric's tracking-by-detection scores them."""
    world = tmp_path / 'world'
    generate_sequences(str(world), sequences=1, val_sequences=1, num_frames=8, seed=2)
    cfg = load(REFINER)
    dataset = cfg.test_dataloader.dataset
    dataset.update(data_root=str(world), pipeline=[])
    ds = DATASETS.build(dataset)
    preds = []
    for i in range(len(ds)):
        info = ds.get_data_info(i)
        ann = info['ann_info']
        preds.append(dict(img_path=info['img_path'], pred_instances_3d=dict(
            bboxes_3d=CameraInstance3DBoxes(ann['gt_bboxes_3d'].tensor),
            scores_3d=torch.ones(len(ann['gt_labels_3d'])),
            labels_3d=torch.as_tensor(ann['gt_labels_3d']))))
    with open(tmp_path / 'preds.pkl', 'wb') as f:
        pickle.dump(preds, f)
    config = tmp_path / 'refiner.py'
    config.write_text(f"_base_ = ['mono3d_plugins::PRTFusion/{REFINER}.py']\n"
                      'model = dict(depth_estimator=None, depth_estimator_checkpoint=None)\n'
                      'test_dataloader = dict(num_workers=0, persistent_workers=False)\n')
    checkpoint = tmp_path / 'empty.pth'
    torch.save(dict(meta={}, state_dict={}), checkpoint)
    env = {'MONO3D_PRT_SYNTH_ROOT': str(world),
           'MONO3D_PRT_PREDICTIONS': str(tmp_path / 'preds.pkl')}
    metrics = run_test(config, checkpoint, tmp_path / 'work', env=env)
    line = [t for t in next((tmp_path / 'work').glob('*/*.log')).read_text().splitlines()
            if 'Epoch(test)' in t][-1]
    counts = {k: int(v) for k, v in re.findall(r'MOT/(IDSW|CLR_FP|CLR_TP|num_gt_dets): (\d+)',
                                                line)}
    # exact boxes: one track per object, no switch, no false positive; the first frames
    # of a track are shown (min_hits 3 from the sequence start), MOTP near 1 (Kalman-smoothed)
    assert counts['IDSW'] == 0 and counts['CLR_FP'] == 0
    assert counts['CLR_TP'] > 0.8 * counts['num_gt_dets']
    assert metrics['MOT/MOTA'] > 0.8 and metrics['MOT/MOTP'] > 0.99
