"""mot_metrics (TrackEval's CLEAR / Identity / HOTA) on hand-made sequences with known values."""
import math

import numpy as np
import pytest

from mono3d_plugins.prt import Sort2DTracker, mot_metrics
from mono3d_plugins.prt.mot_metrics import mot_sequence_data

A, B, FAR = (0., 0., 10., 10.), (100., 0., 10., 10.), (500., 500., 10., 10.)


def rows(entries):
    """[(frame, id, box)] -> (K, 6) MOT rows."""
    return np.array([[f, i, *box] for f, i, box in entries], dtype=np.float64)


GT = rows([(f, 1, A) for f in (1, 2, 3, 4)] + [(f, 2, B) for f in (1, 2, 3)])
# frames 1-2 right, frame 3 both ids swapped, a false positive in frame 3, A missed in frame 4
TRACKS = rows([(1, 11, A), (1, 12, B), (2, 11, A), (2, 12, B), (3, 12, A), (3, 11, B),
               (3, 13, FAR)])


def test_hand_made_sequence():
    out = mot_metrics(GT, TRACKS)
    # CLEAR: 7 gt, TP 6, FN 1 (A at frame 4), FP 1 (FAR), IDSW 2 (both gt at frame 3)
    assert (out['CLR_TP'], out['CLR_FN'], out['CLR_FP'], out['IDSW']) == (6, 1, 1, 2)
    assert out['MOTA'] == pytest.approx(1. - (1 + 1 + 2) / 7.)
    assert out['MOTP'] == pytest.approx(1.)   # every match is a perfect box
    # HOTA (every IoU is 1, so all 19 alphas agree): DetA = TP / (TP + FN + FP) = 6 / 8;
    # AssA = mean over TPs of TPA / (TPA + FNA + FPA) of their (gt, tracker) pair:
    #   (1, 11): 2 / (2 + 2 + 1), twice; (1, 12): 1 / (1 + 3 + 2), once;
    #   (2, 12): 2 / (2 + 1 + 1), twice; (2, 11): 1 / (1 + 2 + 2), once
    det_a = 6. / 8.
    ass_a = (2 * 0.4 + 1. / 6. + 2 * 0.5 + 0.2) / 6.
    assert out['DetA'] == pytest.approx(det_a)
    assert out['AssA'] == pytest.approx(ass_a)
    assert out['HOTA'] == pytest.approx(math.sqrt(det_a * ass_a))
    # IDF1: best one-to-one id pairing (1-11, 2-12) has IDTP 4 -> 2 * 4 / (7 + 7)
    assert out['IDF1'] == pytest.approx(8. / 14.)
    assert out['num_gt_dets'] == 7


def test_threshold_and_empty_tracker():
    shifted = rows([(1, 5, (4., 0., 10., 10.))])   # IoU 6 / 14 with A
    gt = rows([(1, 1, A)])
    assert mot_metrics(gt, shifted)['CLR_TP'] == 0
    assert mot_metrics(gt, shifted, threshold=0.4)['MOTP'] == pytest.approx(6. / 14.)
    empty = mot_metrics(gt, np.zeros((0, 6)))
    assert (empty['CLR_FN'], empty['MOTA']) == (1, 0.)
    with pytest.raises(ValueError, match='twice in one frame'):
        mot_metrics(gt, rows([(1, 5, A), (1, 5, B)]))


def test_sequence_data_layout():
    data = mot_sequence_data(GT, TRACKS)
    assert (data['num_timesteps'], data['num_gt_ids'], data['num_tracker_ids']) == (4, 2, 3)
    assert [ids.tolist() for ids in data['tracker_ids']] == [[0, 1], [0, 1], [1, 0, 2], []]
    assert data['similarity_scores'][3].shape == (1, 0)


def test_sort_output_scores_perfectly_on_clean_detections():
    """Two boxes moving apart: SORT's tracks (frame rows) give MOTA 1 and no switch."""
    tracker, gt, out = Sort2DTracker(), [], []
    for frame in range(1, 11):
        boxes = np.array([[10. + 3 * frame, 10., 50. + 3 * frame, 90.],
                          [300. - 3 * frame, 10., 340. - 3 * frame, 90.]])
        for gt_id, box in zip((1, 2), boxes):
            gt.append((frame, gt_id, (box[0], box[1], box[2] - box[0], box[3] - box[1])))
        tracks = tracker.update(boxes)
        for tid, box in zip(tracks.ids, tracks.bboxes):
            out.append((frame, tid, (box[0], box[1], box[2] - box[0], box[3] - box[1])))
    result = mot_metrics(rows(gt), rows(out))
    assert (result['MOTA'], result['IDSW']) == (1., 0)
