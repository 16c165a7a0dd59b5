"""Upstream KITTI / nuScenes datasets for monocular 3D detection, with input checks.

Upstream ``KittiDataset(load_type='fov_image_based')`` fails with a bare
``KeyError: 'cam_instances'`` on infos that lack per-camera instances, and
``NuScenesDataset(load_type='mv_image_based')`` silently trains on *empty*
targets for them; neither checks that images exist or that ``cam2img`` is a
usable intrinsic matrix (a zero focal length becomes NaN depths much later).
These subclasses keep upstream's behaviour and outputs and raise
:class:`~mono3d_plugins.geometry.CameraInputError` naming the info file, the
sample and the key instead.

``KittiMono3DDataset`` also loads images without objects, which upstream
``KittiDataset.parse_ann_info`` (1.4.0) crashes on in image-based modes: it
writes their ``gt_bboxes_labels`` as the 0-d ``np.array(0)``, which
``_remove_dontcare`` cannot index (``IndexError: too many indices``).
"""
import os.path as osp
from typing import List, Optional, Union

import numpy as np
from mmdet3d.datasets import KittiDataset, NuScenesDataset
from mmdet3d.registry import DATASETS

from ..geometry import CameraInputError, check_cam2img


def check_camera_sample(info: dict, cam: str, where: str, need_instances: bool,
                        check_image: bool = True) -> None:
    """Check one camera of an mmdet3d v2 info record (after path joining).

    Args:
        info: the info dict with ``images[cam]`` (and ``cam_instances[cam]``).
        cam: camera key, e.g. ``'CAM2'`` or ``'CAM_FRONT'``.
        where: ``'<ann_file> sample <idx>'`` for error messages.
        need_instances: require ``cam_instances[cam]`` (training / evaluation).
        check_image: require the image file to exist.
    """
    images = info.get('images')
    if not images or cam not in images:
        raise CameraInputError(f'{where}: key images[{cam!r}] is missing')
    img_info = images[cam]
    check_cam2img(img_info.get('cam2img'), where, key=f'images[{cam!r}][cam2img]')
    img_path = img_info.get('img_path')
    if img_path is None:
        raise CameraInputError(f'{where}: key images[{cam!r}][img_path] is missing')
    if check_image and not osp.isfile(img_path):
        raise CameraInputError(
            f'{where}: image images[{cam!r}][img_path] = {img_path!r} does not exist')
    if need_instances and cam not in (info.get('cam_instances') or {}):
        raise CameraInputError(
            f'{where}: key cam_instances[{cam!r}] is missing (monocular training and '
            'evaluation need per-camera instances: write the infos with mmdet3d 1.x '
            'tools/create_data.py, or add them to older infos)')


@DATASETS.register_module()
class KittiMono3DDataset(KittiDataset):
    """``KittiDataset`` in ``fov_image_based`` mode that validates each sample.

    Same arguments as :class:`mmdet3d.datasets.KittiDataset`; ``load_type``
    defaults to ``'fov_image_based'``. Set ``check_images=False`` to skip the
    per-sample file-existence check on slow network file systems.
    """

    def __init__(self, *args, load_type: str = 'fov_image_based',
                 check_images: bool = True, **kwargs):
        self.check_images = check_images
        super().__init__(*args, load_type=load_type, **kwargs)

    def parse_data_info(self, info: dict) -> dict:
        where = f'{self.ann_file} sample {info.get("sample_idx", "?")}'
        need = self.load_type == 'fov_image_based' and (self.load_eval_anns
                                                        or not self.test_mode)
        if need and self.default_cam_key not in (info.get('cam_instances') or {}):
            check_camera_sample(info, self.default_cam_key, where, need_instances=True,
                                check_image=False)
        data_info = super().parse_data_info(info)
        if self.modality['use_camera']:
            check_camera_sample(data_info, self.default_cam_key, where,
                                need_instances=False, check_image=self.check_images)
        return data_info

    def _remove_dontcare(self, ann_info: dict) -> dict:
        """Upstream's filter, after making an empty image's 0-d arrays empty 1-d ones."""
        if len(ann_info['gt_labels_3d']) == 0:
            ann_info = {key: np.zeros(0, dtype=value.dtype)
                        if isinstance(value, np.ndarray) and value.ndim == 0 else value
                        for key, value in ann_info.items()}
        return super()._remove_dontcare(ann_info)


@DATASETS.register_module()
class NuScenesMono3DDataset(NuScenesDataset):
    """``NuScenesDataset`` in ``mv_image_based`` mode that validates each camera.

    Same arguments as :class:`mmdet3d.datasets.NuScenesDataset`; defaults to
    ``load_type='mv_image_based'``, ``box_type_3d='Camera'``, the camera modality and
    ``use_valid_flag=True`` (camera instances carry ``bbox_3d_isvalid``, as in
    upstream's nuScenes mono3d configs). A frame without ``cam_instances`` raises
    instead of silently becoming six samples without targets.
    """

    def __init__(self, *args, load_type: str = 'mv_image_based', box_type_3d: str = 'Camera',
                 modality: Optional[dict] = None, use_valid_flag: bool = True,
                 check_images: bool = True, **kwargs):
        self.check_images = check_images
        super().__init__(*args, load_type=load_type, box_type_3d=box_type_3d,
                         modality=modality or dict(use_camera=True, use_lidar=False),
                         use_valid_flag=use_valid_flag, **kwargs)

    def parse_data_info(self, info: dict) -> Union[dict, List[dict]]:
        where = f'{self.ann_file} sample {info.get("sample_idx", "?")}'
        need = self.load_type == 'mv_image_based' and (self.load_eval_anns
                                                       or not self.test_mode)
        data = super().parse_data_info(info)
        if self.load_type != 'mv_image_based':
            return data
        for cam in info.get('images', {}):
            check_camera_sample(info, cam, where, need_instances=need,
                                check_image=self.check_images)
        return data
