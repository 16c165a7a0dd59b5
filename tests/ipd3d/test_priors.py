"""SMOKE priors from infos: a hand-built file with known statistics and the real nuScenes sample."""
import json
import pickle

import numpy as np
import pytest
import torch

from mono3d_plugins.cli.ipd3d_priors import main as priors_main
from mono3d_plugins.ipd3d import compute_smoke_priors, smoke_coder_config
from tests.support.upstream_samples import write_nuscenes_mono3d_infos

CATEGORIES = {'car': 0, 'truck': 1, 'pedestrian': 2, 'DontCare': -1}


def inst(label, lhw, z):
    return dict(bbox_label=label, bbox_label_3d=label, bbox_3d=[1.0, 1.5, z, *lhw, 0.3])


def hand_infos():
    """Six boxes of the three classes plus one ignored box and one unknown label."""
    sample0 = dict(cam_instances=dict(
        CAM_FRONT=[inst(0, (4.0, 1.5, 2.0), 10.0), inst(0, (5.0, 1.7, 2.0), 20.0),
                   inst(2, (0.8, 1.8, 0.6), 5.0)],
        CAM_BACK=[inst(1, (8.0, 3.0, 2.5), 30.0), inst(-1, (9.0, 9.0, 9.0), 100.0),
                  inst(7, (9.0, 9.0, 9.0), 100.0)]))
    sample1 = dict(cam_instances=dict(CAM_FRONT=[inst(0, (3.0, 1.3, 1.6), 30.0)],
                                      CAM_BACK=[inst(2, (0.6, 1.6, 0.5), 15.0)]))
    return dict(metainfo=dict(categories=CATEGORIES), data_list=[sample0, sample1])


@pytest.fixture
def info_file(tmp_path):
    path = tmp_path / 'infos_train.pkl'
    path.write_bytes(pickle.dumps(hand_infos()))
    return path


def test_hand_built_statistics(info_file, tmp_path):
    priors = compute_smoke_priors(info_file, ['car', 'truck', 'pedestrian'])
    assert priors['classes'] == ['car', 'truck', 'pedestrian']
    np.testing.assert_allclose(priors['base_dims'],
                               [[4.0, 1.5, 5.6 / 3], [8.0, 3.0, 2.5], [0.7, 1.7, 0.55]])
    depths = np.array([10.0, 20.0, 5.0, 30.0, 30.0, 15.0])
    np.testing.assert_allclose(priors['base_depth'], [depths.mean(), depths.std()])
    assert priors['num_instances'] == [3, 1, 2]
    # default classes: the categories (label >= 0) in label order
    assert compute_smoke_priors(info_file) == priors
    # the classes' order is the head's label order; depth only over their boxes
    sub = compute_smoke_priors([info_file], ['pedestrian', 'car'])
    np.testing.assert_allclose(sub['base_dims'], [[0.7, 1.7, 0.55], [4.0, 1.5, 5.6 / 3]])
    np.testing.assert_allclose(sub['base_depth'][0], np.mean([10, 20, 5, 30, 15]))
    # several files (here a .json copy) pool their boxes
    json_file = tmp_path / 'infos_train.json'
    json_file.write_text(json.dumps(hand_infos()))
    both = compute_smoke_priors([info_file, json_file], ['car', 'truck', 'pedestrian'])
    np.testing.assert_allclose(both['base_dims'], priors['base_dims'])
    np.testing.assert_allclose(both['base_depth'], priors['base_depth'])
    assert both['num_instances'] == [6, 2, 4]


def test_camera_selection(info_file):
    front = compute_smoke_priors(info_file, ['car', 'pedestrian'], cam_key='CAM_FRONT')
    np.testing.assert_allclose(front['base_dims'], [[4.0, 1.5, 5.6 / 3], [0.8, 1.8, 0.6]])
    np.testing.assert_allclose(front['base_depth'][0], np.mean([10, 20, 5, 30]))
    with pytest.raises(ValueError, match=r"classes \['truck'\].*CAM_FRONT"):
        compute_smoke_priors(info_file, ['car', 'truck'], cam_key=['CAM_FRONT'])
    with pytest.raises(ValueError, match=r"cameras \['CAM2'\]"):
        compute_smoke_priors(info_file, ['car'], cam_key=['CAM_FRONT', 'CAM2'])


def test_bad_infos_are_named(tmp_path):
    infos = hand_infos()
    del infos['data_list'][1]['cam_instances']
    path = tmp_path / 'no_cam.pkl'
    path.write_bytes(pickle.dumps(infos))
    with pytest.raises(ValueError, match=r"no_cam.pkl: data_list\[1\] has no 'cam_instances'"):
        compute_smoke_priors(path, ['car'])
    infos = hand_infos()
    infos['data_list'][0]['cam_instances']['CAM_BACK'][0]['bbox_3d'][4] = float('nan')
    path.write_bytes(pickle.dumps(infos))
    with pytest.raises(ValueError, match=r"cam_instances\['CAM_BACK'\]\[0\] has an unusable"):
        compute_smoke_priors(path, ['truck'])
    path.write_bytes(pickle.dumps(dict(data_list=[])))
    with pytest.raises(ValueError, match='not an mmdet3d v2 info file'):
        compute_smoke_priors(path, ['car'])


def test_config_snippet_builds_a_smoke_coder(info_file):
    from mmdet3d.registry import TASK_UTILS
    priors = compute_smoke_priors(info_file, ['car', 'truck', 'pedestrian'])
    snippet = smoke_coder_config(priors, decimals=3)
    assert '# pedestrian; boxes: 2' in snippet and '# z mean, std; boxes: 6' in snippet
    scope = {}
    exec(snippet, scope)
    coder = TASK_UTILS.build(scope['bbox_coder'])
    np.testing.assert_allclose(coder.base_dims, np.round(priors['base_dims'], 3))
    np.testing.assert_allclose(coder.base_depth, np.round(priors['base_depth'], 3))
    dims = coder._decode_dimension(torch.tensor([2]), torch.zeros(1, 3))  # exp(0) * prior
    np.testing.assert_allclose(dims[0].numpy(), [0.7, 1.7, 0.55], rtol=1e-6)


def test_cli_prints_the_snippet_and_writes_json(info_file, tmp_path, capsys):
    out = tmp_path / 'out' / 'priors.json'
    assert priors_main([str(info_file), '--classes', 'car', 'pedestrian', '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed == smoke_coder_config(compute_smoke_priors(info_file, ['car', 'pedestrian']))
    assert json.loads(out.read_text())['num_instances'] == [3, 2]
    assert priors_main([str(info_file), '--classes', 'bus']) == 1
    assert "no camera boxes of classes ['bus']" in capsys.readouterr().err


def _coco_boxes(upstream_testdata, names):
    """The real CAM_BACK_LEFT annotations straight from the upstream COCO-style json."""
    coco = json.loads((upstream_testdata / 'nuscenes' / 'nus_infos_mono3d.coco.json').read_text())
    image = next(i for i in coco['images'] if 'CAM_BACK_LEFT' in i['file_name'])
    category = {c['id']: c['name'] for c in coco['categories']}
    return [(category[a['category_id']], np.array(a['bbox_cam3d'])) for a in coco['annotations']
            if a['image_id'] == image['id'] and category[a['category_id']] in names]


def test_real_nuscenes_sample(upstream_testdata, tmp_path):
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    classes = ['pedestrian', 'traffic_cone']
    priors = compute_smoke_priors(spec['ann_file'], classes)
    boxes = _coco_boxes(upstream_testdata, classes)
    assert priors['num_instances'] == [2, 3]
    for name, dims in zip(classes, priors['base_dims']):
        # COCO stores nuScenes' (w, l, h); v2 and the priors use (l, h, w)
        np.testing.assert_allclose(
            dims, np.mean([np.asarray(b)[[4, 5, 3]] for n, b in boxes if n == name], 0))
    depths = [b[2] for _, b in boxes]
    np.testing.assert_allclose(priors['base_depth'], [np.mean(depths), np.std(depths)])
    assert 13 < priors['base_depth'][0] < 17  # all five objects are 14.8 - 15.6 m away
    with pytest.raises(ValueError, match=r"no camera boxes of classes \['car'"):
        compute_smoke_priors(spec['ann_file'], ['car', 'pedestrian'])


def test_real_nuscenes_pedestrian_prior_is_tallest_along_h(upstream_testdata, tmp_path):
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    length, height, width = compute_smoke_priors(spec['ann_file'], ['pedestrian'])['base_dims'][0]
    assert height > 1.5 and height > 2 * max(length, width)
