"""Sort2DTracker: hand-made sequences with known answers, and the MOT15 anchor against the
reference SORT's own tracks (skipped where ../shared/mot15_sort is absent)."""
import numpy as np
import pytest
from mmdet3d.registry import TASK_UTILS

from mono3d_plugins.prt import Sort2DTracker, track_mot_detections
from mono3d_plugins.prt.mot_io import (
    MOT15_SORT_SEQUENCES,
    find_mot15_sort,
    load_mot_rows,
    renumber_ids,
)
from mono3d_plugins.prt.sort_tracker import boxes_to_measurements, iou_2d, states_to_boxes

LEFT = np.array([[10., 10., 50., 90.]])
RIGHT = np.array([[300., 10., 340., 90.]])


def run(tracker, frames, gt_ids=None):
    """{frame: {id: det_ind}} of the shown tracks."""
    shown = {}
    for f, dets in enumerate(frames, start=1):
        tracks = tracker.update(dets, None if gt_ids is None else gt_ids[f - 1])
        shown[f] = dict(zip(tracks.ids.tolist(), tracks.det_inds.tolist()))
    return shown


def test_iou_and_box_codec_hand_values():
    a = np.array([[0., 0., 10., 10.]])
    b = np.array([[5., 0., 15., 10.], [20., 20., 30., 30.], [0., 0., 10., 10.]])
    np.testing.assert_allclose(iou_2d(a, b), [[50. / 150., 0., 1.]])
    degenerate = np.array([[3., 3., 3., 3.]])
    assert iou_2d(degenerate, degenerate)[0, 0] == 0.
    z = boxes_to_measurements(np.array([[10., 20., 50., 100.]]))
    np.testing.assert_allclose(z, [[30., 60., 3200., 0.5]])
    np.testing.assert_allclose(states_to_boxes(z), [[10., 20., 50., 100.]])


def test_start_rule_and_min_hits():
    """Frames 1..min_hits show every corrected track; later a new track needs its
    (min_hits + 1)-th consecutive detection."""
    tracker = TASK_UTILS.build(dict(type='Sort2DTracker'))
    frames = [LEFT] * 4 + [np.concatenate([LEFT, RIGHT])] * 5
    shown = run(tracker, frames)
    assert all(shown[f] == {1: 0} for f in range(1, 8))
    assert all(shown[f] == {1: 0, 2: 1} for f in (8, 9))


@pytest.mark.parametrize('missed, same_id, first_shown_after', [((7,), True, 10),
                                                                ((7, 8), False, 12)])
def test_max_age(missed, same_id, first_shown_after):
    """max_age = 1: one missed frame keeps the track (hidden until its streak is rebuilt),
    two delete it and the object comes back under a new id."""
    tracker = Sort2DTracker(max_age=1, min_hits=3)
    frames = [np.zeros((0, 4)) if f in missed else LEFT for f in range(1, 15)]
    shown = run(tracker, frames)
    assert all(shown[f] == {1: 0} for f in range(1, 7))
    after = [f for f in range(missed[-1] + 1, 15) if shown[f]]
    assert after[0] == first_shown_after and after == list(range(first_shown_after, 15))
    assert {tid for f in after for tid in shown[f]} == ({1} if same_id else {2})


def test_gt_association_follows_the_given_ids():
    """Two objects swap places: IoU association keeps ids on the places, ground-truth
    association (PRT's headroom rows) keeps them on the objects."""
    pair, swapped = np.concatenate([LEFT, RIGHT]), np.concatenate([RIGHT, LEFT])
    frames = [pair] * 4 + [swapped] * 4
    gt_ids = [np.array([7, 9])] * 8
    by_gt = run(Sort2DTracker(association='gt'), frames, gt_ids)
    assert all(by_gt[f] == {7: 0, 9: 1} for f in range(1, 9))
    by_iou = run(Sort2DTracker(), frames)
    assert by_iou[4] == {1: 0, 2: 1} and by_iou[5] == {1: 1, 2: 0}
    with pytest.raises(ValueError, match='repeats a ground-truth id'):
        Sort2DTracker(association='gt').update(pair, np.array([3, 3]))
    with pytest.raises(ValueError, match='one gt_id per detection'):
        Sort2DTracker(association='gt').update(pair)


def test_hungarian_takes_the_larger_overlap():
    """Two detections overlap one track above the threshold: the assignment gives it the
    larger IoU, the other detection starts track 2."""
    tracker = Sort2DTracker()
    tracker.update(LEFT)
    near, nearer = LEFT + [[12., 0., 12., 0.]], LEFT + [[4., 0., 4., 0.]]
    tracks = tracker.update(np.concatenate([near, nearer]))
    assert dict(zip(tracks.ids.tolist(), tracks.det_inds.tolist())) == {1: 1, 2: 0}


def test_area_velocity_guard():
    """A track whose area would become non-positive keeps its area (ds := 0) before predicting."""
    tracker = Sort2DTracker()
    tracker.update(LEFT)
    area = tracker.kf.x[0, 2]
    tracker.kf.x[0, 6] = -1.5 * area
    tracker.update(np.zeros((0, 4)))
    assert tracker.kf.x[0, 6] == 0. and tracker.kf.x[0, 2] == area


def test_bad_detections_are_skipped_and_counted():
    tracker = Sort2DTracker()
    dets = np.array([[np.nan, 0., 10., 10.], [5., 5., 5., 20.], [10., 10., 50., 90.]])
    tracks = tracker.update(dets)
    assert tracker.num_skipped_detections == 2 and len(tracker) == 1
    assert tracks.det_inds.tolist() == [2]
    np.testing.assert_allclose(tracks.bboxes, dets[2:])


def test_renumber_ids_by_first_appearance():
    rows = np.array([[2., 40., 0, 0, 1, 1], [1., 7., 0, 0, 1, 1], [2., 7., 0, 0, 1, 1],
                     [2., 5., 0, 0, 1, 1]])
    np.testing.assert_array_equal(renumber_ids(rows)[:, :2], [[1, 1], [2, 1], [2, 2], [2, 3]])


@pytest.mark.parametrize('sequence', MOT15_SORT_SEQUENCES)
def test_matches_reference_sort_on_mot15(sequence):
    """Anchor: with the reference defaults (max_age 1, min_hits 3, IoU 0.3), the same tracks
    as abewley/sort on MOT15 public detections, track for track. The reference prints boxes
    with two decimals, so ours must print to the same text (|diff| <= 0.005 px)."""
    root = find_mot15_sort()
    if root is None:
        pytest.skip('MOT15 anchor absent: neither $MONO3D_MOT15_SORT nor '
                    '../shared/mot15_sort is a folder')
    det = load_mot_rows(root / sequence / 'det.txt')
    reference = renumber_ids(load_mot_rows(root / sequence / 'reference_tracks.txt')[:, :6])
    ours = renumber_ids(track_mot_detections(Sort2DTracker(), det))
    assert ours.shape == reference.shape
    np.testing.assert_array_equal(ours[:, :2], reference[:, :2])
    printed = np.array([[float(f'{v:.2f}') for v in row] for row in ours[:, 2:]])
    np.testing.assert_allclose(printed, reference[:, 2:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours[:, 2:], reference[:, 2:], rtol=0, atol=0.005 + 1e-9)


def test_anchor_folder_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv('MONO3D_MOT15_SORT', str(tmp_path))
    assert find_mot15_sort() == tmp_path
    monkeypatch.setenv('MONO3D_MOT15_SORT', str(tmp_path / 'absent'))
    assert find_mot15_sort() is None   # the anchor test then skips with its reason
