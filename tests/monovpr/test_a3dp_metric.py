"""A3DPMetric from data samples: both modes, both ground-truth sources, exact cases.

Paper mode uses a shape basis of boxes (car 0 and car 1 of two sizes, tests/support/meshes):
a prediction with the true box has silhouette IoU 1, one with the other box the IoU the
silhouette module computes for the pair (tested exactly in test_silhouette_iou.py).
"""
import json
import math

import numpy as np
import pytest
import torch
from mmdet.structures import DetDataSample
from mmengine.structures import InstanceData
from pycocotools import mask as mask_utils

from mono3d_plugins.monovpr import A3DPMetric
from mono3d_plugins.monovpr.silhouette_iou import SilhouetteViews
from tests.support.apollocar3d_eval import read_expected
from tests.support.meshes import BOX_FACES, box_vertices, write_box_shape_basis

HALF_EXTENTS = [(2.3, 0.8, 1.0), (1.9, 0.75, 0.9)]  # car 0, car 1
NUM_VIEWS = 8
SIZE = 300.0  # box side (pixels) of every instance: 'large'


def sample(idx, gt_poses, gt_car_ids, pred_poses, scores, pred_car_ids=None,
           rotations_as_quaternions=False):
    """A DetDataSample as the MonoVPR test pipeline + model give it (scale factor 1)."""
    ds = DetDataSample(metainfo=dict(img_path=f'data/apollo/images/{idx:06d}.jpg',
                                     sample_idx=idx, scale_factor=(1.0, 1.0)))
    gt = np.asarray(gt_poses, dtype=np.float32).reshape(-1, 6)
    box = lambda n: torch.tensor([[0.0, 0.0, SIZE, SIZE]] * n).reshape(n, 4)
    ds.gt_instances = InstanceData(
        translations=torch.from_numpy(gt[:, 3:]), rotations=torch.from_numpy(gt[:, :3]),
        car_ids=torch.tensor(gt_car_ids, dtype=torch.long), bboxes=box(len(gt)))
    pred = np.asarray(pred_poses, dtype=np.float64).reshape(-1, 6)
    car_ids = gt_car_ids if pred_car_ids is None else pred_car_ids
    car_ids = list(car_ids)[:len(pred)] + [0] * max(0, len(pred) - len(car_ids))
    rotations = torch.from_numpy(pred[:, :3]).float()
    if rotations_as_quaternions:
        from mono3d_plugins.geometry.rotations import euler_to_quaternion
        rotations = -euler_to_quaternion(rotations)  # either sign
    ds.pred_instances = InstanceData(
        scores=torch.tensor(scores, dtype=torch.float32).reshape(-1),
        translations=torch.from_numpy(pred[:, 3:]).float(), rotations=rotations,
        vertices=torch.from_numpy(np.stack([box_vertices(HALF_EXTENTS[c]) for c in car_ids])
                                  if car_ids else np.zeros((0, 8, 3))).float(),
        car_ids=torch.tensor(car_ids, dtype=torch.long), bboxes=box(len(pred)))
    return ds


def run(metric, samples):
    metric.dataset_meta = dict(classes=('car',))
    metric.process({}, [s.to_dict() for s in samples])
    out = metric.evaluate(len(samples))
    assert all(k.startswith('A3DP/') for k in out)
    assert all(np.isfinite(v) for v in out.values()), out
    return {k[len('A3DP/'):]: v for k, v in out.items()}


@pytest.fixture()
def basis_file(tmp_path):
    return write_box_shape_basis(tmp_path / 'basis.npz', HALF_EXTENTS, [0, 1])


def paper_metric(basis_file, **kw):
    return A3DPMetric(shape_basis_file=str(basis_file), num_views=NUM_VIEWS, view_size=48, **kw)


POSES = [[0.1, 0.0, 1.0, 1.0, 1.5, 10.0], [0.0, 0.05, -2.0, -4.0, 1.4, 30.0],
         [0.0, 0.0, 0.5, 6.0, 1.6, 60.0]]


def test_perfect_predictions_give_100_everywhere(basis_file):
    samples = [sample(0, POSES, [0, 1, 0], POSES, [0.9, 0.8, 0.7]),
               sample(1, POSES[:1], [1], POSES[:1], [0.6])]
    out = run(paper_metric(basis_file), samples)
    for key in ('Abs_mean', 'Abs_c-l', 'Abs_c-s', 'Rel_mean', 'Rel_c-l', 'Rel_c-s',
                *(f'Abs_AP_c{k}' for k in range(10))):
        assert out[key] == pytest.approx(100.0), key
    assert out['pairs_All'] == 4 and out['pairs_L'] == 2
    assert out['pairs_M'] == 1 and out['pairs_S'] == 1
    for row in ('All', 'S', 'M', 'L'):
        assert out[f'RE_{row}'] == pytest.approx(0.0, abs=1e-3)
        assert out[f'TE_{row}'] == pytest.approx(0.0, abs=1e-5)
        assert out[f'mIoU_{row}'] == pytest.approx(100.0)
    assert 'Abs_AP_s' not in out  # no small ground truth: undefined, left out


def test_wrong_shape_passes_the_criteria_below_its_silhouette_iou(basis_file):
    views = SilhouetteViews(BOX_FACES, NUM_VIEWS, 48)
    iou = views.iou(box_vertices(HALF_EXTENTS[1]), box_vertices(HALF_EXTENTS[0]))
    passed = int(np.sum(np.linspace(0.5, 0.95, 10) <= iou))
    assert 0 < passed < 10  # the case discriminates
    out = run(paper_metric(basis_file), [sample(0, POSES[:1], [0], POSES[:1], [0.9],
                                                pred_car_ids=[1])])
    assert [out[f'Abs_AP_c{k}'] for k in range(10)] == pytest.approx(
        [100.0] * passed + [0.0] * (10 - passed))
    assert out['mIoU_All'] == pytest.approx(100 * iou)


def test_known_translation_and_rotation_errors(basis_file):
    """1.15 m passes Abs c0..c5; 11 deg of yaw passes paper c0..c6, official c0..c7."""
    moved = [list(POSES[0])]
    moved[0][3] += 1.15
    out = run(paper_metric(basis_file), [sample(0, POSES[:1], [0], moved, [0.9])])
    assert [out[f'Abs_AP_c{k}'] for k in range(10)] == pytest.approx([100.0] * 6 + [0.0] * 4)
    assert out['TE_All'] == pytest.approx(1.15, abs=1e-5)
    turned = [list(POSES[0])]
    turned[0][2] += math.radians(11.0)
    for rotation, passed in (('paper', 7), ('official', 8)):
        out = run(paper_metric(basis_file, rotation_thresholds=rotation),
                  [sample(0, POSES[:1], [0], turned, [0.9], rotations_as_quaternions=True)])
        assert [out[f'Abs_AP_c{k}'] for k in range(10)] == pytest.approx(
            [100.0] * passed + [0.0] * (10 - passed))
        assert out['RE_All'] == pytest.approx(11.0, abs=1e-3)


def test_duplicates_empty_predictions_and_images_without_ground_truth(basis_file):
    duplicate = run(paper_metric(basis_file), [sample(0, POSES[:1], [0], POSES[:1] * 2,
                                                      [0.5, 0.9])])
    assert duplicate['Abs_mean'] == pytest.approx(100.0)  # the lower-scored copy is an FP
    assert duplicate['Abs_AR_1'] == pytest.approx(100.0)
    empty = run(paper_metric(basis_file), [sample(0, POSES, [0, 1, 0], [], [])])
    assert empty['Abs_mean'] == 0.0 and empty['Rel_mean'] == 0.0 and empty['pairs_All'] == 0
    assert 'RE_All' not in empty
    no_gt = run(paper_metric(basis_file), [sample(0, POSES[:1], [0], POSES[:1], [0.5]),
                                           sample(1, [], [], POSES[:1], [0.9])])
    assert no_gt['Abs_mean'] == pytest.approx(50.0)


def test_ground_truth_from_the_infos_file(basis_file, tmp_path):
    """The converter's infos: poses, car ids, and areas from the RLE masks."""
    mask = np.zeros((400, 400), dtype=np.uint8, order='F')
    mask[:50, :50] = 1  # 2500 px: 'small'
    rle = mask_utils.encode(mask)
    rle['counts'] = rle['counts'].decode()
    infos = dict(metainfo=dict(classes=('car',)), data_list=[dict(
        img_path='000000.jpg', instances=[dict(
            bbox=[0, 0, 50, 50], bbox_label=0, mask=rle, ignore_flag=0, car_id=0,
            rotation=POSES[0][:3], translation=POSES[0][3:])])])
    ann_file = tmp_path / 'infos.json'
    ann_file.write_text(json.dumps(infos))
    ds = sample(0, POSES[1:2], [1], POSES[:1], [0.9], pred_car_ids=[0])
    del ds.gt_instances  # the infos are the ground truth
    ds.pred_instances.masks = torch.from_numpy(mask[None].astype(bool))  # areas from masks
    metric = paper_metric(basis_file, ann_file=str(ann_file))
    metric.process({}, [ds.to_dict()])
    assert metric.results[0]['dt_areas'].tolist() == [2500.0]
    assert metric.results[0]['gt_areas'].tolist() == [2500.0]
    metric.results.clear()
    out = run(metric, [ds])
    assert out['Abs_mean'] == pytest.approx(100.0)
    assert out['Abs_AP_s'] == pytest.approx(100.0)  # area from the mask, 2500 < 64^2
    assert 'Abs_AP_l' not in out


def test_bad_input_is_named(basis_file, tmp_path):
    np.savez(tmp_path / 'no_ids.npz', faces=BOX_FACES, model_vertices=np.zeros((1, 8, 3)))
    with pytest.raises(KeyError, match=r"no_ids.npz has no \['car_ids'\]"):
        A3DPMetric(shape_basis_file=str(tmp_path / 'no_ids.npz'))
    with pytest.raises(ValueError, match='sim_mat_file'):
        A3DPMetric(mode='official')
    with pytest.raises(ValueError, match='shape_basis_file'):
        A3DPMetric()
    ds = sample(3, POSES[:1], [0], POSES[:1], [0.9])
    del ds.pred_instances.vertices
    with pytest.raises(KeyError, match=r"sample 3 .*vertices"):
        paper_metric(basis_file).process({}, [ds.to_dict()])
    ds = sample(4, POSES[:1], [5], POSES[:1], [0.9], pred_car_ids=[0])
    with pytest.raises(KeyError, match='true car_id 5'):
        paper_metric(basis_file).process({}, [ds.to_dict()])


def test_official_mode_reproduces_the_official_evaluator(apollocar3d_eval):
    """The 57 official files as data samples: areas carried by square boxes of that area."""
    root = apollocar3d_eval
    samples = []
    for idx, path in enumerate(sorted((root / 'det3d_gt').iterdir())):
        gts = json.loads(path.read_text())
        dts = json.loads((root / 'det3d_res' / path.name).read_text())
        ds = DetDataSample(metainfo=dict(img_path=path.name, sample_idx=idx,
                                         scale_factor=(1.0, 1.0)))
        square = lambda cars: torch.tensor(
            [[0.0, 0.0, math.sqrt(c['area']), math.sqrt(c['area'])] for c in cars],
            dtype=torch.float64).reshape(-1, 4)
        pose = lambda cars: torch.tensor([c['pose'] for c in cars],
                                         dtype=torch.float64).reshape(-1, 6)
        ds.gt_instances = InstanceData(
            rotations=pose(gts)[:, :3], translations=pose(gts)[:, 3:], bboxes=square(gts),
            car_ids=torch.tensor([c['car_id'] for c in gts], dtype=torch.long))
        ds.pred_instances = InstanceData(
            rotations=pose(dts)[:, :3], translations=pose(dts)[:, 3:], bboxes=square(dts),
            scores=torch.tensor([c['score'] for c in dts], dtype=torch.float64),
            car_ids=torch.tensor([c['car_id'] for c in dts], dtype=torch.long))
        samples.append(ds)
    out = run(A3DPMetric(mode='official', sim_mat_file=str(root / 'sim_mat.txt')), samples)
    for name, value in read_expected(root).items():
        assert out[f'Abs_{name}'] / 100 == pytest.approx(value, abs=1e-4), name
    assert out['Abs_mean'] == out['Abs_AP'] and out['Abs_c-s'] == out['Abs_AP_c3']


def test_ignored_instances_are_ignored_ground_truth(basis_file):
    """A detection of a car that mmdet's packing moved to ``ignored_instances`` (the
    converter's ``ignore_flag = 1``) is neither a true nor a false positive."""
    ds = sample(0, POSES[:1], [0], [POSES[0], POSES[1]], [0.5, 0.9], pred_car_ids=[0, 1])
    ignored = sample(0, POSES[1:2], [1], [], []).gt_instances
    ds.ignored_instances = ignored
    out = run(paper_metric(basis_file), [ds])
    assert out['Abs_mean'] == pytest.approx(100.0)
    assert out['pairs_All'] == 1
    del ds.ignored_instances  # the same detection is now a false positive at rank 1
    assert run(paper_metric(basis_file), [ds])['Abs_mean'] == pytest.approx(50.0, abs=1.0)
