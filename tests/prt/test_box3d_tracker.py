"""KalmanBox3DTracker on hand-made sequences with known answers, and its 3D box overlaps."""
import math

import numpy as np
import pytest
from mmdet3d.registry import TASK_UTILS
from mmdet3d.structures import CameraInstance3DBoxes

from mono3d_plugins.prt import KalmanBox3DTracker
from mono3d_plugins.prt.box3d_tracker import box3d_center_distance, box3d_iou_camera, wrap_angle

CAR = (4.0, 1.5, 1.8)  # l, h, w


def car(x, z, ry=0.0, y=1.6, dims=CAR):
    return np.array([[x, y, z, *dims, ry]])


def test_box_overlaps_hand_values():
    base = car(0., 20.)[0]
    shifted_x = base + [2., 0, 0, 0, 0, 0, 0]      # half a length along the heading
    shifted_y = base + [0, 0.75, 0, 0, 0, 0, 0]    # half the height down
    turned = np.array([0., 1.6, 20., 1.8, 1.5, 4.0, math.pi / 2])  # same footprint
    square, crossed = car(0., 20., 0., dims=(4., 1.5, 2.))[0], car(0., 20., math.pi / 2,
                                                                   dims=(4., 1.5, 2.))[0]
    iou = box3d_iou_camera(np.stack([base, square]),
                           np.stack([base, shifted_x, shifted_y, turned, crossed]))
    np.testing.assert_allclose(iou[0, :4], [1., 1. / 3., 1. / 3., 1.], atol=1e-6)
    np.testing.assert_allclose(iou[1, 4], 4. / 12., atol=1e-6)   # a plus sign: 2x2 of 8 + 8 - 4
    taller = base + [0, 0, 0, 0, 1.0, 0, 0]
    np.testing.assert_allclose(box3d_center_distance(base[None], np.stack([taller, shifted_x])),
                               [[0.5, 2.0]])
    assert box3d_iou_camera(np.zeros((0, 7)), base[None]).shape == (0, 1)


@pytest.mark.parametrize('cost, threshold', [('iou_3d', 0.01), ('center_distance', 2.0)])
def test_two_objects_crossing_keep_their_ids(cost, threshold):
    """A drives right, B left, 1.5 m apart in depth: their boxes overlap when they pass
    (t = 6); the constant-velocity prediction keeps each id on its object."""
    tracker = KalmanBox3DTracker(cost=cost, threshold=threshold)
    for t in range(13):
        tracks = tracker.update(np.concatenate([car(-6. + t, 20.), car(6. - t, 21.5)]))
        assert dict(zip(tracks.ids.tolist(), tracks.det_inds.tolist())) == {1: 0, 2: 1}, t
    np.testing.assert_allclose(tracks.velocities[:, 0], [1., -1.], atol=0.05)


@pytest.mark.parametrize('max_age, ids_after, shown_after', [(1, {1}, 6), (0, {2}, 8)])
def test_missed_detection_within_max_age(max_age, ids_after, shown_after):
    """Frame 5 misses the car: with max_age 1 the track bridges it (same id, shown again at
    once: it has its hits), with max_age 0 it is deleted and the car restarts as id 2."""
    tracker = KalmanBox3DTracker(cost='center_distance', threshold=1.0, max_age=max_age)
    shown = {}
    for frame in range(1, 11):
        dets = np.zeros((0, 7)) if frame == 5 else car(0., 15.)
        shown[frame] = tracker.update(dets).ids.tolist()
    assert all(shown[f] == [1] for f in range(1, 5)) and shown[5] == []
    after = [f for f in range(6, 11) if shown[f]]
    assert after == list(range(shown_after, 11))
    assert {i for f in after for i in shown[f]} == ids_after


def rotation_y(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0., s], [0., 1., 0.], [-s, 0., c]])


def static_object_seen_by_moving_camera(frames=10):
    """Camera-to-global poses H_t (driving 1.5 m a frame, turning 0.04 rad a frame) and the
    camera-frame box of a static car at global (2, 1.6, 30), heading 0.3."""
    poses, boxes = [], []
    centre, position, heading = np.zeros(3), np.array([2., 1.6, 30.]), 0.3
    for t in range(frames):
        rotation = rotation_y(0.04 * t)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rotation, centre
        poses.append(pose)
        p_cam = rotation.T @ (position - centre)
        d_cam = rotation.T @ np.array([math.cos(heading), 0., -math.sin(heading)])
        boxes.append(np.array([[*p_cam, *CAR, math.atan2(-d_cam[2], d_cam[0])]]))
        centre = centre + 1.5 * (rotation @ np.array([0., 0., 1.]))
    return poses, boxes


def test_ego_motion_compensated_static_object_keeps_its_id():
    poses, boxes = static_object_seen_by_moving_camera()
    tracker = KalmanBox3DTracker(cost='center_distance', threshold=1.0)
    for t, det in enumerate(boxes):
        delta = None if t == 0 else np.linalg.inv(poses[t]) @ poses[t - 1]  # PRT eq. 6
        tracks = tracker.update(det, pose_delta=delta)
        assert tracks.ids.tolist() == [1]
        # compensated exactly, the prediction equals the detection: nothing to correct
        np.testing.assert_allclose(tracks.bboxes, det, atol=1e-6)
        np.testing.assert_allclose(tracks.velocities, 0., atol=1e-6)
    uncompensated = KalmanBox3DTracker(cost='center_distance', threshold=1.0)
    ids = {i for det in boxes for i in uncompensated.update(det).ids.tolist()}
    assert len(ids) > 1   # the object moves ~1.5 m a frame in the camera: the track breaks


@pytest.mark.parametrize('mode', ['ab3dmot', 'keep_track', None])
def test_flipped_detection_is_corrected(mode):
    tracker = KalmanBox3DTracker(cost='center_distance', threshold=1.0,
                                 orientation_correction=mode)
    for _ in range(4):
        tracker.update(car(1., 15., ry=0.3))
    tracks = tracker.update(car(1., 15., ry=0.3 + math.pi))
    yaw = tracks.bboxes[0, 6]
    np.testing.assert_allclose(tracks.bboxes[0, :6], car(1., 15.)[0, :6], atol=1e-9)
    if mode == 'ab3dmot':      # the track takes the detection's heading
        assert abs(wrap_angle(yaw - 0.3 - math.pi)) < 1e-9
    elif mode == 'keep_track':  # the track keeps its own
        assert abs(yaw - 0.3) < 1e-9
    else:                       # uncorrected, the estimate swings half way round
        assert min(abs(wrap_angle(yaw - 0.3)), abs(wrap_angle(yaw - 0.3 - math.pi))) > 0.5


def test_heading_crossing_pi_is_a_small_turn():
    """pi - 0.05 then -pi + 0.05 is a 0.1 rad turn: the estimate stays near +-pi."""
    tracker = KalmanBox3DTracker(cost='center_distance', threshold=1.0,
                                 orientation_correction=None)
    for _ in range(4):
        tracker.update(car(0., 12., ry=math.pi - 0.05))
    yaw = tracker.update(car(0., 12., ry=-math.pi + 0.05)).bboxes[0, 6]
    assert abs(wrap_angle(yaw - math.pi)) < 0.05


def test_per_class_settings_and_class_gating():
    cfg = dict(type='KalmanBox3DTracker', cost='center_distance', threshold=2.0,
               classes=('Car', 'Pedestrian'),
               class_settings=dict(Pedestrian=dict(threshold=0.5)))
    tracker = TASK_UTILS.build(cfg)
    assert tracker.setting(1)['threshold'] == 0.5 and tracker.setting(0)['threshold'] == 2.0
    person = (0.8, 1.7, 0.6)
    labels = np.array([0, 1])
    for _ in range(3):
        tracker.update(np.concatenate([car(0., 10.), car(5., 10., dims=person)]), labels)
    # both jump 1 m: within the car's gate, outside the pedestrian's
    tracks = tracker.update(np.concatenate([car(1., 10.), car(6., 10., dims=person)]), labels)
    assert tracker.ids.tolist() == [1, 2, 3]
    assert dict(zip(tracks.ids.tolist(), tracks.labels.tolist())) == {1: 0}
    # a pedestrian detection where the car is does not continue the car
    gated = KalmanBox3DTracker(cost='center_distance', threshold=2.0)
    gated.update(car(0., 10.), np.array([0]))
    gated.update(car(0., 10.), np.array([1]))
    assert gated.ids.tolist() == [1, 2]
    with pytest.raises(ValueError, match='not in classes'):
        KalmanBox3DTracker(class_settings=dict(Truck=dict(threshold=1.)), classes=('Car',))


def test_accepts_camera_boxes_and_rejects_bad_input():
    tracker = KalmanBox3DTracker()
    tracks = tracker.update(CameraInstance3DBoxes(car(0., 10.)))
    assert tracks.ids.tolist() == [1]
    with pytest.raises(ValueError, match='finite'):
        tracker.update(car(np.nan, 10.))
    with pytest.raises(ValueError, match='4x4'):
        tracker.update(car(0., 10.), pose_delta=np.eye(3))
