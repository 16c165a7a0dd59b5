"""``mono3d-synth-mesh`` -> ``mono3d-convert apollocar3d`` / ``apollocar3d-shape-basis``."""
import json
import os.path as osp

import numpy as np
import pytest
from mmengine.fileio import load

from mono3d_plugins.cli import convert, synth_mesh


def test_world_convert_and_basis_from_the_command_line(tmp_path, capsys):
    root = str(tmp_path / 'raw')
    assert synth_mesh.main(['--out', root, '--train', '2', '--val', '1', '--seed', '2',
                            '--models', '3', '--no-progress']) == 0
    assert 'images' in capsys.readouterr().out
    infos = str(tmp_path / 'infos')
    assert convert.main(['apollocar3d', '--root', root, '--out', infos, '--no-progress']) == 0
    out = capsys.readouterr().out
    assert 'train:' in out and 'val:' in out
    train = load(osp.join(infos, 'apollocar3d_infos_train.pkl'))
    assert len(train['data_list']) == 2
    basis = str(tmp_path / 'basis.npz')
    assert convert.main(['apollocar3d-shape-basis', '--root', root, '--out', basis,
                         '--subdivisions', '2', '--no-progress']) == 0
    with np.load(basis) as data:
        assert data['model_vertices'].shape == (3, 162, 3) and data['basis'].shape[0] == 2


def test_bad_input_exits_with_the_message(tmp_path, capsys):
    root = str(tmp_path / 'raw')
    synth_mesh.main(['--out', root, '--train', '1', '--val', '0', '--models', '1',
                     '--no-progress'])
    name = open(osp.join(root, 'split', 'train.txt')).read().split()[0]
    with open(osp.join(root, 'synthetic_world.json')) as f:
        unknown = next(k for k in range(79) if k not in json.load(f)['car_ids'])
    with open(osp.join(root, 'car_poses', name + '.json'), 'w') as f:
        json.dump([{'car_id': unknown, 'pose': [0, 0, 0, 0, 2, 10]}], f)
    with open(osp.join(root, 'split', 'val.txt'), 'w') as f:
        f.write('')
    with pytest.raises(SystemExit) as exc:
        convert.main(['apollocar3d', '--root', root, '--out', str(tmp_path / 'o'),
                      '--no-progress'])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f'{name}.json: entry 0 refers to unknown car_id {unknown}' in err
    with pytest.raises(SystemExit):
        synth_mesh.main(['--out', root, '--min-cars', '3', '--max-cars', '1'])
