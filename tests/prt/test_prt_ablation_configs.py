"""The Table IV ablation configs (projects/PRTFusion/configs/ablations): each is the paper's
Waymo setting with one head mode / number of frames, builds, and is listed."""
from pathlib import Path

import pytest
import yaml
from mmdet3d.registry import MODELS
from mmengine.config import Config

ROOT = Path(__file__).resolve().parents[2]
ABLATIONS = ROOT / 'projects/PRTFusion/configs/ablations'
EXPECTED = {'prt-fusion-rgb_r50_1xb8-20e_waymo': ('rgb', 0, True),
            'prt-fusion-pl_r50_1xb8-20e_waymo': ('pl', 0, False),
            'prt-fusion-pr_r50_1xb8-20e_waymo': ('pr', 0, True),
            'prt-fusion-t-n1_r50_1xb8-20e_waymo': ('t', 1, False),
            'prt-fusion-t-n3_r50_1xb8-20e_waymo': ('t', 3, False)}


def test_the_ablations_are_there_and_listed():
    assert {p.stem for p in ABLATIONS.glob('*.py')} == set(EXPECTED)
    meta = yaml.safe_load((ABLATIONS / 'metafile.yml').read_text())
    assert [m['Name'] for m in meta['Models']] == list(EXPECTED)
    for m in meta['Models']:
        assert m['Config'] == f"configs/PRTFusion/ablations/{m['Name']}.py"
        assert m['In Collection'] == 'PRTFusion'
    index = yaml.safe_load((ROOT / 'model-index.yml').read_text())
    assert 'configs/PRTFusion/ablations/metafile.yml' in index['Import']


@pytest.mark.parametrize('stem', sorted(EXPECTED))
def test_ablation_changes_only_the_mode_and_frames(stem):
    mode, n, rgb = EXPECTED[stem]
    cfg = Config.fromfile(str(ABLATIONS / f'{stem}.py'))
    paper = Config.fromfile(str(ABLATIONS.parent / 'prt-fusion-n1_r50_1xb8-20e_waymo.py'))
    assert (cfg.model.head.mode, cfg.model.head.num_prev_frames) == (mode, n)
    def rest(dataset):
        return {k: v for k, v in dataset.items() if k != 'num_prev_frames'}

    for name in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        assert cfg[name].dataset.num_prev_frames == n
        assert rest(cfg[name].dataset) == rest(paper[name].dataset)
    assert (cfg.model.backbone == paper.model.backbone) if rgb else cfg.model.backbone is None
    head = {k: v for k, v in cfg.model.head.items() if k not in ('mode', 'num_prev_frames')}
    assert head == {k: v for k, v in paper.model.head.items()
                    if k not in ('mode', 'num_prev_frames')}
    assert cfg.optim_wrapper == paper.optim_wrapper and cfg.train_cfg == paper.train_cfg
    model = MODELS.build(cfg.model)
    assert (model.head.mode, model.head.num_prev_frames) == (mode, n)
    assert (model.backbone is not None) == rgb
