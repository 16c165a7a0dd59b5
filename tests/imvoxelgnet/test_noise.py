"""GaussianImageNoise: zero-mean noise of the given sigma, reproducible per sample."""
import numpy as np
import pytest

from mono3d_plugins.imvoxelgnet.noise import GaussianImageNoise
from tests.support.benchmarks import BENCHMARKS, load_benchmark


def _grey(n=2):
    return [np.full((64, 80, 3), 128, np.uint8) for _ in range(n)]


def test_noise_has_the_requested_statistics_and_is_seeded():
    out = GaussianImageNoise(sigma=10.0, seed=1)(dict(img=_grey(), sample_idx='scene0000_00'))
    diff = np.stack(out['img']) - 128.0
    assert out['img'][0].dtype == np.float32
    assert abs(diff.mean()) < 0.2 and diff.std() == pytest.approx(10.0, rel=0.02)
    assert not np.array_equal(out['img'][0], out['img'][1])  # views get their own noise
    again = GaussianImageNoise(sigma=10.0, seed=1)(dict(img=_grey(), sample_idx='scene0000_00'))
    np.testing.assert_array_equal(np.stack(again['img']), np.stack(out['img']))
    other = GaussianImageNoise(sigma=10.0, seed=1)(dict(img=_grey(), sample_idx='scene0001_00'))
    assert not np.array_equal(np.stack(other['img']), np.stack(out['img']))


def test_noise_is_clipped_single_images_work_and_sigma_zero_is_identity():
    img = np.array([[[0, 255, 128]]], np.uint8)
    out = GaussianImageNoise(sigma=200.0)(dict(img=img.copy(), img_path='a.jpg'))['img']
    assert out.shape == img.shape and out.min() >= 0 and out.max() <= 255
    same = GaussianImageNoise(sigma=0.0)(dict(img=img.copy()))['img']
    np.testing.assert_array_equal(same, img)
    with pytest.raises(ValueError, match='sigma'):
        GaussianImageNoise(sigma=-1.0)


def test_noise_sweep_config_inserts_the_noise_before_packing(tmp_path):
    """benchmarks/imvoxelgnet_noise.py's derived config: the shipped test pipeline with
    GaussianImageNoise(sigma, seed) as the step before Pack3DDetInputs."""
    from mmengine.config import Config
    sweep = load_benchmark('imvoxelgnet_noise')
    config = (BENCHMARKS.parent / 'projects' / 'ImVoxelGNet' / 'configs'
              / 'imvoxelgnet_r18-tiny_1xb2-cpu_synthetic-rooms-mv3d.py')
    shipped = Config.fromfile(str(config)).test_dataloader.dataset.pipeline
    derived = Config.fromfile(str(sweep.noisy_config(str(config), 7.5, 3, tmp_path)))
    pipeline = derived.test_dataloader.dataset.pipeline
    assert [s['type'] for s in pipeline] == ([s['type'] for s in shipped[:-1]]
                                             + ['GaussianImageNoise', 'Pack3DDetInputs'])
    assert (pipeline[-2]['sigma'], pipeline[-2]['seed']) == (7.5, 3)
    assert derived.model == Config.fromfile(str(config)).model
