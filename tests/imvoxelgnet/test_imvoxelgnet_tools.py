"""The CPU ImVoxelGNet config through mmdet3d's own tools/train.py and tools/test.py on a
synthetic room (slow: about a minute on an idle 2-core CPU).

The learning check: one room (7 posed views) listed 40 times is one epoch of 20 iterations at
batch 2; tools/test.py then scores the same room with upstream IndoorMetric. A detector that
learns finds some of its objects (an in-process run of this setting passed the threshold
with a wide margin); at lr = 0 it stays at its initialisation, whose scores are all below the
head's ``score_thr`` (no box at all, mAP 0), so the assertion fails there.
"""
import json
import pickle

import pytest

from mono3d_plugins.imvoxelgnet.scannet_converter import convert_scannet_multiview
from mono3d_plugins.synthetic.rooms import generate_rooms
from tests.support.tool_runs import run_test, run_train, write_config

pytestmark = pytest.mark.slow

CPU = 'ImVoxelGNet/imvoxelgnet_r18-tiny_1xb2-cpu_synthetic-rooms-mv3d'
REPEATS = 40


@pytest.fixture(scope='module')
def room(tmp_path_factory):
    """One synthetic room at the config's 160 x 120, its multi-view infos once (test) and
    ``REPEATS`` times (train)."""
    root = tmp_path_factory.mktemp('imvoxelgnet_room')
    paths = generate_rooms(str(root), rooms=1, val_rooms=0, views=8, seed=5)
    once = root / 'multiview_infos_room.pkl'
    convert_scannet_multiview(paths['train'], str(root), str(once))
    with open(once, 'rb') as f:
        data = pickle.load(f)
    data['data_list'] = data['data_list'] * REPEATS
    with open(root / 'multiview_infos_repeated.pkl', 'wb') as f:
        pickle.dump(data, f)
    return root


@pytest.mark.parametrize('lr, repeats', [(1e-3, REPEATS), (0.0, 4)], ids=['lr1e-3', 'lr0'])
def test_trains_with_tools_and_tools_test_reports_map(room, tmp_path, lr, repeats):
    # the lr = 0 control needs no long budget: nothing can change (``indices`` keeps the
    # first ``repeats`` copies)
    cfg = write_config(tmp_path / 'cfg.py', CPU, f'optim_wrapper = dict(optimizer=dict(lr={lr}))\n',
                       batch=2,
                       data=dict(data_root=f'{room}/', ann_file='multiview_infos_room.pkl'),
                       train_data=dict(data_root=f'{room}/', indices=repeats,
                                       ann_file='multiview_infos_repeated.pkl'))
    checkpoint = run_train(cfg, tmp_path / 'train')
    scalars = [json.loads(line) for line in
               next((tmp_path / 'train').glob('*/vis_data/scalars.json')).read_text()
               .splitlines()]
    losses = [s['loss'] for s in scalars if 'loss' in s]
    assert len(losses) == repeats // 2
    metrics = run_test(cfg, checkpoint, tmp_path / 'test')
    assert {'mAP_0.25', 'mAP_0.50'} <= set(metrics)
    if lr > 0:
        assert losses[-1] < 0.75 * losses[0]
        assert metrics['mAP_0.25'] > 0.2
    else:
        assert metrics['mAP_0.25'] == 0.0
