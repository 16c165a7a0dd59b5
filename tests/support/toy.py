"""A tiny regression model, dataset, metric and hook for the compat tests.

They are registered in mmengine's root registries under ``Mono3DCompat*``
names, so a real :class:`mmengine.runner.Runner` builds them from a config
as ``mim train`` builds mmdet3d ones. The config keeps the project's
``default_scope='mmdet3d'`` (the mmdet3d registries find these names through
their parents), so the Runner leaves the session's current scope as
``tests/conftest.py`` set it. The torchrun worker ``ddp_train.py`` imports
this module too.
"""
import copy

import numpy as np
import torch
from mmengine.config import Config
from mmengine.evaluator import BaseMetric
from mmengine.hooks import Hook
from mmengine.model import BaseModel
from mmengine.registry import DATASETS, HOOKS, METRICS, MODELS
from torch import nn
from torch.utils.data import Dataset

#: The linear map the toy data follows (targets = inputs @ W_TRUE + noise).
W_TRUE = torch.tensor([[1.0], [-2.0], [0.5], [3.0]])


@MODELS.register_module()
class Mono3DCompatToyModel(BaseModel):
    """A linear regressor: ``inputs`` (B, 4) -> (B, 1), MSE loss on ``targets``."""

    def __init__(self):
        super().__init__()
        self.linear = nn.Linear(4, 1)

    def forward(self, inputs, targets=None, index=None, mode='tensor'):
        out = self.linear(inputs)
        if mode == 'loss':
            return dict(loss=((out - targets) ** 2).mean())
        if mode == 'predict':
            return [dict(pred=p, target=t) for p, t in zip(out, targets)]
        return out


@DATASETS.register_module()
class Mono3DCompatToyDataset(Dataset):
    """``length`` samples, each a deterministic function of its index."""

    metainfo = dict(classes=('toy',))

    def __init__(self, length=16):
        self.length = length

    def __len__(self):
        return self.length

    def __getitem__(self, index):
        generator = torch.Generator().manual_seed(index)
        inputs = torch.randn(4, generator=generator)
        noise = 0.1 * torch.randn(1, generator=generator)
        return dict(inputs=inputs, targets=inputs @ W_TRUE + noise, index=index)


@METRICS.register_module()
class Mono3DCompatToyMetric(BaseMetric):
    """Negative MSE as a numpy float32, like a metric computed with numpy."""

    default_prefix = 'toy'

    def process(self, data_batch, data_samples):
        self.results += [float((s['pred'] - s['target']).pow(2).sum()) for s in data_samples]

    def compute_metrics(self, results):
        return dict(score=np.float32(-np.mean(results)))


@HOOKS.register_module()
class Mono3DCompatRecordHook(Hook):
    """Records the state a run starts from and the sample indices it trains on."""

    def before_train(self, runner):
        model = runner.model.module if hasattr(runner.model, 'module') else runner.model
        self.start_iter = runner.iter
        self.start_weights = copy.deepcopy(model.state_dict())
        self.start_optimizer = copy.deepcopy(runner.optim_wrapper.state_dict())
        self.start_schedulers = [s.state_dict() for s in runner.param_schedulers]
        self.start_best_score = runner.message_hub.get_info('best_score')
        self.indices = []

    def after_train_iter(self, runner, batch_idx, data_batch=None, outputs=None):
        self.indices += [int(i) for i in data_batch['index']]


def toy_config(work_dir, max_iters, dataset_length=16, **overrides):
    """A Runner config training the toy model for ``max_iters`` iterations.

    SGD with momentum and two LR schedulers, so resuming must restore optimizer
    and scheduler state; a checkpoint every 2 iterations plus the best one by
    the float32 ``toy/score`` (validation every 2 iterations); a test loop.
    """
    loader = dict(dataset=dict(type='Mono3DCompatToyDataset', length=dataset_length),
                  batch_size=4, num_workers=0, sampler=dict(type='DefaultSampler', shuffle=True),
                  collate_fn=dict(type='default_collate'))
    cfg = dict(
        model=dict(type='Mono3DCompatToyModel'),
        work_dir=str(work_dir),
        default_scope='mmdet3d',
        train_dataloader=loader,
        train_cfg=dict(type='IterBasedTrainLoop', max_iters=max_iters, val_interval=2),
        val_dataloader=dict(loader, sampler=dict(type='DefaultSampler', shuffle=False)),
        val_cfg=dict(type='ValLoop'),
        val_evaluator=dict(type='Mono3DCompatToyMetric'),
        test_dataloader=dict(loader, sampler=dict(type='DefaultSampler', shuffle=False)),
        test_cfg=dict(type='TestLoop'),
        test_evaluator=dict(type='Mono3DCompatToyMetric'),
        optim_wrapper=dict(optimizer=dict(type='SGD', lr=0.05, momentum=0.9)),
        param_scheduler=[
            dict(type='LinearLR', start_factor=0.5, by_epoch=False, begin=0, end=2),
            dict(type='MultiStepLR', milestones=[3], by_epoch=False)],
        default_hooks=dict(
            checkpoint=dict(type='CheckpointHook', by_epoch=False, interval=2,
                            save_best='toy/score', rule='greater'),
            logger=dict(type='LoggerHook', interval=1)),
        custom_hooks=[dict(type='Mono3DCompatRecordHook')],
        log_processor=dict(by_epoch=False),
        randomness=dict(seed=0),
    )
    cfg.update(overrides)
    return Config(cfg)


def record_hook(runner):
    """The runner's :class:`Mono3DCompatRecordHook`."""
    return next(h for h in runner.hooks if isinstance(h, Mono3DCompatRecordHook))
