"""A one-line training progress bar for mmengine's Runner (iterations, loss, ETA), in place
of pages of log lines, and the per-iteration losses it saw (the learning curve)."""
import sys
import time
from typing import List, Optional

from mmengine.hooks import Hook
from mmengine.registry import HOOKS
from tqdm import tqdm


@HOOKS.register_module()
class TrainProgressBarHook(Hook):
    """tqdm bar over all training iterations with the smoothed loss and the learning rate.

    Args:
        smoothing (float): weight of the newest loss in the displayed moving average.
        stream: where the bar is drawn (default ``sys.stderr``).

    Attributes:
        losses (list[float]): the total loss of every iteration, in order.
        seconds (float): wall time of the training loop.
    """

    priority = 'VERY_LOW'

    def __init__(self, smoothing: float = 0.05, stream=None) -> None:
        self.smoothing = float(smoothing)
        self.stream = stream
        self.losses: List[float] = []
        self.seconds = 0.0
        self._bar: Optional[tqdm] = None
        self._average: Optional[float] = None
        self._start = 0.0

    def before_train(self, runner) -> None:
        self._bar = tqdm(total=runner.max_iters, initial=runner.iter, desc='train',
                         unit='it', file=self.stream or sys.stderr, dynamic_ncols=True,
                         bar_format='{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} '
                                    '[{elapsed}<{remaining}, {rate_fmt}{postfix}]')
        self._start = time.perf_counter()

    def after_train_iter(self, runner, batch_idx: int, data_batch=None, outputs=None) -> None:
        loss = (outputs or {}).get('loss', float('nan'))
        loss = float(loss.detach()) if hasattr(loss, 'detach') else float(loss)
        self.losses.append(loss)
        self._average = loss if self._average is None else (
            (1 - self.smoothing) * self._average + self.smoothing * loss)
        lr = runner.optim_wrapper.get_lr()
        lr = next(iter(lr.values()))[0] if isinstance(lr, dict) else lr[0]
        self._bar.set_postfix_str(f'epoch {runner.epoch + 1}/{runner.max_epochs} '
                                  f'loss {self._average:.3f} lr {lr:.2e}', refresh=False)
        self._bar.update(1)

    def after_train(self, runner) -> None:
        self.seconds = time.perf_counter() - self._start
        if self._bar is not None:
            self._bar.close()
