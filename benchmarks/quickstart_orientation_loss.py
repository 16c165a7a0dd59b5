"""Does IPD3DHead's direct orientation loss (``loss_ori``) let the quickstart learn the yaw, and
what do other changes on top of it bring?

Arms that differ in one thing only, on the same worlds, budget and seeds (:data:`ARMS`):
``corner_loss``, the quickstart's IPD3D config without ``loss_ori`` (SMOKE's corner loss + ORC
supervise the orientation); ``loss_ori``, the same with
``loss_ori=dict(type='mmdet.L1Loss', loss_weight=WEIGHT)`` (the quickstart's config until the
DLA neck, today's ``--model ctneck``); ``loss_ori`` plus one change each; and ``dla_neck``
(today's quickstart config) with or without changes (``--arms``). Each arm and seed is one run of
``benchmarks/quickstart_learning_curve.py`` (320 training frames, ``EPOCHS`` epochs of batch 8,
lr 4e-3, 320 x 96, one torch thread, 20 held-out frames; :data:`FRAMES`: other training frames,
the same iterations); the final checkpoint is then scored by
``benchmarks/quickstart_error_budget.py`` (median yaw error mod pi, share of matched cars whose
projected box reaches IoU 0.7).

    python benchmarks/quickstart_orientation_loss.py OUT --seeds 0 1 --epochs 20 \\
        --results benchmarks/results/quickstart_orientation_loss
    python benchmarks/quickstart_orientation_loss.py OUT --arms loss_ori ema marked_fronts \\
        loss_depth symmetric_orientation input_416 --results benchmarks/results/quickstart_arms
    python benchmarks/quickstart_orientation_loss.py OUT --arms loss_ori dla_neck \\
        --results benchmarks/results/quickstart_neck

Runs whose ``OUT/<arm>_seed<S>/curve.json`` exists are reused (not retrained); ``--jobs`` runs
that many trainings side by side.
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _results import command_line, write_results

HERE = Path(__file__).resolve().parent
#: arm -> (quickstart --model, input width, lr, flags of quickstart_learning_curve.py besides
#: ``--loss-ori WEIGHT``); ``corner_loss`` turns ``loss_ori`` off (``--loss-ori 0``). The arms
#: up to ``lr_8e-3`` were measured on the quickstart config of their time: the CenterNet neck
#: (``ctneck``), no EMA (``--ema 0``); ``dla_neck`` has the DLA neck, and the arms after it add
#: the EMA (the config's) and more training frames (:data:`FRAMES`): today's quickstart config
#: is ``dla_neck_1280_frames``.
NO_EMA = ['--ema', '0']
ARMS = {
    'corner_loss': ('ctneck', 320, 0.004, NO_EMA),
    'loss_ori': ('ctneck', 320, 0.004, NO_EMA),
    # mmengine EMAHook, momentum 0.01 (~100 iterations)
    'ema': ('ctneck', 320, 0.004, ['--ema', '0.01']),
    'marked_fronts': ('ctneck', 320, 0.004, NO_EMA + ['--marked-fronts']),  # fronts painted
    'loss_depth': ('ctneck', 320, 0.004, NO_EMA + ['--loss-depth', '1']),  # weight 1
    'symmetric_orientation': ('ctneck', 320, 0.004, NO_EMA + ['--symmetric-orientation']),
    'input_416': ('ctneck', 416, 0.004, NO_EMA),  # 416 x 128 input instead of 320 x 96
    'lr_2e-3': ('ctneck', 320, 0.002, NO_EMA),  # Adam lr 2e-3 instead of 4e-3
    'lr_8e-3': ('ctneck', 320, 0.008, NO_EMA),
    'dla_neck': ('ipd3d', 320, 0.004, NO_EMA),  # all four stages into the DLA neck
    'dla_neck_ema': ('ipd3d', 320, 0.004, ['--ema', '0.01']),
    'dla_neck_640_frames': ('ipd3d', 320, 0.004, ['--ema', '0.01']),
    'dla_neck_1280_frames': ('ipd3d', 320, 0.004, ['--ema', '0.01']),
}
#: arms trained on other than 320 frames; their epochs scale so that the iterations stay equal
FRAMES = {'dla_neck_640_frames': 640, 'dla_neck_1280_frames': 1280}
#: arms compared on their own -> (title, what the arms differ in)
TITLES = {('corner_loss', 'loss_ori'): ('direct orientation loss vs. the corner loss alone',
                                       'only in `loss_ori` (weight {weight})'),
          ('loss_ori', 'dla_neck'): ('the DLA neck vs. the CenterNet neck',
                                     'only in the neck: `loss_ori` has the CenterNet neck on '
                                     'the last stage (`--model ctneck`), `dla_neck` the DLA '
                                     'neck on all four (`--model ipd3d`); `loss_ori` weight '
                                     '{weight} in both')}


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('out', type=Path, help='work folder (one sub-folder per arm and seed)')
    parser.add_argument('--arms', nargs='+', choices=list(ARMS),
                        default=['corner_loss', 'loss_ori'],
                        help='arms (default corner_loss loss_ori); the first is the reference')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
    parser.add_argument('--epochs', type=int, default=20, help='epochs of 40 iterations (20)')
    parser.add_argument('--weight', type=float, default=1.0, help='loss_ori weight (1.0)')
    parser.add_argument('--jobs', type=int, default=2, help='trainings side by side (2)')
    parser.add_argument('--results', type=Path, required=True,
                        help='write RESULTS.json and RESULTS.md')
    return parser.parse_args(argv)


def run_dir(out: Path, arm: str, seed: int) -> Path:
    return out / f'{arm}_seed{seed}'


def arm_epochs(args, arm: str) -> int:
    """``--epochs`` of 320 frames, as epochs of the arm's frames (the same iterations)."""
    return args.epochs * 320 // FRAMES.get(arm, 320)


def train_command(args, arm: str, seed: int) -> list:
    model, width, lr, flags = ARMS[arm]
    frames, epochs = FRAMES.get(arm, 320), arm_epochs(args, arm)
    every = max(1, epochs // 4)
    weight = 0.0 if arm == 'corner_loss' else args.weight
    return [sys.executable, str(HERE / 'quickstart_learning_curve.py'),
            str(run_dir(args.out, arm, seed)), str(frames), str(epochs), str(every), str(width),
            str(lr), '35', '8', '--seed', str(seed), '--loss-ori', str(weight),
            '--model', model, *flags]


def run_all(commands: list, jobs: int) -> None:
    env = dict(os.environ, OMP_NUM_THREADS='1')
    running = []
    for cmd, log in commands:
        while len(running) >= jobs:
            running.pop(0).wait()
        running.append(subprocess.Popen(cmd, env=env, stdout=open(log, 'w'),
                                        stderr=subprocess.STDOUT))
    for proc in running:
        proc.wait()


def main(argv=None):
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = [(arm, seed) for seed in args.seeds for arm in args.arms]
    todo = [(train_command(args, arm, seed), args.out / f'{arm}_seed{seed}.log')
            for arm, seed in runs if not (run_dir(args.out, arm, seed) / 'curve.json').exists()]
    run_all(todo, args.jobs)
    budget = []
    for arm, seed in runs:
        folder = run_dir(args.out, arm, seed)
        if not (folder / 'error_budget.json').exists():
            budget.append(([sys.executable, str(HERE / 'quickstart_error_budget.py'), str(folder),
                            str(folder / f'work/epoch_{arm_epochs(args, arm)}.pth'),
                            '--results', str(folder / 'error_budget'),
                            '--model', ARMS[arm][0], '--input-width', str(ARMS[arm][1])],
                           folder / 'error_budget.log'))
    run_all(budget, args.jobs)

    rows = []
    for arm, seed in runs:
        folder = run_dir(args.out, arm, seed)
        curve = json.loads((folder / 'curve.json').read_text())
        held = json.loads((folder / 'error_budget.json').read_text())['results']['held-out']
        final = curve['curve'][-1]
        rows.append(dict(arm=arm, seed=seed, argv=curve['argv'], train_s=curve['train_s'],
                         curve=curve['curve'], final=final, held_out_budget=held))
    arms = tuple(args.arms)
    if arms in TITLES:
        title, differ = TITLES[arms]
        differ = differ.format(weight=args.weight) + '; same worlds'
    else:
        title = f'{", ".join(arms[1:])} vs. {arms[0]}'
        differ = (f'from `{arms[0]}` in one thing each (`ARMS` in the script; `loss_ori` weight '
                  f'{args.weight}); same worlds'
                  + (' (`marked_fronts`: the same objects, fronts painted)'
                     if 'marked_fronts' in arms else ''))
    lines = [f'# Quickstart: {title}', '',
             f'Held-out frames of the training camera (20 frames, '
             f'{rows[0]["held_out_budget"]["true_cars"]} true cars); '
             f'{args.epochs} epochs = {args.epochs * 40} iterations of batch 8'
             + (' (arms on more frames: fewer epochs, the same iterations)'
                if any(arm in FRAMES for arm in args.arms) else '') + ', one torch '
             f'thread. Arms differ {differ}, seeds and budget. Matched cars: score >= 0.3.',
             '',
             '| arm | seed | Car 2D AP40 (moderate) by iteration | final Car 2D AP40 | matched '
             '| median depth ratio | median yaw err mod pi (rad) | matched cars at IoU >= 0.7 '
             '(predicted / true yaw) | train s |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        b, f = r['held_out_budget'], r['final']
        by_iter = ', '.join(f'{c["iters"]}: {c["car_2d_ap40"]:.1f}' for c in r['curve'])
        ratio = '-' if f['median_ratio'] is None else f'{f["median_ratio"]:.3f}'
        lines.append(
            f'| {r["arm"]} | {r["seed"]} | {by_iter} | {f["car_2d_ap40"]:.1f} | '
            f'{f["matched"]} | {ratio} | {b["median_yaw_err_mod_pi"]:.2f} | '
            f'{b["iou"]["predicted"]["share_at_0p7"]:.2f} / '
            f'{b["iou"]["true yaw"]["share_at_0p7"]:.2f} | {r["train_s"]:.0f} |')
    if len(arms) > 1:
        final = {(r['arm'], r['seed']): r['final']['car_2d_ap40'] for r in rows}
        lines += ['', '| arm | final Car 2D AP40 by seed | mean | mean change vs. '
                  f'`{arms[0]}` |', '|---|---|---|---|']
        for arm in arms:
            ap = [final[arm, seed] for seed in args.seeds]
            change = sum(a - final[arms[0], seed] for a, seed in zip(ap, args.seeds))
            lines.append(f'| {arm} | {" / ".join(f"{a:.1f}" for a in ap)} | '
                         f'{sum(ap) / len(ap):.1f} | {change / len(ap):+.1f} |')
        lines += ['', '`train s` is the wall time under the load of its moment (two runs side by '
                  'side, at times next to other jobs): it does not time the arms.']
    command = command_line(__file__, argv)
    lines += ['', f'Command: `{command}` (per-run commands: `argv` in the json).']
    write_results(args.results, dict(command=command, rows=rows), '\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
