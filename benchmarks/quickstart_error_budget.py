"""What limits the quickstart model's Car 2D AP40: an error budget of its matched cars.

KittiMetric's 2D AP for this model compares the *projected predicted 3D box* with the true 2D
box at IoU 0.7, so every 3D parameter enters it. For each true car matched in the image to a
predicted car (the quickstart's ``matched_car_pairs`` rule: score >= 0.3, nearest projected centre
within half the 2D box diagonal), this script computes the 2D IoU of the projected predicted
box with the true 2D box, then the same IoU with one group of parameters replaced by its
true value (yaw; dimensions; depth; the x / y position; the whole centre). The group whose
replacement lifts the share of cars at IoU >= 0.7 the most is what limits AP at IoU 0.7. It
also reports the median errors: yaw modulo pi (the synthetic world's cars are boxes whose
front and back look the same, so only yaw mod pi is visible; a yaw that does not depend on the
image gives a uniform error on [0, pi/2], median pi/4 = 0.785 rad), relative depth and
relative dimensions.

    python benchmarks/quickstart_error_budget.py WORK CHECKPOINT --results benchmarks/results/NAME

``WORK`` is a ``benchmarks/quickstart_learning_curve.py`` work folder (``train/`` and
``test/`` worlds of the quickstart); the frames scored are the 20 held-out ones and the first
``--train-frames`` training frames (to tell learning from generalisation).
"""
import argparse
import pickle
from pathlib import Path

import numpy as np
from _results import command_line, write_results

KEYS = ('predicted', 'true yaw', 'true dimensions', 'true depth', 'true x, y', 'true centre')
REPLACED = {'true yaw': [6], 'true dimensions': [3, 4, 5], 'true depth': [2],
            'true x, y': [0, 1], 'true centre': [0, 1, 2]}


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('work', type=Path, help='learning-curve work folder (train/, test/)')
    parser.add_argument('checkpoint', type=Path, help='checkpoint of the quickstart config')
    parser.add_argument('--train-frames', type=int, default=80,
                        help='training frames scored as well (default 80)')
    parser.add_argument('--score-thr', type=float, default=0.3, help='matching score (0.3)')
    parser.add_argument('--input-width', type=int, default=None,
                        help="the checkpoint's input width, when not the config's (320)")
    parser.add_argument('--model', default='ipd3d',
                        help="the checkpoint's quickstart --model (default ipd3d)")
    parser.add_argument('--results', type=Path, required=True,
                        help='write RESULTS.json and RESULTS.md')
    return parser.parse_args(argv)


def projected_box(box: np.ndarray, cam2img: np.ndarray, image_hw) -> np.ndarray:
    """``[x1, y1, x2, y2]`` of the 8 projected corners of one (7,) bottom-centre camera box,
    clipped to the image as KittiMetric clips its 2D boxes."""
    import torch
    from mmdet3d.structures import CameraInstance3DBoxes, points_cam2img
    corners = CameraInstance3DBoxes(torch.tensor(box[None], dtype=torch.float32)).corners[0]
    uv = points_cam2img(corners, torch.tensor(cam2img, dtype=torch.float32)).numpy()
    (x1, y1), (x2, y2) = uv.min(0), uv.max(0)
    return np.array([max(x1, 0), max(y1, 0), min(x2, image_hw[1]), min(y2, image_hw[0])])


def iou_2d(a: np.ndarray, b: np.ndarray) -> float:
    inter = (max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
             * max(0.0, min(a[3], b[3]) - max(a[1], b[1])))
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def error_budget(frames, car: int, score_thr: float, image_hw) -> dict:
    """Share of matched cars at IoU >= 0.7 and median IoU, as predicted and with each group of
    :data:`REPLACED` set to the truth; median yaw (mod pi), depth and dimension errors."""
    ious = {key: [] for key in KEYS}
    yaw_err, depth_err, dims_err = [], [], []
    n_true = int(sum((f['gt_labels'] == car).sum() for f in frames))
    from mono3d_plugins.cli.quickstart import matched_car_pairs
    for frame, pred, gt, gt_2d in matched_car_pairs(frames, car, score_thr):
        cam2img = frame['cam2img']
        ious['predicted'].append(iou_2d(projected_box(pred, cam2img, image_hw), gt_2d))
        for key, idx in REPLACED.items():
            box = pred.copy()
            box[idx] = gt[idx]
            ious[key].append(iou_2d(projected_box(box, cam2img, image_hw), gt_2d))
        yaw_err.append(abs((pred[6] - gt[6] + np.pi / 2) % np.pi - np.pi / 2))
        depth_err.append(abs(pred[2] - gt[2]) / gt[2])
        dims_err.append(float(np.mean(np.abs(pred[3:6] - gt[3:6]) / gt[3:6])))
    return dict(
        true_cars=n_true, matched=len(yaw_err),
        iou={key: dict(share_at_0p7=float(np.mean(np.asarray(v) >= 0.7)),
                       median=float(np.median(v))) for key, v in ious.items()},
        median_yaw_err_mod_pi=float(np.median(yaw_err)),
        yaw_err_mod_pi_histogram=np.histogram(yaw_err, bins=6, range=(0, np.pi / 2))[0].tolist(),
        median_depth_abs_rel=float(np.median(depth_err)),
        median_dims_abs_rel=float(np.median(dims_err)))


def main(argv=None):
    args = parse_args(argv)
    import torch
    from mmdet3d.registry import MODELS
    from mmdet3d.utils import register_all_modules

    from mono3d_plugins.cli import quickstart as qs
    from mono3d_plugins.synthetic import PRESETS
    register_all_modules(init_default_scope=True)
    width = [] if args.input_width is None else ['--input-width', str(args.input_width)]
    cfg = qs.load_config(
        qs.build_parser().parse_args(['--threads', '1', '--model', args.model, *width]),
        args.work / 'train')
    model = MODELS.build(cfg.model)
    state = torch.load(args.checkpoint, map_location='cpu', weights_only=False)
    model.load_state_dict(state['state_dict'])
    # the first training frames, seen as a held-out split: a folder of links
    seen = args.work / 'train_as_test'
    seen.mkdir(exist_ok=True)
    with open(args.work / 'train' / 'kitti_infos_train.pkl', 'rb') as f:
        infos = pickle.load(f)
    infos['data_list'] = infos['data_list'][:args.train_frames]
    with open(seen / 'kitti_infos_val.pkl', 'wb') as f:
        pickle.dump(infos, f)
    for name in ('images', 'depth'):
        if not (seen / name).exists():
            (seen / name).symlink_to((args.work / 'train' / name).resolve())
    camera = PRESETS['kitti']
    car = qs.CLASSES.index('Car')
    results = {}
    for split, root in (('held-out', args.work / 'test'), ('training', seen)):
        metrics, frames = qs.evaluate_camera(model, cfg, root, 'kitti')
        results[split] = dict(
            frames=len(frames), car_2d_ap40=metrics.get(qs.AP_KEY.format(cls='Car', kind='2D')),
            **error_budget(frames, car, args.score_thr, (camera.height, camera.width)))
    command = command_line(__file__, argv)
    lines = ['# Quickstart model: what limits its Car 2D AP40', '',
             f'Checkpoint `{args.checkpoint.name}` of `{args.work}`; matched cars: score >= '
             f'{args.score_thr}, matched in the image. Cells: share of matched cars whose '
             'projected box reaches IoU >= 0.7 with the true 2D box (median IoU), as predicted '
             'and with one group of parameters set to the truth.', '',
             '| split | frames | Car 2D AP40 | true cars | matched | ' + ' | '.join(KEYS)
             + ' | median yaw err mod pi (rad) | yaw err mod pi, 6 bins over [0, pi/2] '
             '| median depth abs-rel | median dims abs-rel |',
             '|---' * (9 + len(KEYS)) + '|']
    for split, r in results.items():
        cells = [f'{r["iou"][k]["share_at_0p7"]:.2f} ({r["iou"][k]["median"]:.2f})'
                 for k in KEYS]
        lines.append(f'| {split} | {r["frames"]} | {r["car_2d_ap40"]:.1f} | {r["true_cars"]} | '
                     f'{r["matched"]} | ' + ' | '.join(cells)
                     + f' | {r["median_yaw_err_mod_pi"]:.2f} | {r["yaw_err_mod_pi_histogram"]} | '
                     f'{r["median_depth_abs_rel"]:.3f} | {r["median_dims_abs_rel"]:.3f} |')
    lines += ['', f'Command: `{command}`']
    write_results(args.results, dict(command=command, results=results), '\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
