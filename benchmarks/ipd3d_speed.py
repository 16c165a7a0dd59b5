"""IPD3D cost on the CPU, as ratios measured in one run (these machines are noisy).

Models: upstream SMOKE (``mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py``:
DLA-34 + DLANeck + SMOKEMono3DHead) and IPD3D with the same backbone and neck
(``IPD3D`` detector + ``IPDNeck`` (Phi = 1000) + ``IPD3DHead`` with ORC, KITTI classes, one
group). The necks' DCN is switched off in both: mmcv's CPU DCN alone takes ~85% of the time
and would hide everything else (on a GPU it is cheap). Input: one 1242x375 KITTI-preset frame
of the synthetic world through the upstream SMOKE test pipeline (AffineResize to 1280x384),
so the metas (``cam2img``, ``trans_mat``) are real and IPD zooms by s = 1000 / 721.5.

Reported: the IPDNeck forward time as a fraction of the whole IPD3D forward (target <= 3%);
IPD3D inference throughput relative to SMOKE (target >= 0.95x); parameter counts.
Both models carry the same weights wherever the shapes agree (all but the ORC-widened 1x1
regression conv), so they decode the same peaks. Timings interleave the models in ABBA order,
``--repeats`` times after ``--warmup`` runs; medians.

    python benchmarks/ipd3d_speed.py [--repeats 7]
"""
import argparse
import copy
import os.path as osp
import statistics
import tempfile
import time

import torch

SMOKE_CFG = 'smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py'


def build_models():
    import mmdet3d
    from mmdet3d.registry import MODELS
    from mmdet3d.utils import register_all_modules
    from mmengine.config import Config

    import mono3d_plugins  # noqa: F401  (registers the plugins)
    register_all_modules(init_default_scope=True)
    cfg = Config.fromfile(osp.join(osp.dirname(mmdet3d.__file__), '.mim', 'configs', SMOKE_CFG))
    smoke_cfg = copy.deepcopy(cfg.model)
    smoke_cfg.backbone.init_cfg = None
    smoke_cfg.neck.use_dcn = False
    ipd_cfg = copy.deepcopy(smoke_cfg)
    ipd_cfg.type = 'IPD3D'
    ipd_cfg.ipd_neck = dict(type='IPDNeck', virtual_focal=1000.0)
    ipd_cfg.bbox_head.type = 'IPD3DHead'
    ipd_cfg.bbox_head.update(class_groups=None, use_orc=True, orc_score=True)
    torch.manual_seed(0)
    smoke, ipd = MODELS.build(smoke_cfg), MODELS.build(ipd_cfg)
    # the same weights wherever the shapes agree (all but the ORC-widened 1x1 regression
    # conv), so both heads decode the same peaks: random, different weights would change
    # how many detections pass the score threshold and so the post-processing time
    ipd_state = ipd.state_dict()
    shared = {k: v for k, v in smoke.state_dict().items()
              if k in ipd_state and ipd_state[k].shape == v.shape}
    ipd.load_state_dict(shared, strict=False)
    return cfg, smoke.eval(), ipd.eval()


def one_batch(cfg, model):
    from mmdet3d.registry import DATASETS
    from mmengine.dataset import pseudo_collate

    from mono3d_plugins import synthetic
    root = tempfile.mkdtemp()
    synthetic.generate(root, frames=1, val_frames=1, cameras=('kitti', ), seed=0, progress=False)
    dataset = DATASETS.build(synthetic.dataset_cfg(root, 'kitti', 'val', cfg.test_pipeline))
    return model.data_preprocessor(pseudo_collate([dataset[0]]), training=False)


def timed(fn, *args):
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--warmup', type=int, default=2)
    args = parser.parse_args(argv)

    cfg, smoke, ipd = build_models()
    batch = one_batch(cfg, smoke)
    inputs, samples = batch['inputs'], batch['data_samples']

    def predict(model):
        model.predict(inputs, copy.deepcopy(samples))

    from mmdet3d.models.detectors import SingleStageMono3DDetector
    with torch.no_grad():
        # backbone + neck only (the parent's extract_feat): the IPDNeck's input
        feats = SingleStageMono3DDetector.extract_feat(ipd, inputs)

        def neck_only():
            ipd.ipd_neck(feats, copy.deepcopy(samples))

        runs = {'SMOKE predict': [], 'IPD3D predict': [], 'IPDNeck forward': []}
        for i in range(args.warmup + args.repeats):
            # ABBA order: neither model always runs first (allocator / cache state)
            if i % 2:
                t_ipd, t_smoke = timed(predict, ipd), timed(predict, smoke)
            else:
                t_smoke, t_ipd = timed(predict, smoke), timed(predict, ipd)
            times = (t_smoke, t_ipd, timed(neck_only))
            if i >= args.warmup:
                for key, t in zip(runs, times):
                    runs[key].append(t)
    med = {k: statistics.median(v) for k, v in runs.items()}
    n_smoke = sum(p.numel() for p in smoke.parameters())
    n_ipd = sum(p.numel() for p in ipd.parameters())
    rows = [
        ('SMOKE inference (s / image)', f'{med["SMOKE predict"]:.3f}'),
        ('IPD3D inference (s / image)', f'{med["IPD3D predict"]:.3f}'),
        ('IPD3D / SMOKE throughput', f'{med["SMOKE predict"] / med["IPD3D predict"]:.3f}x'),
        ('IPDNeck forward (s)', f'{med["IPDNeck forward"]:.4f}'),
        ('IPDNeck share of the IPD3D forward',
         f'{100 * med["IPDNeck forward"] / med["IPD3D predict"]:.2f}%'),
        ('parameters SMOKE / IPD3D', f'{n_smoke:,} / {n_ipd:,} (+{n_ipd - n_smoke:,})'),
    ]
    text = ('| quantity | value |\n|---|---|\n' +
            '\n'.join(f'| {k} | {v} |' for k, v in rows) +
            f'\n\nDLA-34 + DLANeck (DCN off), 1x3x384x1280, CPU, torch '
            f'{torch.__version__}, {torch.get_num_threads()} threads, median of '
            f'{args.repeats} interleaved (ABBA) runs, shared weights.\n')
    print(text)
    return rows


if __name__ == '__main__':
    main()
