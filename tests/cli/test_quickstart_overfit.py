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
                             iterations=300)
    # measured (world seed 0, the config's DLA neck and loss_ori): 300 iterations, 2 torch
    # threads: loss 7.99 -> 1.06; 2D AP40 Car / Pedestrian / Cyclist 69.1 / 100 / 100 (mean
    # 89.7), matched 0.87, median depth ratio 1.01; 1 thread: loss -> 1.07, Car 65.4 (mean
    # 88.5), matched 0.87. Fewer iterations do not memorise on every thread count: 150
    # iterations, 1 thread: mean 69.3, matched 0.53 (2 threads: 91.0, 0.87); 200, 1 thread:
    # 82.9, 0.80
    assert_memorised(scores, losses, min_ap40=80, min_matched=0.8)
