"""A3DPMetric end to end on the synthetic mesh world: raw ApolloCar3D layout -> converter ->
ApolloCar3DDataset -> packed samples -> metric, through mmengine's Evaluator.

Predictions are made from each packed sample's own ground truth (boxes and masks rescaled
to the original image as mmdet's ``rescale=True`` gives them; meshes the true models of the
world file, which is also the shape basis): they must score 100 with the resized samples'
areas scaled back, and a known translation error must pass exactly its criteria.
"""
import numpy as np
import pytest
import torch
from mmdet.structures.bbox import get_box_tensor
from mmdet3d.registry import DATASETS, METRICS
from mmengine.evaluator import Evaluator
from mmengine.registry import init_default_scope
from mmengine.structures import InstanceData

from tests.support.apollocar3d_world import converted_world, pipeline


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    init_default_scope('mmdet3d')
    return converted_world(str(tmp_path_factory.mktemp('a3dp_world')), train=1, val=3, seed=2)


def predicted_samples(world, scale=None, shift_x=0.0):
    """The packed val samples with ``pred_instances`` = their ground truth (module doc)."""
    ds = DATASETS.build(dict(type='ApolloCar3DDataset', data_root=world['raw'],
                             ann_file=world['infos']['val'], pipeline=pipeline(scale),
                             test_mode=True))
    with np.load(world['world']['world_file']) as data:
        models = dict(zip(data['car_ids'].tolist(), data['model_vertices']))
    samples = []
    for i in range(len(ds)):
        sample = ds[i]['data_samples']
        gt = sample.gt_instances
        sx, sy = sample.metainfo.get('scale_factor', (1.0, 1.0))
        translations = gt.translations.clone()
        translations[:, 0] += shift_x
        sample.pred_instances = InstanceData(
            scores=torch.linspace(0.9, 0.5, len(gt)), translations=translations,
            rotations=gt.rotations.clone(),
            bboxes=get_box_tensor(gt.bboxes) / torch.tensor([sx, sy, sx, sy]),
            vertices=torch.from_numpy(np.stack([models[int(c)] for c in gt.car_ids])
                                      if len(gt) else np.zeros((0, 1, 3))))
        samples.append(sample)
    return samples


def evaluate(world, samples):
    evaluator = Evaluator(dict(type='A3DPMetric', shape_basis_file=world['world']['world_file'],
                               num_views=4, view_size=32))
    evaluator.process(samples)
    out = evaluator.evaluate(len(samples))
    assert all(np.isfinite(v) for v in out.values())
    return {k[len('A3DP/'):]: v for k, v in out.items()}


def test_ground_truth_predictions_score_100_through_the_dataset(world):
    samples = predicted_samples(world)
    assert sum(len(s.gt_instances) for s in samples) > 0
    out = evaluate(world, samples)
    assert out['Abs_mean'] == pytest.approx(100.0) and out['Rel_mean'] == pytest.approx(100.0)
    assert out['mIoU_All'] == pytest.approx(100.0)
    assert out['TE_All'] == pytest.approx(0.0, abs=1e-5)
    assert out['pairs_All'] == sum(len(s.gt_instances) for s in samples)


def test_resized_samples_keep_the_original_areas(world):
    """Areas of resized masks are divided by the scale factors' product (the area ranges
    are in original pixels): equal to the unresized ones up to the resampling."""
    def gt_areas(samples):
        metric = METRICS.build(dict(type='A3DPMetric', num_views=2, view_size=16,
                                    shape_basis_file=world['world']['world_file']))
        metric.process({}, [s.to_dict() for s in samples])
        return np.concatenate([r['gt_areas'] for r in metric.results])

    plain = predicted_samples(world)
    half = predicted_samples(world, scale=(plain[0].metainfo['ori_shape'][1] // 2,
                                           plain[0].metainfo['ori_shape'][0] // 2))
    assert half[0].metainfo['scale_factor'] == pytest.approx((0.5, 0.5), abs=0.01)
    original, rescaled = gt_areas(plain), gt_areas(half)
    assert (original > 100).any()
    big = original > 100  # small masks lose relatively more to the resampling
    assert rescaled[big] == pytest.approx(original[big], rel=0.15)
    assert evaluate(world, half)['Abs_mean'] == pytest.approx(100.0)


def test_known_translation_error_through_the_dataset(world):
    out = evaluate(world, predicted_samples(world, shift_x=1.15))
    assert [out[f'Abs_AP_c{k}'] for k in range(10)] == pytest.approx([100.0] * 6 + [0.0] * 4)
    assert out['TE_All'] == pytest.approx(1.15, abs=1e-4)
