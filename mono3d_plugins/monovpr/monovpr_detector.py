"""``MonoVPR``: the two-stage detector of MonoVPR (paper Fig. 2), a Mask R-CNN.

An mmdet :class:`MaskRCNN` (backbone such as mmdet's ``Res2Net`` / ``ResNet``, ``FPN`` neck,
``RPNHead``) whose RoI head is :class:`MonoVPRRoIHead`: it keeps Mask R-CNN's box and mask
branches and adds the 3D ones (translation by HDCA, rotation by three FC layers, the mesh by
BIMR). ``loss`` returns mmdet's RPN / box / mask losses (lambda_d = 1) and the RoI head's 3D
losses; ``predict`` returns per image ``pred_instances`` with ``bboxes``, ``scores`` (the 3D
score after the 3D NMS), ``labels``, ``masks``, ``translations``, ``rotations``, ``vertices``,
``car_ids``.

The paper's two-stage schedule (2D stage, then end-to-end fine-tuning) is two configs: the
first sets ``roi_head.with_3d_loss=False``, the second loads its checkpoint and trains all.
"""
from mmdet.models.detectors import MaskRCNN
from mmdet3d.registry import MODELS

from .monovpr_roi_head import MonoVPRRoIHead


@MODELS.register_module()
class MonoVPR(MaskRCNN):
    """Mask R-CNN with :class:`MonoVPRRoIHead` (module docstring); arguments are MaskRCNN's."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if not isinstance(self.roi_head, MonoVPRRoIHead):
            raise TypeError(f'MonoVPR needs roi_head of type MonoVPRRoIHead, got '
                            f'{type(self.roi_head).__name__}')
