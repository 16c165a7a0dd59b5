r"""``GaussianImageNoise``: the noise-robustness test of ImVoxelGNet (paper Table 4).

The paper adds "noise with a mean of 0 and different standard deviations" to the input
images of the baseline and of ImVoxelGNet at test time. Here every pixel value ``I`` (0-255
scale, before the data preprocessor's normalisation) of every view becomes

    I' = clip(I + sigma * n, 0, 255),     n ~ N(0, 1) i.i.d. per pixel and channel,

as float32. The noise is reproducible: its generator is seeded with ``(seed, crc32 of the
sample's name)`` (``sample_idx``, else the image path), so a sample gets the same noise in
every run and under any data-loader order, and different samples get different noise.
``sigma = 0`` leaves the images unchanged. ``benchmarks/imvoxelgnet_noise.py`` sweeps
``sigma``.
"""
import zlib

import numpy as np
from mmcv.transforms import BaseTransform
from mmdet3d.registry import TRANSFORMS

__all__ = ['GaussianImageNoise']


@TRANSFORMS.register_module()
class GaussianImageNoise(BaseTransform):
    """Add seeded zero-mean Gaussian noise of standard deviation ``sigma`` to ``img``.

    Works on one image ``(H, W, C)`` or on a list of views (:class:`~.MultiViewImages`).
    Place it after loading / resizing and before ``Pack3DDetInputs``.

    Args:
        sigma: Standard deviation in pixel-value units (0-255), ``>= 0``.
        seed: Base seed.
    """

    def __init__(self, sigma: float, seed: int = 0) -> None:
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f'sigma must be finite and >= 0, got {sigma!r}')
        self.sigma = float(sigma)
        self.seed = int(seed)

    def _generator(self, results: dict) -> np.random.Generator:
        name = results.get('sample_idx')
        if name is None:
            name = results.get('img_path')
        return np.random.default_rng([self.seed, zlib.crc32(str(name).encode())])

    def transform(self, results: dict) -> dict:
        if self.sigma == 0:
            return results
        rng = self._generator(results)
        imgs = results['img']
        many = isinstance(imgs, (list, tuple))
        noisy = [np.clip(img.astype(np.float32)
                         + rng.standard_normal(img.shape, dtype=np.float32) * self.sigma,
                         0, 255) for img in (imgs if many else [imgs])]
        results['img'] = noisy if many else noisy[0]
        return results

    def __repr__(self) -> str:
        return f'{self.__class__.__name__}(sigma={self.sigma}, seed={self.seed})'
