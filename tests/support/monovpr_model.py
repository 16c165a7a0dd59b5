"""Shared by the MonoVPR model tests: a small shape basis, a tiny MonoVPR built from the shipped
base config, and a tiny synthetic batch (packed as the room's dataset packs samples)."""
from pathlib import Path

import numpy as np
import torch
from mmdet.structures import DetDataSample
from mmdet.structures.mask import BitmapMasks
from mmengine.config import Config
from mmengine.structures import InstanceData

BASE_MODEL = (Path(__file__).resolve().parents[2] / 'projects' / 'MonoVPR' / 'configs'
              / '_base_' / 'monovpr_r50-fpn.py')
IMG_SHAPE = (64, 96)  # h, w of the tiny batch
CAR_IDS = (3, 7, 11)  # the car ids of the small basis (not 0..M-1 on purpose)


def make_shape_basis(num_vertices: int = 12, num_basis: int = 3, seed: int = 0) -> dict:
    """A shape basis with the npz keys: a box-like template, ``num_basis`` deformations and
    one model per basis direction (``model_vertices = template + basis``)."""
    rng = np.random.default_rng(seed)
    template = (rng.normal(size=(num_vertices, 3)) * [1.0, 0.7, 2.2]).astype(np.float32)
    basis = rng.normal(scale=0.2, size=(num_basis, num_vertices, 3)).astype(np.float32)
    faces = np.stack([np.arange(num_vertices), np.roll(np.arange(num_vertices), 1),
                      np.roll(np.arange(num_vertices), 2)], 1)
    return dict(template=template, basis=basis, faces=faces,
                model_vertices=(template + basis).astype(np.float32),
                car_ids=np.array(CAR_IDS[:num_basis]))


def tiny_model_cfg(shape_basis=None, **roi_head):
    """The shipped base model at toy size (ResNet-18, 32-channel FPN, small heads, no weights
    to download); ``roi_head`` overrides MonoVPRRoIHead's keys."""
    cfg = Config.fromfile(str(BASE_MODEL)).model
    cfg.backbone.update(depth=18, init_cfg=None, norm_eval=False, frozen_stages=-1)
    cfg.neck.update(in_channels=[64, 128, 256, 512], out_channels=32)
    cfg.rpn_head.update(in_channels=32, feat_channels=32)
    head = cfg.roi_head
    head.shape_basis = shape_basis if shape_basis is not None else make_shape_basis()
    head.obj_channels = 32
    head.bbox_roi_extractor.out_channels = 32
    head.mask_roi_extractor.out_channels = 32
    head.bbox_head.update(in_channels=32, fc_out_channels=64)
    head.mask_head.update(in_channels=32, conv_out_channels=32, num_convs=1)
    head.hdca_head.update(feat_channels=32, context_channels=32, num_heads=4)
    head.bimr_head.update(num_heads=2, offset_hidden=32, num_concepts=4)
    head.update(roi_head)
    for stage in ('rpn_proposal', ):
        cfg.train_cfg[stage].update(nms_pre=200, max_per_img=100)
    cfg.test_cfg.rpn.update(nms_pre=200, max_per_img=100)
    return cfg


def tiny_sample(seed: int, num_objects: int, car_ids=CAR_IDS) -> DetDataSample:
    """One packed sample: ``num_objects`` cars with boxes, masks and 3D targets."""
    rng = np.random.default_rng(seed)
    h, w = IMG_SHAPE
    sample = DetDataSample(metainfo=dict(
        img_shape=IMG_SHAPE, ori_shape=IMG_SHAPE, pad_shape=IMG_SHAPE,
        batch_input_shape=IMG_SHAPE, scale_factor=(1.0, 1.0), img_path=f'tiny_{seed}.jpg',
        cam2img=[[80.0, 0, w / 2], [0, 80.0, h / 2], [0, 0, 1]]))
    x1 = rng.uniform(0, w - 40, num_objects)
    y1 = rng.uniform(0, h - 30, num_objects)
    boxes = np.stack([x1, y1, x1 + rng.uniform(16, 40, num_objects),
                      y1 + rng.uniform(12, 30, num_objects)], 1).astype(np.float32)
    masks = np.zeros((num_objects, h, w), dtype=np.uint8)
    for i, (a, b, c, d) in enumerate(boxes.astype(int)):
        masks[i, b:d, a:c] = 1
    gt = InstanceData()
    gt.bboxes = torch.as_tensor(boxes).reshape(-1, 4)
    gt.labels = torch.zeros(num_objects, dtype=torch.long)
    gt.masks = BitmapMasks(masks, h, w)
    gt.translations = torch.as_tensor(
        np.stack([rng.uniform(-5, 5, num_objects), rng.uniform(1, 2, num_objects),
                  rng.uniform(8, 40, num_objects)], 1), dtype=torch.float32).reshape(-1, 3)
    gt.rotations = torch.as_tensor(rng.uniform(-0.3, 0.3, (num_objects, 3)),
                                   dtype=torch.float32).reshape(-1, 3)
    gt.car_ids = torch.as_tensor(rng.choice(car_ids, num_objects), dtype=torch.long)
    sample.gt_instances = gt
    return sample


def tiny_batch(counts=(2, 3), seed: int = 0):
    """``(inputs (B, 3, h, w), data_samples)``: already normalised images with ``counts`` cars."""
    generator = torch.Generator().manual_seed(seed)
    inputs = torch.randn(len(counts), 3, *IMG_SHAPE, generator=generator)
    return inputs, [tiny_sample(seed + i, n) for i, n in enumerate(counts)]
