"""Test models of the IPD3D tests, registered under ``IPD3DTest*`` names.

A pooling backbone (channel 0 of the image at stride :data:`STRIDE`), a SMOKE head that
also reports 2D boxes, and a head with fixed predictions (:func:`fixed_prediction_detector`).
"""
import copy
import os.path as osp

import mmdet3d
import torch
import torch.nn.functional as F
from mmdet3d.models.dense_heads import SMOKEMono3DHead
from mmdet3d.registry import MODELS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.config import Config
from mmengine.model import BaseModule
from mmengine.structures import InstanceData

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
