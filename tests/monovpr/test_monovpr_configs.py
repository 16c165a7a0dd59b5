"""projects/MonoVPR/configs: every config parses, is shipped with the wheel and in the
metafile, the paper's setting is the paper's, and each ablation changes only its own switch."""
from pathlib import Path

import pytest
import yaml
from mmdet3d.registry import MODELS
from mmengine.config import Config

from mono3d_plugins.cli.mm_tools import package_config
from tests.support.monovpr_model import make_shape_basis

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'projects' / 'MonoVPR' / 'configs'
CONFIGS = sorted(CONFIG_DIR.glob('*.py'))
SUFFIX = 'res2net101-fpn_2xb2-e2e-40e_apollocar3d'
MAIN = f'monovpr_{SUFFIX}'
CPU = 'monovpr_r18-fpn_1xb2-cpu_synthetic-apollocar3d'
BAAM_HDCA = dict(context_levels=(-1, ), context_pool=(2, 4), gda='none')
BAAM_BIMR = dict(num_mha_layers=0, with_offsets=False)
#: ablation -> the only keys of roi_head.hdca_head / bimr_head it changes
ABLATIONS = {
    'baseline': dict(hdca_head=BAAM_HDCA, bimr_head=BAAM_BIMR),
    'hdca': dict(bimr_head=BAAM_BIMR),
    'bimr': dict(hdca_head=BAAM_HDCA),
    'bimr-t1': dict(bimr_head=dict(num_iters=1)),
    'bimr-t2': dict(bimr_head=dict(num_iters=2)),
    'bimr-t4': dict(bimr_head=dict(num_iters=4)),
    'nogda': dict(hdca_head=dict(gda='none')),
    'ldp': dict(hdca_head=dict(gda='ldp')),
    'ggp': dict(hdca_head=dict(gda='ggp')),
    'fixedw': dict(bimr_head=dict(learnable_fusion=False)),
}


def load(stem):
    return Config.fromfile(str(CONFIG_DIR / f'{stem}.py'))


def test_the_expected_configs_are_there():
    expected = {MAIN, CPU, 'monovpr-2d_res2net101-fpn_2xb2-40e_apollocar3d',
                'monovpr_r50-fpn_2xb2-e2e-40e_apollocar3d'}
    expected |= {f'monovpr-{name}_{SUFFIX}' for name in ABLATIONS}
    assert {p.stem for p in CONFIGS} == expected


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
def test_config_parses_and_is_packaged(path):
    cfg = Config.fromfile(str(path))
    assert cfg.custom_imports == dict(imports=['mono3d_plugins'], allow_failed_imports=False)
    assert cfg.model.type == 'MonoVPR' and cfg.model.roi_head.type == 'MonoVPRRoIHead'
    assert cfg.test_evaluator.type == 'A3DPMetric'
    assert cfg.test_evaluator.shape_basis_file == cfg.model.roi_head.shape_basis
    assert package_config(f'MonoVPR/{path.name}').read_text() == path.read_text()


def test_metafile_lists_every_config():
    meta = yaml.safe_load((CONFIG_DIR / 'metafile.yml').read_text())
    names = [m['Name'] for m in meta['Models']]
    assert sorted(names) == sorted(p.stem for p in CONFIGS) and len(set(names)) == len(names)
    for model in meta['Models']:
        assert model['Config'] == f"configs/MonoVPR/{model['Name']}.py"


def test_paper_setting():
    cfg = load(MAIN)
    assert cfg.model.backbone.type == 'mmdet.Res2Net' and cfg.model.backbone.depth == 101
    head = cfg.model.roi_head
    assert head.loss_weights == dict(translation=0.5, rotation=1.0, shape=3.0, spatial=0.01)
    assert head.hdca_head.gda == 'full' and head.hdca_head.with_relation
    assert head.bimr_head.num_iters == 3 and head.bimr_head.learnable_fusion
    assert head.nms_3d == dict(max_dx=2.0, max_dz=1.5) and head.with_3d_loss
    assert cfg.optim_wrapper.optimizer.type == 'AdamW' and cfg.optim_wrapper.optimizer.lr == 1e-4
    decay = cfg.param_scheduler[-1]
    assert decay.milestones == [cfg.max_epochs - 10] and decay.gamma == 0.1  # 1e-5, last 10
    assert cfg.train_dataloader.batch_size * 2 == 4  # 2 GPUs x 2: global batch 4
    stage1 = load('monovpr-2d_res2net101-fpn_2xb2-40e_apollocar3d')
    assert not stage1.model.roi_head.with_3d_loss and stage1.load_from is None
    assert cfg.load_from.startswith('work_dirs/monovpr-2d_res2net101-fpn_2xb2-40e_apollocar3d/')


@pytest.mark.parametrize('name', list(ABLATIONS))
def test_ablation_changes_only_its_switch(name):
    main = load(MAIN).model.roi_head
    ablation = load(f'monovpr-{name}_{SUFFIX}').model.roi_head
    for part in ('hdca_head', 'bimr_head'):
        changed = ABLATIONS[name].get(part, {})
        expected = dict(main[part], **changed)
        assert dict(ablation[part]) == expected, part
    rest = {k: v for k, v in main.items() if k not in ('hdca_head', 'bimr_head')}
    assert {k: v for k, v in ablation.items() if k not in ('hdca_head', 'bimr_head')} == rest


@pytest.mark.parametrize('stem', [CPU, f'monovpr-baseline_{SUFFIX}'])
def test_config_builds(stem):
    cfg = load(stem).model
    cfg.backbone.init_cfg = None  # no download
    cfg.roi_head.shape_basis = make_shape_basis()
    model = MODELS.build(cfg)
    assert type(model).__name__ == 'MonoVPR'
    if stem == CPU:
        assert model.roi_head.hdca_head.gda.mode == 'full'
    else:
        assert not model.roi_head.bimr_head.with_offsets
