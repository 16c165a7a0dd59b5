"""MonoVPR's two claims probed on the synthetic mesh world: HDCA (translation) and BIMR (shape).

The paper changes two heads of the BAAM-style network: translation from HDCA's hierarchical,
GDA-gated scene context instead of BAAM's 8 tokens of the top pyramid level, and the mesh
from BIMR's concept attention + bounded iterative offsets instead of a single-step template
deformation. The probe measures what those heads output, on ground-truth boxes (so the 2D
detector, the same in both, is factored out):

* baseline: ``hdca_head`` = BAAM-like bi-contextual attention (``context_levels=(-1,)``,
  ``context_pool=(2, 4)``, ``gda='none'``), ``bimr_head`` = single-step template deformation
  (``num_mha_layers=0``, ``with_offsets=False``): the shipped
  ``monovpr-baseline_*`` ablation;
* MonoVPR: HDCA (4 levels, GDA) + BIMR (T = 3, learnable fusion): the shipped main config.

Both are the heads of the CPU config (128-channel object features on a ResNet-18 +
64-channel FPN) on the *same frozen* pyramid features: on a 2-core CPU shared with other
jobs a backbone cannot be trained from scratch in the budget, so the backbone and FPN keep
their seeded random initialisation (the same weights for both methods), their features are
computed once, and only the 3D branches (object encoder, translation, rotation and shape
heads) train: the same seed, data, batches and number of steps (the 3D losses of Eq. 11 with
the paper's weights; AdamW at ``--lr``, x0.1 for the last 20 %), on the train images of a
seeded synthetic mesh world
(:func:`mono3d_plugins.synthetic.mesh_world.generate_mesh_world`) and evaluated on its val
images: translation error |dt| (m) overall and per distance (Table 5's S > 50 m, M 20-50 m,
L < 20 m), depth error |dz|, rotation error (deg, the official quaternion distance), the mean
vertex error of the mesh (cm) and its share of cars whose nearest basis model is the right
one; plus a reference that ignores the image (the training cars' mean translation and
circular-mean rotation, the template mesh), the level a head must beat to have learned
anything. The shape basis is the world's CAD models: ``M_s`` their mean, ``V`` their deviations
from it (as BAAM's basis of the 79 ApolloCar3D models). Boxes: the projected mesh's extent,
clipped to the image. Run for two seeds; writes ``benchmarks/results/monovpr_synthetic_probe
.{json,md}``.

    python benchmarks/monovpr_synthetic_probe.py
"""
import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

BASELINE = dict(hdca_head=dict(context_levels=(-1, ), context_pool=(2, 4), gda='none'),
                bimr_head=dict(num_mha_layers=0, with_offsets=False))
METHODS = {'baseline (BAAM-like heads)': BASELINE, 'MonoVPR (HDCA + BIMR)': {}}
REFERENCE = 'reference: no image (mean translation, mean rotation, template)'
CPU_CONFIG = 'MonoVPR/monovpr_r18-fpn_1xb2-cpu_synthetic-apollocar3d.py'
DISTANCE_BINS = (('S (> 50 m)', 50.0, math.inf), ('M (20-50 m)', 20.0, 50.0),
                 ('L (< 20 m)', 0.0, 20.0))
MEAN = np.array([123.675, 116.28, 103.53])
STD = np.array([58.395, 57.12, 57.375])


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=Path('benchmarks/results'))
    parser.add_argument('--train-images', type=int, default=120)
    parser.add_argument('--val-images', type=int, default=40)
    parser.add_argument('--width', type=int, default=256, help='image width (px)')
    parser.add_argument('--iters', type=int, default=400)
    parser.add_argument('--batch', type=int, default=4)
    parser.add_argument('--lr', type=float, default=1e-3)
    parser.add_argument('--seeds', type=int, nargs='+', default=(0, 1))
    parser.add_argument('--world-seed', type=int, default=0)
    return parser.parse_args(argv)


def make_world(root: str, args) -> dict:
    from mono3d_plugins.synthetic.mesh_world import generate_mesh_world
    world = generate_mesh_world(root, train=args.train_images, val=args.val_images,
                                seed=args.world_seed, width=args.width, progress=False)
    shapes = np.load(world['world_file'])
    models = shapes['model_vertices'].astype(np.float32)
    template = models.mean(0)
    basis = dict(template=template, basis=models - template, faces=shapes['faces'],
                 model_vertices=models, car_ids=shapes['car_ids'])
    cam = world['camera']
    cam2img = np.array([[cam['fx'], 0, cam['cx']], [0, cam['fy'], cam['cy']], [0, 0, 1.0]])
    samples = dict(train=[], val=[])
    for name, split in world['images'].items():
        image = cv2.imread(f"{world['root']}/images/{name}.jpg")[..., ::-1]
        h, w = image.shape[:2]
        cars = world['cars'][name]
        pixels = [(c['vertices'] @ cam2img.T) for c in cars]
        pixels = [p[:, :2] / p[:, 2:] for p in pixels]
        boxes = [np.clip([*p.min(0), *p.max(0)], 0, [w, h, w, h]) for p in pixels]
        samples[split].append(dict(
            name=name, image=((image - MEAN) / STD).transpose(2, 0, 1).astype(np.float32),
            boxes=np.array(boxes, np.float32).reshape(-1, 4),
            translations=np.array([c['translation'] for c in cars], np.float32).reshape(-1, 3),
            rotations=np.array([c['euler'] for c in cars], np.float32).reshape(-1, 3),
            car_ids=np.array([c['car_id'] for c in cars], np.int64), cam2img=cam2img))
    return dict(basis=basis, samples=samples)


def batch_of(samples):
    from mmdet.structures import DetDataSample
    from mmengine.structures import InstanceData
    inputs = torch.from_numpy(np.stack([s['image'] for s in samples]))
    data = []
    for s in samples:
        shape = s['image'].shape[1:]
        sample = DetDataSample(metainfo=dict(img_shape=shape, ori_shape=shape, pad_shape=shape,
                                             batch_input_shape=shape, scale_factor=(1.0, 1.0),
                                             img_path=s['name'], cam2img=s['cam2img']))
        gt = InstanceData()
        gt.bboxes = torch.from_numpy(s['boxes'])
        gt.labels = torch.zeros(len(s['boxes']), dtype=torch.long)
        gt.translations = torch.from_numpy(s['translations'])
        gt.rotations = torch.from_numpy(s['rotations'])
        gt.car_ids = torch.from_numpy(s['car_ids'])
        sample.gt_instances = gt
        data.append(sample)
    pad = [(-x) % 32 for x in inputs.shape[-2:]]
    inputs = torch.nn.functional.pad(inputs, (0, pad[1], 0, pad[0]))
    return inputs, data


def build(basis, method: dict, seed: int):
    from mmdet3d.registry import MODELS
    from mmengine.config import Config
    from mmengine.runner import set_random_seed

    from mono3d_plugins.cli.mm_tools import package_config
    set_random_seed(seed)
    cfg = Config.fromfile(str(package_config(CPU_CONFIG))).model
    cfg.roi_head.shape_basis = basis
    for key, value in method.items():
        cfg.roi_head[key].update(value)
    model = MODELS.build(cfg)
    model.init_weights()
    return model


def pyramid_features(model, samples):
    """The frozen backbone + FPN's levels of each sample, computed once: list of tuples."""
    model.eval()
    feats = []
    with torch.no_grad():
        for start in range(0, len(samples), 4):
            inputs, _ = batch_of(samples[start:start + 4])
            levels = model.extract_feat(inputs)
            feats += [tuple(level[i:i + 1] for level in levels) for i in range(len(inputs))]
    return feats


def stack(feats, indices):
    return tuple(torch.cat([feats[i][level] for i in indices]) for level in
                 range(len(feats[0])))


def train(model, samples, feats, args, seed: int):
    rng = np.random.default_rng(seed)
    params = [p for p in model.roi_head.parameters() if p.requires_grad]
    optim = torch.optim.AdamW(params, lr=args.lr, weight_decay=1e-4)
    model.train()
    history = []
    for it in range(args.iters):
        if it == int(args.iters * 0.8):
            for group in optim.param_groups:
                group['lr'] = args.lr * 0.1
        indices = rng.choice(len(samples), args.batch, replace=False)
        _, data = batch_of([samples[i] for i in indices])
        losses = model.roi_head.loss_3d(stack(feats, indices), data)
        total = sum(losses.values())
        optim.zero_grad()
        total.backward()
        torch.nn.utils.clip_grad_norm_(params, 35)
        optim.step()
        history.append({k: round(v.item(), 4) for k, v in losses.items()})
    return history


def summarise(rows) -> dict:
    """Means of the per-car errors, overall and per distance bin."""
    result = dict(cars=len(rows))
    for key in ('te', 'dz', 're', 'vertex_cm', 'model_right'):
        result[key] = float(np.mean([r[key] for r in rows]))
    for label, low, high in DISTANCE_BINS:
        sel = [r for r in rows if low <= r['distance'] < high]
        result[label] = dict(cars=len(sel), te=float(np.mean([r['te'] for r in sel]))
                             if sel else None,
                             re=float(np.mean([r['re'] for r in sel])) if sel else None)
    return result


def error_row(translation, euler, vertices, nearest_id, gt_t, gt_r, gt_v, gt_id) -> dict:
    from mono3d_plugins.geometry.rotations import euler_to_quaternion, rotation_distance_deg
    return dict(distance=gt_t.norm().item(), te=(translation - gt_t).norm().item(),
                dz=(translation[2] - gt_t[2]).abs().item(),
                re=rotation_distance_deg(euler_to_quaternion(euler),
                                         euler_to_quaternion(gt_r)).item(),
                vertex_cm=100 * (vertices - gt_v).norm(dim=1).mean().item(),
                model_right=float(nearest_id == gt_id))


def constant_reference(train_samples, val_samples, basis) -> dict:
    """The errors of a predictor that ignores the image: the training cars' mean translation,
    their per-angle circular mean rotation, the template mesh (nearest model: the template's)."""
    t = torch.from_numpy(np.concatenate([s['translations'] for s in train_samples]).mean(0))
    angles = np.concatenate([s['rotations'] for s in train_samples])
    euler = torch.from_numpy(np.arctan2(np.sin(angles).mean(0), np.cos(angles).mean(0)))
    models = torch.from_numpy(basis['model_vertices'])
    template = torch.from_numpy(basis['template'])
    nearest = int(basis['car_ids'][((models - template) ** 2).sum((1, 2)).argmin()])
    rows = [error_row(t.float(), euler.float(), template, nearest, torch.from_numpy(s[
        'translations'][i]), torch.from_numpy(s['rotations'][i]), models[list(
            basis['car_ids']).index(s['car_ids'][i])], int(s['car_ids'][i]))
            for s in val_samples for i in range(len(s['car_ids']))]
    return summarise(rows)


def evaluate(model, samples, feats) -> dict:
    from mmdet.structures.bbox import bbox2roi
    model.eval()
    head = model.roi_head
    rows = []
    with torch.no_grad():
        for start in range(0, len(samples), 4):
            indices = list(range(start, min(start + 4, len(samples))))
            _, data = batch_of([samples[i] for i in indices])
            rois = bbox2roi([d.gt_instances.bboxes for d in data])
            out = head.forward_3d(stack(feats, indices), rois, [d.metainfo for d in data])
            gt_t = torch.cat([d.gt_instances.translations for d in data])
            gt_r = torch.cat([d.gt_instances.rotations for d in data])
            gt_ids = torch.cat([d.gt_instances.car_ids for d in data])
            gt_v = head.gt_vertices(gt_ids, [d.metainfo for d in data], rois[:, 0])
            euler = head.euler_of(out['rotation'])
            nearest = head.model_car_ids[torch.cdist(
                out['vertices'].flatten(1), head.model_vertices.flatten(1)).argmin(1)]
            rows += [error_row(out['translation'][i], euler[i], out['vertices'][i],
                               int(nearest[i]), gt_t[i], gt_r[i], gt_v[i], int(gt_ids[i]))
                     for i in range(len(gt_t))]
    return summarise(rows)


def main(argv=None):
    args = parse_args(argv)
    from mmdet3d.utils import register_all_modules

    import mono3d_plugins  # noqa: F401
    register_all_modules()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as root:
        world = make_world(root, args)
    results = {REFERENCE: {'-': constant_reference(world['samples']['train'],
                                                    world['samples']['val'], world['basis'])}}
    for seed in args.seeds:
        feats = None
        for name, method in METHODS.items():
            start = time.time()
            model = build(world['basis'], method, seed)
            if feats is None:  # the first model's frozen pyramid serves both methods
                feats = {split: pyramid_features(model, world['samples'][split])
                         for split in ('train', 'val')}
            history = train(model, world['samples']['train'], feats['train'], args, seed)
            metrics = evaluate(model, world['samples']['val'], feats['val'])
            metrics.update(seconds=round(time.time() - start, 1), final_losses=history[-1])
            results.setdefault(name, {})[f'seed {seed}'] = metrics
            print(name, seed, json.dumps(metrics), flush=True)
    write(results, args)


def write(results, args):
    args.out.mkdir(parents=True, exist_ok=True)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    (args.out / 'monovpr_synthetic_probe.json').write_text(json.dumps(
        dict(command='python benchmarks/monovpr_synthetic_probe.py', settings=settings,
             results=results), indent=2) + '\n')
    head = ('| method | seed | TE (m) | TE S / M / L (m) | |dz| (m) | RE (deg) | vertex err (cm) '
            '| nearest model right |')
    lines = ['# MonoVPR synthetic probe: HDCA + BIMR vs the BAAM-like heads', '',
             '`python benchmarks/monovpr_synthetic_probe.py` '
             f'(train {args.train_images} / val {args.val_images} images of the synthetic mesh '
             f'world, width {args.width} px, {args.iters} steps of batch {args.batch}, AdamW '
             f'{args.lr}, ground-truth boxes, frozen randomly initialised backbone + FPN '
             'shared by both, same seed / data / steps for both).', '',
             head, '|---|---|---|---|---|---|---|---|']

    def fmt(v):
        return '-' if v is None else f'{v:.2f}'
    for name, per_seed in results.items():
        for seed, m in per_seed.items():
            bins = ' / '.join(fmt(m[label]['te']) for label, _, _ in DISTANCE_BINS)
            lines.append(f"| {name} | {seed} | {m['te']:.2f} | {bins} | {m['dz']:.2f} | "
                         f"{m['re']:.1f} | {m['vertex_cm']:.2f} | {m['model_right']:.2f} |")
    counts = next(iter(next(iter(results.values())).values()))
    lines += ['', 'Val cars per distance bin: ' + ', '.join(
        f"{label} {counts[label]['cars']}" for label, _, _ in DISTANCE_BINS) + '.']
    (args.out / 'monovpr_synthetic_probe.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
