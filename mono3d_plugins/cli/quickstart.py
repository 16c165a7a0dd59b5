"""``make quickstart`` / ``mono3d-quickstart``: train this package's IPD3D on the synthetic
world, test it on its training camera and on a camera it never saw, write a report with
pictures.

Steps (each printed with its wall time; training shows one progress bar):

1. data: a synthetic KITTI-like world (:mod:`mono3d_plugins.synthetic`), simpler than the
   default one (10-24 objects within ``--max-distance`` 35 m): training frames
   seen by the KITTI-preset camera (f = 721.5 px, 1242 x 375, 1.65 m high), and held-out
   frames seen by that camera and by an unseen one of another focal length (default a
   1000 px lens on the same mount and sensor). Reused when the parameters match.
2. train ``--model`` (default IPD3D with image-level IPD, ``configs/quickstart/``) with
   mmengine's Runner, in this process.
3. evaluate on both cameras' held-out frames with ``KittiMetric`` (AP40, CPU rotated IoU)
   and ``CameraGroupMetric`` (nuScenes-style AP / ATE / ASE / AOE and depth errors), and
   match predicted to true cars in the image for the depth ratio z_pred / z_gt.
4. pictures through :class:`mono3d_plugins.apis.Mono3DInferencer` (held-out frames with
   predicted and ground-truth boxes, bird's-eye views) and a plot of predicted vs true
   depth over distance.
5. ``report.md`` / ``report.json`` (+ ``pictures/``) in ``--work-dir``.
"""
import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

#: --model -> (config under mono3d_plugins::quickstart/, description)
MODELS = {
    'ipd3d': ('quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py',
              'IPD3D (image-level IPD + IPD3DHead with ORC and loss_ori, DLA neck)'),
    'no-ipd': ('quickstart/ipd3d-noipd_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py',
               'the same network without IPD (no virtual camera)'),
    'ctneck': ('quickstart/ipd3d_res18-ctneck_1xb8-cpu_synthetic-kitti-mono3d.py',
               'the same IPD3D with the CenterNet neck on the stride-32 features alone'),
}
TRAIN_CAMERA = 'kitti'
UNSEEN_CAMERA = 'unseen'
CLASSES = ('Pedestrian', 'Cyclist', 'Car')
#: KittiMetric keys of the report, per class: AP40 at moderate difficulty
AP_KEY = 'Kitti metric/pred_instances_3d/KITTI/{cls}_{kind}_AP40_moderate_strict'
CENTRE_METRICS = ('mAP', 'mATE', 'mASE', 'mAOE', 'mean_depth_err', 'mean_depth_abs_rel')
#: how the quickstart's world draws its scenes (``synthetic.sample_scene`` options): fewer
#: objects than the default world (15-40), all within 35 m rather than 60 m, so that a car
#: stays at least ~8 px tall in the 320 x 96 input (2 cells of the stride-4 heat map)
WORLD = dict(num_objects=(10, 24), distance=(5.0, 35.0))
#: the targets of issue 11 on the training camera's held-out frames
TARGET_AP = 50.0
TARGET_RATIO = (0.9, 1.1)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='mono3d-quickstart', description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--work-dir', type=Path, default=Path('work_dirs/quickstart'),
                        help='where data, checkpoint, report.md and pictures go '
                             '(default work_dirs/quickstart)')
    parser.add_argument('--model', choices=sorted(MODELS), default='ipd3d',
                        help='; '.join(f'{k}: {v[1]}' for k, v in MODELS.items())
                        + ' (default ipd3d)')
    parser.add_argument('--frames', type=int, default=1280,
                        help='training frames (default 1280)')
    parser.add_argument('--val-frames', type=int, default=60,
                        help='held-out frames per camera (default 60)')
    parser.add_argument('--epochs', type=int, default=5,
                        help='training epochs (default 5: 800 iterations of batch 8)')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the world and of the training (default 0)')
    parser.add_argument('--max-distance', type=float, default=WORLD['distance'][1],
                        help='farthest object of the world, in metres from the ego '
                             f'(default {WORLD["distance"][1]:.0f}; the full synthetic world: 60)')
    parser.add_argument('--unseen-focal', type=float, default=1000.0,
                        help='focal length (px) of the unseen test camera, otherwise the '
                             'KITTI preset (default 1000)')
    parser.add_argument('--lr', type=float, default=None, help="override the config's lr")
    parser.add_argument('--input-width', type=int, default=None,
                        help="override the config's input width (height follows the "
                             'camera, multiple of 32)')
    parser.add_argument('--threads', type=int, default=2, help='torch CPU threads (default 2)')
    parser.add_argument('--pictures', type=int, default=2,
                        help='held-out frames drawn per camera (default 2)')
    parser.add_argument('--score-thr', type=float, default=0.2,
                        help='score threshold of the pictures and the depth matching '
                             '(default 0.2)')
    parser.add_argument('--copy-report-to', type=Path, default=None,
                        help='also copy report.md, report.json and pictures/ there')
    return parser


def say(text: str) -> None:
    print(f'[quickstart {time.strftime("%H:%M:%S")}] {text}', flush=True)


# ------------------------------------------------------------------------------ data
def unseen_camera(focal: float):
    """The KITTI preset with another lens: only the focal length differs."""
    from mono3d_plugins.synthetic import PRESETS
    return replace(PRESETS[TRAIN_CAMERA], name=UNSEEN_CAMERA, fx=focal, fy=focal,
                   info_key='CAM_UNSEEN')


def ensure_world(root: Path, params: dict) -> bool:
    """Generate a world with ``params`` unless ``root`` holds one; True if reused."""
    from mono3d_plugins import synthetic
    stamp = root / 'quickstart_params.json'
    if stamp.is_file() and json.loads(stamp.read_text()) == params:
        return True
    cameras = [TRAIN_CAMERA] + ([unseen_camera(params['unseen_focal'])]
                                if 'unseen_focal' in params else [])
    synthetic.generate(root, frames=params['frames'], val_frames=params['val_frames'],
                       cameras=cameras, seed=params['seed'], progress=True,
                       scene_options=params['world'])
    stamp.write_text(json.dumps(params))
    return False


def prepare_data(data_dir: Path, args) -> Dict[str, Path]:
    """Training world (training camera only) and test world (both cameras, other scenes)."""
    roots = dict(train=data_dir / 'train', test=data_dir / 'test')
    world = dict(num_objects=list(WORLD['num_objects']),
                 distance=[WORLD['distance'][0], args.max_distance])
    reused = [ensure_world(roots['train'], dict(frames=args.frames, val_frames=0,
                                                seed=args.seed, world=world)),
              ensure_world(roots['test'], dict(frames=1, val_frames=args.val_frames,
                                               seed=args.seed + 1000, world=world,
                                               unseen_focal=args.unseen_focal))]
    say('data: ' + ('reused ' if all(reused) else 'generated ') + str(data_dir))
    return roots


# ----------------------------------------------------------------------------- train
def load_config(args, train_root: Path):
    from mmengine.config import Config

    from mono3d_plugins.cli.mm_tools import package_config
    os.environ['MONO3D_SYNTH_ROOT'] = f'{train_root}/'
    cfg = Config.fromfile(str(package_config(MODELS[args.model][0])))
    if args.input_width is not None:
        from mono3d_plugins.apis import input_size
        from mono3d_plugins.synthetic import PRESETS
        spec = PRESETS[TRAIN_CAMERA]
        for pipeline in (cfg.train_dataloader.dataset.pipeline,
                         cfg.test_dataloader.dataset.pipeline):
            for step in pipeline:
                if 'img_scale' in step:
                    step['img_scale'] = input_size(args.input_width, spec.width, spec.height)
    return cfg


def train(cfg, args, work_dir: Path):
    """Train in this process; returns (model, checkpoint path, progress hook). The model holds
    the saved checkpoint's weights (with an ``EMAHook``: the averaged ones, as the checkpoint
    and hence the pictures and the demo), not the last step's."""
    import torch
    from mmengine.runner import Runner

    from mono3d_plugins.cli.progress import TrainProgressBarHook

    torch.set_num_threads(args.threads)
    epochs = args.epochs
    cfg.work_dir = str(work_dir)
    cfg.log_level = 'WARNING'
    cfg.train_cfg.max_epochs = epochs
    cfg.train_cfg.val_interval = epochs + 1
    cfg.val_cfg = cfg.val_dataloader = cfg.val_evaluator = None
    cfg.param_scheduler[-1].end = epochs
    cfg.default_hooks.checkpoint.interval = epochs
    cfg.default_hooks.logger.interval = 10
    cfg.randomness = dict(seed=args.seed)
    if args.lr is not None:
        cfg.optim_wrapper.optimizer.lr = args.lr
    runner = Runner.from_cfg(cfg)
    progress = TrainProgressBarHook()
    runner.register_hook(progress)
    model = runner.train()
    checkpoint = work_dir / f'epoch_{epochs}.pth'
    state = torch.load(checkpoint, map_location='cpu', weights_only=False)
    model.load_state_dict(state['state_dict'])
    return model, checkpoint, progress


# -------------------------------------------------------------------------- evaluate
def camera_dataset(cfg, root: Path, camera: str):
    from mmdet3d.registry import DATASETS
    dataset = dict(cfg.test_dataloader.dataset)
    dataset.update(data_root=str(root), ann_file=f'{camera}_infos_val.pkl',
                   data_prefix=dict(img=f'images/{camera}'), test_mode=True)
    return DATASETS.build(dataset)


def evaluate_camera(model, cfg, root: Path, camera: str) -> tuple:
    """KittiMetric + CameraGroupMetric on one camera's held-out frames; also the per-frame
    predictions and ground truth ``dict(pred, gt_boxes, gt_labels, cam2img)``."""
    import torch
    from mmengine.dataset import pseudo_collate
    from mmengine.evaluator import Evaluator
    from tqdm import tqdm

    dataset = camera_dataset(cfg, root, camera)
    evaluator = Evaluator([
        dict(type='KittiMetric', ann_file=str(root / f'{camera}_infos_val.pkl'), metric='bbox'),
        dict(type='CameraGroupMetric', camera_groups={camera: [camera]}, with_all=False,
             tp_error_mode='mean')])
    evaluator.dataset_meta = dataset.metainfo
    frames = []
    model.eval()
    with torch.no_grad():
        for i in tqdm(range(len(dataset)), desc=f'test {camera}', unit='img', file=sys.stderr):
            data = pseudo_collate([dataset[i]])
            outputs = model.test_step(data)
            evaluator.process(data_samples=outputs, data_batch=data)
            info = dataset.get_data_info(i)
            ann = info['eval_ann_info']
            inst = outputs[0].pred_instances_3d
            frames.append(dict(
                img_path=info['images']['CAM2']['img_path'],
                cam2img=np.asarray(info['images']['CAM2']['cam2img'], dtype=np.float64),
                pred_boxes=inst.bboxes_3d.tensor.numpy()[:, :7],
                pred_scores=inst.scores_3d.numpy(), pred_labels=inst.labels_3d.numpy(),
                gt_boxes=ann['gt_bboxes_3d'].tensor.numpy()[:, :7],
                gt_labels=np.asarray(ann['gt_labels_3d']),
                gt_bboxes=np.asarray(ann['gt_bboxes']).reshape(-1, 4)))
    metrics = evaluator.evaluate(len(dataset))
    return metrics, frames


def gravity_centres(boxes: np.ndarray) -> np.ndarray:
    """(N, 3) gravity centres of (N, 7) bottom-centre camera boxes (y points down)."""
    return boxes[:, :3] - np.array([0.0, 0.5, 0.0]) * boxes[:, 4:5]


def matched_car_pairs(frames: List[dict], car: int, score_thr: float):
    """Yield ``(frame, pred_box, gt_box, gt_bbox_2d)`` for true cars matched one-to-one to
    predicted cars (score >= ``score_thr``) in the image: by descending score, each prediction
    takes the unmatched true car whose projected centre is nearest to its own, if nearer than
    half that car's 2D box diagonal. Image-space matching keeps cars whose depth is badly
    wrong."""
    from mono3d_plugins.apis.visualization import project
    for f in frames:
        gt_sel = f['gt_labels'] == car
        pred_sel = (f['pred_labels'] == car) & (f['pred_scores'] >= score_thr)
        gt, pred = f['gt_boxes'][gt_sel], f['pred_boxes'][pred_sel]
        if not len(gt) or not len(pred):
            continue
        gt_uv, _ = project(gravity_centres(gt), f['cam2img'])
        pred_uv, _ = project(gravity_centres(pred), f['cam2img'])
        boxes2d = f['gt_bboxes'][gt_sel]
        radius = 0.5 * np.hypot(boxes2d[:, 2] - boxes2d[:, 0], boxes2d[:, 3] - boxes2d[:, 1])
        taken = np.zeros(len(gt), dtype=bool)
        for p in np.argsort(-f['pred_scores'][pred_sel], kind='stable'):
            dist = np.linalg.norm(gt_uv - pred_uv[p], axis=1)
            dist[taken] = np.inf
            g = int(dist.argmin())
            if dist[g] < radius[g]:
                taken[g] = True
                yield f, pred[p], gt[g], boxes2d[g]


def match_cars(frames: List[dict], car: int, score_thr: float) -> np.ndarray:
    """``(z_gt, z_pred)`` (gravity-centre depths) of the cars :func:`matched_car_pairs`
    matches."""
    rows = [(gravity_centres(gt[None])[0, 2], gravity_centres(pred[None])[0, 2])
            for _, pred, gt, _ in matched_car_pairs(frames, car, score_thr)]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 2)


def depth_summary(zz: np.ndarray) -> dict:
    if not len(zz):
        return dict(matched=0, median_ratio=None, mean_abs_rel=None)
    return dict(matched=int(len(zz)), median_ratio=float(np.median(zz[:, 1] / zz[:, 0])),
                mean_abs_rel=float(np.mean(np.abs(zz[:, 1] - zz[:, 0]) / zz[:, 0])))


# -------------------------------------------------------------------------- pictures
def draw_pictures(config, checkpoint: Path, frames: Dict[str, List[dict]],
                  pictures_dir: Path, args) -> Dict[str, List[dict]]:
    """Boxes and BEV of the first ``args.pictures`` held-out frames of each camera, drawn by
    :class:`~mono3d_plugins.apis.Mono3DInferencer` from the saved checkpoint."""
    from mono3d_plugins.apis import Mono3DInferencer
    inferencer = Mono3DInferencer(config, str(checkpoint), score_thr=args.score_thr)
    written = {}
    for camera, camera_frames in frames.items():
        chosen = camera_frames[:args.pictures]
        result = inferencer([f['img_path'] for f in chosen], [f['cam2img'] for f in chosen],
                            out_dir=str(pictures_dir / camera),
                            gt_boxes=[f['gt_boxes'] for f in chosen],
                            titles=[f'{camera}: {Path(f["img_path"]).name} (green dashed: '
                                    'ground truth)' for f in chosen])
        written[camera] = result['visualization']
    return written


def plot_depth(pairs: Dict[str, np.ndarray], path: Path, focal: Dict[str, float]) -> None:
    """Predicted vs true depth of the matched cars, one colour per camera."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 5))
    top = 5.0
    for camera, zz in pairs.items():
        if len(zz):
            ax.scatter(zz[:, 0], zz[:, 1], s=10, alpha=0.6,
                       label=f'{camera} (f = {focal[camera]:.0f} px, n = {len(zz)})')
            top = max(top, zz.max())
    ax.plot([0, top], [0, top], color='k', lw=0.8, label='z_pred = z_gt')
    ax.set_xlabel('true depth z_gt (m)')
    ax.set_ylabel('predicted depth z_pred (m)')
    ax.set_title('matched cars on held-out frames')
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_losses(losses: List[float], path: Path, iters_per_epoch: int) -> None:
    """The training loss per iteration and its 25-iteration moving mean."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    ax.plot(losses, color='0.7', lw=0.6, label='loss')
    if len(losses) >= 25:
        ax.plot(np.arange(24, len(losses)), np.convolve(losses, np.ones(25) / 25, 'valid'),
                color='C0', label='25-iteration mean')
    for e in range(iters_per_epoch, len(losses), iters_per_epoch):
        ax.axvline(e, color='0.85', lw=0.6)
    ax.set_xlabel('iteration')
    ax.set_ylabel('training loss')
    ax.set_yscale('log')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# ---------------------------------------------------------------------------- report
def camera_results(metrics: dict, zz: np.ndarray, camera: str) -> dict:
    ap = {cls: {kind: metrics.get(AP_KEY.format(cls=cls, kind=kind))
                for kind in ('2D', 'BEV', '3D')} for cls in CLASSES}
    centre = {k: metrics.get(f'CameraGroup/{camera}/{k}') for k in CENTRE_METRICS}
    return dict(ap40_moderate=ap, centre_distance=centre, car_depth=depth_summary(zz),
                car_depth_pairs=zz.round(3).tolist())


def fmt(value, spec='.2f') -> str:
    return '-' if value is None else format(value, spec)


def ratio(depth: dict) -> str:
    if depth['median_ratio'] is None:
        return '(no car matched) x'
    return f'{depth["median_ratio"]:.2f}x'


def write_report(work_dir: Path, report: dict) -> str:
    cams = report['cameras']
    train, unseen = cams[TRAIN_CAMERA], cams[UNSEEN_CAMERA]
    t_car, u_car = train['ap40_moderate']['Car'], unseen['ap40_moderate']['Car']
    t_d, u_d = train['car_depth'], unseen['car_depth']
    setup = report['setup']
    met_ap = t_car['2D'] is not None and t_car['2D'] >= TARGET_AP
    met_ratio = (t_d['median_ratio'] is not None and
                 TARGET_RATIO[0] <= t_d['median_ratio'] <= TARGET_RATIO[1])
    lines = [
        '# mono3d_plugins quickstart report', '',
        f'{setup["model_description"]}, trained for {report["times"]["train_s"] / 60:.1f} min '
        f'({setup["iterations"]} iterations) on a 2-core CPU, reaches Car 2D AP40 (moderate) '
        f'{fmt(t_car["2D"], ".1f")} on held-out frames of its training camera, with matched '
        f'cars at a median {ratio(t_d)} their true depth, and {fmt(u_car["2D"], ".1f")} / '
        f'{ratio(u_d)} on a camera it never saw (same mount, f = {setup["unseen_focal"]:.0f} '
        'px instead of 721.5 px): in the pictures below, green boxes are the ground truth and '
        'coloured boxes its detections.', '']
    if not (met_ap and met_ratio):
        lines += [f'Below the targets (Car 2D AP40 >= {TARGET_AP:.0f}, depth ratio '
                  f'{TARGET_RATIO[0]}-{TARGET_RATIO[1]}): the training loss fell from '
                  f'{report["loss"]["first_25"]:.2f} (first 25 iterations) to '
                  f'{report["loss"]["last_25"]:.2f} (last 25)' + (
                      ' and is still falling at the end (the 25 before: '
                      f'{report["loss"]["previous_25"]:.2f}; see the training loss below): the '
                      'model is under-trained at this budget; `--epochs` trains longer.'
                      if report['loss']['last_25'] < report['loss']['previous_25'] else
                      ', and has levelled off (the 25 before: '
                      f'{report["loss"]["previous_25"]:.2f}): the schedule or the model size '
                      'limits it (`--lr`, `--input-width`).'), '']
    lines += ['## Numbers (held-out frames)', '',
              '| camera | f (px) | Car 2D AP40 | Car BEV AP40 | Car 3D AP40 | matched cars | '
              'median z_pred/z_gt | mean abs-rel | mAP | mATE (m) | mASE | mAOE |',
              '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for camera, res in cams.items():
        car, d, c = res['ap40_moderate']['Car'], res['car_depth'], res['centre_distance']
        lines.append(
            f'| {camera} ({"training" if camera == TRAIN_CAMERA else "never seen"}) | '
            f'{setup["focal"][camera]:.1f} | {fmt(car["2D"])} | {fmt(car["BEV"])} | '
            f'{fmt(car["3D"])} | {d["matched"]} | {fmt(d["median_ratio"], ".3f")} | '
            f'{fmt(d["mean_abs_rel"], ".3f")} | {fmt(c["mAP"], ".3f")} | '
            f'{fmt(c["mATE"], ".3f")} | {fmt(c["mASE"], ".3f")} | {fmt(c["mAOE"], ".3f")} |')
    lines += ['', 'AP40 at KITTI moderate difficulty (`KittiMetric`, IoU 0.7 for cars; the 2D '
              'boxes are the projected 3D boxes); matched cars: predicted cars (score >= '
              f'{setup["score_thr"]}) matched one-to-one to true cars in the image (nearest '
              'projected centre within half the 2D box diagonal); mAP / mATE / mASE / mAOE: '
              '`CameraGroupMetric` (nuScenes definitions, mean over classes).', '',
              'Other classes, AP40 2D / BEV / 3D (moderate):', '']
    for camera, res in cams.items():
        cells = ', '.join(f'{cls} {fmt(v["2D"], ".1f")} / {fmt(v["BEV"], ".1f")} / '
                          f'{fmt(v["3D"], ".1f")}' for cls, v in res['ap40_moderate'].items()
                          if cls != 'Car')
        lines.append(f'- {camera}: {cells}')
    lines += ['', f'Targets on the training camera: Car 2D AP40 (moderate) >= {TARGET_AP:.0f}: '
              f'{"met" if met_ap else "not met"}; median depth ratio of matched cars in '
              f'{TARGET_RATIO[0]}-{TARGET_RATIO[1]}: {"met" if met_ratio else "not met"}.', '']
    lines += ['## Pictures', '']
    for camera, shots in report['pictures'].items():
        lines.append(f'### {camera} camera ({"training" if camera == TRAIN_CAMERA else "unseen"}'
                     f', f = {setup["focal"][camera]:.1f} px)')
        lines.append('')
        for shot in shots:
            lines.append(f'![{camera} boxes]({shot["image"]})')
            lines.append('')
            lines.append(f'![{camera} bird\'s-eye view]({shot["bev"]})')
            lines.append('')
    lines += ['### Depth over distance', '', '![predicted vs true depth](pictures/depth.png)', '',
              '### Training loss', '', '![training loss](pictures/loss.png)', '']
    lines += ['## Setup', '',
              f'- config: `{setup["config"]}`; seed {setup["seed"]}; {setup["frames"]} training '
              f'frames, {setup["epochs"]} epochs = {setup["iterations"]} iterations of batch '
              f'{setup["batch_size"]}; input {setup["input_size"][0]} x '
              f'{setup["input_size"][1]}; lr {setup["lr"]}; {setup["threads"]} torch threads',
              f'- held-out: {setup["val_frames"]} frames of other scenes, seen by both cameras',
              '- wall time: ' + ', '.join(f'{k[:-2]} {v:.0f} s' for k, v in
                                           report['times'].items()),
              f'- load average before / after: {setup["load_before"]} / {setup["load_after"]}',
              f'- checkpoint: `{setup["checkpoint"]}`', '']
    text = '\n'.join(lines)
    (work_dir / 'report.md').write_text(text)
    (work_dir / 'report.json').write_text(json.dumps(report, indent=1))
    return text


def main(argv: Optional[List[str]] = None) -> dict:
    args = build_parser().parse_args(argv)
    for name in ('frames', 'val_frames', 'epochs', 'threads'):
        if getattr(args, name) < 1:
            build_parser().error(f'--{name.replace("_", "-")} must be >= 1')
    if not WORLD['distance'][0] < args.max_distance < float('inf'):
        build_parser().error(f'--max-distance must be a number above {WORLD["distance"][0]}')
    from mono3d_plugins.cli.mm_tools import package_config
    from mono3d_plugins.synthetic import PRESETS

    work_dir = args.work_dir.resolve()
    pictures_dir = work_dir / 'pictures'
    work_dir.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()
    times, start_all = {}, time.perf_counter()

    def step(name: str, start: float) -> None:
        times[f'{name}_s'] = time.perf_counter() - start
        say(f'{name}: {times[name + "_s"]:.1f} s')

    start = time.perf_counter()
    roots = prepare_data(work_dir / 'data', args)
    step('data', start)

    import mono3d_plugins  # noqa: F401  (registers the plugins)
    cfg = load_config(args, roots['train'])
    config_path = package_config(MODELS[args.model][0])
    start = time.perf_counter()
    say(f'training {MODELS[args.model][1]} ({config_path.name}), {args.epochs} epochs on '
        f'{args.frames} frames')
    model, checkpoint, progress = train(cfg, args, work_dir / 'train')
    step('train', start)

    start = time.perf_counter()
    results, frames, pairs = {}, {}, {}
    car = CLASSES.index('Car')
    for camera in (TRAIN_CAMERA, UNSEEN_CAMERA):
        metrics, frames[camera] = evaluate_camera(model, cfg, roots['test'], camera)
        pairs[camera] = match_cars(frames[camera], car, args.score_thr)
        results[camera] = camera_results(metrics, pairs[camera], camera)
    step('evaluate', start)

    start = time.perf_counter()
    if pictures_dir.exists():
        shutil.rmtree(pictures_dir)
    shots = draw_pictures(cfg, checkpoint, frames, pictures_dir, args)
    focal = {TRAIN_CAMERA: PRESETS[TRAIN_CAMERA].fx, UNSEEN_CAMERA: args.unseen_focal}
    plot_depth(pairs, pictures_dir / 'depth.png', focal)
    iters_per_epoch = max(1, len(progress.losses) // args.epochs)
    plot_losses(progress.losses, pictures_dir / 'loss.png', iters_per_epoch)
    step('pictures', start)
    times['total_s'] = time.perf_counter() - start_all

    resize = [t for t in cfg.test_dataloader.dataset.pipeline if 'img_scale' in t][0]
    losses = progress.losses
    report = dict(
        setup=dict(model=args.model, model_description=MODELS[args.model][1],
                   config=f'configs/{MODELS[args.model][0]}', seed=args.seed,
                   frames=args.frames, val_frames=args.val_frames, epochs=args.epochs,
                   iterations=len(losses), batch_size=cfg.train_dataloader.batch_size,
                   input_size=list(resize['img_scale']), lr=cfg.optim_wrapper.optimizer.lr,
                   threads=args.threads, unseen_focal=args.unseen_focal, focal=focal,
                   score_thr=args.score_thr, checkpoint=str(checkpoint.relative_to(work_dir)),
                   load_before=[round(v, 2) for v in load_before],
                   load_after=[round(v, 2) for v in os.getloadavg()]),
        times={k: round(v, 1) for k, v in times.items()},
        loss=dict(first_25=float(np.mean(losses[:25])),
                  previous_25=float(np.mean(losses[-50:-25] or losses[:1])),
                  last_25=float(np.mean(losses[-25:]))),
        cameras=results,
        pictures={cam: [{k: str(Path(v).relative_to(work_dir)) for k, v in shot.items()}
                        for shot in shots_] for cam, shots_ in shots.items()})
    text = write_report(work_dir, report)
    if args.copy_report_to is not None:
        target = args.copy_report_to.resolve()
        target.mkdir(parents=True, exist_ok=True)
        for name in ('report.md', 'report.json'):
            shutil.copy2(work_dir / name, target / name)
        shutil.rmtree(target / 'pictures', ignore_errors=True)
        shutil.copytree(pictures_dir, target / 'pictures',
                        ignore=shutil.ignore_patterns('*.json'))
    print('\n' + text.split('\n## Pictures')[0])
    say(f'total {times["total_s"]:.0f} s; report: {work_dir / "report.md"}')
    return report


if __name__ == '__main__':
    main()
