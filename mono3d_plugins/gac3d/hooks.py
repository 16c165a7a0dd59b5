"""GAC3DLossRampHook: feeds the training progress to the GAC3D head's loss ramp-up.

The position and 3D-confidence losses of :class:`~mono3d_plugins.gac3d.GAC3DHead` are
multiplied by ``exp(-5 (1 - p)^2)`` (reference notes; KM3D lineage), where ``p`` is the
fraction of training done. The head cannot know ``p``; this hook sets
``bbox_head.train_progress = runner.iter / runner.max_iters`` before every training
iteration (iteration- and epoch-based loops alike: mmengine counts iterations in both).
"""
from mmdet3d.registry import HOOKS
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper

__all__ = ['GAC3DLossRampHook']


@HOOKS.register_module()
class GAC3DLossRampHook(Hook):
    """Set ``model.bbox_head.train_progress`` to the fraction of iterations done."""

    priority = 'NORMAL'

    def before_train_iter(self, runner, batch_idx: int, data_batch=None) -> None:
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        head = getattr(model, 'bbox_head', None)
        if head is None or not hasattr(head, 'train_progress'):
            raise TypeError('GAC3DLossRampHook needs a model whose bbox_head has '
                            f'train_progress (GAC3DHead); got {type(model).__name__}')
        head.train_progress = runner.iter / max(1, runner.max_iters)
