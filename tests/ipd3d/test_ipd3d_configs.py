"""projects/IPD3D/configs: every config parses and builds; the settings are the paper's."""
import json
import os
import os.path as osp
import re
from pathlib import Path

import mmdet3d
import numpy as np
import pytest
import torch
import yaml
from mmdet3d.registry import MODELS
from mmdet3d.structures import Det3DDataSample
from mmengine.config import Config

import mono3d_plugins
from mono3d_plugins.cli.ipd3d_priors import main as priors_main
from mono3d_plugins.cli.mm_tools import package_config
from mono3d_plugins.ipd3d import NUSCENES_CLASS_GROUPS
from mono3d_plugins.ipd3d.ipd3d_head import SMOKE_HEAD_DEFAULTS
from mono3d_plugins.ipd3d.priors import smoke_coder_from_file
from tests.support.ipd3d_models import blob_batch, fixed_prediction_detector

ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = ROOT / 'projects' / 'IPD3D' / 'configs'
CONFIGS = sorted(CONFIG_DIR.glob('*.py'))
MAIN = 'ipd3d_hourglass104_8xb4-24e_nus-mono3d'
DLA_NUS = 'ipd3d_dla34_dlaneck_gn-all_8xb4-24e_nus-mono3d'
KITTI = 'ipd3d_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d'
ZERO_SHOT = 'ipd3d_hourglass104_8xb4-24e_nus-to-kitti-mono3d'
CPU_SMOKE = 'smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d'
CPU_IPD = 'ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d'
CPU_VCAM = 'smoke-vcam_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d'
CPU_SMOKE_2CAM = 'smoke_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d'
CPU_IPD_2CAM = 'ipd3d_res18-ctneck_1xb4-cpu_synthetic-nus-frontrear-mono3d'
LADDER = [f'ipd3d_hourglass104-abl{i}-{tag}_8xb4-24e_nus-mono3d'
          for i, tag in enumerate(('smoke', 'pos', 'ipd', 'mg', 'orc'), start=1)]
NUS_CLASSES = ['car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
               'motorcycle', 'pedestrian', 'traffic_cone', 'barrier']
KITTI_CLASSES = ['Pedestrian', 'Cyclist', 'Car']
UPSTREAM = Path(osp.dirname(mmdet3d.__file__)) / '.mim' / 'configs'
# IPD3DHead options beyond upstream SMOKEMono3DHead's arguments
IPD3D_HEAD_KEYS = ('class_names', 'class_groups', 'use_orc', 'orc_score', 'loss_orc',
                   'gaussian_radius_scale', 'min_radius')


NUSCENES_PAPER_CONFIGS = [MAIN, DLA_NUS, ZERO_SHOT, *LADDER]


def nuscenes_like_infos():
    """Eleven camera boxes of the ten nuScenes classes (class i: depth 10 + 2 i, dims
    (1 + i, 1.5, 0.5 + 0.1 i); a second car at 40 m of dims (3, 1.7, 0.9)), two cameras."""
    categories = {name: label for label, name in enumerate(NUS_CLASSES)}

    def box(label, z, lhw):
        return dict(bbox_label=label, bbox_label_3d=label, bbox_3d=[0.5, 1.0, z, *lhw, 0.0])

    front = [box(i, 10.0 + 2 * i, (1.0 + i, 1.5, 0.5 + 0.1 * i)) for i in range(10)]
    back = [box(0, 40.0, (3.0, 1.7, 0.9))]
    return dict(metainfo=dict(categories=categories),
                data_list=[dict(cam_instances=dict(CAM_FRONT=front, CAM_BACK=back))])


@pytest.fixture(scope='module')
def priors_file(tmp_path_factory):
    """The documented step: `mono3d-ipd3d-priors <infos> --classes ... --json <file>`."""
    root = tmp_path_factory.mktemp('ipd3d_priors')
    infos = root / 'nuscenes_infos_train.json'
    infos.write_text(json.dumps(nuscenes_like_infos()))
    out = root / 'ipd3d_smoke_priors_train.json'
    assert priors_main([str(infos), '--classes', *NUS_CLASSES, '--json', str(out)]) == 0
    return out


@pytest.fixture(autouse=True)
def _nuscenes_priors(monkeypatch, priors_file):
    """The paper's nuScenes configs parse only with a priors file (IPD3D_NUS_PRIORS)."""
    monkeypatch.setenv('IPD3D_NUS_PRIORS', str(priors_file))


def load(stem):
    return Config.fromfile(str(CONFIG_DIR / f'{stem}.py'))


def build_model(model_cfg):
    model_cfg = model_cfg.copy()
    if model_cfg.backbone.get('init_cfg') is not None:
        model_cfg.backbone.init_cfg = None  # no download
    return MODELS.build(model_cfg)


def flatten(value, prefix=''):
    """``{'a.b': leaf}`` of nested dicts and lists of dicts (other values are leaves)."""
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, dict) for v in value):
        value = dict(enumerate(value))
    if not isinstance(value, dict):
        return {prefix: value}
    out = {}
    for key, item in value.items():
        out.update(flatten(item, f'{prefix}.{key}' if prefix else str(key)))
    return out


def changed(a, b):
    """Flattened keys whose values differ (mmengine's ``_scope_`` tags of bases ignored)."""
    fa, fb = flatten(a), flatten(b)
    return {k for k in fa.keys() | fb.keys()
            if fa.get(k, KeyError) != fb.get(k, KeyError) and '_scope_' not in k}


def test_the_expected_configs_are_there():
    stems = {p.stem for p in CONFIGS}
    assert stems == {MAIN, DLA_NUS, KITTI, ZERO_SHOT, CPU_SMOKE, CPU_IPD, CPU_VCAM,
                     CPU_SMOKE_2CAM, CPU_IPD_2CAM, *LADDER}


@pytest.mark.parametrize('path', CONFIGS, ids=lambda p: p.stem)
def test_config_parses_and_builds(path):
    cfg = Config.fromfile(str(path))
    assert cfg.custom_imports == dict(imports=['mono3d_plugins'], allow_failed_imports=False)
    assert cfg.default_scope == 'mmdet3d'
    # the upstream naming scheme {algo}_{components}_{schedule}_{dataset}
    assert re.fullmatch(r'[a-z0-9-]+_[a-z0-9_-]+_\d+xb\d+-[a-z0-9-]+_[a-z0-9-]+-mono3d',
                        path.stem), path.stem
    model = build_model(cfg.model)
    assert type(model).__name__ == cfg.model.type
    # shipped through the package: mono3d_plugins/.mim/configs/IPD3D -> projects/IPD3D/configs
    assert package_config(f'IPD3D/{path.name}').resolve() == path.resolve()


def test_inheritable_by_package_scope(tmp_path):
    child = tmp_path / 'child.py'
    child.write_text(f"_base_ = ['mono3d_plugins::IPD3D/{KITTI}.py']\n"
                     "model = dict(ipd_neck=dict(virtual_focal=700.0))\n")
    cfg = Config.fromfile(str(child))
    assert cfg.model.type == 'IPD3D' and cfg.model.ipd_neck.virtual_focal == 700.0


def test_metafile_and_model_index():
    meta = yaml.safe_load((CONFIG_DIR / 'metafile.yml').read_text())
    names = [m['Name'] for m in meta['Models']]
    assert len(names) == len(set(names))
    assert set(names) == {p.stem for p in CONFIGS}
    # mmengine and mim read model-index.yml and the metafiles relative to the package's .mim
    mim = Path(mono3d_plugins.__file__).resolve().parent / '.mim'
    for model in meta['Models']:
        assert Path(model['Config']).stem == model['Name']
        assert (mim / model['Config']).resolve() == CONFIG_DIR / f'{model["Name"]}.py'
        assert model['In Collection'] == 'IPD3D'
    index = yaml.safe_load((mim / 'model-index.yml').read_text())
    assert 'configs/IPD3D/metafile.yml' in index['Import']
    for entry in index['Import']:  # a missing one breaks every `mono3d_plugins::` base
        assert (mim / entry).is_file(), entry


def test_paper_nuscenes_setting():
    cfg = load(MAIN)
    model = cfg.model
    assert model.type == 'IPD3D'
    assert model.backbone.type == 'mmdet.HourglassNet'
    assert (model.backbone.num_stacks, model.backbone.downsample_times) == (2, 5)
    assert model.ipd_neck == dict(type='IPDNeck', virtual_focal=1000.0, center='image_center')
    head = model.bbox_head
    assert head.type == 'IPD3DHead' and head.num_classes == 10
    assert head.class_names == NUS_CLASSES == cfg.train_dataloader.dataset.metainfo.classes
    assert [tuple(g) for g in head.class_groups] == list(NUSCENES_CLASS_GROUPS)
    assert head.use_orc and head.orc_score and head.gaussian_radius_scale > 1
    assert len(head.bbox_coder.base_dims) == 10 and len(head.bbox_coder.base_depth) == 2
    assert model.test_cfg.pred_box_dim == 9  # NuScenesMetric reads velocities
    # data: 6-camera nuScenes mono through the checked dataset and SMOKE's AffineResize
    for loader in (cfg.train_dataloader, cfg.val_dataloader, cfg.test_dataloader):
        dataset = loader.dataset
        assert dataset.type == 'NuScenesMono3DDataset' and dataset.load_type == 'mv_image_based'
        assert {k for k in dataset.data_prefix if k.startswith('CAM')} == {
            'CAM_FRONT', 'CAM_FRONT_LEFT', 'CAM_FRONT_RIGHT', 'CAM_BACK', 'CAM_BACK_LEFT',
            'CAM_BACK_RIGHT'}
        resize = [t for t in dataset.pipeline if t.type == 'AffineResize']
        assert len(resize) == 1 and all(s % 128 == 0 for s in resize[0].img_scale)
    assert {e.type for e in cfg.val_evaluator} == {'NuScenesMetric', 'CameraGroupMetric'}
    # schedule (Sec. IV-B b): SGD 2.5e-4 / 0.9 / 1e-4, 24 epochs, x0.1 at 12 and 20, 8 x 4
    assert cfg.optim_wrapper.optimizer == dict(type='SGD', lr=2.5e-4, momentum=0.9,
                                               weight_decay=1e-4)
    assert cfg.train_cfg.max_epochs == 24
    assert [(s.type, s.milestones, s.gamma) for s in cfg.param_scheduler] == [
        ('MultiStepLR', [12, 20], 0.1)]
    assert cfg.train_dataloader.batch_size == 4 and cfg.auto_scale_lr.base_batch_size == 32


@pytest.mark.parametrize('stem', NUSCENES_PAPER_CONFIGS)
def test_nuscenes_paper_configs_carry_the_training_infos_priors(stem, priors_file):
    """The SMOKE priors are the statistics of the infos the priors tool read (hand-computed
    here), not numbers of the synthetic world."""
    coder = load(stem).model.bbox_head.bbox_coder
    depths = np.array([10.0 + 2 * i for i in range(10)] + [40.0])
    assert coder.type == 'SMOKECoder' and coder.code_size == 7
    np.testing.assert_allclose(coder.base_depth, [depths.mean(), depths.std()])
    expected_dims = [[1.0 + i, 1.5, 0.5 + 0.1 * i] for i in range(10)]
    expected_dims[0] = [(1.0 + 3.0) / 2, (1.5 + 1.7) / 2, (0.5 + 0.9) / 2]  # two cars
    np.testing.assert_allclose(coder.base_dims, expected_dims)
    assert load(stem).smoke_priors_file == str(priors_file)


@pytest.mark.parametrize('stem', NUSCENES_PAPER_CONFIGS)
def test_nuscenes_paper_configs_refuse_to_parse_without_priors(stem, monkeypatch, tmp_path):
    missing = tmp_path / 'no_priors.json'
    monkeypatch.setenv('IPD3D_NUS_PRIORS', str(missing))
    with pytest.raises(FileNotFoundError, match='mono3d-ipd3d-priors') as err:
        load(stem)
    assert f'--json {missing}' in str(err.value)  # the command that writes the file


def test_priors_file_must_match_the_head_classes(priors_file, tmp_path):
    good = json.loads(priors_file.read_text())
    assert smoke_coder_from_file(priors_file, NUS_CLASSES)['base_dims'][0] == tuple(
        good['base_dims'][0])
    for name, change in (('order', dict(classes=NUS_CLASSES[::-1])),
                         ('subset', dict(classes=NUS_CLASSES[:3])),
                         ('std', dict(base_depth=[30.0, 0.0])),
                         ('size', dict(base_dims=[[1.0, -1.0, 1.0]] * 10)),
                         ('rows', dict(base_dims=good['base_dims'][:9]))):
        bad = tmp_path / f'{name}.json'
        bad.write_text(json.dumps(dict(good, **change)))
        with pytest.raises(ValueError):
            smoke_coder_from_file(bad, NUS_CLASSES)


def test_hourglass104_forward_on_a_small_image():
    """The paper's HourglassNet-104 network built from the config, one forward at 120 x 250:
    the preprocessor pads to the hourglass' multiple of 128, the head's maps come out at
    the stride AffineResize's `trans_mat` (down_ratio) maps boxes to, finite."""
    torch.manual_seed(0)
    cfg = load(MAIN)
    model = build_model(cfg.model).eval()
    down_ratios = {t.down_ratio for t in cfg.train_pipeline + cfg.test_pipeline
                   if t.type == 'AffineResize'}
    assert down_ratios == {4}
    img = torch.randint(0, 256, (3, 120, 250), dtype=torch.uint8)
    data = model.data_preprocessor(dict(inputs=dict(img=[img]),
                                        data_samples=[Det3DDataSample()]), False)
    imgs = data['inputs']['imgs']
    assert imgs.shape == (1, 3, 128, 256)
    with torch.no_grad():
        feats = model.neck(model.backbone(imgs))
        cls_scores, bbox_preds = model.bbox_head(feats)
    assert len(feats) == 1 and feats[0].shape == (1, 256, 128 // 4, 256 // 4)
    groups = len(NUSCENES_CLASS_GROUPS)
    assert cls_scores[0].shape == (1, 10, 32, 64)
    assert bbox_preds[0].shape == (1, groups * 9, 32, 64)  # 8 SMOKE channels + ORC, per group
    assert torch.isfinite(feats[0]).all() and torch.isfinite(bbox_preds[0]).all()
    assert ((cls_scores[0] >= 1e-4) & (cls_scores[0] <= 1 - 1e-4)).all()
    assert feats[0].std() > 0  # not a dead network


def test_hourglass_adapter_hands_the_head_the_last_stack():
    neck = MODELS.build(load(MAIN).model.neck)
    stacks = (torch.randn(1, 256, 8, 8), torch.randn(1, 256, 8, 8))
    out = neck(stacks)
    assert len(out) == 1 and out[0] is stacks[-1]


def test_dla34_variant_swaps_only_the_backbone():
    main, dla = load(MAIN).model, load(DLA_NUS).model
    assert {k.split('.')[0] if not k.startswith('bbox_head') else k
            for k in changed(main, dla)} == {
        'data_preprocessor', 'backbone', 'neck', 'bbox_head.in_channels',
        'bbox_head.feat_channels'}
    assert dla.backbone.type == 'DLANet' and dla.neck.type == 'DLANeck'
    assert dla.neck.use_dcn  # GPU setting keeps DCN
    assert dla.backbone.init_cfg.type == 'Pretrained'


def test_ablation_ladder_switches_one_component_per_row():
    configs = [load(stem) for stem in [MAIN] + LADDER]
    expected = [
        # row 1 from the full model: everything off
        {'ipd_neck', 'bbox_head.class_groups', 'bbox_head.use_orc',
         'bbox_head.gaussian_radius_scale', 'bbox_head.min_radius'},
        {'bbox_head.gaussian_radius_scale', 'bbox_head.min_radius'},  # + positives
        {'ipd_neck'},  # + IPD
        {'bbox_head.class_groups'},  # + multi-group
        {'bbox_head.use_orc'},  # + ORC
    ]
    for previous, current, want in zip(configs, configs[1:], expected):
        diff = changed(previous.model, current.model)
        assert {k if k.startswith('bbox_head') else k.split('.')[0] for k in diff} == want
        for key in previous.keys() - {'model'}:  # data, schedule, runtime: the same
            assert previous[key] == current[key], key
    assert configs[-1].model == configs[0].model  # the last row is the full model
    row1, row3 = configs[1].model, configs[3].model
    assert row1.ipd_neck is None and row1.bbox_head.class_groups is None
    assert not row1.bbox_head.use_orc and row1.bbox_head.gaussian_radius_scale == 1.0
    assert row3.ipd_neck.virtual_focal == 1000.0


def test_ablation_baseline_is_upstream_smoke():
    """Row 1 has upstream SMOKEMono3D's modules, parameter names and shapes."""
    cfg = load(LADDER[0]).model
    upstream = cfg.copy()
    upstream.type = 'SMOKEMono3D'
    upstream.pop('ipd_neck')
    upstream.bbox_head = dict(SMOKE_HEAD_DEFAULTS, dim_channel=[3, 4, 5], ori_channel=[6, 7],
                              **{k: v for k, v in cfg.bbox_head.items()
                                 if k not in IPD3D_HEAD_KEYS})
    upstream.bbox_head['type'] = 'SMOKEMono3DHead'
    ours, theirs = build_model(cfg), build_model(upstream)
    assert type(theirs).__name__ == 'SMOKEMono3D' and not ours.with_ipd_neck
    assert {k: v.shape for k, v in ours.state_dict().items()} == \
        {k: v.shape for k, v in theirs.state_dict().items()}


def test_kitti_config_is_upstream_smoke_with_ipd3d_parts():
    cfg, smoke = load(KITTI), Config.fromfile(
        str(UPSTREAM / 'smoke' / 'smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py'))
    head = cfg.model.bbox_head
    assert cfg.model.type == 'IPD3D' and head.type == 'IPD3DHead'
    assert head.num_classes == 3 and head.class_groups is None
    assert head.class_names == KITTI_CLASSES == cfg.train_dataloader.dataset.metainfo.classes
    assert head.bbox_coder == smoke.model.bbox_head.bbox_coder  # KITTI priors as upstream
    assert head.use_orc and head.gaussian_radius_scale > 1
    assert cfg.model.ipd_neck.virtual_focal == pytest.approx(721.5377)
    assert cfg.model.neck.get('use_dcn', True)  # GPU setting keeps DCN
    assert {k.split('.')[0] for k in changed(smoke.model, cfg.model)} == {
        'type', 'ipd_neck', 'bbox_head'}
    for key in ('train_dataloader', 'val_dataloader', 'test_dataloader'):
        assert changed(smoke[key], cfg[key]) == {'dataset.type'}, key
        assert cfg[key].dataset.type == 'KittiMono3DDataset'
    for key in ('optim_wrapper', 'param_scheduler', 'train_cfg', 'val_evaluator'):
        assert not changed(smoke[key], cfg[key]), key


def test_zero_shot_class_mapping_hand_case():
    cfg = load(ZERO_SHOT)
    mapping = cfg.model.test_cfg.label_mapping
    assert mapping == [2, -1, -1, -1, -1, 1, -1, 0, -1, -1]
    assert {NUS_CLASSES[i]: KITTI_CLASSES[m] for i, m in enumerate(mapping) if m >= 0} == \
        dict(car='Car', pedestrian='Pedestrian', bicycle='Cyclist')
    # through the detector: nuScenes car, pedestrian, bicycle, truck
    model, _ = fixed_prediction_detector(**cfg.model.test_cfg)
    samples, imgs = blob_batch()
    with torch.no_grad():
        pred = model.predict(dict(imgs=imgs), samples)[0].pred_instances_3d
    classes = cfg.test_dataloader.dataset.metainfo.classes
    assert [classes[i] for i in pred.labels_3d] == ['Car', 'Pedestrian', 'Cyclist']
    assert pred.bboxes_3d.box_dim == 7


def test_zero_shot_keeps_the_network_input_virtual_camera():
    main, zero = load(MAIN), load(ZERO_SHOT)
    nus_scale = [t for t in main.test_pipeline if t.type == 'AffineResize'][0].img_scale
    kitti_scale = [t for t in zero.test_dataloader.dataset.pipeline
                   if t.type == 'AffineResize'][0].img_scale
    # Phi_in = k * Phi: 1600 px nuScenes images, 1242 px KITTI images
    assert main.model.ipd_neck.virtual_focal * nus_scale[0] / 1600 == pytest.approx(
        zero.model.ipd_neck.virtual_focal * kitti_scale[0] / 1242)
    assert all(s % 128 == 0 for s in kitti_scale)  # HourglassNet input
    assert changed(main.model, zero.model) == {'ipd_neck.virtual_focal',
                                              'test_cfg.label_mapping', 'test_cfg.pred_box_dim'}
    for loader in (zero.test_dataloader, zero.val_dataloader):
        assert loader.dataset.type == 'KittiMono3DDataset'
        assert loader.dataset.metainfo.classes == KITTI_CLASSES
    assert [e.type for e in zero.test_evaluator] == ['KittiMetric']


def test_cpu_image_level_ipd_differs_from_the_baseline_only_in_its_pipelines():
    smoke, vcam = load(CPU_SMOKE), load(CPU_VCAM)
    assert vcam.model == smoke.model  # upstream SMOKE, unchanged
    vcam_step = dict(type='VirtualCameraTransform', virtual_focal=1000.0, center='image_center')
    for get in (lambda c: c.train_dataloader.dataset.pipeline,
                lambda c: c.val_dataloader.dataset.pipeline,
                *(lambda c, i=i: c.test_dataloader.dataset.datasets[i].pipeline for i in (0, 1))):
        base, ours = get(smoke), get(vcam)
        assert vcam_step in ours
        i = ours.index(vcam_step)
        assert ours[i + 1 if ours[i + 1].type != 'RandomFlip3D' else i + 2].type == 'AffineResize'
        assert [t for t in ours if t != vcam_step] == base


def test_cpu_synthetic_pair(monkeypatch):
    monkeypatch.setenv('MONO3D_SYNTH_ROOT', '/data/synth/')
    smoke, ipd = load(CPU_SMOKE), load(CPU_IPD)
    assert smoke.data_root == '/data/synth/'
    assert smoke.model.type == 'SMOKEMono3D' and smoke.model.bbox_head.type == 'SMOKEMono3DHead'
    assert changed(smoke.model, ipd.model) == {'type', 'ipd_neck.type', 'ipd_neck.virtual_focal',
                                              'ipd_neck.center'}
    assert ipd.model.type == 'IPD3D' and ipd.model.ipd_neck.virtual_focal == 1000.0
    for cfg in (smoke, ipd):
        assert cfg.model.neck.type == 'mmdet.CTResNetNeck' and not cfg.model.neck.use_dcn
        assert cfg.model.backbone.depth == 18
        assert cfg.train_dataloader.dataset.ann_file == 'nus_front_infos_train.pkl'
        assert cfg.train_dataloader.dataset.data_root == '/data/synth/'
        tests = cfg.test_dataloader.dataset
        assert tests.type == 'ConcatDataset'
        assert [d.ann_file for d in tests.datasets] == ['nus_front_infos_val.pkl',
                                                        'nus_rear_infos_val.pkl']
        assert [e.type for e in cfg.test_evaluator] == ['CameraGroupMetric']
        assert os.path.basename(cfg.val_evaluator[0].ann_file) == 'nus_front_infos_val.pkl'


def test_cpu_two_camera_pair_trains_on_front_and_rear(monkeypatch):
    """The two-camera configs are the single-camera pair with the rear camera's training
    images added (same pipeline, dataset options, model and everything else)."""
    monkeypatch.setenv('MONO3D_SYNTH_ROOT', '/data/synth/')
    for one, two in ((CPU_SMOKE, CPU_SMOKE_2CAM), (CPU_IPD, CPU_IPD_2CAM)):
        single, double = load(one), load(two)
        front, rear = double.train_dataloader.dataset.datasets
        assert double.train_dataloader.dataset.type == 'ConcatDataset'
        assert front == single.train_dataloader.dataset
        assert changed(front, rear) == {'ann_file', 'data_prefix.img'}
        assert (rear.ann_file, rear.data_prefix.img) == ('nus_rear_infos_train.pkl',
                                                         'images/nus_rear')
        for key in ('model', 'test_dataloader', 'val_dataloader', 'optim_wrapper', 'train_cfg'):
            assert double[key] == single[key], key
