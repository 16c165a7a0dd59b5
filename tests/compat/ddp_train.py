"""torchrun worker for ``test_dist.py``: train the toy model with ``launcher='pytorch'``.

Usage: ``python -m torch.distributed.run --nproc_per_node 2 ddp_train.py WORK_DIR OUT_DIR``.
The config keeps mmengine's default ``env_cfg`` (``backend='nccl'``) and seeds
each rank differently (``diff_rank_seed``), so the ranks start from different
weights until DDP broadcasts rank 0's. Each rank writes ``OUT_DIR/rank{r}.pth``
with its weights before and after training and the sample indices it saw.
"""
import sys
from pathlib import Path

import torch
from mmengine.dist import get_backend, get_dist_info
from mmengine.runner import Runner

import mono3d_plugins.compat  # noqa: F401  (what `import mono3d_plugins` applies)
from tests.support.toy import record_hook, toy_config


def main(work_dir, out_dir):
    # 32 samples = 4 iterations of batch 4 per rank: one epoch, disjoint shards.
    cfg = toy_config(work_dir, max_iters=4, dataset_length=32, launcher='pytorch',
                     randomness=dict(seed=0, diff_rank_seed=True))
    runner = Runner.from_cfg(cfg)
    runner.train()
    rank, world_size = get_dist_info()
    hook = record_hook(runner)
    torch.save(dict(rank=rank, world_size=world_size, backend=get_backend(),
                    wrapper=type(runner.model).__name__, device_ids=runner.model.device_ids,
                    iters=runner.iter, indices=hook.indices, init=hook.start_weights,
                    final=runner.model.module.state_dict()),
               Path(out_dir) / f'rank{rank}.pth')


if __name__ == '__main__':
    main(*sys.argv[1:3])
