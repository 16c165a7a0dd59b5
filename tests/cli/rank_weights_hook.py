"""Test-only hook: every rank saves its parameters before and after training (DDP test).

Parameters, not buffers: mmengine wraps with ``broadcast_buffers=False``, so BN running
statistics legitimately stay per rank.
"""
import os

import torch
from mmdet3d.registry import HOOKS
from mmengine.dist import get_rank
from mmengine.hooks import Hook
from mmengine.model import is_model_wrapper


@HOOKS.register_module()
class DumpRankWeightsHook(Hook):
    """Write ``{before,after}_rank{r}.pth`` (parameters, iteration) into ``out_dir``."""

    def __init__(self, out_dir: str):
        self.out_dir = out_dir

    def _dump(self, runner, stage: str) -> None:
        model = runner.model.module if is_model_wrapper(runner.model) else runner.model
        os.makedirs(self.out_dir, exist_ok=True)
        torch.save(dict(iter=runner.iter, world_size=runner.world_size,
                        params={k: v.detach().cpu() for k, v in model.named_parameters()}),
                   os.path.join(self.out_dir, f'{stage}_rank{get_rank()}.pth'))

    def before_train(self, runner) -> None:
        self._dump(runner, 'before')

    def after_train(self, runner) -> None:
        self._dump(runner, 'after')
