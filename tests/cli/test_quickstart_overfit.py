"""The quickstart's models memorise four synthetic KITTI-preset frames: its default model
(IPD3D with image-level IPD and IPD3DHead with ORC, ``mono3d-quickstart --model ipd3d``) and
upstream SMOKE on the same network. Training tests that fail when training is broken (see
tests/support/overfit.py for the scores)."""
import pytest

from tests.support.overfit import assert_memorised, overfit

CONFIG = 'quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'
IPD3D_CONFIG = 'quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py'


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
    # measured (world seed 0, 150 iterations, with the config's loss_ori): 2 torch threads:
    # loss 7.58 -> 1.27; 2D AP40 Car / Pedestrian / Cyclist 74.7 / 100 / 100 (mean 91.6),
    # matched 0.87, median depth ratio 1.002; 1 thread: loss 7.58 -> 1.42, Car 64.7 (mean
    # 88.2), matched 0.87 (200 iterations, 2 threads: Car 55.0, matched 0.80, loss -> 1.26);
    # with lr = 0: loss 7.58 -> 7.58, AP40 0, matched 0
    assert_memorised(scores, losses, min_ap40=80, min_matched=0.8)
