"""A3DP maths: ApolloScape's own evaluator reproduced, and hand-computed cases.

Poses are ``[roll, pitch, yaw, x, y, z]``. With one true positive per ground truth and no
false positive the 101-point AP of a criterion is 1 (up to the official ``eps`` in the
precision), with none it is 0; the cases below are built so that each criterion is clearly
passed or failed (no value on a threshold).
"""
import math

import numpy as np
import pytest

from mono3d_plugins.monovpr.a3dp import (
    OFFICIAL_SUMMARY_NAMES,
    a3dp_criteria,
    accumulate,
    car_id_shape_similarity,
    distance_table,
    evaluate_apollo_folders,
    image_entry,
    match_image,
    pose_distances,
    summarize,
)
from tests.support.apollocar3d_eval import read_expected

BASE = [0.15, -0.05, 1.2, 2.0, 1.5, 20.0]  # an arbitrary, non-trivial true pose
LARGE = 300.0 ** 2  # an area in the 'large' range


def entry(dt_poses, gt_poses, scores=None, dt_areas=None, gt_areas=None, shape=None, **kw):
    """One image; shape similarity 1 everywhere unless given."""
    dt = np.asarray(dt_poses, dtype=np.float64).reshape(-1, 6)
    gt = np.asarray(gt_poses, dtype=np.float64).reshape(-1, 6)
    scores = np.linspace(0.9, 0.5, len(dt)) if scores is None else scores
    return image_entry(dt, scores, np.full(len(dt), LARGE) if dt_areas is None else dt_areas,
                       gt, np.full(len(gt), LARGE) if gt_areas is None else gt_areas,
                       np.ones((len(dt), len(gt))) if shape is None else shape, **kw)


def per_criterion_ap(entries, **crit):
    out = summarize(accumulate(entries, a3dp_criteria(**crit)))
    return np.array([out[f'AP_c{k}'] for k in range(10)]), out


def shifted(pose, dx=0.0, dyaw_deg=0.0):
    p = list(pose)
    p[3] += dx
    p[2] += math.radians(dyaw_deg)
    return p


def test_official_evaluator_reproduced(apollocar3d_eval):
    """All twelve numbers of ApolloScape's eval_car_instances.py on its own test data."""
    root = apollocar3d_eval
    expected = read_expected(root)
    assert sorted(expected) == sorted(OFFICIAL_SUMMARY_NAMES)
    got = evaluate_apollo_folders(root / 'det3d_gt', root / 'det3d_res', root / 'sim_mat.txt')
    for name in OFFICIAL_SUMMARY_NAMES:
        assert got[name] == pytest.approx(expected[name], abs=1e-4), name


def test_criteria_thresholds():
    paper = a3dp_criteria()
    assert np.allclose(paper.shape_sim, np.arange(10) * 0.05 + 0.5)
    assert np.allclose(paper.rotation_deg, 30 - 3 * np.arange(10))
    assert np.allclose(paper.translation, 2.8 - 0.3 * np.arange(10))
    assert not paper.relative
    official = a3dp_criteria(rotation='official', translation='rel')
    assert np.allclose(official.rotation_deg, 50 - 5 * np.arange(10))
    assert np.allclose(official.translation, 0.10 - 0.01 * np.arange(10))
    assert official.relative
    with pytest.raises(ValueError, match='rotation'):
        a3dp_criteria(rotation='loose')


def test_pose_distances_hand_computed():
    gt = np.array([BASE])
    dt = np.array([shifted(BASE, dx=0.6, dyaw_deg=11.0)])
    dt[0, 5] += 0.8  # translation error (0.6, 0, 0.8): L2 1.0, L1 1.4
    d = pose_distances(dt, gt)
    norm = np.linalg.norm(BASE[3:])
    assert d['trans_abs'][0, 0] == pytest.approx(1.0)
    assert d['trans_rel'][0, 0] == pytest.approx(1.4 / norm)
    assert pose_distances(dt, gt, relative_norm='l2')['trans_rel'][0, 0] == pytest.approx(1 / norm)
    # a yaw change of the composed R_z R_y R_x is a rotation by that angle (conjugation)
    assert d['rot_deg'][0, 0] == pytest.approx(11.0, abs=1e-6)
    # q and -q: a full turn of yaw is no rotation
    assert pose_distances([shifted(BASE, dyaw_deg=360.0)], gt)['rot_deg'][0, 0] == pytest.approx(
        0.0, abs=1e-5)


def test_perfect_predictions_give_one_everywhere():
    areas = [30.0 ** 2, 100.0 ** 2, 300.0 ** 2]  # one ground truth per area range
    gts = [shifted(BASE, dx=3.0 * k) for k in range(3)]
    images = [entry(gts, gts, dt_areas=areas, gt_areas=areas) for _ in range(2)]
    for crit in (dict(), dict(translation='rel'), dict(rotation='official')):
        aps, out = per_criterion_ap(images, **crit)
        assert aps == pytest.approx(np.ones(10))
        assert all(out[name] == pytest.approx(1.0) for name in OFFICIAL_SUMMARY_NAMES
                   if name != 'AR_1')
        assert out['AR_1'] == pytest.approx(1 / 3)  # one detection of three per image


def test_known_translation_error_passes_exactly_its_criteria():
    # 1.15 m: Abs thresholds 2.8 .. 1.3 (c0..c5) pass, 1.0 .. 0.1 fail
    images = [entry([shifted(BASE, dx=1.15)], [BASE])]
    aps, out = per_criterion_ap(images)
    assert aps == pytest.approx([1.0] * 6 + [0.0] * 4)
    assert out['AP'] == pytest.approx(0.6)
    assert out['AP_c3'] == pytest.approx(1.0)
    # Rel: 1.15 / |t| = 0.0568.. passes 0.10 .. 0.06 (c0..c4), fails 0.05 .. 0.01
    rel = 1.15 / np.linalg.norm(BASE[3:])
    assert 0.05 < rel < 0.06
    aps, _ = per_criterion_ap(images, translation='rel')
    assert aps == pytest.approx([1.0] * 5 + [0.0] * 5)


def test_known_rotation_error_passes_exactly_its_criteria():
    images = [entry([shifted(BASE, dyaw_deg=11.0)], [BASE])]
    aps, _ = per_criterion_ap(images)  # 30 .. 12 pass (c0..c6), 9 .. 3 fail
    assert aps == pytest.approx([1.0] * 7 + [0.0] * 3)
    aps, _ = per_criterion_ap(images, rotation='official')  # 50 .. 15 pass, 10, 5 fail
    assert aps == pytest.approx([1.0] * 8 + [0.0] * 2)


def test_known_shape_similarity_passes_exactly_its_criteria():
    images = [entry([BASE], [BASE], shape=np.array([[0.72]]))]  # 0.50 .. 0.70 pass
    aps, _ = per_criterion_ap(images)
    assert aps == pytest.approx([1.0] * 5 + [0.0] * 5)


def test_duplicates_are_false_positives():
    other = shifted(BASE, dx=6.0)
    image = entry([BASE, BASE, other], [BASE, other], scores=[0.9, 0.8, 0.7])
    match = match_image(image, a3dp_criteria())
    assert match['dt_gt'][:, 0].tolist() == [0] * 10
    assert match['dt_gt'][:, 1].tolist() == [-1] * 10  # the duplicate: a false positive
    assert match['dt_gt'][:, 2].tolist() == [1] * 10
    # TP, FP, TP: precision 1 up to recall 0.5 (51 points), then 2/3 (50 points)
    aps, out = per_criterion_ap([image])
    assert aps == pytest.approx(np.full(10, (51 + 50 * 2 / 3) / 101))
    assert out['AR_100'] == 1.0


def test_empty_predictions_and_images_without_ground_truth():
    aps, out = per_criterion_ap([entry(np.zeros((0, 6)), [BASE])])
    assert np.all(aps == 0.0) and out['AR_100'] == 0.0
    # an image without ground truth: its detection (the highest score) is a false positive;
    # an image with neither plays no part
    images = [entry([BASE], [BASE], scores=[0.5]),
              entry([BASE], np.zeros((0, 6)), scores=[0.9]),
              entry(np.zeros((0, 6)), np.zeros((0, 6)))]
    assert match_image(images[2], a3dp_criteria()) is None
    aps, _ = per_criterion_ap(images)
    assert aps == pytest.approx(np.full(10, 0.5))
    # no ground truth at all: undefined (-1), never NaN
    _, out = per_criterion_ap([entry([BASE], np.zeros((0, 6)))])
    assert out['AP'] == -1.0 and out['AR_100'] == -1.0


def test_area_ranges_ignore_ground_truth_and_unmatched_detections():
    small, large = 30.0 ** 2, 300.0 ** 2
    far = shifted(BASE, dx=8.0)
    # a large car found, a small car missed, a false positive of small area
    image = entry([BASE, shifted(BASE, dx=-9.0)], [BASE, far], dt_areas=[large, small],
                  gt_areas=[large, small])
    _, out = per_criterion_ap([image])
    assert out['AP_l'] == pytest.approx(1.0)  # the small FP and the small GT are ignored there
    assert out['AP_s'] == 0.0 and out['AR_s'] == 0.0
    assert out['AP_m'] == -1.0  # no medium ground truth: undefined
    # all areas: TP then FP, one of two found
    assert out['AR_100'] == 0.5
    assert out['AP'] == pytest.approx(51 / 101)


def test_match_takes_the_candidate_better_in_all_three():
    """The official 'best match so far': a later candidate replaces the current one only
    when it is at least as good in shape, translation and rotation."""
    crit = a3dp_criteria()
    gts = [BASE, shifted(BASE, dx=0.5)]
    better = entry([shifted(BASE, dx=0.4)], gts)  # 0.4 m from gt 0, 0.1 m from gt 1
    assert match_image(better, crit)['dt_gt'][0, 0] == 1
    # closer to gt 1 but with a worse rotation: gt 0 kept
    rot_worse = [BASE, shifted(BASE, dx=0.5, dyaw_deg=-2.0)]
    assert match_image(entry([shifted(BASE, dx=0.4)], rot_worse), crit)['dt_gt'][0, 0] == 0


def test_car_id_shape_similarity_lookup_and_bad_ids():
    sim = np.arange(16, dtype=np.float64).reshape(4, 4)
    assert car_id_shape_similarity(sim, [1, 3], [2]).tolist() == [[6.0], [14.0]]
    with pytest.raises(ValueError, match=r'car ids \[7\]'):
        car_id_shape_similarity(sim, [7], [0])


def test_distance_table_bins():
    near, mid, far = ([0.0, 0.0, 0.0, 0.0, 1.0, z] for z in (10.0, 30.0, 70.0))
    dts = [shifted(near, dx=0.5), shifted(mid, dx=1.0, dyaw_deg=6.0), shifted(far, dx=2.0)]
    image = entry(dts, [near, mid, far], shape=np.diag([0.9, 0.8, 0.7]))
    table = distance_table([image, entry(np.zeros((0, 6)), np.zeros((0, 6)))], a3dp_criteria())
    assert table['L'] == pytest.approx(dict(num=1, RE=0.0, TE=0.5, mIoU=0.9), abs=1e-6)
    assert table['M'] == pytest.approx(dict(num=1, RE=6.0, TE=1.0, mIoU=0.8), abs=1e-6)
    assert table['S'] == pytest.approx(dict(num=1, RE=0.0, TE=2.0, mIoU=0.7), abs=1e-6)
    assert table['All'] == pytest.approx(dict(num=3, RE=2.0, TE=3.5 / 3, mIoU=0.8), abs=1e-6)
    empty = distance_table([], a3dp_criteria())
    assert empty['All'] == dict(num=0)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match='dt_poses holds non-finite'):
        entry([[0, 0, float('nan'), 0, 0, 10]], [BASE])
    with pytest.raises(ValueError, match='camera centre'):
        pose_distances([BASE], [[0, 0, 0, 0, 0, 0]])
