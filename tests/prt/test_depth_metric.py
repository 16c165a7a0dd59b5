"""ObjectDepthMetric against hand-computed values, bad input, and the LiDAR ground truth."""
import math

import numpy as np
import pytest
import torch
from mmdet3d.registry import METRICS
from mmdet3d.structures import CameraInstance3DBoxes

from mono3d_plugins.prt.depth_metric import (
    ObjectDepthMetric,
    depth_errors,
    lidar_percentile_depth,
    points_in_camera_boxes,
)

PRED, GT = np.array([10., 22., 30.]), np.array([10., 20., 40.])
# by hand: ratios 1, 1.1, 4/3; errors 0, 2, -10
HAND = dict(delta1=2. / 3., delta2=1., delta3=1., abs_rel=(0. + 2. / 20. + 10. / 40.) / 3.,
            sq_rel=(0. + 4. / 20. + 100. / 40.) / 3., rmse=math.sqrt((0. + 4. + 100.) / 3.),
            rmse_log=math.sqrt((math.log(1.1) ** 2 + math.log(0.75) ** 2) / 3.))


def test_depth_errors_hand_values():
    out = depth_errors(PRED, GT)
    assert out.keys() == HAND.keys()
    for key, value in HAND.items():
        assert out[key] == pytest.approx(value, rel=1e-12), key


def test_bins_and_bad_input_are_counted_never_nan():
    metric = ObjectDepthMetric(distance_bins=(0., 15., 45.), depth_range=(0., 80.))
    pred = np.concatenate([PRED, [np.nan, 0., 12., 5., np.inf]])
    gt = np.concatenate([GT, [10., 10., -1., 100., np.nan]])
    out = metric.summarize(pred, gt)
    assert (out['num_objects'], out['num_invalid_pred'], out['num_invalid_gt'],
            out['num_out_of_range']) == (3, 3, 2, 1)
    for key, value in HAND.items():
        assert out[key] == pytest.approx(value, rel=1e-12)
    assert out['0-15m/num_objects'] == 1 and out['0-15m/abs_rel'] == 0.
    assert out['15-45m/num_objects'] == 2
    assert out['15-45m/abs_rel'] == pytest.approx((2. / 20. + 10. / 40.) / 2.)
    assert all(np.isfinite(v) for v in out.values())
    empty = metric.summarize(np.array([np.nan]), np.array([10.]))
    assert empty == {'num_objects': 0, 'num_invalid_pred': 1, 'num_invalid_gt': 0,
                     'num_out_of_range': 0, '0-15m/num_objects': 0, '15-45m/num_objects': 0}


def test_last_bin_is_closed():
    out = ObjectDepthMetric(distance_bins=(0., 40., 80.)).summarize(np.array([40., 80.]),
                                                                   np.array([40., 80.]))
    assert out['0-40m/num_objects'] == 0 and out['40-80m/num_objects'] == 2


def test_points_in_boxes_and_lidar_percentile():
    # bottom centre (0, 1.5, 20), l 4 along x, h 1.5 (y from 0 to 1.5), w 2 along z
    box = np.array([[0., 1.5, 20., 4., 1.5, 2., 0.]])
    turned = np.array([[0., 1.5, 20., 4., 1.5, 2., math.pi / 2]])  # l along -z, w along x
    points = np.array([[1.9, 1., 20.9], [0., 0.1, 19.5], [2.1, 1., 20.], [0., -0.1, 20.],
                       [0.9, 1., 21.9]])
    inside = points_in_camera_boxes(points, np.concatenate([box, turned]))
    np.testing.assert_array_equal(inside, [[True, False], [True, True], [False, False],
                                           [False, False], [False, True]])
    depths = np.array([19., 19.5, 20., 20.5, 21.])
    cloud = np.concatenate([np.stack([np.zeros(5), np.ones(5), depths], axis=1),
                            [[0., -3., 19.2], [8., 1., 5.]]])   # above / beside the box
    # 10th percentile, linear: 19 + 0.4 * (19.5 - 19)
    np.testing.assert_allclose(lidar_percentile_depth(cloud, box), [19.2])
    assert np.isnan(lidar_percentile_depth(cloud, box, min_points=6)[0])


def sample(pred_depths, gt_boxes, points=None):
    ann = dict(gt_bboxes_3d=CameraInstance3DBoxes(gt_boxes))
    if points is not None:
        ann['points'] = points
    return dict(pred_instances_3d=dict(depths=torch.as_tensor(pred_depths)), eval_ann_info=ann)


def test_metric_through_the_registry_both_gt_modes():
    boxes = np.array([[0., 1.5, z, 4., 1.5, 2., 0.] for z in GT])
    metric = METRICS.build(dict(type='ObjectDepthMetric', distance_bins=None))
    metric.process({}, [sample(PRED[:2], boxes[:2]), sample(PRED[2:], boxes[2:])])
    out = metric.evaluate(2)
    assert out['depth/num_objects'] == 3
    assert out['depth/abs_rel'] == pytest.approx(HAND['abs_rel'])
    # LiDAR ground truth: one point per box 4% beyond its centre depth (inside:
    # w = 2 m along z), one box without points
    points = np.array([[0., 1., 1.04 * z] for z in GT[:2]])
    lidar = METRICS.build(dict(type='ObjectDepthMetric', gt_depth='lidar_percentile'))
    lidar.process({}, [sample(PRED, boxes, points)])
    out = lidar.evaluate(1)
    assert (out['depth/num_objects'], out['depth/num_invalid_gt']) == (2, 1)
    expected = depth_errors(PRED[:2], 1.04 * GT[:2])
    assert out['depth/rmse'] == pytest.approx(expected['rmse'])
    with pytest.raises(ValueError, match='pair by position'):
        metric.process({}, [sample(PRED, boxes[:2])])
    with pytest.raises(KeyError, match='points'):
        lidar.process({}, [sample(PRED, boxes)])


def test_depth_falls_back_to_predicted_box_centres():
    boxes = np.array([[0., 1.5, z, 4., 1.5, 2., 0.] for z in GT])
    pred = np.array([[0., 1.5, z, 4., 1.5, 2., 0.] for z in PRED])
    metric = ObjectDepthMetric()
    metric.process({}, [dict(pred_instances_3d=dict(bboxes_3d=CameraInstance3DBoxes(pred)),
                             eval_ann_info=dict(gt_bboxes_3d=CameraInstance3DBoxes(boxes)))])
    assert metric.evaluate(1)['depth/sq_rel'] == pytest.approx(HAND['sq_rel'])
