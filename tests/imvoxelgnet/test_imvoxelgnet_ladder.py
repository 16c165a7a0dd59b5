"""benchmarks/imvoxelgnet_ladder.py: the Table 2 rows are the shipped CPU config with only the
two modules changed (same data, classes, budget and seed), and they build."""

import pytest
from mmdet3d.registry import MODELS
from mmengine.config import Config

from tests.support.benchmarks import load_benchmark


@pytest.fixture(scope='module')
def ladder():
    return load_benchmark('imvoxelgnet_ladder')


def test_rows_differ_only_in_the_two_modules(ladder, tmp_path):
    args = ladder.parse_args(['--epochs', '6', '--classes', 'bed', 'sofa', 'table'])
    world = tmp_path / 'world'
    configs = {(arm, seed): Config.fromfile(str(ladder.arm_config(
                   args, arm, seed, world, tmp_path / f'{i}_{seed}')))
               for i, arm in enumerate(ladder.ARMS) for seed in (0, 1)}
    expected = {'baseline': (None, False), 'a1 fixed4': ('fixed4', False),
                'a2 fixed8': ('fixed8', False), 'a3 learnable8': ('learnable8', False),
                'b GIP': (None, True), 'a3 + b': ('learnable8', True)}
    reference = None
    for (arm, seed), cfg in configs.items():
        expansion, gip = cfg.model.feature_expansion, cfg.model.gip_neck
        assert ((expansion or {}).get('mode'), gip is not None) == expected[arm]
        assert cfg.randomness.seed == seed
        assert cfg.model.bbox_head.n_classes == 3
        assert cfg.model.test_cfg.nms_pre == 100
        assert cfg.param_scheduler[0].milestones == [4, 6]  # the CPU config's 16, 22 of 24
        for loader, split, views in ((cfg.train_dataloader, 'train', 6),
                                     (cfg.test_dataloader, 'val', 10)):
            assert loader.dataset.data_root == f'{world}/'
            assert loader.dataset.ann_file == f'multiview_infos_{split}.pkl'
            assert loader.dataset.metainfo == dict(classes=['bed', 'sofa', 'table'])
            step = [t for t in loader.dataset.pipeline if t['type'] == 'MultiViewImages'][0]
            assert step['n_views'] == views
        rest = cfg.to_dict()
        for key in ('feature_expansion', 'gip_neck'):
            rest['model'].pop(key)
        rest.pop('randomness')
        rest.pop('work_dir')
        reference = rest if reference is None else reference
        assert rest == reference, arm
    model = MODELS.build(configs[('a3 + b', 0)].model)
    assert model.feature_expansion.mode == 'learnable8' and model.gip_neck is not None
    assert MODELS.build(configs[('baseline', 0)].model).feature_expansion is None
