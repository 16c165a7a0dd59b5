"""Pipeline transforms of :class:`~.tracklet_dataset.TrackletDataset` samples (the contract there).

- :class:`LoadTrackletDepth`: the dense depth map of every frame ``t - j`` ->
  ``results['depth_maps']`` (n + 1, H, W) float32 (0 = no depth).
- :class:`AddDepthNoise`: a depth *estimate* from the exact (rendered) depth: multiplicative
  log-normal noise, spatially correlated, independent across frames, with a configurable
  level (PRT's premise: dense depth estimates carry >= 8 % relative error, Sec. I).
- :class:`PackTrackletInputs`: ``Pack3DDetInputs`` plus the depth maps, the poses and the
  tracklet fields of the contract.
"""
import logging
import zlib
from typing import Optional, Sequence

import cv2
import mmcv
import numpy as np
import torch
from mmcv.transforms import BaseTransform
from mmdet3d.datasets.transforms import Pack3DDetInputs
from mmdet3d.registry import TRANSFORMS
from mmengine.fileio import get
from mmengine.logging import print_log

__all__ = ['AddDepthNoise', 'LoadTrackletDepth', 'PackTrackletInputs']


@TRANSFORMS.register_module()
class LoadTrackletDepth(BaseTransform):
    """Load the dense depth maps of frames ``t - j`` (``results['frames'][j]['depth_path']``).

    Required keys: ``frames`` (n + 1 dicts with ``valid``, ``depth_path``), ``img_shape`` or
    ``images['CAM2']`` (``height``, ``width``). Added: ``depth_maps`` (n + 1, H, W) float32.

    Args:
        depth_scale: a 16-bit PNG holds ``depth * depth_scale`` (KITTI / the synthetic world:
            256); ``.npy`` files hold metres.
    Invalid frames get an all-zero map; non-finite and non-positive depths become 0 (their
    count is logged). A missing file of a valid frame is an error naming the sample.
    """

    def __init__(self, depth_scale: float = 256.0) -> None:
        self.depth_scale = float(depth_scale)

    def _read(self, path: str) -> np.ndarray:
        if path.endswith('.npy'):
            return np.load(path).astype(np.float32)
        depth = mmcv.imfrombytes(get(path), flag='unchanged')
        if depth is None:
            raise OSError(f'could not decode the depth map {path}')
        return depth.astype(np.float32) / self.depth_scale

    def transform(self, results: dict) -> dict:
        if 'img_shape' in results:
            height, width = results['img_shape'][:2]
        else:
            cam = results['images']['CAM2']
            height, width = cam['height'], cam['width']
        maps = np.zeros((len(results['frames']), height, width), np.float32)
        for j, lag in enumerate(results['frames']):
            if not lag['valid']:
                continue
            if lag.get('depth_path') is None:
                raise KeyError(f'sample_idx={results.get("sample_idx")}: frame {lag["frame"]} '
                               'has no depth_path (give the dataset dense depth maps)')
            try:
                depth = self._read(lag['depth_path'])
            except FileNotFoundError as exc:
                raise FileNotFoundError(
                    f'sample_idx={results.get("sample_idx")}: depth map of frame '
                    f'{lag["frame"]} not found: {lag["depth_path"]}') from exc
            if depth.shape != (height, width):
                raise ValueError(f'sample_idx={results.get("sample_idx")}: depth map '
                                 f'{lag["depth_path"]} is {depth.shape}, the image '
                                 f'{(height, width)}')
            bad = ~np.isfinite(depth) | (depth < 0)
            if bad.any():
                print_log(f'LoadTrackletDepth: {lag["depth_path"]}: {int(bad.sum())} '
                          'non-finite / negative depths set to 0', logger='current',
                          level=logging.WARNING)
                depth = np.where(bad, 0.0, depth)
            maps[j] = depth
        results['depth_maps'] = maps
        return results


@TRANSFORMS.register_module()
class AddDepthNoise(BaseTransform):
    """Turn exact depth maps into noisy estimates: ``d' = d exp(e)`` per pixel, frame by frame.

    ``e = relative_std * F + pixel_std * N``: ``F`` is white noise on a grid of
    ``correlation_px`` pixels, upsampled bicubically to the image and rescaled to unit
    standard deviation (errors of a depth network are smooth over an object, not independent
    per pixel, so averaging a patch does not remove them), ``N`` is per-pixel white noise. The
    noise of frame ``f`` of sequence ``s`` is drawn from ``rng(seed, crc32(s), f)``: the same
    frame gets the same estimate whether it is the current or a previous frame of a sample
    (like a depth network run once per image), different frames get independent errors.
    Pixels without depth (0) stay 0. ``relative_std = 0`` and ``pixel_std = 0`` are the
    identity.

    Args:
        relative_std: standard deviation of the smooth log-depth error (0.1 ~ 10 % relative
            error).
        pixel_std: standard deviation of the per-pixel log-depth error.
        correlation_px: grid spacing of the smooth error (pixels).
        seed: noise seed.
    """

    def __init__(self, relative_std: float = 0.1, pixel_std: float = 0.02,
                 correlation_px: int = 16, seed: int = 0) -> None:
        if relative_std < 0 or pixel_std < 0 or correlation_px < 1:
            raise ValueError('AddDepthNoise: need relative_std >= 0, pixel_std >= 0 and '
                             f'correlation_px >= 1; got {relative_std}, {pixel_std}, '
                             f'{correlation_px}')
        self.relative_std, self.pixel_std = float(relative_std), float(pixel_std)
        self.correlation_px, self.seed = int(correlation_px), int(seed)

    def log_noise(self, sequence: str, frame: int, height: int, width: int) -> np.ndarray:
        """The (H, W) float32 log-depth error ``e`` of one frame."""
        rng = np.random.default_rng([self.seed, zlib.crc32(str(sequence).encode()),
                                     int(frame) + 1])
        grid = rng.standard_normal((height // self.correlation_px + 2,
                                    width // self.correlation_px + 2)).astype(np.float32)
        smooth = cv2.resize(grid, (width, height), interpolation=cv2.INTER_CUBIC)
        smooth = (smooth - smooth.mean()) / max(float(smooth.std()), 1e-6)
        pixel = rng.standard_normal((height, width)).astype(np.float32)
        return self.relative_std * smooth + self.pixel_std * pixel

    def transform(self, results: dict) -> dict:
        maps = results['depth_maps']
        height, width = maps.shape[-2:]
        out = maps.copy()
        for j, lag in enumerate(results['frames']):
            if lag['valid']:
                noise = self.log_noise(results['sequence'], lag['frame'], height, width)
                out[j] = np.where(maps[j] > 0, maps[j] * np.exp(noise), 0.0)
        results['depth_maps'] = out.astype(np.float32)
        return results


@TRANSFORMS.register_module()
class PackTrackletInputs(Pack3DDetInputs):
    """``Pack3DDetInputs`` for tracklet samples (the contract in :mod:`.tracklet_dataset`).

    Packs ``keys`` as upstream, then adds ``depth_maps`` as a tensor data field of the data
    sample, the track fields (``track_ids``, ``gt_track_ids``, ``track_bboxes``,
    ``track_valid`` from ``results['ann_info']``) to ``gt_instances`` and the sequence keys to
    the metainfo.
    """

    TRACK_KEYS = ('track_ids', 'gt_track_ids', 'track_bboxes', 'track_valid')
    SEQUENCE_META_KEYS = ('sequence', 'frame_idx', 'num_prev_frames', 'cam2global',
                          'frame_valid')

    def __init__(self, keys: Sequence[str] = ('img', 'gt_bboxes', 'gt_bboxes_labels',
                                              'gt_bboxes_3d', 'gt_labels_3d', 'centers_2d',
                                              'depths'),
                 meta_keys: Optional[Sequence[str]] = None) -> None:
        if meta_keys is None:
            meta_keys = ('img_path', 'ori_shape', 'img_shape', 'cam2img', 'pad_shape',
                         'scale_factor', 'box_type_3d', 'sample_idx') + self.SEQUENCE_META_KEYS
        super().__init__(keys=tuple(keys), meta_keys=tuple(meta_keys))

    def pack_single_results(self, results: dict) -> dict:
        packed = super().pack_single_results(results)
        sample = packed['data_samples']
        ann = results.get('ann_info')
        if ann is not None:
            num = len(ann['track_ids'])
            if 'bboxes' in sample.gt_instances and len(sample.gt_instances.bboxes) != num:
                raise ValueError(f'PackTrackletInputs: sample_idx={results.get("sample_idx")}: '
                                 f'{len(sample.gt_instances.bboxes)} boxes but {num} tracks '
                                 '(a transform dropped boxes without their tracks)')
            for key in self.TRACK_KEYS:
                setattr(sample.gt_instances, key, torch.from_numpy(np.ascontiguousarray(ann[key])))
        if 'depth_maps' in results:
            sample.depth_maps = torch.from_numpy(np.ascontiguousarray(results['depth_maps']))
        return packed
