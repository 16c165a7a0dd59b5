"""PRT's application claim in miniature (Sec. IV-C, Tables V-VI): replacing a monocular
detector's per-object depth by the enhanced estimate improves its depth and its 3D tracks.

Per seed, on the synthetic ego sequences (``mono3d_plugins.synthetic.ego_sequences``):

1. the CPU PRT depth model (``PRTFusion/prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq``,
   PRT fusion with n = 1 on depth maps with 10 % smooth log-depth noise) is trained by
   mmdet3d's ``tools/train.py`` on the train sequences;
2. a "detector" is simulated on the val sequences: its boxes are the ground-truth boxes moved
   along their viewing rays by a log-normal depth error (``--depth-error``, the only error it
   makes: the paper's headroom analysis, Fig. 2, finds depth to be the bottleneck), its 2D
   boxes the ground truth's; it is stored as a ``DumpResults`` file;
3. ``tools/test.py`` runs the refiner config
   (``PRTFusion/prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq``) twice on it:
   without an estimator (the detector's own boxes) and with the trained one, scoring
   per-object depth (``ObjectDepthMetric``) and 3D tracking-by-detection of the boxes
   (``MOTMetric``, ``KalmanBox3DTracker``, 3D IoU >= 0.25).

Writes ``benchmarks/results/prt_refiner_synthetic.{json,md}``. Run::

    OMP_NUM_THREADS=2 python benchmarks/prt_refiner_synthetic.py --seeds 0 1
"""
import argparse
import json
import pickle
import re
from pathlib import Path

import numpy as np
import torch

import mono3d_plugins  # noqa: F401  (registers the plugins)
from mono3d_plugins.cli.mm_tools import run_tool

CPU_CONFIG = 'PRTFusion/prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq'
REFINER_CONFIG = 'PRTFusion/prt-fusion-refiner-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq'
RESULTS = Path(__file__).resolve().parent / 'results'
DEPTH_KEYS = ('abs_rel', 'rmse', 'delta1')
MOT_KEYS = ('MOTA', 'IDSW', 'HOTA', 'MOTP')


def simulated_detector(world: Path, seed: int, depth_error: float) -> list:
    """DumpResults entries of the val frames: GT boxes with a log-normal depth error."""
    from mmdet3d.registry import DATASETS
    from mmdet3d.structures import CameraInstance3DBoxes
    from mmdet3d.utils import register_all_modules

    from mono3d_plugins.prt.prt_fusion import move_to_depth
    register_all_modules(init_default_scope=True)
    ds = DATASETS.build(dict(type='TrackletDataset', data_root=str(world),
                             ann_file='tracklet_infos_val.pkl',
                             data_prefix=dict(img='training'), metainfo=dict(classes=['Car']),
                             test_mode=True, pipeline=[]))
    rng = np.random.default_rng([seed, 99])
    entries = []
    for i in range(len(ds)):
        info = ds.get_data_info(i)
        ann = info['ann_info']
        boxes = ann['gt_bboxes_3d']
        factor = torch.as_tensor(np.exp(rng.normal(0.0, depth_error, len(boxes))),
                                 dtype=torch.float32)
        moved = move_to_depth(boxes.tensor, boxes.gravity_center[:, 2] * factor, info['cam2img'])
        entries.append(dict(
            img_path=info['img_path'],
            pred_instances_3d=dict(bboxes_3d=CameraInstance3DBoxes(moved),
                                   scores_3d=torch.ones(len(moved)),
                                   labels_3d=torch.as_tensor(ann['gt_labels_3d'])),
            pred_instances=dict(bboxes=torch.as_tensor(ann['gt_bboxes']),
                                scores=torch.ones(len(moved)),
                                labels=torch.as_tensor(ann['gt_labels_3d']))))
    return entries


def last_metrics(work_dir: Path) -> dict:
    """The metrics of the last ``Epoch(test)`` line of a tools/test.py text log."""
    line = [t for t in next(work_dir.glob('*/*.log')).read_text().splitlines()
            if 'Epoch(test)' in t][-1]
    return {k: float(v) for k, v in re.findall(r'(\S+/\S+): (-?[\d.]+)', line)}


def run_seed(root: Path, seed: int, epochs: int, depth_error: float, sequences: int,
             val_sequences: int, frames: int) -> dict:
    from mono3d_plugins.synthetic.ego_sequences import generate_sequences
    world = root / f'world_seed{seed}'
    generate_sequences(str(world), sequences=sequences, val_sequences=val_sequences,
                       num_frames=frames, seed=seed)
    env = {'MONO3D_PRT_SYNTH_ROOT': str(world)}
    train_cfg = root / f'train_seed{seed}.py'
    train_cfg.write_text(
        f"_base_ = ['mono3d_plugins::{CPU_CONFIG}.py']\n"
        f'max_epochs = {epochs}\n'
        f"train_cfg = dict(max_epochs={epochs}, val_interval={epochs})\n"
        f"param_scheduler = [dict(type='MultiStepLR', begin=0, end={epochs}, by_epoch=True, "
        f'milestones=[{int(epochs * 0.8)}], gamma=0.1)]\n'
        f'default_hooks = dict(checkpoint=dict(interval={epochs}))\n'
        'val_cfg = None\nval_dataloader = None\nval_evaluator = None\n'
        f'randomness = dict(seed={seed})\n')
    work = root / f'train_seed{seed}'
    run_tool('train.py', [train_cfg, '--work-dir', work], env=env)
    estimator = work / f'epoch_{epochs}.pth'
    preds = root / f'detector_seed{seed}.pkl'
    with open(preds, 'wb') as f:
        pickle.dump(simulated_detector(world, seed, depth_error), f)
    empty = root / 'empty.pth'
    torch.save(dict(meta={}, state_dict={}), empty)
    out = {}
    for name, with_estimator in (('detector', False), ('detector + PRT depth', True)):
        cfg = root / f'refine_seed{seed}_{int(with_estimator)}.py'
        estimator_line = (f"model = dict(depth_estimator_checkpoint='{estimator}')\n"
                          if with_estimator else
                          'model = dict(depth_estimator=None, depth_estimator_checkpoint=None)\n')
        cfg.write_text(
            f"_base_ = ['mono3d_plugins::{REFINER_CONFIG}.py']\n" + estimator_line +
            "test_evaluator = [dict(type='ObjectDepthMetric', gt_depth='box_center', "
            'depth_range=(0.0, 80.0)), {{_base_.test_evaluator}}]\n')
        test_work = root / f'test_seed{seed}_{int(with_estimator)}'
        run_tool('test.py', [cfg, empty, '--work-dir', test_work],
                 env={**env, 'MONO3D_PRT_PREDICTIONS': str(preds)})
        out[name] = last_metrics(test_work)
    return out


def summarise(per_seed: dict) -> str:
    rows = ['| seed | boxes | AbsRel | RMSE (m) | delta<1.25 | MOTA | IDS | HOTA | MOTP |',
            '|---|---|---|---|---|---|---|---|---|']
    for seed, runs in per_seed.items():
        for name, metrics in runs.items():
            depth = {k: next((v for m, v in metrics.items() if m.endswith('/' + k)), float('nan'))
                     for k in DEPTH_KEYS}
            mot = {k: metrics.get(f'MOT/{k}', float('nan')) for k in MOT_KEYS}
            rows.append(f'| {seed} | {name} | {depth["abs_rel"]:.4f} | {depth["rmse"]:.3f} | '
                        f'{depth["delta1"]:.4f} | {mot["MOTA"]:.4f} | {int(mot["IDSW"])} | '
                        f'{mot["HOTA"]:.4f} | {mot["MOTP"]:.4f} |')
    return '\n'.join(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--work-dir', default='work_dirs/prt_refiner_synthetic')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
    parser.add_argument('--epochs', type=int, default=12)
    parser.add_argument('--depth-error', type=float, default=0.15,
                        help='std of the simulated detector\'s log-depth error')
    parser.add_argument('--sequences', type=int, default=6)
    parser.add_argument('--val-sequences', type=int, default=3)
    parser.add_argument('--frames', type=int, default=20)
    args = parser.parse_args(argv)
    root = Path(args.work_dir).resolve()
    root.mkdir(parents=True, exist_ok=True)
    per_seed = {seed: run_seed(root, seed, args.epochs, args.depth_error, args.sequences,
                               args.val_sequences, args.frames) for seed in args.seeds}
    RESULTS.mkdir(exist_ok=True)
    settings = {k: v for k, v in vars(args).items() if k != 'work_dir'}
    (RESULTS / 'prt_refiner_synthetic.json').write_text(
        json.dumps(dict(settings=settings, results=per_seed), indent=2, sort_keys=True) + '\n')
    (RESULTS / 'prt_refiner_synthetic.md').write_text(
        '# PRT refiner on synthetic ego sequences\n\n'
        f'Written by `python benchmarks/prt_refiner_synthetic.py --seeds '
        f'{" ".join(map(str, args.seeds))} --epochs {args.epochs} --depth-error '
        f'{args.depth_error} --sequences {args.sequences} --val-sequences {args.val_sequences} '
        f'--frames {args.frames}` ({args.sequences} train / {args.val_sequences} val sequences '
        f'of {args.frames} frames; training {args.epochs} epochs). A simulated detector whose '
        f'only error is a log-normal depth error (std {args.depth_error}) along each box\'s '
        'viewing ray, scored as is and after '
        'the PRTFusion refiner replaced each depth by the CPU PRT model\'s estimate (n = 1, '
        'depth maps with 10 % smooth noise). Depth: ObjectDepthMetric on the val objects; '
        'tracking: KalmanBox3DTracker on the boxes, MOTMetric (3D IoU >= 0.25).\n\n'
        + summarise(per_seed) + '\n')
    print(summarise(per_seed))


if __name__ == '__main__':
    main()
