"""``ScanNetMultiViewDataset``: ScanNet scenes as sets of posed RGB views (ImVoxelGNet).

Upstream mmdet3d 1.4 ships ScanNet for point clouds only (its multi-view ScanNet lives in
the NeRF-Det project, outside the wheel). This subclass of upstream ``ScanNetDataset`` keeps
its classes, its ``parse_ann_info`` (gravity-centre ``DepthInstance3DBoxes`` without yaw in
the axis-aligned frame) and ``IndoorMetric``'s evaluation, and reads the views from the
multi-view infos written by ``mono3d-convert scannet-multiview``
(:mod:`.scannet_converter`): each sample's ``images`` is ``{frame id: {'img_path',
'cam2img', 'lidar2cam', 'depth2img'}}`` with ``depth2img = K inv(A P)`` (``A`` the
axis-align matrix, ``P`` the camera-to-world pose), so the boxes and the projections share
the axis-aligned depth frame ImVoxelNet works in. :class:`~.MultiViewImages` then samples
and loads the views.
"""
from typing import Callable, Optional, Sequence, Union

from mmdet3d.datasets import Det3DDataset, ScanNetDataset
from mmdet3d.registry import DATASETS

from mono3d_plugins.geometry.intrinsics import CameraInputError, sample_name

from .multiview_transforms import check_projection

__all__ = ['ScanNetMultiViewDataset']


@DATASETS.register_module()
class ScanNetMultiViewDataset(ScanNetDataset):
    """Multi-view ScanNet (posed RGB images + axis-aligned boxes, 18 classes).

    Args:
        data_root: Dataset root; view paths are relative to ``data_root / data_prefix['img']``.
        ann_file: Multi-view info file (``mono3d-convert scannet-multiview``).
        data_prefix: Default ``dict(img='')``: the view paths start with ``posed_images/``.
        modality: Default ``dict(use_camera=True, use_lidar=False)``.
        box_with_yaw: Give the (axis-aligned) GT boxes an explicit yaw of 0
            (``with_yaw=True``, 7 values). Upstream ``ImVoxelHead`` regresses 7 values and
            compares them with 7-value targets only for boxes with a yaw; ScanNet's boxes
            have none (``ScanNetDataset``: ``with_yaw=False``, 6 targets), which its loss
            cannot take. ``False`` keeps upstream's yaw-free boxes (for yaw-free heads).
        box_type_3d, filter_empty_gt, test_mode, metainfo, pipeline, **kwargs: as upstream
            ``ScanNetDataset``.

    Raises (when the infos are parsed, naming the sample and the key):
        CameraInputError: a sample without ``images``, a view without ``img_path`` or with a
            missing / non-finite / singular ``depth2img``.
    """

    def __init__(self,
                 data_root: str,
                 ann_file: str,
                 metainfo: Optional[dict] = None,
                 data_prefix: Optional[dict] = None,
                 pipeline: Sequence[Union[dict, Callable]] = (),
                 modality: Optional[dict] = None,
                 box_type_3d: str = 'Depth',
                 filter_empty_gt: bool = True,
                 test_mode: bool = False,
                 box_with_yaw: bool = True,
                 **kwargs) -> None:
        self.box_with_yaw = box_with_yaw
        super().__init__(data_root=data_root, ann_file=ann_file, metainfo=metainfo,
                         data_prefix=dict(img='') if data_prefix is None else data_prefix,
                         pipeline=list(pipeline),
                         modality=(dict(use_camera=True, use_lidar=False) if modality is None
                                   else modality),
                         box_type_3d=box_type_3d, filter_empty_gt=filter_empty_gt,
                         test_mode=test_mode, **kwargs)

    def parse_data_info(self, info: dict) -> dict:
        """Check the views, then parse as ``Det3DDataset`` (image paths joined with the
        prefix, ``ann_info`` / ``eval_ann_info``); the point-cloud mask paths of
        ``ScanNetDataset.parse_data_info`` are not needed by a camera-only sample."""
        info['axis_align_matrix'] = self._get_axis_align_matrix(info)
        where = sample_name(info)
        images = info.get('images')
        if not isinstance(images, dict) or not images:
            raise CameraInputError(f'{self.ann_file} {where}: key images is missing or empty '
                                   '(write multi-view infos with mono3d-convert '
                                   'scannet-multiview)')
        for view_id, view in images.items():
            name = f'{self.ann_file} {where}, view {view_id!r}'
            if not view.get('img_path'):
                raise CameraInputError(f'{name}: key img_path is missing')
            check_projection(view.get('depth2img'), name, 'depth2img')
        info = Det3DDataset.parse_data_info(self, info)
        info['seg_label_mapping'] = self.seg_label_mapping
        return info

    def parse_ann_info(self, info: dict) -> dict:
        """Upstream ``ScanNetDataset``'s boxes, with an explicit zero yaw if ``box_with_yaw``."""
        ann_info = super().parse_ann_info(info)
        boxes = ann_info['gt_bboxes_3d']
        if self.box_with_yaw and not boxes.with_yaw:
            # the tensor already holds the bottom centre, sizes and a zero yaw column
            ann_info['gt_bboxes_3d'] = type(boxes)(boxes.tensor.clone(), box_dim=7,
                                                   with_yaw=True)
        return ann_info
