"""CameraGroupMetric: nuScenes AP / TP errors per camera group against hand-computed values.

Boxes are written as camera-frame rows ``[x, y, z, l, h, w, yaw]`` (bottom centre, mmdet3d's
default origin). AP values follow the nuScenes definition: precision interpolated at recall
``i / 100``, ``AP = sum_{i=11}^{100} max(p_i - 0.1, 0) / (90 * 0.9)``.
"""
import math

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS
from mmdet3d.structures import CameraInstance3DBoxes, Det3DDataSample, LiDARInstance3DBoxes
from mmengine.evaluator import Evaluator
from mmengine.structures import InstanceData

from mono3d_plugins.evaluation import CameraGroupMetric
from mono3d_plugins.evaluation.camera_group_metric import camera_from_path
from mono3d_plugins.evaluation.nuscenes_matching import accumulate_class
from mono3d_plugins.synthetic import PRESETS, dataset_cfg, generate
from tests.support.upstream_samples import write_nuscenes_mono3d_infos

CLASSES = ('car', 'pedestrian', 'barrier', 'traffic_cone')
CAR, PED, BARRIER, CONE = range(4)


def box(x, z, dims=(4.0, 1.5, 1.8), yaw=0.0, y=1.6):
    """One camera-frame box row (bottom centre at ``(x, y, z)``)."""
    return [x, y, z, *dims, yaw]


def sample(cam, gt, gt_labels, pred, pred_labels, scores, idx=0, gt_origin=None):
    """A ``Det3DDataSample`` as a mono test pipeline + detector produce it."""
    ds = Det3DDataSample(metainfo=dict(
        img_path=f'data/nuscenes/samples/{cam}/n015-2018__{cam}__15{idx:04d}.jpg',
        sample_idx=idx))
    pred_t = torch.tensor(pred, dtype=torch.float32).reshape(-1, 7)
    ds.pred_instances_3d = InstanceData(
        bboxes_3d=CameraInstance3DBoxes(pred_t),
        scores_3d=torch.tensor(scores, dtype=torch.float32),
        labels_3d=torch.tensor(pred_labels, dtype=torch.long))
    gt_arr = np.asarray(gt, dtype=np.float32).reshape(-1, 7)
    gt_boxes = (CameraInstance3DBoxes(gt_arr) if gt_origin is None else
                CameraInstance3DBoxes(gt_arr, origin=gt_origin))
    ds.eval_ann_info = dict(gt_bboxes_3d=gt_boxes,
                            gt_labels_3d=np.asarray(gt_labels, dtype=np.int64))
    return ds


def evaluate(samples, **kwargs):
    """Run the metric the way mmengine's ``Evaluator`` does; keys without the prefix."""
    metric = CameraGroupMetric(**kwargs)
    metric.dataset_meta = dict(classes=CLASSES)
    metric.process({}, [s.to_dict() for s in samples])
    out = metric.evaluate(len(samples))
    assert all(k.startswith('CameraGroup/') for k in out)
    assert all(np.isfinite(v) for v in out.values()), out
    return {k[len('CameraGroup/'):]: v for k, v in out.items()}


def two_cars_shifted(first_score, second_score, cam='CAM_FRONT'):
    """GT cars at depths 10 m and 30 m; predictions 0.3 m and 1.5 m deeper."""
    gt = [box(-5.0, 10.0), box(5.0, 30.0)]
    pred = [box(-5.0, 10.3), box(5.0, 31.5)]
    return sample(cam, gt, [CAR, CAR], pred, [CAR, CAR], [first_score, second_score])


# ----------------------------------------------------------------------------- AP


@pytest.mark.parametrize('mode', ['nuscenes', 'mean'])
def test_perfect_predictions_give_ap_one_and_zero_errors(mode):
    gt = [box(-3, 12), box(4, 25, yaw=0.7), box(1, 8, dims=(0.8, 1.8, 0.6))]
    labels = [CAR, CAR, PED]
    # GT boxes as the nuScenes dataset builds them: from gravity centres, origin (0.5, 0.5, 0.5)
    gt_centre = [row[:1] + [row[1] - row[4] / 2] + row[2:] for row in gt]
    out = evaluate([sample('CAM_FRONT', gt_centre, labels, gt, labels, [0.9, 0.8, 0.7],
                           gt_origin=(0.5, 0.5, 0.5))], tp_error_mode=mode)
    for group in ('front_side', 'all'):
        assert out[f'{group}/mAP'] == pytest.approx(1.0)
        for th in ('0.5', '1.0', '2.0', '4.0'):
            assert out[f'{group}/car_AP_dist_{th}'] == pytest.approx(1.0)
        for key in ('mATE', 'mASE', 'mAOE', 'mean_depth_err', 'mean_depth_abs_rel'):
            assert out[f'{group}/{key}'] == pytest.approx(0.0, abs=1e-6)
        assert out[f'{group}/num_tp'] == 3
    assert out['rear/num_images'] == 0 and 'rear/mAP' not in out


def test_hand_case_ap_per_threshold():
    # Visiting order: the 1.5 m prediction (score 0.9), then the 0.3 m one (0.8).
    out = evaluate([two_cars_shifted(0.8, 0.9)])
    # d = 0.5, 1: FP then TP -> (recall, precision) = (0, 0), (0.5, 0.5); interpolated
    # p(r) = r for r <= 0.5, 0 beyond: AP = sum_{i=11}^{50} (i/100 - 0.1) / 81
    #                                       = sum_{k=1}^{40} k / 8100 = 820 / 8100.
    ap_strict = sum((i / 100 - 0.1) for i in range(11, 51)) / 81
    assert ap_strict == pytest.approx(820 / 8100)
    assert out['all/car_AP_dist_0.5'] == pytest.approx(ap_strict)
    assert out['all/car_AP_dist_1.0'] == pytest.approx(ap_strict)
    # d = 2, 4: both TPs, precision 1 at every recall.
    assert out['all/car_AP_dist_2.0'] == pytest.approx(1.0)
    assert out['all/car_AP_dist_4.0'] == pytest.approx(1.0)
    assert out['all/car_AP'] == pytest.approx((2 * ap_strict + 2) / 4)
    assert out['all/mAP'] == pytest.approx(out['all/car_AP'])  # the only class with GT


def test_hand_case_tp_errors_mean_mode():
    out = evaluate([two_cars_shifted(0.8, 0.9)], tp_error_mode='mean')
    assert out['all/car_ATE'] == pytest.approx((0.3 + 1.5) / 2)
    assert out['all/mATE'] == pytest.approx(0.9)
    assert out['all/mean_depth_err'] == pytest.approx(0.9)
    assert out['all/mean_depth_abs_rel'] == pytest.approx((0.3 / 10 + 1.5 / 30) / 2)
    assert out['all/num_tp'] == 2


@pytest.mark.parametrize('scores, expected', [
    # TPs in score order: errors (1.5, 0.3), running mean (1.5, 0.9) at confidences
    # (0.9, 0.8) and recalls (0.5, 1). Confidence at recall r: 0.9 for r <= 0.5, then
    # 0.9 - 0.2 (r - 0.5); the error follows the confidence linearly: 1.5 for r <= 0.5,
    # 1.5 - 1.2 (r - 0.5) beyond. Mean over i = 11..100:
    # (40 * 1.5 + sum_{k=1}^{50} (1.5 - 0.012 k)) / 90 = (60 + 75 - 15.3) / 90.
    ((0.8, 0.9), (60 + 75 - 15.3) / 90),
    # Reversed order: errors (0.3, 1.5), running mean (0.3, 0.9):
    # (40 * 0.3 + sum_{k=1}^{50} (0.3 + 0.012 k)) / 90 = (12 + 15 + 15.3) / 90.
    ((0.9, 0.8), (12 + 15 + 15.3) / 90),
])
def test_hand_case_tp_errors_nuscenes_mode(scores, expected):
    out = evaluate([two_cars_shifted(*scores)])
    assert out['all/car_ATE'] == pytest.approx(expected)
    # Depth errors are plain means over the TPs in both modes.
    assert out['all/mean_depth_err'] == pytest.approx(0.9)


def test_highest_scoring_false_positive_lowers_ap():
    gt = [box(-5, 10), box(5, 30)]
    perfect = evaluate([sample('CAM_FRONT', gt, [CAR, CAR], gt, [CAR, CAR], [0.8, 0.7])])
    assert perfect['all/car_AP'] == pytest.approx(1.0)
    fp = box(0, 60)  # >= 30 m from both GTs: a false positive at every threshold
    out = evaluate([sample('CAM_FRONT', gt, [CAR, CAR], gt + [fp], [CAR] * 3, [0.8, 0.7, 0.9])])
    # (recall, precision): (0, 0), (0.5, 1/2), (1, 2/3); p(r) = r up to 0.5, then
    # 0.5 + (r - 0.5) / 3. AP = [sum_{k=1}^{40} k/100 + sum_{k=1}^{50} (0.4 + k/300)] / 81
    #                         = (8.2 + 20 + 4.25) / 81.
    expected = (8.2 + 20 + 4.25) / 81
    for th in ('0.5', '1.0', '2.0', '4.0'):
        assert out[f'all/car_AP_dist_{th}'] == pytest.approx(expected)
    assert perfect['all/car_AP'] - out['all/car_AP'] == pytest.approx(1 - expected)
    assert out['all/car_ATE'] == pytest.approx(0.0, abs=1e-6)  # TP errors: TPs only


# ----------------------------------------------------------------------------- TP errors


@pytest.mark.parametrize('mode', ['nuscenes', 'mean'])
def test_scale_error_of_ten_percent_larger_box(mode):
    gt = [box(0, 15, dims=(4.0, 1.5, 1.8))]
    pred = [box(0, 15, dims=(4.4, 1.65, 1.98))]
    out = evaluate([sample('CAM_FRONT', gt, [CAR], pred, [CAR], [0.9])], tp_error_mode=mode)
    assert out['all/car_ASE'] == pytest.approx(1 - 1 / 1.331, abs=1e-6)
    assert out['all/car_ATE'] == pytest.approx(0.0, abs=1e-6)
    assert out['all/car_AOE'] == pytest.approx(0.0, abs=1e-6)


def test_yaw_error_and_wrap_around():
    gt = [box(-4, 15, yaw=0.3), box(4, 15, yaw=3.1)]
    pred = [box(-4, 15, yaw=0.5), box(4, 15, yaw=-3.1)]
    one = evaluate([sample('CAM_FRONT', gt[:1], [CAR], pred[:1], [CAR], [0.9])])
    assert one['all/car_AOE'] == pytest.approx(0.2, abs=1e-6)
    wrapped = evaluate([sample('CAM_FRONT', gt[1:], [CAR], pred[1:], [CAR], [0.9])])
    assert wrapped['all/car_AOE'] == pytest.approx(2 * math.pi - 6.2, abs=1e-6)


def test_barrier_orientation_is_pi_periodic_and_cones_have_no_aoe():
    turned = math.pi + 0.1
    gt = [box(-6, 20), box(0, 20, dims=(0.5, 1.0, 2.5)), box(6, 20, dims=(0.4, 0.7, 0.4))]
    pred = [box(-6, 20, yaw=turned), box(0, 20, dims=(0.5, 1.0, 2.5), yaw=turned),
            box(6, 20, dims=(0.4, 0.7, 0.4), yaw=turned)]
    labels = [CAR, BARRIER, CONE]
    out = evaluate([sample('CAM_FRONT', gt, labels, pred, labels, [0.9, 0.8, 0.7])])
    assert out['all/car_AOE'] == pytest.approx(math.pi - 0.1, abs=1e-5)
    assert out['all/barrier_AOE'] == pytest.approx(0.1, abs=1e-5)
    assert 'all/traffic_cone_AOE' not in out
    assert out['all/traffic_cone_AP'] == pytest.approx(1.0)
    assert out['all/mAOE'] == pytest.approx((math.pi - 0.1 + 0.1) / 2, abs=1e-5)
    # Periods are configurable per class.
    custom = evaluate([sample('CAM_FRONT', gt, labels, pred, labels, [0.9, 0.8, 0.7])],
                      orientation_period=dict(car=math.pi, traffic_cone=2 * math.pi))
    assert custom['all/car_AOE'] == pytest.approx(0.1, abs=1e-5)
    assert custom['all/traffic_cone_AOE'] == pytest.approx(math.pi - 0.1, abs=1e-5)


def test_accumulate_class_without_matches_reports_nuscenes_defaults():
    gts = [np.array([box(0, 10)], dtype=np.float64)]
    preds = [np.array([box(0, 20)], dtype=np.float64)]
    res = accumulate_class(gts, preds, [np.array([0.9])])
    assert res['AP'] == 0.0 and res['ATE'] == 1.0 and res['ASE'] == 1.0 and res['AOE'] == 1.0
    assert res['num_gts'] == 1 and len(res['depth_abs']) == 0


def test_accumulate_class_strict_threshold_and_devkit_tie_order():
    gts = [np.array([box(0, 10)], dtype=np.float64)]
    # Exactly 1 m off: not a match at 1 m (distance must be < threshold), a match at 2 m.
    res = accumulate_class(gts, [np.array([box(0, 11)], dtype=np.float64)], [np.array([0.9])],
                           dist_thresholds=(1.0, 2.0), tp_error_mode='mean')
    assert res['AP_dist'] == {1.0: 0.0, 2.0: pytest.approx(1.0)}
    # Equal scores: the later prediction is visited first and takes the ground truth.
    preds = [np.array([box(0, 10.3), box(0, 10.1)], dtype=np.float64)]
    res = accumulate_class(gts, preds, [np.array([0.5, 0.5])], tp_error_mode='mean')
    assert res['ATE'] == pytest.approx(0.1)


@pytest.mark.parametrize('cls', ['car', 'barrier'])
def test_accumulate_class_agrees_with_the_nuscenes_devkit(cls):
    """Random scenes: AP at every threshold and the TP errors equal the devkit's numbers."""
    pytest.importorskip('nuscenes')
    from nuscenes.eval.common.data_classes import EvalBoxes
    from nuscenes.eval.common.utils import center_distance as nus_center_distance
    from nuscenes.eval.detection.algo import accumulate, calc_ap, calc_tp
    from nuscenes.eval.detection.data_classes import DetectionBox
    from pyquaternion import Quaternion

    rng = np.random.default_rng(3)
    gts, preds, scores = [], [], []
    gt_boxes, pred_boxes = EvalBoxes(), EvalBoxes()
    for s in range(6):
        n_gt = int(rng.integers(0, 6))
        gt = np.zeros((n_gt, 7))
        gt[:, [0, 2]] = rng.uniform([-10, 5], [10, 40], (n_gt, 2))
        gt[:, 3:6] = rng.uniform(0.5, 4.0, (n_gt, 3))
        gt[:, 6] = rng.uniform(-np.pi, np.pi, n_gt)
        hit = gt[rng.random(n_gt) < 0.8]
        pred = hit + np.concatenate([rng.normal(0, 0.5, (len(hit), 3)) * [1, 0, 1],
                                     rng.normal(0, 0.2, (len(hit), 3)),
                                     rng.normal(0, 0.6, (len(hit), 1))], axis=1)
        pred[:, 3:6] = np.abs(pred[:, 3:6]) + 0.1
        n_fp = int(rng.integers(0, 3))
        fp = np.concatenate([rng.uniform([-10, 0, 5], [10, 0, 40], (n_fp, 3)),
                             rng.uniform(0.5, 4.0, (n_fp, 3)),
                             rng.uniform(-np.pi, np.pi, (n_fp, 1))], axis=1)
        pred = np.concatenate([pred, fp])
        score = rng.random(len(pred))
        gts.append(gt)
        preds.append(pred)
        scores.append(score)

        def to_nus(rows, conf=None, token=f's{s}'):
            return [DetectionBox(sample_token=token, translation=(r[0], r[2], 0.0),
                                 size=tuple(r[3:6]),
                                 rotation=tuple(Quaternion(axis=[0, 0, 1], angle=r[6])),
                                 detection_name=cls,
                                 detection_score=-1.0 if conf is None else float(conf[i]))
                    for i, r in enumerate(rows)]
        gt_boxes.add_boxes(f's{s}', to_nus(gt))
        pred_boxes.add_boxes(f's{s}', to_nus(pred, score))

    period = math.pi if cls == 'barrier' else 2 * math.pi
    ours = accumulate_class(gts, preds, scores, orientation_period=period)
    assert ours['num_gts'] > 10 and 0 < ours['AP_dist'][0.5] < ours['AP_dist'][4.0] < 1
    for th in (0.5, 1.0, 2.0, 4.0):
        md = accumulate(gt_boxes, pred_boxes, cls, nus_center_distance, th)
        assert ours['AP_dist'][th] == pytest.approx(calc_ap(md, 0.1, 0.1), abs=1e-9)
    md = accumulate(gt_boxes, pred_boxes, cls, nus_center_distance, 2.0)
    for ours_key, nus_key in (('ATE', 'trans_err'), ('ASE', 'scale_err'),
                              ('AOE', 'orient_err')):
        assert ours[ours_key] == pytest.approx(calc_tp(md, 0.1, nus_key), abs=1e-9)


# ----------------------------------------------------------------------------- groups


def test_samples_land_in_their_camera_groups():
    gt = [box(-5, 10), box(5, 30)]
    front = sample('CAM_FRONT', gt, [CAR, CAR], gt, [CAR, CAR], [0.9, 0.8], idx=0)
    back_left = sample('CAM_BACK_LEFT', gt, [CAR, CAR], gt, [CAR, CAR], [0.9, 0.8], idx=1)
    # Rear: both predictions 1.5 m too deep, plus a top-scoring false positive.
    rear_pred = [box(-5, 11.5), box(5, 31.5), box(0, 60)]
    rear = sample('CAM_BACK', gt, [CAR, CAR], rear_pred, [CAR] * 3, [0.9, 0.8, 0.95], idx=2)
    out = evaluate([front, back_left, rear])
    assert out['front_side/num_images'] == 2 and out['rear/num_images'] == 1
    assert out['all/num_images'] == 3 and out['all/num_gts'] == 6
    assert out['front_side/mAP'] == pytest.approx(1.0)
    assert out['front_side/mATE'] == pytest.approx(0.0, abs=1e-6)
    assert out['rear/car_AP_dist_2.0'] == pytest.approx((8.2 + 20 + 4.25) / 81)
    assert out['rear/mATE'] == pytest.approx(1.5, abs=1e-5)  # constant error curve
    assert out['rear/mean_depth_err'] == pytest.approx(1.5, abs=1e-5)
    # 'all' pools the images: 4 TPs at 0 m and 2 at 1.5 m.
    assert out['all/mean_depth_err'] == pytest.approx(0.5, abs=1e-5)
    assert 0 < out['all/mAP'] < 1


def test_camera_from_path_tokens():
    names = ['CAM_BACK', 'CAM_BACK_LEFT', 'CAM_FRONT', 'image_2']
    assert camera_from_path('samples/CAM_BACK/n015__CAM_BACK__1533.jpg', names) == 'CAM_BACK'
    assert camera_from_path('samples/CAM_BACK_LEFT/n015__CAM_BACK_LEFT__1.jpg',
                            names) == 'CAM_BACK_LEFT'
    assert camera_from_path('n015__CAM_BACK_LEFT__1.jpg', ['CAM_BACK']) is None
    assert camera_from_path('kitti/training/image_2/000001.png', names) == 'image_2'
    assert camera_from_path('kitti/training/image_3/000001.png', names) is None


def test_camera_key_fn_and_images_outside_every_group():
    gt = [box(0, 10)]
    samples = [sample(cam, gt, [CAR], gt, [CAR], [0.9], idx=i)
               for i, cam in enumerate(['CAM_FRONT', 'CAM_BACK', 'CAM_BACK'])]
    out = evaluate(samples, camera_groups=dict(rear=['CAM_BACK']))
    assert out['rear/num_images'] == 2 and out['all/num_images'] == 3
    by_idx = evaluate(samples, camera_groups=dict(first=['cam0']),
                      camera_key_fn=lambda s: f'cam{s["sample_idx"]}')
    assert by_idx['first/num_images'] == 1 and set(by_idx) >= {'first/mAP', 'all/mAP'}


def test_class_range_filters_gt_and_predictions():
    gt = [box(0, 20, dims=(0.8, 1.8, 0.6)), box(2, 45, dims=(0.8, 1.8, 0.6))]
    pred = [gt[0], box(2, 46, dims=(0.8, 1.8, 0.6))]
    s = sample('CAM_FRONT', gt, [PED, PED], pred, [PED, PED], [0.9, 0.8])
    unfiltered = evaluate([s], tp_error_mode='mean')
    assert unfiltered['all/pedestrian_ATE'] == pytest.approx(0.5, abs=1e-5)
    near = evaluate([s], tp_error_mode='mean', class_range=dict(pedestrian=40.0))
    assert near['all/num_gts'] == 1 and near['all/num_preds'] == 1
    assert near['all/pedestrian_ATE'] == pytest.approx(0.0, abs=1e-6)


# ----------------------------------------------------------------------------- edge cases


def test_empty_predictions_give_zero_ap_and_unit_errors():
    gt = [box(-5, 10), box(5, 30)]
    no_pred = sample('CAM_FRONT', gt, [CAR, CAR], [], [], [], idx=0)
    nothing = sample('CAM_BACK', [], [], [], [], [], idx=1)
    out = evaluate([no_pred, nothing])
    assert out['all/mAP'] == 0.0 and out['all/car_AP_dist_4.0'] == 0.0
    assert out['all/mATE'] == 1.0 and out['all/mASE'] == 1.0 and out['all/mAOE'] == 1.0
    assert out['all/num_tp'] == 0 and 'all/mean_depth_err' not in out
    assert out['rear/num_images'] == 1 and out['rear/num_gts'] == 0 and 'rear/mAP' not in out


def test_ignored_labels_and_unknown_predicted_labels_are_dropped():
    gt = [box(-5, 10), box(5, 30)]
    out = evaluate([sample('CAM_FRONT', gt, [CAR, -1], gt, [CAR, 7], [0.9, 0.95])])
    assert out['all/num_gts'] == 1 and out['all/num_preds'] == 1
    assert out['all/mAP'] == pytest.approx(1.0)


def test_bad_input_raises_naming_the_sample():
    metric = CameraGroupMetric()
    metric.dataset_meta = dict(classes=CLASSES)
    s = sample('CAM_FRONT', [box(0, 10)], [CAR], [box(0, 10)], [CAR], [0.9], idx=5)
    no_gt = s.clone()
    no_gt.eval_ann_info = None
    with pytest.raises(KeyError, match="sample 5 .*load_eval_anns"):
        metric.process({}, [no_gt.to_dict()])
    lidar = s.clone()
    lidar.eval_ann_info = dict(gt_bboxes_3d=LiDARInstance3DBoxes(torch.zeros(1, 7)),
                               gt_labels_3d=np.zeros(1, dtype=np.int64))
    with pytest.raises(TypeError, match='gt_bboxes_3d must be CameraInstance3DBoxes'):
        metric.process({}, [lidar.to_dict()])
    nan = sample('CAM_FRONT', [box(0, 10)], [CAR], [box(0, float('nan'))], [CAR], [0.9])
    with pytest.raises(ValueError, match='non-finite values in pred_boxes'):
        metric.process({}, [nan])
    with pytest.raises(ValueError, match="'all' is reserved"):
        CameraGroupMetric(camera_groups=dict(all=['CAM_FRONT']))
    with pytest.raises(ValueError, match='orientation periods must be positive'):
        CameraGroupMetric(orientation_period=dict(car=0.0))


def test_runs_through_mmengine_evaluator_from_the_registry():
    evaluator = Evaluator(dict(type='CameraGroupMetric', tp_error_mode='mean'))
    evaluator.dataset_meta = dict(classes=CLASSES)
    batch = [two_cars_shifted(0.8, 0.9), two_cars_shifted(0.8, 0.9, cam='CAM_BACK')]
    evaluator.process(data_samples=batch, data_batch={})
    out = evaluator.evaluate(len(batch))
    assert out['CameraGroup/front_side/mATE'] == pytest.approx(0.9)
    assert out['CameraGroup/rear/mATE'] == pytest.approx(0.9)
    assert out['CameraGroup/all/num_images'] == 2


# ----------------------------------------------------------------------------- data flow

TEST_PIPELINE = [dict(type='LoadImageFromFileMono3D'), dict(type='Pack3DDetInputs', keys=['img'])]


def predict_ground_truth(data_sample, depth_shift=0.0):
    """Attach the sample's own ground truth (``depth_shift`` m deeper) as its prediction."""
    gt = data_sample.eval_ann_info
    labels = torch.as_tensor(gt['gt_labels_3d'])
    boxes = gt['gt_bboxes_3d'][labels >= 0].clone()  # no predictions for ignored objects
    boxes.tensor[:, 2] += depth_shift
    data_sample.pred_instances_3d = InstanceData(
        bboxes_3d=boxes, scores_3d=torch.linspace(0.9, 0.5, len(boxes)),
        labels_3d=labels[labels >= 0])
    return data_sample


def test_real_nuscenes_sample_through_the_upstream_test_pipeline(upstream_testdata, tmp_path):
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    classes = ('car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
               'motorcycle', 'pedestrian', 'traffic_cone', 'barrier')
    dataset = DATASETS.build(dict(
        type='NuScenesDataset', load_type='mv_image_based', box_type_3d='Camera',
        data_root=spec['data_root'], ann_file=spec['ann_file'], data_prefix=spec['data_prefix'],
        modality=dict(use_lidar=False, use_camera=True), use_valid_flag=True,
        metainfo=dict(classes=classes), pipeline=TEST_PIPELINE, test_mode=True))
    data_sample = dataset[0]['data_samples']
    assert 'CAM_BACK_LEFT' in data_sample.img_path
    gt = data_sample.eval_ann_info
    assert isinstance(gt['gt_bboxes_3d'], CameraInstance3DBoxes) and len(gt['gt_bboxes_3d']) > 0
    keep = gt['gt_labels_3d'] >= 0
    evaluator = Evaluator(dict(type='CameraGroupMetric'))
    evaluator.dataset_meta = dataset.metainfo
    evaluator.process(data_samples=[predict_ground_truth(data_sample)], data_batch={})
    out = evaluator.evaluate(1)
    assert out['CameraGroup/front_side/num_images'] == 1  # CAM_BACK_LEFT is a side camera
    assert out['CameraGroup/rear/num_images'] == 0
    assert out['CameraGroup/front_side/num_gts'] == int(keep.sum())
    assert out['CameraGroup/front_side/mAP'] == pytest.approx(1.0)
    assert out['CameraGroup/front_side/mATE'] == pytest.approx(0.0, abs=1e-6)


def test_synthetic_multi_camera_world_by_preset_names(tmp_path):
    cams = [PRESETS[n].scaled(0.25) for n in ('nus_front', 'nus_rear', 'nus_rear_left')]
    generate(str(tmp_path), frames=1, val_frames=0, cameras=cams, seed=0, taxonomy='nuscenes',
             progress=False)
    dataset = DATASETS.build(dataset_cfg(str(tmp_path), 'mv', 'train', pipeline=TEST_PIPELINE,
                                         test_mode=True))
    samples = []
    for i in range(len(dataset)):
        data_sample = dataset[i]['data_samples']
        rear = '/nus_rear/' in data_sample.img_path
        samples.append(predict_ground_truth(data_sample, depth_shift=1.5 if rear else 0.0))
    # The synthetic image folders carry the preset names; 'nus_rear' does not match
    # 'nus_rear_left'.
    metric = CameraGroupMetric(camera_groups=dict(front_side=['nus_front', 'nus_rear_left'],
                                                  rear=['nus_rear']), tp_error_mode='mean')
    metric.dataset_meta = dataset.metainfo
    metric.process({}, [s.to_dict() for s in samples])
    out = metric.evaluate(len(samples))
    assert out['CameraGroup/front_side/num_images'] == 2
    assert out['CameraGroup/rear/num_images'] == 1
    assert out['CameraGroup/rear/num_gts'] > 0 and out['CameraGroup/front_side/num_gts'] > 0
    assert out['CameraGroup/front_side/mAP'] == pytest.approx(1.0)
    assert out['CameraGroup/front_side/mATE'] == pytest.approx(0.0, abs=1e-5)
    assert out['CameraGroup/rear/mATE'] == pytest.approx(1.5, abs=1e-5)
    assert out['CameraGroup/rear/mean_depth_err'] == pytest.approx(1.5, abs=1e-5)
    # 1.5 m misses the 0.5 and 1 m thresholds and meets 2 and 4 m.
    assert out['CameraGroup/rear/mAP'] == pytest.approx(0.5)
