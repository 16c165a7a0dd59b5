"""PRTDepthEstimator and DenseDepthSource on TrackletDataset samples of the synthetic world."""
import copy

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import Det3DDataSample
from mmengine.config import Config
from mmengine.dataset import pseudo_collate

from mono3d_plugins.cli.mm_tools import package_config
from mono3d_plugins.prt import ObjectDepthMetric
from mono3d_plugins.prt.dense_depth import stack_sample_depths
from mono3d_plugins.synthetic.ego_sequences import generate_sequences

CPU_CONFIG = 'PRTFusion/prt-fusion-n1_res18-tiny_1xb4-cpu_synthetic-ego-seq.py'
FRAMES = 4


@pytest.fixture(scope='module')
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp('prt_world')
    generate_sequences(str(root), sequences=1, val_sequences=0, num_frames=FRAMES, seed=5)
    return root


def model_cfg(mode: str, n: int):
    cfg = Config.fromfile(str(package_config(CPU_CONFIG)))
    cfg.model.head.update(mode=mode, num_prev_frames=n)
    return cfg


def batch_of(world, cfg, n: int, test_mode: bool = False, indices=(1, 2, 3)):
    data = copy.deepcopy(cfg.train_dataloader.dataset)
    data.update(data_root=str(world), ann_file='tracklet_infos_train.pkl', num_prev_frames=n,
                test_mode=test_mode)
    dataset = DATASETS.build(data)
    return pseudo_collate([dataset[i] for i in indices])


def build(cfg, seed=0):
    torch.manual_seed(seed)
    model = MODELS.build(cfg.model)
    model.init_weights()
    return model


@pytest.mark.parametrize('mode,n', [('rgb', 0), ('pl', 0), ('pr', 0), ('t', 1), ('prt', 1)])
def test_every_mode_trains_on_tracklet_samples(world, mode, n):
    cfg = model_cfg(mode, n)
    model = build(cfg).train()
    torch.nn.init.normal_(model.head.output.weight, std=0.1)   # zero-initialised: open the path
    batch = model.data_preprocessor(batch_of(world, cfg, max(n, 1)), training=True)
    losses = model(**batch, mode='loss')
    assert torch.isfinite(losses['loss_depth'])
    num_gt = sum(len(s.gt_instances_3d.depths) for s in batch['data_samples'])
    assert losses['num_objects'] == num_gt > 0
    losses['loss_depth'].backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0
               for p in model.head.parameters() if p.requires_grad)
    if mode in ('rgb', 'pr', 'prt'):
        assert any(p.grad is not None and p.grad.abs().sum() > 0
                   for p in model.backbone.parameters())


def test_predict_pairs_with_the_ground_truth_for_the_depth_metric(world):
    """predict() gives one depth per ground-truth object, in its order, that
    ObjectDepthMetric consumes; untrained, the PL depth is the patch's foreground centroid."""
    cfg = model_cfg('pl', 0)
    model = build(cfg).eval()
    batch = model.data_preprocessor(batch_of(world, cfg, 1, test_mode=True), training=False)
    with torch.no_grad():
        results = model(**batch, mode='predict')
    tracklets = model.tracklets(batch['inputs'], batch['data_samples'])
    patch = model.head.pl_encoder.patches(tracklets.depth[:, 0], tracklets.cam2img[:, 0],
                                          tracklets.boxes[:, 0], tracklets.batch_idx)
    depths = torch.cat([r.pred_instances_3d.depths for r in results])
    torch.testing.assert_close(depths, patch.centroid()[:, 2])
    metric = ObjectDepthMetric()
    metric.process({}, [r.to_dict() for r in results])
    scores = metric.compute_metrics(metric.results)
    gt = np.concatenate([r.eval_ann_info['gt_bboxes_3d'].tensor[:, 2].numpy() for r in results])
    assert scores['num_objects'] == len(gt) == len(depths)
    expected = np.mean(np.abs(depths.numpy() - gt) / gt)
    assert scores['abs_rel'] == pytest.approx(expected, rel=1e-5)
    for result in results:
        pred = result.pred_instances_3d
        assert len(pred.depth_uncertainties) == len(pred.depths) == len(pred.bboxes)
        assert torch.equal(pred.track_ids, result.gt_instances.track_ids)


def test_missing_frames_follow_frame_valid_and_track_valid(world):
    cfg = model_cfg('t', 1)
    model = build(cfg)
    batch = model.data_preprocessor(batch_of(world, cfg, 1, indices=(0, 2)), training=False)
    tracklets = model.tracklets(batch['inputs'], batch['data_samples'])
    first, later = batch['data_samples']
    assert first.metainfo['frame_valid'].tolist() == [True, False]   # frame 0: a track start
    assert not tracklets.box_valid[tracklets.batch_idx == 0, 1].any()
    assert torch.equal(tracklets.box_valid[tracklets.batch_idx == 1],
                       later.gt_instances.track_valid)


def test_a_sample_without_track_boxes_is_a_tracklet_of_length_one(world):
    cfg = model_cfg('t', 1)
    model = build(cfg).eval()
    torch.nn.init.normal_(model.head.output.weight, std=0.1)
    batch = model.data_preprocessor(batch_of(world, cfg, 1, indices=(2, )), training=False)
    sample = batch['data_samples'][0]
    with torch.no_grad():
        full = model._forward(batch['inputs'], batch['data_samples'])['depth']
        alone = copy.deepcopy(sample)
        del alone.gt_instances.track_bboxes
        del alone.gt_instances.track_valid
        single = model._forward(batch['inputs'], [alone])['depth']
        current = copy.deepcopy(sample)
        current.gt_instances.track_valid[:, 1:] = False
        masked = model._forward(batch['inputs'], [current])['depth']
    assert torch.equal(single, masked)
    assert not torch.equal(single, full)


def test_bad_samples_raise_naming_the_sample(world):
    cfg = model_cfg('pl', 0)
    model = build(cfg)
    batch = model.data_preprocessor(batch_of(world, cfg, 1, indices=(1, )), training=False)
    sample = batch['data_samples'][0]
    sample.set_metainfo(dict(cam2global=np.eye(4)[None].repeat(3, 0)))
    with pytest.raises(ValueError, match=r'sample_idx=1.*cam2global must have shape \(2, 4, 4\)'):
        model.tracklets(batch['inputs'], [sample])
    del sample.depth_maps
    with pytest.raises(KeyError, match="sample_idx=1.*no 'depth_maps'"):
        model.tracklets(batch['inputs'], [sample])
    with pytest.raises(ValueError, match='needs a backbone'):
        MODELS.build(dict(type='PRTDepthEstimator', head=dict(type='PRTFusionHead', mode='pr',
                                                              num_prev_frames=0)))


def samples_with_maps(*maps):
    out = []
    for i, value in enumerate(maps):
        sample = Det3DDataSample(metainfo=dict(sample_idx=i))
        if value is not None:
            sample.depth_maps = value
        out.append(sample)
    return out


def test_depth_source_stacks_and_pads_the_samples_maps():
    a, b = torch.rand(2, 4, 6) + 1, torch.rand(2, 3, 5) + 1
    stacked = stack_sample_depths(samples_with_maps(a, b))
    assert stacked.shape == (2, 2, 4, 6)
    assert torch.equal(stacked[0], a) and torch.equal(stacked[1, :, :3, :5], b)
    assert not stacked[1, :, 3:].any() and not stacked[1, :, :, 5:].any()   # padding = no depth
    with pytest.raises(ValueError, match='different numbers of frames'):
        stack_sample_depths(samples_with_maps(a, b[:1]))


def test_depth_source_network_on_single_and_multi_frame_inputs():
    torch.manual_seed(0)
    source = MODELS.build(dict(type='DenseDepthSource',
                               depth_net=dict(type='Conv2d', in_channels=3, out_channels=1,
                                              kernel_size=1)))
    net = source.depth_net
    assert not any(p.requires_grad for p in net.parameters())       # frozen by default
    frames = torch.rand(2, 3, 3, 4, 6)
    out = source(dict(imgs=frames), samples_with_maps(None, None))
    assert out.shape == (2, 3, 4, 6)
    torch.testing.assert_close(out[:, 1], net(frames[:, 1])[:, 0])
    cached = torch.rand(3, 4, 6)
    out = source(dict(imgs=frames[:, 0]), samples_with_maps(cached, cached))
    torch.testing.assert_close(out[:, 0], net(frames[:, 0])[:, 0])
    assert torch.equal(out[:, 1:], cached[1:].expand(2, 2, 4, 6))
    out = source(dict(imgs=frames[:, 0]), samples_with_maps(None, None), num_frames=3)
    assert out.shape == (2, 3, 4, 6) and not out[:, 1:].any()        # no depth: missing
    wrong = MODELS.build(dict(type='DenseDepthSource',
                              depth_net=dict(type='Conv2d', in_channels=3, out_channels=2,
                                             kernel_size=1)))
    with pytest.raises(ValueError, match=r'to \(2, 1, H, W\) depth'):
        wrong(dict(imgs=frames[:, 0]), samples_with_maps(None, None))
