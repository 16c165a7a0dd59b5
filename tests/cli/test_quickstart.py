"""The quickstart end to end at a tiny size: data, training with the progress bar,
KittiMetric + CameraGroupMetric on both cameras, pictures through Mono3DInferencer, report."""
import json
import re

import cv2
import pytest

from mono3d_plugins.cli import quickstart


def test_help_documents_the_knobs(capsys):
    with pytest.raises(SystemExit):
        quickstart.main(['--help'])
    text = capsys.readouterr().out
    for knob in ('--frames', '--epochs', '--seed', '--work-dir', '--model', '--val-frames',
                 '--max-distance'):
        assert knob in text


@pytest.mark.slow
def test_tiny_quickstart_writes_report_pictures_and_reuses_its_data(tmp_path, capsys):
    work = tmp_path / 'qs'
    args = ['--work-dir', str(work), '--frames', '8', '--val-frames', '3', '--epochs', '1',
            '--seed', '1', '--input-width', '256', '--pictures', '1', '--threads', '2']
    report = quickstart.main(args)
    out = capsys.readouterr()
    assert 'train:' in out.err and 'it' in out.err  # the progress bar
    assert re.search(r'\] train: [0-9.]+ s', out.out) and 'evaluate:' in out.out
    saved = json.loads((work / 'report.json').read_text())
    assert saved['cameras'].keys() == {'kitti', 'unseen'}
    for camera in saved['cameras'].values():
        for cls in ('Car', 'Pedestrian', 'Cyclist'):
            assert all(0.0 <= v <= 100.0 for v in camera['ap40_moderate'][cls].values())
        assert camera['car_depth']['matched'] == len(camera['car_depth_pairs'])
    assert saved['setup']['iterations'] == 1 and saved['setup']['input_size'] == [256, 64]
    for world in ('train', 'test'):  # the quickstart's simpler world reached the generator
        manifest = json.loads((work / 'data' / world / 'synth_meta.json').read_text())
        assert manifest['scene_options'] == dict(num_objects=[10, 24], distance=[5.0, 35.0])
    text = (work / 'report.md').read_text()
    pictures = re.findall(r'!\[[^]]*\]\(([^)]+)\)', text)
    assert len(pictures) == 2 * 2 + 2  # boxes + BEV per camera, depth and loss plots
    for picture in pictures:
        assert cv2.imread(str(work / picture)) is not None, picture
    numbers = re.findall(r'^\| kitti \(training\) \| ([0-9.]+) \| ([0-9.-]+) \|', text, re.M)
    assert numbers and float(numbers[0][0]) == pytest.approx(721.5, abs=0.1)
    assert report['cameras'] == saved['cameras']
    # a second run reuses the data (its first step; the rest is what ran above)
    quickstart.prepare_data(work / 'data', quickstart.build_parser().parse_args(args))
    assert 'data: reused' in capsys.readouterr().out


def test_cars_are_matched_one_to_one_in_the_image():
    import numpy as np
    cam2img = np.array([[700.0, 0, 600, 0], [0, 700.0, 180, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    car = 2
    gt = np.array([[0.0, 1.6, 20.0, 4.0, 1.5, 1.7, 0.0], [6.0, 1.6, 30.0, 4.0, 1.5, 1.7, 0.0],
                   [-3.0, 1.6, 10.0, 0.8, 1.7, 0.6, 0.0]])  # the last is a pedestrian
    # 2D boxes: diagonal ~ 160 px and ~ 110 px
    gt_bboxes = np.array([[540, 100, 660, 210], [700, 120, 780, 190], [380, 60, 420, 210]])
    pred = np.array([[0.3, 1.6, 22.0, 4.0, 1.5, 1.7, 0.0],     # car 0, z ratio 1.1
                     [0.2, 1.6, 19.0, 4.0, 1.5, 1.7, 0.0],     # car 0 again, lower score
                     [6.0, 1.6, 33.0, 4.0, 1.5, 1.7, 0.0],     # car 1, ratio 1.1
                     [-3.0, 1.6, 10.0, 4.0, 1.5, 1.7, 0.0],    # at the pedestrian: no car
                     [-20.0, 1.6, 20.0, 4.0, 1.5, 1.7, 0.0]])  # nowhere near a car
    frame = dict(cam2img=cam2img, gt_boxes=gt, gt_labels=np.array([car, car, 0]),
                 gt_bboxes=gt_bboxes, pred_boxes=pred,
                 pred_scores=np.array([0.9, 0.8, 0.7, 0.6, 0.95]),
                 pred_labels=np.array([car, car, car, car, car]))
    pairs = quickstart.match_cars([frame], car, score_thr=0.5)
    gz = gt[:2, 2]
    np.testing.assert_allclose(pairs, [[gz[0], 22.0], [gz[1], 33.0]])
    assert quickstart.depth_summary(pairs)['median_ratio'] == pytest.approx(1.1)
    assert quickstart.match_cars([frame], car, score_thr=0.99).shape == (0, 2)


@pytest.mark.parametrize('model', sorted(quickstart.MODELS))
def test_quickstart_configs_build_and_are_listed(model):
    from pathlib import Path

    import yaml
    from mmdet3d.registry import MODELS
    from mmengine.config import Config

    from mono3d_plugins.cli.mm_tools import package_config
    from mono3d_plugins.ipd3d import IPD3D, IPD_META_KEYS
    path = package_config(quickstart.MODELS[model][0])
    cfg = Config.fromfile(str(path))
    assert isinstance(MODELS.build(cfg.model), IPD3D)
    steps = {name: [t['type'] for t in cfg[name].dataset.pipeline]
             for name in ('train_dataloader', 'test_dataloader')}
    assert ('VirtualCameraTransform' in steps['test_dataloader']) == (model != 'no-ipd')
    assert ('VirtualCameraTransform' in steps['train_dataloader']) == (model != 'no-ipd')
    # the head reads all four backbone stages through the DLA neck, except in the ablation
    neck = 'CTResNetNeck' if model == 'ctneck' else 'DLANeck'
    assert cfg.model.neck.type.endswith(neck)
    assert len(cfg.model.backbone.out_indices) == (1 if model == 'ctneck' else 4)
    for name in steps:
        pack = cfg[name].dataset.pipeline[-1]
        assert tuple(pack['meta_keys']) == IPD_META_KEYS
    meta = yaml.safe_load((Path(path).parent / 'metafile.yml').read_text())
    assert path.stem in [m['Name'] for m in meta['Models']]


@pytest.mark.slow
def test_kitti_metric_scores_the_worlds_own_ground_truth_at_100(tmp_path):
    """The quickstart's yardstick: its world's ground truth, given to upstream ``KittiMetric``
    as predictions the way the quickstart feeds them, scores Car AP40 (moderate) 100 on both
    cameras (the 2D boxes are the projected 3D boxes, the world's are the same hull). KITTI's
    evaluation caps AP40 near (cars / 40) * 100 when fewer than 40 cars are counted (each
    score threshold stands for one of the 40 recall points), which is why the quickstart keeps
    enough held-out frames for 40 or more cars and why 4 frames score odd AP40."""
    from mono3d_plugins import synthetic
    synthetic.generate(str(tmp_path), frames=1, val_frames=30, seed=3, progress=False,
                       cameras=[quickstart.TRAIN_CAMERA, quickstart.unseen_camera(1000.0)],
                       scene_options=quickstart.WORLD)
    for camera in (quickstart.TRAIN_CAMERA, quickstart.UNSEEN_CAMERA):
        assert_ground_truth_scores_100(str(tmp_path / f'{camera}_infos_val.pkl'))


def assert_ground_truth_scores_100(ann: str) -> None:
    import pickle

    import numpy as np
    import torch
    from mmdet3d.evaluation.metrics import KittiMetric
    from mmdet3d.structures import CameraInstance3DBoxes, Det3DDataSample
    from mmengine.structures import InstanceData

    metric = KittiMetric(ann_file=ann, metric='bbox')
    metric.dataset_meta = dict(classes=list(quickstart.CLASSES))
    with open(ann, 'rb') as f:
        infos = pickle.load(f)['data_list']
    moderate_cars = 0
    for info in infos:
        inst = info['instances']
        moderate_cars += sum(i['bbox_label_3d'] == 2 and 0 <= i['difficulty'] <= 1 for i in inst)
        pred = InstanceData(
            bboxes_3d=CameraInstance3DBoxes(torch.tensor([i['bbox_3d'] for i in inst],
                                                         dtype=torch.float32).reshape(-1, 7)),
            scores_3d=torch.ones(len(inst)),
            labels_3d=torch.tensor([i['bbox_label_3d'] for i in inst], dtype=torch.long))
        sample = Det3DDataSample(pred_instances_3d=pred, pred_instances=InstanceData())
        sample.sample_idx = info['sample_idx']
        metric.process({}, [sample.to_dict()])
    scores = metric.evaluate(len(infos))  # prefixed as in the quickstart's Evaluator
    assert moderate_cars >= 40
    for kind in ('2D', 'BEV', '3D'):
        assert scores[quickstart.AP_KEY.format(cls='Car', kind=kind)] == pytest.approx(100.0)
    assert np.isfinite(list(scores.values())).all()
