"""Learning curve of the quickstart's IPD3D config on the quickstart's world: train with the
quickstart's own ``train`` (one torch thread), keep a checkpoint every ``EVERY`` epochs, and
score each on 20 held-out frames of the training camera (KittiMetric Car 2D / BEV AP40
moderate, and the quickstart's image-space car matching for the depth ratio).

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/quickstart_learning_curve.py \\
        OUT FRAMES EPOCHS EVERY WIDTH LR MAX_DISTANCE BATCH

writes OUT/curve.json (the losses and the curve). The runs of
``benchmarks/results/quickstart_learning_curve.md`` (its json collects the three curves):
A = ``OUT 240 10 2 320 0.004 35 8``, B = ``... 320 0.004 35 4``, C = ``... 320 0.008 35 4``,
D = ``OUT 320 40 5 320 0.004 35 8``, E = ``OUT 320 40 5 320 0.004 25 8``,
H = ``OUT 320 40 5 320 0.004 35 8 --seed 0 --marked-fronts``,
R = ``OUT 320 20 5 320 0.004 35 8 --seed 0 --heading-spread=0.26``,
S = ``... --heading-spread=0.26 --azimuth 0.7 --num-objects 8 16``,
T = ``... --azimuth 0.7 --num-objects 8 16``,
L / L1 = ``OUT 320 60 10 320 0.004 35 8 --seed 0 / 1 --loss-ori 1``; the arms of
``benchmarks/quickstart_orientation_loss.py`` are runs of this script (``--loss-ori``). The
runs up to L1 trained the quickstart config of their time, which had the CenterNet neck:
today's ``--model ctneck``.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import torch
from mmdet3d.utils import register_all_modules
from mmengine.runner import Runner

from mono3d_plugins import synthetic
from mono3d_plugins.cli import quickstart as qs

parser = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
for name, kind, help_text in [
        ('out', Path, 'work folder (data, checkpoints, curve.json)'),
        ('frames', int, 'training frames'), ('epochs', int, 'training epochs'),
        ('every', int, 'score a checkpoint every this many epochs'),
        ('width', int, 'input width (px)'), ('lr', float, 'learning rate'),
        ('max_distance', float, 'farthest object (m)'), ('batch', int, 'batch size')]:
    parser.add_argument(name, type=kind, help=help_text)
parser.add_argument('--seed', type=int, default=0, help='training seed (default 0)')
parser.add_argument('--marked-fronts', action='store_true',
                    help="paint the objects' front faces (synthetic.sample_scene's marked_fronts)")
parser.add_argument('--heading-spread', type=float, default=None,
                    help="road-aligned traffic turned by at most this many rad "
                         "(synthetic.sample_scene's heading_spread; default: uniform yaw)")
parser.add_argument('--azimuth', type=float, default=None,
                    help="objects within this many rad of the ego's heading "
                         "(synthetic.sample_scene's azimuth; default: all around)")
parser.add_argument('--num-objects', type=int, nargs=2, default=None,
                    help='range of objects per scene (default: the quickstart WORLD)')
parser.add_argument('--loss-ori', type=float, default=None, metavar='WEIGHT',
                    help="IPD3DHead's direct orientation loss (L1) with this weight, 0: off "
                         "(default: the config's, weight 1)")
parser.add_argument('--loss-depth', type=float, default=None, metavar='WEIGHT',
                    help="add IPD3DHead's direct depth loss (L1 on z_pred / z_gt) with this weight")
parser.add_argument('--symmetric-orientation', action='store_true',
                    help="IPD3DHead's symmetric_orientation (yaw scored up to a turn by pi)")
parser.add_argument('--model', choices=sorted(qs.MODELS), default='ipd3d',
                    help="the quickstart's --model (default ipd3d; ctneck: its CenterNet-neck "
                         'ablation)')
parser.add_argument('--ema', type=float, default=None, metavar='MOMENTUM',
                    help="mmengine's EMAHook (ExponentialMovingAverage of this momentum, buffers "
                         "too; checkpoints then hold the averaged weights); 0: off (default: "
                         "the config's, momentum 0.01 since the quickstart has it)")
cli = parser.parse_args()
out, frames, epochs, every = cli.out, cli.frames, cli.epochs, cli.every
width, lr, max_distance, batch = cli.width, cli.lr, cli.max_distance, cli.batch
world = dict(qs.WORLD, distance=(qs.WORLD['distance'][0], max_distance),
             marked_fronts=cli.marked_fronts, heading_spread=cli.heading_spread)
if cli.azimuth is not None:
    world['azimuth'] = (-cli.azimuth, cli.azimuth)
if cli.num_objects is not None:
    world['num_objects'] = tuple(cli.num_objects)
if not (out / 'train/synth_meta.json').exists():
    synthetic.generate(out / 'train', frames=frames, val_frames=0, cameras=['kitti'], seed=0,
                       progress=False, scene_options=world)
    synthetic.generate(out / 'test', frames=1, val_frames=20, cameras=['kitti'], seed=1000,
                       progress=False, scene_options=world)
args = qs.build_parser().parse_args(['--epochs', str(epochs), '--input-width', str(width),
                                     '--lr', str(lr), '--threads', '1',
                                     '--frames', str(frames), '--seed', str(cli.seed),
                                     '--model', cli.model])
register_all_modules(init_default_scope=True)
cfg = qs.load_config(args, out / 'train')
cfg.train_dataloader.batch_size = batch
if cli.loss_ori is not None:  # 0: off
    cfg.model.bbox_head.loss_ori = (dict(type='mmdet.L1Loss', loss_weight=cli.loss_ori)
                                    if cli.loss_ori > 0 else None)
if cli.loss_depth is not None:
    cfg.model.bbox_head.loss_depth = dict(type='mmdet.L1Loss', loss_weight=cli.loss_depth)
if cli.symmetric_orientation:
    cfg.model.bbox_head.symmetric_orientation = True
if cli.ema is not None:  # 0: off
    cfg.custom_hooks = [dict(type='EMAHook', ema_type='ExponentialMovingAverage',
                             momentum=cli.ema, update_buffers=True)] if cli.ema > 0 else []
from_cfg = Runner.from_cfg.__func__


def with_checkpoints(cls, config):
    """qs.train keeps only the last checkpoint; keep one every ``every`` epochs."""
    config.default_hooks.checkpoint.interval = every
    return from_cfg(cls, config)


Runner.from_cfg = classmethod(with_checkpoints)
start = time.time()
model, _, progress = qs.train(cfg, args, out / 'work')
train_s = time.time() - start
curve = []
for epoch in range(every, epochs + 1, every):
    state = torch.load(out / f'work/epoch_{epoch}.pth', map_location='cpu', weights_only=False)
    model.load_state_dict(state['state_dict'])
    metrics, shots = qs.evaluate_camera(model, cfg, out / 'test', 'kitti')
    row = dict(epoch=epoch, iters=epoch * len(progress.losses) // epochs,
               car_2d_ap40=metrics.get(qs.AP_KEY.format(cls='Car', kind='2D')),
               car_bev_ap40=metrics.get(qs.AP_KEY.format(cls='Car', kind='BEV')),
               **qs.depth_summary(qs.match_cars(shots, qs.CLASSES.index('Car'), 0.3)))
    curve.append(row)
    print(row, flush=True)
with open(out / 'curve.json', 'w') as f:
    json.dump(dict(argv=sys.argv[1:], train_s=train_s, losses=progress.losses, curve=curve), f)
