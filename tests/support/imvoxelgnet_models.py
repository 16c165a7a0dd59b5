"""Upstream ImVoxelNet configs shrunk for the CPU, and small synthetic posed-view inputs.

The model configs are read from the installed mmdet3d's own ImVoxelNet configs
(``mmdet3d::imvoxelnet/...``) and shrunk (ResNet-18 with 8 base channels, 16 FPN
channels, a coarser voxel grid over the same range) so a forward takes a fraction of a
second; ``ImVoxelGNet`` configs are the same dict with ``type`` changed and its options added.
"""
import copy
from pathlib import Path

import mmdet3d
import numpy as np
import torch
from mmdet3d.structures import DepthInstance3DBoxes, Det3DDataSample, LiDARInstance3DBoxes
from mmengine.config import Config, ConfigDict
from mmengine.structures import InstanceData

CONFIGS = Path(mmdet3d.__file__).parent / '.mim' / 'configs' / 'imvoxelnet'
SUNRGBD_CONFIG = CONFIGS / 'imvoxelnet_2xb4_sunrgbd-3d-10class.py'
KITTI_CONFIG = CONFIGS / 'imvoxelnet_8xb4_kitti-3d-car.py'
FPN_CHANNELS = 16
INDOOR_VOXELS = [16, 16, 8]
#: the SUN RGB-D config's voxel range (x, y, z min, x, y, z max), depth frame (y forward)
INDOOR_RANGE = [-3.2, -0.2, -2.28, 3.2, 6.2, 0.28]


def _tiny_backbone(model: dict) -> None:
    model['backbone'] = dict(type='mmdet.ResNet', depth=18, base_channels=8, num_stages=4,
                             out_indices=(0, 1, 2, 3), norm_cfg=dict(type='BN'),
                             norm_eval=True, style='pytorch', init_cfg=None)
    model['neck'] = dict(type='mmdet.FPN', in_channels=[8, 16, 32, 64],
                         out_channels=FPN_CHANNELS, num_outs=4)


def indoor_model_cfg(**imvoxelgnet) -> dict:
    """Upstream's SUN RGB-D ImVoxelNet model, shrunk; ``type='ImVoxelGNet'`` when options given
    (``imvoxelgnet`` keyword arguments: ``feature_expansion``, ``gip_neck``, ...)."""
    model = Config.fromfile(SUNRGBD_CONFIG).model.to_dict()
    _tiny_backbone(model)
    model['neck_3d'].update(in_channels=FPN_CHANNELS, out_channels=16)
    model['bbox_head'].update(n_channels=16)
    model['n_voxels'] = list(INDOOR_VOXELS)
    return _as_gnet(model, imvoxelgnet)


def kitti_model_cfg(**imvoxelgnet) -> dict:
    """Upstream's KITTI ImVoxelNet model (OutdoorImVoxelNeck + Anchor3DHead), shrunk to a
    24 x 28 x 9 grid over the same range (the neck halves z twice and needs 3 left; the
    head's anchors follow the neck's map)."""
    model = Config.fromfile(KITTI_CONFIG).model.to_dict()
    _tiny_backbone(model)
    model['neck_3d'].update(in_channels=FPN_CHANNELS, out_channels=32)
    model['bbox_head'].update(in_channels=32, feat_channels=32)
    model['n_voxels'] = [24, 28, 9]
    return _as_gnet(model, imvoxelgnet)


def _as_gnet(model: dict, options: dict) -> ConfigDict:
    if options:
        model = dict(model, type='ImVoxelGNet', **options)
    return ConfigDict(copy.deepcopy(model))


def depth_camera(fx=120.0, fy=120.0, cx=64.0, cy=48.0, yaw=0.0, position=(0.0, -0.5, 0.0)):
    """``depth2img`` (4x4) of a camera at ``position`` looking along depth ``+y`` turned by
    ``yaw`` about ``z``: depth frame (x right, y forward, z up) -> camera (x right, y down,
    z forward) -> pixels."""
    c, s = np.cos(yaw), np.sin(yaw)
    turn = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # depth -> camera-aligned
    axes = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rot = axes @ turn
    extr = np.eye(4)
    extr[:3, :3] = rot
    extr[:3, 3] = -rot @ np.asarray(position, dtype=np.float64)
    intr = np.eye(4)
    intr[:3, :3] = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    return intr @ extr


def indoor_sample(projections, img_shape=(96, 128), boxes=None, labels=None, **meta):
    """A ``Det3DDataSample`` with ``depth2img`` (one matrix or a list), the image shape and
    Depth-frame ground truth (default: one bed-sized box 2.5 m ahead, label 0)."""
    sample = Det3DDataSample()
    boxes = boxes if boxes is not None else [[0.3, 2.5, -1.0, 1.8, 1.2, 0.8, 0.4]]
    labels = labels if labels is not None else [0] * len(boxes)
    info = dict(depth2img=projections, img_shape=img_shape, ori_shape=img_shape,
                pad_shape=img_shape, box_type_3d=DepthInstance3DBoxes, sample_idx=0)
    info.update(meta)
    sample.set_metainfo(info)
    gt = InstanceData()
    gt.bboxes_3d = DepthInstance3DBoxes(torch.tensor(boxes, dtype=torch.float32))
    gt.labels_3d = torch.tensor(labels, dtype=torch.long)
    sample.gt_instances_3d = gt
    return sample


def lidar_camera(fx=100.0, fy=100.0, cx=160.0, cy=48.0, height=1.6):
    """``lidar2img`` (4x4) of a camera ``height`` m above the LiDAR origin looking along the
    LiDAR ``+x``: LiDAR (x forward, y left, z up) -> camera (x right, y down, z forward)."""
    extr = np.eye(4)
    extr[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    extr[:3, 3] = extr[:3, :3] @ np.array([0.0, 0.0, -height])
    intr = np.eye(4)
    intr[:3, :3] = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    return intr @ extr


def kitti_sample(projections, img_shape=(96, 320), boxes=None, **meta):
    """A ``Det3DDataSample`` with ``lidar2img`` and LiDAR-frame ground truth (default: one
    car 12 m ahead, label 0)."""
    sample = Det3DDataSample()
    boxes = boxes if boxes is not None else [[12.0, 1.0, -1.6, 3.9, 1.6, 1.56, 0.3]]
    info = dict(lidar2img=projections, img_shape=img_shape, ori_shape=img_shape,
                pad_shape=img_shape, box_type_3d=LiDARInstance3DBoxes, sample_idx=0)
    info.update(meta)
    sample.set_metainfo(info)
    gt = InstanceData()
    gt.bboxes_3d = LiDARInstance3DBoxes(torch.tensor(boxes, dtype=torch.float32))
    gt.labels_3d = torch.zeros(len(boxes), dtype=torch.long)
    sample.gt_instances_3d = gt
    return sample


def random_images(*shape, seed=0):
    """Normalised-looking images of ``shape`` (seeded)."""
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed))
