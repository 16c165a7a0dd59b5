"""Training runs through mmdet3d's own tools on the synthetic world (slow: minutes on a CPU)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from mono3d_plugins import synthetic
from mono3d_plugins.cli.mm_tools import mmdet3d_tool

QUICKSTART = 'quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'
HERE = Path(__file__).resolve().parent


@pytest.fixture(scope='module')
def synth_root(tmp_path_factory):
    root = tmp_path_factory.mktemp('synth')
    synthetic.generate(root, frames=8, val_frames=4, cameras=('kitti',), seed=3, progress=False)
    return root


def _env(synth_root):
    return dict(os.environ, MONO3D_SYNTH_ROOT=f'{synth_root}/', OMP_NUM_THREADS='1',
                PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get('PYTHONPATH', '')]))


@pytest.mark.slow
def test_torchrun_two_cpu_ranks_end_with_identical_weights(synth_root, tmp_path):
    """`torchrun --nproc_per_node 2 tools/train.py CFG --launcher pytorch` on gloo."""
    dump = tmp_path / 'weights'
    cfg = tmp_path / 'ddp_cfg.py'
    cfg.write_text(
        f"_base_ = ['mono3d_plugins::{QUICKSTART}']\n"
        "custom_imports = dict(imports=['mono3d_plugins', 'rank_weights_hook'],\n"
        "                      allow_failed_imports=False)\n"
        f"custom_hooks = [dict(type='DumpRankWeightsHook', out_dir={str(dump)!r})]\n"
        "env_cfg = dict(dist_cfg=dict(backend='nccl'))  # replaced by gloo without CUDA\n"
        "train_dataloader = dict(batch_size=2, num_workers=0, persistent_workers=False)\n"
        "train_cfg = dict(max_epochs=1, val_interval=100)\n")
    # --standalone: a free port of its own (a fixed one collides with a concurrent run)
    cmd = [sys.executable, '-m', 'torch.distributed.run', '--standalone', '--nproc_per_node', '2',
           str(mmdet3d_tool('train.py')), str(cfg),
           '--work-dir', str(tmp_path / 'work'), '--launcher', 'pytorch']
    out = subprocess.run(cmd, env=_env(synth_root), capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    before, after = ([torch.load(dump / f'{stage}_rank{r}.pth', weights_only=True)
                      for r in (0, 1)] for stage in ('before', 'after'))
    assert all(r['world_size'] == 2 for r in after)
    assert after[0]['iter'] == after[1]['iter'] == 2  # 8 frames / (2 ranks x batch 2)
    changed = 0
    for key, value in after[0]['params'].items():
        assert torch.equal(value, after[1]['params'][key]), key
        assert torch.equal(before[0]['params'][key], before[1]['params'][key]), key
        changed += int(not torch.equal(value, before[0]['params'][key]))
    assert changed > 0.5 * len(after[0]['params'])  # the ranks really trained
    # rank 0's checkpoint holds the same final weights
    ckpt = torch.load(tmp_path / 'work' / 'epoch_1.pth', weights_only=True)['state_dict']
    assert all(torch.equal(ckpt[k], v) for k, v in after[0]['params'].items())
