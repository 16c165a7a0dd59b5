"""mim (openmim) in this environment: `mim train` / `mim test` of a user config that lives
outside the package and inherits a `mono3d_plugins::` config; `pip check` stays clean for
this package's requirements after `make setup` installed mim."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mono3d_plugins import synthetic

BASE = 'quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py'


def _mim():
    path = shutil.which('mim', path=str(Path(sys.executable).parent))
    if path is None:
        pytest.skip('mim is not installed in this environment (make setup installs openmim)')
    return path


def test_pip_check_is_clean_for_this_package():
    """The only conflicts `pip check` may report are openxlab's own setuptools pin (mim's
    dataset downloader; setuptools 80.9.0 is re-pinned for torch and this package)."""
    _mim()
    run = subprocess.run([sys.executable, '-m', 'pip', 'check'], capture_output=True,
                         text=True)
    problems = [line for line in run.stdout.splitlines()
                if line.strip() and not line.startswith('openxlab ')
                and 'No broken requirements' not in line]
    assert not problems, run.stdout


@pytest.mark.slow
def test_mim_train_and_test_a_user_config_outside_the_package(tmp_path):
    mim = _mim()
    data = tmp_path / 'data'
    synthetic.generate(data, frames=4, val_frames=2, cameras=('kitti',), seed=2, progress=False)
    cfg = tmp_path / 'user_config' / 'my_ipd3d.py'
    cfg.parent.mkdir()
    cfg.write_text(
        f"_base_ = ['mono3d_plugins::{BASE}']\n"
        f"data_root = {str(data) + '/'!r}\n"
        "train_dataloader = dict(batch_size=2, num_workers=0, persistent_workers=False,\n"
        "                        dataset=dict(data_root=data_root))\n"
        "test_dataloader = dict(num_workers=0, persistent_workers=False,\n"
        "                       dataset=dict(data_root=data_root))\n"
        "test_evaluator = [dict(type='KittiMetric', metric='bbox',\n"
        "                       ann_file=data_root + 'kitti_infos_val.pkl')]\n"
        "val_cfg = None\nval_dataloader = None\nval_evaluator = None\n"
        "train_cfg = dict(max_epochs=1)\n"
        "param_scheduler = [dict(type='ConstantLR', factor=1.0, by_epoch=False, begin=0)]\n"
        "default_hooks = dict(logger=dict(interval=1), checkpoint=dict(interval=1))\n")
    work = tmp_path / 'work'
    env = dict(OMP_NUM_THREADS='2', PATH=f'{Path(sys.executable).parent}:/usr/bin:/bin')
    train = subprocess.run([mim, 'train', 'mmdet3d', str(cfg), '--work-dir', str(work)],
                           capture_output=True, text=True, timeout=900, env=env,
                           cwd=tmp_path)
    assert train.returncode == 0, train.stdout[-3000:] + train.stderr[-3000:]
    checkpoint = work / 'epoch_1.pth'
    assert checkpoint.is_file()
    test = subprocess.run([mim, 'test', 'mmdet3d', str(cfg), '--checkpoint', str(checkpoint),
                           '--work-dir', str(tmp_path / 'test')], capture_output=True,
                          text=True, timeout=900, env=env, cwd=tmp_path)
    assert test.returncode == 0, test.stdout[-3000:] + test.stderr[-3000:]
    log = test.stdout + test.stderr
    assert re.search(r'Car_2D_AP40_moderate_strict: [0-9.]+', log), log[-3000:]
