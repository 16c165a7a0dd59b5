"""MOTMetric (METRICS) on hand-made sequences with known CLEAR / HOTA values."""
import math

import numpy as np
import pytest
import torch
from mmdet3d.registry import METRICS

A, B, FAR = (0., 0., 10., 10.), (100., 0., 10., 10.), (500., 500., 10., 10.)


def xyxy(box):
    x, y, w, h = box
    return [x, y, x + w, y + h]


def frame(sequence, index, gt, pred, num_frames_valid=2):
    """One evaluator sample (``to_dict`` form): gt / pred = [(id, xywh box)]."""
    pose = np.eye(4)
    return dict(
        sequence=sequence, frame_idx=index, cam2global=np.stack([pose, pose]),
        frame_valid=np.array([True, index > 0]),
        gt_instances=dict(bboxes=torch.tensor([xyxy(b) for _, b in gt]).reshape(-1, 4),
                          labels=torch.zeros(len(gt), dtype=torch.long),
                          gt_track_ids=torch.tensor([i for i, _ in gt], dtype=torch.long)),
        pred_instances=dict(bboxes=torch.tensor([xyxy(b) for _, b in pred]).reshape(-1, 4),
                            scores=torch.ones(len(pred)),
                            labels=torch.zeros(len(pred), dtype=torch.long),
                            track_ids=torch.tensor([i for i, _ in pred], dtype=torch.long)))


# sequence 'a': frames 0-1 right, frame 2 both ids swapped plus a false positive, A missed in
# frame 3 (TP 6, FN 1, FP 1, IDSW 2); sequence 'b': one object tracked perfectly (TP 2)
SEQ_A = [frame('a', 0, [(1, A), (2, B)], [(11, A), (12, B)]),
         frame('a', 1, [(1, A), (2, B)], [(11, A), (12, B)]),
         frame('a', 2, [(1, A), (2, B)], [(12, A), (11, B), (13, FAR)]),
         frame('a', 3, [(1, A)], [])]
SEQ_B = [frame('b', 0, [(7, A)], [(1, A)]), frame('b', 1, [(7, A)], [(1, A)])]


def test_two_sequences_combined_as_trackeval():
    metric = METRICS.build(dict(type='MOTMetric', similarity='iou_2d'))
    metric.process({}, SEQ_B + SEQ_A[::-1])     # any order: frames are sorted per sequence
    out = metric.compute_metrics(metric.results)
    assert (out['CLR_TP'], out['CLR_FN'], out['CLR_FP'], out['IDSW']) == (8, 1, 1, 2)
    assert out['MOTA'] == pytest.approx(1. - (1 + 1 + 2) / 9.)
    # every IoU is 1, so all HOTA alphas agree: DetA = 8 / 10; AssA is TrackEval's
    # TP-weighted mean of the sequences' AssA ('a': see test_mot_metrics, 'b': 1)
    ass_a = (6 * (2 * 0.4 + 1. / 6. + 2 * 0.5 + 0.2) / 6. + 2 * 1.) / 8.
    assert out['DetA'] == pytest.approx(0.8)
    assert out['AssA'] == pytest.approx(ass_a)
    assert out['HOTA'] == pytest.approx(math.sqrt(0.8 * ass_a))
    assert out['num_gt_dets'] == 9


def test_tracking_by_detection_with_ego_motion():
    """A static car seen by a camera driving 1 m forward per frame; the detections sit 1 m to
    its right. The tracker (ego motion compensated) keeps one id; MOTP = 1 - 1 / 2."""
    samples = []
    for f in range(6):
        pose_t, pose_prev = np.eye(4), np.eye(4)
        pose_t[2, 3], pose_prev[2, 3] = float(f), float(f - 1)
        car = [0., 1.5, 20. - f, 4., 1.5, 1.6, 0.]
        det = [1., 1.5, 20. - f, 4., 1.5, 1.6, 0.]
        samples.append(dict(
            sequence='s', frame_idx=f, cam2global=np.stack([pose_t, pose_prev]),
            frame_valid=np.array([True, f > 0]),
            gt_instances=dict(labels=torch.zeros(1, dtype=torch.long),
                              gt_track_ids=torch.tensor([5])),
            gt_instances_3d=dict(bboxes_3d=torch.tensor([car]),
                                 labels_3d=torch.zeros(1, dtype=torch.long)),
            pred_instances_3d=dict(bboxes_3d=torch.tensor([det]), scores_3d=torch.ones(1),
                                   labels_3d=torch.zeros(1, dtype=torch.long))))
    metric = METRICS.build(dict(
        type='MOTMetric', similarity='center_distance', threshold=2.0,
        tracker=dict(type='KalmanBox3DTracker', cost='center_distance', threshold=2.0)))
    metric.process({}, samples)
    out = metric.compute_metrics(metric.results)
    assert (out['MOTA'], out['IDSW'], out['CLR_TP']) == (1.0, 0, 6)
    assert out['MOTP'] == pytest.approx(0.5, abs=1e-6)
    # 3 m off is no match: every frame a miss and a false positive
    far = METRICS.build(dict(type='MOTMetric', similarity='center_distance', threshold=2.0,
                             tracker=dict(type='KalmanBox3DTracker', cost='center_distance',
                                          threshold=5.0)))
    for s in samples:
        s['pred_instances_3d']['bboxes_3d'][0, 0] = 3.
    far.process({}, samples)
    out = far.compute_metrics(far.results)
    assert (out['CLR_TP'], out['CLR_FN'], out['CLR_FP']) == (0, 6, 6)


def test_missing_track_ids_without_a_tracker():
    sample = frame('a', 0, [(1, A)], [(1, A)])
    del sample['pred_instances']['track_ids']
    metric = METRICS.build(dict(type='MOTMetric', similarity='iou_2d'))
    metric.process({}, [sample])
    with pytest.raises(KeyError, match='give the metric a tracker'):
        metric.compute_metrics(metric.results)
    with pytest.raises(ValueError, match='similarity'):
        METRICS.build(dict(type='MOTMetric', similarity='giou'))
