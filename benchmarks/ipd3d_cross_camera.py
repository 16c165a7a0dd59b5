"""IPD3D's core claim, measured on the synthetic world: intrinsic bias and its removal.

Train a SMOKE-style baseline and the same model with IPD (Phi = 1000 px, at the feature level
with ``IPDNeck`` or at the image level with ``VirtualCameraTransform``) on images of one
camera (``nus_front``, f = 1266 px), same seed, same budget, each with mmdet3d's own
``tools/train.py``; then test them on that camera and on unseen ones (``nus_rear``,
f = 809 px; ``kitti``, f = 721 px). Geometry predicts (IPD3D paper, III.B.1) that the
baseline's depth on a camera of focal f' is biased by about f_train / f' (objects look
smaller, so they are placed farther), and that IPD removes most of that bias. A second pair,
the baseline and the feature-level IPD trained on the front AND rear cameras (same number of
iterations), is the paper's multi-camera setting (Table III): one network, two focal lengths.

Per test camera it reports two depth measurements and the detection metrics:

- probe: for every fully visible ground-truth object (not occluded, not truncated), the
  depth the head regresses at the object's own heatmap cell, where training supervises it
  (:func:`depth_at_centres`), whether or not the object is detected: the depth branch's bias.
  An object whose centre falls off a method's feature map (image-level IPD zooms the image,
  so its borders differ) has no probe value for it; every method is scored on the objects
  that all methods of the run probe, per test camera (:func:`common_objects`; the counts
  before intersecting are reported too), up to ``--probe-max-depth`` and over all depths;
- matched: ground-truth objects matched to a prediction (score >= ``--score-thr``) in the
  *image* (nearest projected centre within half the 2D box diagonal; image-space matching
  keeps objects whose depth is badly wrong, which 3D matching would drop);
- for both: the median depth ratio z_pred / z_gt, the mean |dz| and the mean abs-rel
  |dz| / z (the probe's of objects up to ``--probe-max-depth``); and from
  :class:`mono3d_plugins.evaluation.CameraGroupMetric` (nuScenes definitions): mAP and ATE.

Every method is trained once per ``--seeds`` training seed on the same data (generated with
``--data-seed``). Writes ``results.json`` (every probe and matched pair, with its object id),
``results.md`` and ``depth_error_vs_distance_seed<S>.png`` (probe on the common objects,
signed error per 5 m bin) into ``--out``, and copies the json / markdown to ``--results``
when given. Trained checkpoints are kept: a second call with the same ``--out`` only
evaluates.

    python benchmarks/ipd3d_cross_camera.py --out work_dirs/ipd3d_cross_camera --seeds 0 1
"""
import argparse
import os
import shutil
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from _results import command_line
from synthetic_eval import (
    depth_matches,
    depth_summary,
    fmt,
    group_metrics,
    predict_samples,
    train_config,
    write_run_results,
)

TRAIN_CAMERA = 'nus_front'
#: cameras of the training scenes: the one-camera methods use the first, the others both
TRAIN_CAMERAS = (TRAIN_CAMERA, 'nus_rear')
TEST_CAMERAS = ('nus_front', 'nus_rear', 'kitti')
#: method -> (config, image-level IPD in the test pipeline, training cameras)
METHODS = {
    'baseline (SMOKE)': ('IPD3D/smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py', False,
                         (TRAIN_CAMERA, )),
    'IPD feature level': ('IPD3D/ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py', False,
                          (TRAIN_CAMERA, )),
    'IPD image level': ('IPD3D/smoke-vcam_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py', True,
                        (TRAIN_CAMERA, )),
    'baseline (SMOKE), front + rear': (
        'IPD3D/smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py', False,
        TRAIN_CAMERAS),
    'IPD feature level, front + rear': (
        'IPD3D/ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d.py', False,
        TRAIN_CAMERAS),
}


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=Path('work_dirs/ipd3d_cross_camera'))
    parser.add_argument('--train-frames', type=int, default=600)
    parser.add_argument('--test-frames', type=int, default=60)
    parser.add_argument('--epochs', type=int, default=6,
                        help='epochs of the one-camera trainings (two cameras: half)')
    parser.add_argument('--seeds', type=int, nargs='+', default=[0],
                        help='training seeds (every method is trained once per seed)')
    parser.add_argument('--data-seed', type=int, default=0,
                        help='seed of the synthetic scenes (test scenes: data seed + 1000)')
    parser.add_argument('--scale', type=float, default=0.2,
                        help='network input = scale x camera image size (same for all cameras)')
    parser.add_argument('--score-thr', type=float, default=0.3)
    parser.add_argument('--probe-max-depth', type=float, default=34.0,
                        help='summarise the probe over objects up to this depth (m): the world '
                             'places objects at 5-60 m, and beyond 60 / 1.76 = 34 m the unseen '
                             'cameras show objects smaller than any training object')
    parser.add_argument('--jobs', type=int, default=1,
                        help='trainings run at once (each on max(1, 2 // jobs) threads)')
    parser.add_argument('--methods', nargs='+', choices=list(METHODS), default=list(METHODS))
    parser.add_argument('--checkpoint-interval', type=int, default=None,
                        help='also keep checkpoints every N epochs (to follow the training)')
    parser.add_argument('--results', type=Path, default=None,
                        help='also write the results to <stem>.json / <stem>.md, e.g. '
                        'benchmarks/results/ipd3d_cross_camera')
    return parser.parse_args(argv)


def input_size(camera: str, scale: float):
    """AffineResize output (W, H) for a camera: one pixel scale for every camera, so that the
    network-pixel focal lengths keep the ratio of the cameras' real ones."""
    from mono3d_plugins.synthetic import PRESETS
    spec = PRESETS[camera]
    return int(round(spec.width * scale / 4)) * 4, int(round(spec.height * scale / 4)) * 4


def prepare_data(out: Path, args) -> dict:
    """Train data (the front and rear cameras of the same scenes) and test data (all test
    cameras, other scenes)."""
    from mono3d_plugins import synthetic
    roots = dict(train=out / 'data_train', test=out / 'data_test')
    if not all((roots['train'] / f'{c}_infos_train.pkl').is_file() for c in TRAIN_CAMERAS):
        synthetic.generate(roots['train'], frames=args.train_frames, val_frames=4,
                           cameras=TRAIN_CAMERAS, seed=args.data_seed)
    if not all((roots['test'] / f'{c}_infos_val.pkl').is_file() for c in TEST_CAMERAS):
        synthetic.generate(roots['test'], frames=1, val_frames=args.test_frames,
                           cameras=TEST_CAMERAS, seed=args.data_seed + 1000)
    return roots


def train_resize_keys(cfg) -> list:
    """Config keys of the ``img_scale`` of the AffineResize of every training dataset."""
    dataset = cfg.train_dataloader.dataset
    prefixes, datasets = ((['train_dataloader.dataset'], [dataset]) if 'datasets' not in dataset
                          else ([f'train_dataloader.dataset.datasets.{i}'
                                 for i in range(len(dataset.datasets))], dataset.datasets))
    return [f'{prefix}.pipeline.{i}.img_scale' for prefix, d in zip(prefixes, datasets)
            for i, t in enumerate(d.pipeline) if t['type'] == 'AffineResize']


def train(config: Path, work_dir: Path, data_root: Path, resize_keys: list, cameras: tuple,
          seed: int, args) -> Path:
    """Train on ``cameras`` for the same number of iterations whatever their count: with
    ``n`` cameras (n times the images) ``args.epochs // n`` epochs."""
    size = input_size(TRAIN_CAMERA, args.scale)  # front and rear are both 1600 x 900
    options = [f'{key}=({size[0]},{size[1]})' for key in resize_keys]
    if args.checkpoint_interval:
        options.append(f'default_hooks.checkpoint.interval={args.checkpoint_interval}')
    return train_config(config, work_dir, data_root, max(1, args.epochs // len(cameras)),
                        seed, options, threads=max(1, 2 // args.jobs))


def camera_dataset(cfg, data_root: Path, camera: str, image_level: bool, args):
    """One test camera's val set, resized to the common pixel scale (IPD: image level)."""
    from mmdet3d.registry import DATASETS
    size = input_size(camera, args.scale)
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                *([cfg.virtual_camera] if image_level else []),
                dict(type='AffineResize', img_scale=size, down_ratio=4),
                dict(type='Pack3DDetInputs', keys=['img'])]
    return DATASETS.build(dict(
        type='KittiMono3DDataset', data_root=str(data_root), ann_file=f'{camera}_infos_val.pkl',
        data_prefix=dict(img=f'images/{camera}'), pipeline=pipeline, test_mode=True,
        modality=dict(use_lidar=False, use_camera=True), box_type_3d='Camera',
        metainfo=dict(classes=list(cfg.class_names))))


def depth_at_centres(model, dataset) -> np.ndarray:
    """``(sample, object, z_gt, z_pred)`` rows (N, 4) of every fully visible ground-truth
    object, with ``z_pred`` the depth the head regresses at the object's own heatmap cell
    (SMOKE's depth channel 0 at the integer feature-map position of the projected 3D centre,
    decoded by the head's coder); ``sample`` / ``object`` are the dataset index and the index
    among the sample's ground truth, the object's id for :func:`common_objects`.

    This reads the depth regression where training supervised it, whether or not the object
    is detected, so it measures the intrinsic bias of the depth branch alone. The position
    is ``trans_mat @ project(cam2img, centre)`` with the ``cam2img`` the head decodes with:
    the real camera for the baseline, the virtual one set by ``VirtualCameraTransform`` or
    by the ``IPDNeck`` for IPD (depth is the same in both cameras, Eq. 1). Objects whose
    cell falls off the feature map have no row.
    """
    import torch
    from mmengine.dataset import pseudo_collate
    from synthetic_eval import project

    rows = []
    model.eval()
    with torch.no_grad():
        for i in range(len(dataset)):
            ann = dataset.get_data_info(i)['eval_ann_info']
            visible = np.flatnonzero((np.asarray(ann['occluded']) == 0)
                                     & (np.asarray(ann['truncated']) == 0))
            if not len(visible):
                continue
            batch = model.data_preprocessor(pseudo_collate([dataset[i]]), training=False)
            samples = batch['data_samples']
            if getattr(model, 'with_ipd_neck', False):
                feats, samples = model.head_inputs(batch['inputs'], samples)
            else:
                feats = model.extract_feat(batch['inputs'])
            bbox_pred = model.bbox_head(feats)[1][0][0]  # (C, H, W) of the only level
            meta = samples[0].metainfo
            centres = ann['gt_bboxes_3d'].gravity_center.numpy()[visible]
            uv = project(centres, meta['cam2img'])
            cells = np.concatenate([uv, np.ones((len(uv), 1))], 1) @ np.asarray(
                meta['trans_mat'], dtype=np.float64).T
            cells = np.floor(cells[:, :2]).astype(int)
            height, width = bbox_pred.shape[-2:]
            inside = ((cells >= 0) & (cells < [width, height])).all(1)
            offsets = bbox_pred[0, cells[inside, 1], cells[inside, 0]]
            depth = model.bbox_head.bbox_coder._decode_depth(offsets).numpy()
            rows += [(i, g, z, d) for g, z, d in
                     zip(visible[inside].tolist(), centres[inside, 2].tolist(), depth.tolist())]
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def common_objects(probes) -> set:
    """The ``(sample, object)`` ids present in every one of ``probes`` (rows of
    :func:`depth_at_centres`): the one object set all methods are scored on."""
    sets = [set(map(tuple, np.asarray(rows)[:, :2].astype(int).tolist())) for rows in probes]
    return set.intersection(*sets) if sets else set()


def probe_on(rows, common: set, max_depth: float = float('inf')) -> np.ndarray:
    """``(z_gt, z_pred)`` pairs of the probe ``rows`` whose object is in ``common`` and whose
    ground-truth depth is at most ``max_depth``."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    keep = np.array([(int(a), int(b)) in common for a, b in rows[:, :2]], dtype=bool)
    keep &= rows[:, 2] <= max_depth
    return rows[keep][:, 2:]


def evaluate(config: Path, checkpoint: Path, data_root: Path, image_level: bool, args) -> dict:
    from mmdet3d.registry import MODELS
    from mmdet3d.utils import register_all_modules
    from mmengine.config import Config
    from mmengine.runner import load_checkpoint

    import mono3d_plugins  # noqa: F401  (registers the plugins)
    register_all_modules(init_default_scope=True)
    cfg = Config.fromfile(str(config))
    model = MODELS.build(cfg.model)
    load_checkpoint(model, str(checkpoint), map_location='cpu')
    per_camera = {}
    for camera in TEST_CAMERAS:
        dataset = camera_dataset(cfg, data_root, camera, image_level, args)
        samples = predict_samples(model, dataset)
        zz = depth_matches(samples, args.score_thr)
        group = group_metrics(samples, cfg.class_names)
        per_camera[camera] = dict(
            **depth_summary(zz), mAP=group.get('cam/mAP'), mATE=group.get('cam/mATE'),
            pairs=zz.tolist(), probe_rows=depth_at_centres(model, dataset).tolist())
    return per_camera


def score_probes(results: dict, max_depth: float) -> dict:
    """Per test camera, the common object set of all methods and seeds of ``results``
    (``{method: {seed: {camera: evaluate() result}}}``); adds to each camera's result the
    probe summaries on it: ``probe`` (up to ``max_depth``), ``probe_all`` (all depths) and
    ``probe_own_n`` (the method's own count before intersecting). Returns ``{camera: n}``."""
    counts = {}
    for camera in TEST_CAMERAS:
        runs = [per_seed[seed][camera] for per_seed in results.values() for seed in per_seed]
        common = common_objects([r['probe_rows'] for r in runs])
        counts[camera] = len(common)
        for r in runs:
            r['probe'] = depth_summary(probe_on(r['probe_rows'], common, max_depth))
            r['probe_all'] = depth_summary(probe_on(r['probe_rows'], common))
            r['probe_own_n'] = len(r['probe_rows'])
    return counts


def plot(results: dict, path: Path) -> None:
    """Probe's mean signed depth error on the common objects per 5 m ground-truth depth bin,
    one panel per method (``{method: {camera: result}}`` of one seed, after
    :func:`score_probes`)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cols = min(3, len(results))
    rows = -(-len(results) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.2 * rows), sharey=True,
                             squeeze=False)
    for ax in axes.flat[len(results):]:
        ax.set_visible(False)
    common = {camera: common_objects([per_camera[camera]['probe_rows']
                                      for per_camera in results.values()])
              for camera in TEST_CAMERAS}
    for ax, (method, per_camera) in zip(axes.flat, results.items()):
        for camera, res in per_camera.items():
            zz = probe_on(res['probe_rows'], common[camera])
            if len(zz) == 0:
                continue
            bins = np.arange(0, 65, 5.0)
            idx = np.digitize(zz[:, 0], bins)
            centers = [bins[i - 1] + 2.5 for i in np.unique(idx)]
            errs = [np.mean(zz[idx == i, 1] - zz[idx == i, 0]) for i in np.unique(idx)]
            ax.plot(centers, errs, marker='o', label=f'{camera} (n={len(zz)})')
        ax.axhline(0, color='k', lw=0.5)
        cameras = ' + '.join(METHODS[method][2])
        ax.set_title(f'{method}\n(trained on {cameras})', fontsize=10)
        ax.set_xlabel('ground-truth depth (m)')
        ax.legend(fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel('mean signed depth error z_pred - z_gt (m)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def table(results: dict, focal: dict) -> list:
    """Markdown rows: per method, seed and test camera, the probe on the common objects (up
    to the probe depth and over all depths), matched depth, mAP, ATE."""
    def depth_cells(r, count=True):
        return ((f'{r["matched"]} | ' if count else '') + f'{fmt(r["depth_ratio_median"])} | '
                f'{fmt(r["mean_depth_err"], ".2f")} | {fmt(r["mean_abs_rel"])}')

    lines = ['| method | seed | trained on | camera | f_train/f | own probe n | probe n | '
             'probe median z_pred/z_gt | probe mean abs err (m) | probe abs-rel | all-depth '
             'probe n | all-depth median z_pred/z_gt | all-depth mean abs err (m) | all-depth '
             'abs-rel | matched n | matched median z_pred/z_gt | matched mean abs err (m) | '
             'matched abs-rel | mAP | mATE (m) |',
             '|---|---|---|---|---|' + '---|' * 15]
    for method, per_seed in results.items():
        cameras = METHODS[method][2]
        for seed, per_camera in per_seed.items():
            for camera, r in per_camera.items():
                ratio = ('seen' if camera in cameras and len(cameras) > 1
                         else f'{focal[cameras[0]] / focal[camera]:.2f}')
                lines.append(
                    f'| {method} | {seed} | {" + ".join(cameras)} | {camera} | {ratio} | '
                    f'{r["probe_own_n"]} | {depth_cells(r["probe"])} | '
                    f'{depth_cells(r["probe_all"])} | {depth_cells(r)} | {fmt(r["mAP"])} | '
                    f'{fmt(r["mATE"])} |')
    return lines


def main(argv=None):
    args = parse_args(argv)
    from mmengine.config import Config

    from mono3d_plugins.cli.mm_tools import package_config
    from mono3d_plugins.synthetic import PRESETS
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    roots = prepare_data(out, args)
    configs = {method: package_config(METHODS[method][0]) for method in args.methods}
    # parsed here, not in the threads: mmengine's config parsing is not thread-safe
    resize = {method: train_resize_keys(Config.fromfile(str(config)))
              for method, config in configs.items()}
    runs = [(method, seed) for seed in args.seeds for method in configs]

    def run(run_key):
        method, seed = run_key
        t0 = time.perf_counter()
        checkpoint = train(configs[method], out / f'{configs[method].stem}_seed{seed}',
                           roots['train'], resize[method], METHODS[method][2], seed, args)
        return checkpoint, time.perf_counter() - t0

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        trained = dict(zip(runs, pool.map(run, runs)))
    times = {f'{method} seed {seed}': t for (method, seed), (_, t) in trained.items()}
    results = {method: {seed: evaluate(configs[method], trained[method, seed][0],
                                       roots['test'], METHODS[method][1], args)
                        for seed in args.seeds}
               for method in configs}
    counts = score_probes(results, args.probe_max_depth)
    focal = {c: PRESETS[c].fx for c in TEST_CAMERAS}
    seeds = ', '.join(map(str, args.seeds))
    lines = [f'# IPD3D cross-camera evidence (synthetic world, training seeds {seeds})', '',
             f'{args.train_frames} training scenes (data seed {args.data_seed}), {args.epochs} '
             f'epochs on one camera (two cameras: {args.epochs // 2} epochs, the same '
             f'iterations), input scale {args.scale}; tested on {args.test_frames} other scenes '
             'per camera. Geometry predicts a baseline depth ratio of about f_train / f_test. '
             'Probe: on the objects every method and seed probes (per camera: '
             + ', '.join(f'{c} {n}' for c, n in counts.items()) + '; "own probe n" is a '
             "method's count before intersecting), up to "
             f'{args.probe_max_depth:g} m and over all depths; matched: score >= '
             f'{args.score_thr}.', '', *table(results, focal), '',
             f'Command: `{command_line(__file__, argv)}` (trainings {args.jobs} at once, '
             f'{max(1, 2 // args.jobs)} thread(s) each).']
    text = write_run_results(out, args, lines, dict(common_objects=counts, runs=results),
                             times, start)
    for seed in args.seeds:
        plot({method: per_seed[seed] for method, per_seed in results.items()},
             out / f'depth_error_vs_distance_seed{seed}.png')
    if args.results is not None:
        args.results.parent.mkdir(parents=True, exist_ok=True)
        for suffix in ('.json', '.md'):
            shutil.copyfile(out / f'results{suffix}', f'{args.results}{suffix}')
    print(text)
    print(f'written: {out / "results.md"}, {out}/depth_error_vs_distance_seed*.png')


if __name__ == '__main__':
    os.environ.setdefault('OMP_NUM_THREADS', '2')
    main()
