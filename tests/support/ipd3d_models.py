"""Test models of the IPD3D tests, registered under ``IPD3DTest*`` names.

A pooling backbone (channel 0 of the image at stride :data:`STRIDE`), a SMOKE head that
also reports 2D boxes, a head with fixed predictions (:func:`fixed_prediction_detector`),
and the blob world (:func:`blob_detector`, :func:`blob_batch`): one object per image at
:data:`DEPTH` m, seen by two real nuScenes cameras, where an image is one Gaussian blob.
"""
import copy
import os.path as osp

import mmdet3d
import numpy as np
import torch
import torch.nn.functional as F
from mmdet3d.models.dense_heads import SMOKEMono3DHead
from mmdet3d.registry import MODELS
from mmdet3d.structures import CameraInstance3DBoxes, Det3DDataSample
from mmengine.config import Config
from mmengine.model import BaseModule
from mmengine.structures import InstanceData

from mono3d_plugins.geometry import apply_affine
from mono3d_plugins.ipd3d import IPD3D

STRIDE = 4
SMOKE_BASE = osp.join(osp.dirname(mmdet3d.__file__), '.mim/configs/_base_/models/smoke.py')


@MODELS.register_module(name='IPD3DTestPool', force=True)
class Pool(BaseModule):
    """Test backbone: channel 0 of the image average-pooled to stride 4, (B, 1, H/4, W/4)."""

    def forward(self, imgs):
        return (F.avg_pool2d(imgs[:, :1], STRIDE), )


@MODELS.register_module(name='IPD3DTest2DHead', force=True)
class Head2D(SMOKEMono3DHead):
    """SMOKE head that also reports a 20 x 20 px 2D box around each peak (input pixels)."""

    def predict_by_feat(self, cls_scores, bbox_preds, batch_img_metas=None, rescale=None):
        results = super().predict_by_feat(cls_scores, bbox_preds, batch_img_metas, rescale)
        heat = cls_scores[0]
        results_2d = []
        for i, result in enumerate(results):
            ys, xs = torch.nonzero(heat[i, 0] > 0.5, as_tuple=True)
            peak = int(torch.argmax(heat[i, 0, ys, xs]))
            centre = (torch.stack([xs[peak], ys[peak]]).float() + 0.5) * STRIDE
            results_2d.append(InstanceData(bboxes=torch.cat([centre - 10, centre + 10])[None],
                                           labels=result.labels_3d[:1],
                                           scores=result.scores_3d[:1]))
        return results, results_2d


@MODELS.register_module(name='IPD3DTestFixedHead', force=True)
class FixedHead(SMOKEMono3DHead):
    """SMOKE head whose predictions are ``self.fixed`` (one InstanceData per image)."""

    def predict(self, x, batch_data_samples, rescale=False):
        return [copy.deepcopy(self.fixed) for _ in batch_data_samples]


def fixed_prediction_detector(**test_cfg):
    head_cfg = Config.fromfile(SMOKE_BASE).model.bbox_head.to_dict()
    head_cfg.update(type='IPD3DTestFixedHead', num_classes=10, in_channels=1, feat_channels=1,
                    cls_branch=(1, ), reg_branch=((1, ), ), norm_cfg=None)
    model = IPD3D(backbone=dict(type='IPD3DTestPool'), bbox_head=head_cfg,
                  test_cfg=test_cfg or None)
    boxes = torch.arange(4 * 7, dtype=torch.float32).view(4, 7)
    model.bbox_head.fixed = InstanceData(
        bboxes_3d=CameraInstance3DBoxes(boxes), labels_3d=torch.tensor([0, 7, 5, 1]),
        scores_3d=torch.tensor([0.9, 0.8, 0.7, 0.6]))
    return model.eval(), boxes


ORI_SIZE = (1600, 900)  # (W, H) of the nuScenes cameras
IMG_SCALE = (640, 360)  # AffineResize output, k = 0.4; stride-4 map 160 x 90
NUS_FRONT = [[1266.417, 0.0, 816.267], [0.0, 1266.417, 491.507], [0.0, 0.0, 1.0]]
NUS_REAR = [[809.221, 0.0, 829.220], [0.0, 809.221, 481.778], [0.0, 0.0, 1.0]]
DEPTH = 20.0
# one object per image, gravity centres in the camera frame (m), all at DEPTH
POINTS = {'front': [5.0, 1.0, DEPTH], 'rear': [-4.0, 0.5, DEPTH]}
CAMS = {'front': NUS_FRONT, 'rear': NUS_REAR}


def trans_mat(ori_size=ORI_SIZE, out_size=IMG_SCALE, stride=STRIDE):
    """AffineResize's original image -> stride-``stride`` map affine (no augmentation)."""
    k = out_size[0] / stride / ori_size[0]
    return np.array([[k, 0, out_size[0] / stride / 2 - k * ori_size[0] / 2],
                     [0, k, out_size[1] / stride / 2 - k * ori_size[1] / 2],
                     [0, 0, 1]], dtype=np.float32)


def to_input(ori_size=ORI_SIZE):
    """Original image -> network input (AffineResize's image affine)."""
    return np.diag([STRIDE, STRIDE, 1.0]) @ trans_mat(ori_size).astype(np.float64)


def make_sample(cam2img, **meta):
    sample = Det3DDataSample()
    sample.set_metainfo(dict(
        cam2img=copy.deepcopy(cam2img), trans_mat=trans_mat(), img_shape=IMG_SCALE[::-1],
        pad_shape=IMG_SCALE[::-1], batch_input_shape=IMG_SCALE[::-1], affine_aug=False,
        box_type_3d=CameraInstance3DBoxes, img_path='img.png', **meta))
    return sample


def project(cam2img, point):
    hom = np.asarray(cam2img, dtype=np.float64)[:3, :3] @ np.asarray(point)
    return hom[:2] / hom[2]


def blob_images(pixels, sigma=8.0):
    """(B, 3, H, W) zeros with one Gaussian blob of peak 1 at each input-pixel location."""
    ys = torch.arange(IMG_SCALE[1], dtype=torch.float32) + 0.5
    xs = torch.arange(IMG_SCALE[0], dtype=torch.float32) + 0.5
    imgs = []
    for u, v in pixels:
        blob = torch.exp(-((xs[None] - u) ** 2 + (ys[:, None] - v) ** 2) / (2 * sigma ** 2))
        imgs.append(blob.expand(3, -1, -1))
    return torch.stack(imgs)


def blob_detector(ipd_neck=True, head='SMOKEMono3DHead', **kwargs):
    """IPD3D whose upstream SMOKE head puts one detection on each blob peak, depth DEPTH.

    The 3x3 branch convs are identities, the heatmap is sigmoid(8 f - 4) of the pooled
    image, the regression constant: depth offset (DEPTH - 28.01) / 16.32, centre offset
    (0.5, 0.5) (the decoded centre is the peak cell's centre), zero dims / yaw offsets.
    """
    head_cfg = Config.fromfile(SMOKE_BASE).model.bbox_head.to_dict()
    head_cfg.update(type=head, num_classes=1, in_channels=1, feat_channels=1, cls_branch=(1, ),
                    reg_branch=((1, ), ), norm_cfg=None,
                    bbox_coder=dict(type='SMOKECoder', base_depth=(28.01, 16.32),
                                    base_dims=((3.88, 1.63, 1.53), ), code_size=7))
    model = IPD3D(backbone=dict(type='IPD3DTestPool'),
                  ipd_neck=dict(type='IPDNeck', virtual_focal=1000.0) if ipd_neck is True
                  else ipd_neck, bbox_head=head_cfg, **kwargs)
    with torch.no_grad():
        for conv in (model.bbox_head.conv_cls_prev[0].conv,
                     model.bbox_head.conv_reg_prevs[0][0].conv):
            conv.weight.zero_()
            conv.weight[0, 0, 1, 1] = 1.0
            conv.bias.zero_()
        model.bbox_head.conv_cls.weight.fill_(8.0)
        model.bbox_head.conv_cls.bias.fill_(-4.0)
        model.bbox_head.conv_regs[0].weight.zero_()
        model.bbox_head.conv_regs[0].bias.copy_(torch.tensor(
            [(DEPTH - 28.01) / 16.32, 0.5, 0.5, 0, 0, 0, 0, 1]))
    return model.eval()


def blob_batch(names=('front', 'rear')):
    """Samples and images of the real cameras: each blob where its point projects."""
    samples = [make_sample(CAMS[n]) for n in names]
    pixels = [apply_affine(to_input(), project(CAMS[n], POINTS[n])[None])[0] for n in names]
    return samples, blob_images(pixels)
