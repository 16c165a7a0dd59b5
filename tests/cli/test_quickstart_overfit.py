"""The quickstart's models memorise four synthetic KITTI-preset frames: its default model
(IPD3D with image-level IPD and IPD3DHead with ORC, ``mono3d-quickstart --model ipd3d``) and
upstream SMOKE on the same network. Training tests that fail when training is broken (see
tests/support/overfit.py for the scores)."""
import pytest

from tests.support.overfit import assert_memorised, overfit

CONFIG = 'quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'
IPD3D_CONFIG = 'quickstart/ipd3d_res18-ctneck_1xb8-cpu_synthetic-kitti-mono3d.py'


@pytest.mark.slow
def test_quickstart_smoke_memorises_its_frames(tmp_path):
    scores, losses = overfit(tmp_path, CONFIG, 'kitti', img_scale=(320, 96), iterations=100)
    # measured (world seed 0, 100 iterations): loss 20.8 -> 0.79; 2D AP40 Car / Pedestrian /
    # Cyclist 100 / 100 / 100, matched 1.00, median depth ratio 1.001 (60 iterations: AP40
    # 53, matched 0.93); with lr = 0 (weights stay at their initialisation): loss 20.8 -> 20.8,
    # AP40 0, matched 0
    assert_memorised(scores, losses, min_ap40=80, min_matched=0.8)


@pytest.mark.slow
def test_quickstart_ipd3d_memorises_its_frames(tmp_path):
    scores, losses = overfit(tmp_path, IPD3D_CONFIG, 'kitti', img_scale=(320, 96),
                             iterations=150)
    # measured (world seed 0, 150 iterations): loss 6.20 -> 1.03; 2D AP40 Car / Pedestrian /
    # Cyclist 86.4 / 100 / 100 (mean 95.5), matched 0.93, median depth ratio 0.999 (100
    # iterations: Car 81.8, mean 93.9, loss 6.20 -> 1.05, too near the 0.2 x start floor);
    # with lr = 0: loss 6.20 -> 6.20, AP40 0, matched 0
    assert_memorised(scores, losses, min_ap40=80, min_matched=0.8)
