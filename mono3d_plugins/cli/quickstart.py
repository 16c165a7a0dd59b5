"""``make quickstart``: synthetic KITTI-like data -> upstream SMOKE -> KittiMetric on CPU.

Steps (each printed with its wall time):

1. generate a small synthetic KITTI-like dataset (:mod:`mono3d_plugins.synthetic`),
   reused when it already exists with the same parameters;
2. train upstream SMOKE, sized for a CPU (config
   ``mono3d_plugins::quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py``),
   with mmdet3d's own ``tools/train.py`` from the installed wheel;
3. evaluate the final checkpoint with mmdet3d's ``tools/test.py`` and ``KittiMetric``
   (CPU rotated IoU);
4. print and save ``report.md`` / ``report.json`` in the work directory.
"""
import argparse
import json
import time
from pathlib import Path

CONFIG = 'quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'
CLASSES = ('Car', 'Pedestrian', 'Cyclist')


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--work-dir', type=Path, default=Path('work_dirs/quickstart'))
    parser.add_argument('--frames', type=int, default=240, help='training frames')
    parser.add_argument('--val-frames', type=int, default=60, help='validation frames')
    parser.add_argument('--epochs', type=int, default=10)
    parser.add_argument('--seed', type=int, default=0)
    return parser.parse_args(argv)


def ensure_data(data_dir: Path, frames: int, val_frames: int, seed: int) -> None:
    """Generate the synthetic dataset unless an identical one is already there."""
    from mono3d_plugins import synthetic

    params = dict(frames=frames, val_frames=val_frames, seed=seed, cameras=['kitti'])
    stamp = data_dir / 'quickstart_params.json'
    if stamp.is_file() and json.loads(stamp.read_text()) == params:
        print(f'reusing synthetic data in {data_dir}')
        return
    synthetic.generate(data_dir, frames=frames, val_frames=val_frames, cameras=('kitti',),
                       seed=seed, progress=True)
    stamp.write_text(json.dumps(params))


def latest_metrics(run_dir: Path) -> dict:
    """The last logged scalars that contain KITTI metrics, from mmengine's json logs
    (``<timestamp>/<timestamp>.json`` of a test run, ``vis_data/*.json`` of training)."""
    found = {}
    for log in sorted([*run_dir.glob('*/*.json'), *run_dir.glob('*/vis_data/*.json')]):
        for line in log.read_text().splitlines():
            record = json.loads(line)
            if any('KITTI' in k for k in record):
                found = record
    if not found:
        raise RuntimeError(f'no KITTI metrics were logged under {run_dir}')
    return found


#: CameraGroupMetric keys of the report (nuScenes definitions, group ``kitti``).
CENTRE_METRICS = ('mAP', 'mATE', 'mASE', 'mAOE', 'mean_depth_err', 'mean_depth_abs_rel')


def centre_metrics(metrics: dict) -> dict:
    """nuScenes-style mAP / TP errors / depth errors of the CameraGroupMetric run."""
    return {k: metrics[f'CameraGroup/kitti/{k}'] for k in CENTRE_METRICS
            if f'CameraGroup/kitti/{k}' in metrics}


def metric_table(metrics: dict) -> list:
    """Rows (class, AP40 3D / BEV / 2D at moderate difficulty) from KittiMetric keys."""
    rows = []
    for cls in CLASSES:
        row = [cls]
        for kind in ('3D', 'BEV', '2D'):
            key = f'Kitti metric/pred_instances_3d/KITTI/{cls}_{kind}_AP40_moderate_strict'
            row.append(metrics.get(key, float('nan')))
        rows.append(row)
    return rows


def main(argv=None) -> dict:
    args = parse_args(argv)
    from mono3d_plugins.cli.mm_tools import package_config, run_tool

    work_dir = args.work_dir.resolve()
    data_dir = work_dir / 'data'
    data_dir.mkdir(parents=True, exist_ok=True)
    times = {}

    start = time.perf_counter()
    ensure_data(data_dir, args.frames, args.val_frames, args.seed)
    times['data_s'] = time.perf_counter() - start

    config = package_config(CONFIG)
    env = {'MONO3D_SYNTH_ROOT': f'{data_dir}/'}
    epochs = args.epochs
    # no validation during training: tools/test.py evaluates the final checkpoint
    options = [f'train_cfg.max_epochs={epochs}', f'train_cfg.val_interval={epochs + 1}',
               f'default_hooks.checkpoint.interval={epochs}',
               f'param_scheduler.1.end={epochs}',
               f'param_scheduler.1.milestones=[{max(1, int(0.8 * epochs))}]',
               f'randomness.seed={args.seed}']
    train_dir = work_dir / 'train'
    start = time.perf_counter()
    run_tool('train.py', [config, '--work-dir', train_dir, '--cfg-options', *options], env=env,
             log_file=work_dir / 'train.log')
    times['train_s'] = time.perf_counter() - start

    checkpoint = train_dir / f'epoch_{epochs}.pth'
    test_dir = work_dir / 'test'
    start = time.perf_counter()
    run_tool('test.py', [config, checkpoint, '--work-dir', test_dir], env=env,
             log_file=work_dir / 'test.log')
    times['test_s'] = time.perf_counter() - start

    metrics = latest_metrics(test_dir)
    rows = metric_table(metrics)
    centre = centre_metrics(metrics)
    report = dict(config=str(config), checkpoint=str(checkpoint), seed=args.seed,
                  frames=args.frames, val_frames=args.val_frames, epochs=epochs,
                  times=times, ap40_moderate={r[0]: dict(zip(('3D', 'BEV', '2D'), r[1:]))
                                              for r in rows},
                  centre_distance=centre, metrics=metrics)
    lines = ['# mono3d_plugins quickstart report', '',
             f'SMOKE (ResNet-18 + CTResNetNeck, 640x192), synthetic KITTI-like world, '
             f'{args.frames} train / {args.val_frames} val frames, {epochs} epochs, '
             f'seed {args.seed}.', '',
             '| class | AP40 3D (mod.) | AP40 BEV (mod.) | AP40 2D (mod.) |',
             '|---|---|---|---|']
    lines += [f'| {r[0]} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.2f} |' for r in rows]
    lines += ['', 'nuScenes-style centre-distance metrics (CameraGroupMetric, mean over classes; '
              'depth errors of true positives at 2 m):', '',
              '| ' + ' | '.join(centre) + ' |', '|' + '---|' * len(centre),
              '| ' + ' | '.join(f'{v:.3f}' for v in centre.values()) + ' |']
    lines += ['', 'Wall time: ' + ', '.join(f'{k[:-2]} {v:.0f} s' for k, v in times.items())]
    text = '\n'.join(lines) + '\n'
    (work_dir / 'report.md').write_text(text)
    (work_dir / 'report.json').write_text(json.dumps(report, indent=2))
    print('\n' + text)
    print(f'report saved to {work_dir / "report.md"}')
    return report


if __name__ == '__main__':
    main()
