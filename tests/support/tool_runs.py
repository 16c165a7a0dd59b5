"""Shared helpers of the slow tests that run shipped configs through mmdet3d's own
tools/train.py and tools/test.py: small configs in ``tmp_path`` inherit the shipped ones by
``mono3d_plugins::<Project>/<name>.py`` and change only the data and the budget."""
import json
import math
import re
from pathlib import Path

from mmdet3d.datasets.transforms import AffineResize
from mmdet3d.registry import TRANSFORMS
from mmengine.config import Config

from mono3d_plugins.cli.mm_tools import run_tool

BUDGET = """
train_dataloader = dict(batch_size={batch}, num_workers=0, persistent_workers=False{train})
test_dataloader = dict(num_workers=0, persistent_workers=False{test})
train_cfg = dict(max_epochs=1)
val_cfg = None  # no validation inside training: tools/test.py evaluates the checkpoint
val_dataloader = None
val_evaluator = None
default_hooks = dict(logger=dict(interval=1), checkpoint=dict(interval=1))
"""
ENV = {'OMP_NUM_THREADS': '2'}


def write_config(path: Path, base: str, body: str, batch: int = 2, data: dict = None,
                 train_data: dict = None) -> Path:
    """A config inheriting the shipped ``base`` ('<Project>/<name>') with a 1-epoch budget;
    ``data`` overrides the train and test datasets' keys, ``train_data`` (default ``data``)
    the train dataset's."""
    train_data = data if train_data is None else train_data

    def extra(keys):
        return '' if keys is None else f', dataset=dict(**{keys!r})'

    path.write_text(f"_base_ = ['mono3d_plugins::{base}.py']\n" + body
                    + BUDGET.format(batch=batch, train=extra(train_data), test=extra(data)))
    return path


def input_size(cfg: Path, size, *pipelines):
    """``--cfg-options`` that set the ``AffineResize`` (or subclass) of each pipeline of ``cfg``.

    ``pipelines`` are dotted keys of the resolved config (``'train_dataloader.dataset.pipeline'``,
    ``'test_dataloader.dataset.datasets.0.pipeline'``); the step is found by its type, so the
    options follow the shipped pipelines whatever their order.
    """
    resolved = Config.fromfile(str(cfg))
    options = []
    for key in pipelines:
        steps = resolved
        for part in key.split('.'):
            steps = steps[int(part)] if part.isdigit() else steps[part]
        index = [i for i, step in enumerate(steps)
                 if issubclass(TRANSFORMS.get(step['type']), AffineResize)]
        assert len(index) == 1, f'{cfg}: {key} has {len(index)} AffineResize steps'
        options.append(f'{key}.{index[0]}.img_scale=({size[0]},{size[1]})')
    return ['--cfg-options'] + options


def run_train(cfg: Path, work_dir: Path, env=None, options=()) -> Path:
    """tools/train.py for one epoch; asserts finite logged losses; the checkpoint."""
    run_tool('train.py', [cfg, '--work-dir', work_dir, *options], env={**ENV, **(env or {})})
    scalars = [json.loads(line) for line in
               next(work_dir.glob('*/vis_data/scalars.json')).read_text().splitlines()]
    losses = [s['loss'] for s in scalars if 'loss' in s]
    assert losses and all(math.isfinite(v) for v in losses)
    checkpoint = work_dir / 'epoch_1.pth'
    assert checkpoint.is_file()
    return checkpoint


def run_test(cfg: Path, checkpoint: Path, work_dir: Path, env=None, options=()) -> dict:
    """tools/test.py; the metrics it logged.

    Floats from the json log; integer metrics (CameraGroupMetric's counts) are null there,
    so they are read from the text log's last ``Epoch(test)`` line.
    """
    run_tool('test.py', [cfg, checkpoint, '--work-dir', work_dir, *options],
             env={**ENV, **(env or {})})
    metrics = json.loads(next(work_dir.glob('*/*.json')).read_text().splitlines()[-1])
    line = [t for t in next(work_dir.glob('*/*.log')).read_text().splitlines()
            if 'Epoch(test)' in t][-1]
    for key, value in re.findall(r'(\S+/num_\w+): (\d+)', line):
        metrics[key] = int(value)
    return metrics
