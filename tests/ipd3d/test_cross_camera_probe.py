"""benchmarks/ipd3d_cross_camera.py: every method is scored on one object set per camera (the
objects all methods and seeds probe), with each method's own count kept (issue 10)."""
import numpy as np
import pytest

from tests.support.benchmarks import load_benchmark


@pytest.fixture(scope='module')
def probe():
    return load_benchmark('ipd3d_cross_camera')


def rows(*objects):
    """Probe rows ``(sample, object, z_gt, z_pred)``."""
    return np.asarray(objects, dtype=np.float64).reshape(-1, 4)


def test_common_objects_is_the_intersection_of_ids(probe):
    a = rows((0, 0, 10, 11), (0, 1, 20, 22), (1, 2, 30, 30))
    b = rows((0, 1, 20, 18), (1, 2, 30, 33), (2, 0, 40, 44))
    assert probe.common_objects([a, b]) == {(0, 1), (1, 2)}
    # same ground truth, so the rows' depths do not matter
    assert probe.common_objects([a, a]) == {(0, 0), (0, 1), (1, 2)}


def test_probe_on_keeps_common_objects_up_to_the_depth(probe):
    a = rows((0, 0, 10, 11), (0, 1, 20, 22), (1, 2, 40, 30))
    np.testing.assert_array_equal(probe.probe_on(a, {(0, 1), (1, 2)}), [[20, 22], [40, 30]])
    np.testing.assert_array_equal(probe.probe_on(a, {(0, 1), (1, 2)}, 34.0), [[20, 22]])
    assert probe.probe_on(rows(), {(0, 1)}).shape == (0, 2)


def test_score_probes_scores_every_method_and_seed_on_the_same_objects(probe):
    # method "wide" probes objects 0..3 of sample 0; "narrow" (an image-level IPD zoom cuts
    # the borders) only 1..2, and in seed 1 also loses object 2 on one camera
    wide = rows(*[(0, g, 10.0 * (g + 1), 12.0 * (g + 1)) for g in range(4)])
    narrow = rows((0, 1, 20, 30), (0, 2, 30, 45))
    narrow_seed1 = {c: (narrow if c != 'nus_rear' else narrow[:1])
                    for c in probe.TEST_CAMERAS}
    results = {
        'wide': {0: {c: dict(probe_rows=wide.tolist()) for c in probe.TEST_CAMERAS}},
        'narrow': {0: {c: dict(probe_rows=narrow.tolist()) for c in probe.TEST_CAMERAS},
                   1: {c: dict(probe_rows=narrow_seed1[c].tolist())
                       for c in probe.TEST_CAMERAS}}}
    counts = probe.score_probes(results, max_depth=25.0)
    assert counts == {'nus_front': 2, 'nus_rear': 1, 'kitti': 2}
    front_wide = results['wide'][0]['nus_front']
    assert front_wide['probe_own_n'] == 4
    # all depths: objects 1 and 2 (z 20, 30), ratio 1.2 for "wide", 1.5 for "narrow"
    assert front_wide['probe_all']['matched'] == 2
    assert front_wide['probe_all']['depth_ratio_median'] == pytest.approx(1.2)
    assert results['narrow'][0]['nus_front']['probe_all']['depth_ratio_median'] == \
        pytest.approx(1.5)
    # up to 25 m: object 1 only; mean abs error 4 m for "wide", 10 m for "narrow"
    assert front_wide['probe']['matched'] == 1
    assert front_wide['probe']['mean_depth_err'] == pytest.approx(4.0)
    assert results['narrow'][1]['kitti']['probe']['mean_depth_err'] == pytest.approx(10.0)
    # the rear camera: seed 1 of "narrow" lost object 2, so everyone is scored on object 1
    assert [results[m][s]['nus_rear']['probe_all']['matched']
            for m, s in (('wide', 0), ('narrow', 0), ('narrow', 1))] == [1, 1, 1]
