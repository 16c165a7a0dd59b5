"""GAC3D's CPU model (PAC branches guided by the rendered depth, ground guide) memorises four
synthetic KITTI-preset frames: a training test that fails when training is broken (see
tests/support/overfit.py for the scores)."""
import pytest

from tests.support.overfit import overfit

CONFIG = 'GAC3D/gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'


@pytest.mark.slow
def test_gac3d_memorises_its_frames(tmp_path):
    scores, losses = overfit(tmp_path, CONFIG, 'kitti', frames=4, img_scale=(320, 96),
                             iterations=150)
    # measured (world seed 0, 150 iterations): loss 35.1 -> 3.58; 2D AP40 Car / Pedestrian /
    # Cyclist 69.1 / 65.0 / 100 (mean 78.0), matched 0.80, median depth ratio 1.033 (100
    # iterations: AP40 52.6, matched 0.80, ratio 1.021; GAC3D's eight losses learn slower
    # than SMOKE's two); with lr = 0 (weights stay at their
    # initialisation): loss 35.1 -> 35.1, AP40 0, matched 0
    assert losses[-1] < 0.2 * losses[0]
    assert scores['ap40'] >= 60 and scores['matched'] >= 0.7
    assert 0.9 <= scores['depth_ratio_median'] <= 1.1
