"""The package as users meet it: the version gate, registration, config lookup, the wheels."""
import base64
import hashlib
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from mmengine.config import Config

import mono3d_plugins
from mono3d_plugins.cli.mm_tools import package_config
from tests.support.upstream_samples import write_kitti_mono3d_infos

ROOT = Path(__file__).resolve().parents[1]
PTH = 'mono3d_plugins.pth'
QUICKSTART = str(package_config('quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'))


def test_version_gate_names_what_to_install(monkeypatch):
    real = mono3d_plugins._metadata.version

    def fake_version(dist):
        return {'mmcv': '2.2.0', 'mmdet': '3.3.0'}.get(dist, real(dist))

    monkeypatch.setattr(mono3d_plugins._metadata, 'version', fake_version)
    with pytest.raises(ImportError) as err:
        mono3d_plugins.check_mm_stack()
    msg = str(err.value)
    assert 'mmcv==2.2.0 is installed' in msg and '2.0.0rc4 <= mmcv < 2.2.0' in msg
    assert 'MMCV_WITH_OPS=1' in msg and 'mmdet==' not in msg


def test_version_gate_missing_package(monkeypatch):
    def fake_version(dist):
        raise mono3d_plugins._metadata.PackageNotFoundError(dist)

    monkeypatch.setattr(mono3d_plugins._metadata, 'version', fake_version)
    with pytest.raises(ImportError, match='mmdet3d is not installed; install it with: '
                                          'pip install "mmdet3d==1.4.0"'):
        mono3d_plugins.check_mm_stack()


def test_user_config_inherits_package_bases_under_upstream_tools(tmp_path, upstream_testdata):
    """A user's config outside the package: `mono3d_plugins::` bases resolve in a fresh
    interpreter *before* custom_imports runs (mono3d_plugins.pth start-up hook), and the
    modules they name build (the `mono3d_plugins` scope falls back to mmdet3d's registries)."""
    spec = write_kitti_mono3d_infos(tmp_path, upstream_testdata)
    (tmp_path / 'user_cfg.py').write_text(
        "_base_ = ['mmdet3d::_base_/default_runtime.py',\n"
        "          'mono3d_plugins::_base_/datasets/synthetic-kitti-mono3d.py']\n"
        "custom_imports = dict(imports=['mono3d_plugins'], allow_failed_imports=False)\n")
    code = (
        'import sys\n'
        'from mmengine.config import Config\n'
        f'cfg = Config.fromfile({str(tmp_path / "user_cfg.py")!r})\n'
        'from mmdet3d.registry import DATASETS, METRICS\n'
        'from mmengine.registry import init_default_scope\n'
        'init_default_scope(cfg.default_scope)\n'
        f'spec = {spec!r}\n'
        'ds_cfg = cfg.train_dataloader.dataset\n'
        'assert ds_cfg["_scope_"] == "mono3d_plugins"\n'
        'ds_cfg.update(data_root=spec["data_root"], ann_file=spec["ann_file"],\n'
        '              data_prefix=spec["data_prefix"])\n'
        'ds = DATASETS.build(ds_cfg)\n'
        'assert type(ds).__name__ == "KittiMono3DDataset" and len(ds) == 2\n'
        'assert tuple(ds[0]["inputs"]["img"].shape) == (3, 384, 1280)\n'
        'print("ok")\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith('ok')
    assert 'not installed' not in out.stdout + out.stderr


def test_quickstart_config_inherits_upstream_smoke():
    cfg = Config.fromfile(QUICKSTART)
    assert cfg.default_scope == 'mmdet3d'
    assert cfg.model.type == 'SMOKEMono3D' and cfg.model.bbox_head.type == 'SMOKEMono3DHead'
    assert cfg.model.backbone.type == 'mmdet.ResNet' and cfg.model.neck.use_dcn is False
    assert cfg.model.bbox_head.bbox_coder.base_depth == (28.01, 16.32)  # upstream's
    assert cfg.train_dataloader.dataset.type == 'KittiMono3DDataset'
    assert cfg.val_evaluator.type == 'KittiMetric'


def test_cpu_model_base_is_the_quickstart_and_ipd3d_cpu_model():
    """`_base_/models/smoke_res18-ctneck.py` is the CPU SMOKE model of the IPD3D CPU configs
    (which inherit it) and of the quickstart (which inherits upstream SMOKE's KITTI config,
    whose `model` mmengine would not let a second base define): the two must not drift."""
    base = Config.fromfile(str(package_config('_base_/models/smoke_res18-ctneck.py'))).model
    ipd3d_cpu = Config.fromfile(str(package_config(
        'IPD3D/smoke_res18-ctneck_1xb4-cpu_synthetic-nus-mono3d.py'))).model
    assert base == ipd3d_cpu == Config.fromfile(QUICKSTART).model
    assert base.type == 'SMOKEMono3D' and base.backbone.depth == 18
    assert base.neck.type == 'mmdet.CTResNetNeck' and base.neck.use_dcn is False
    assert base.bbox_head.in_channels == base.neck.num_deconv_filters[-1] == 64


def assert_ships_startup_hook(wheel: Path):
    """``mono3d_plugins.pth`` at the wheel's root, equal to the source one, hashed in RECORD."""
    with zipfile.ZipFile(wheel) as archive:
        data = archive.read(PTH)
        record = archive.read(next(n for n in archive.namelist()
                                   if n.endswith('.dist-info/RECORD'))).decode()
    assert data == (ROOT / PTH).read_bytes()
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b'=').decode()
    assert f'{PTH},sha256={digest},{len(data)}' in record.splitlines()


def test_wheel_ships_configs_and_the_startup_hook(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--no-deps',
                          '--no-build-isolation', '-q', '-w', str(tmp_path), str(ROOT)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    wheel = next(tmp_path.glob('mono3d_plugins-*.whl'))
    assert_ships_startup_hook(wheel)
    names = zipfile.ZipFile(wheel).namelist()
    for cfg in ('mono3d_plugins/.mim/configs/_base_/datasets/synthetic-kitti-mono3d.py',
                'mono3d_plugins/.mim/configs/_base_/models/smoke_res18-ctneck.py',
                'mono3d_plugins/.mim/configs/quickstart/'
                'smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'):
        assert cfg in names
    top_level = next(n for n in names if n.endswith('top_level.txt'))
    assert zipfile.ZipFile(wheel).read(top_level).decode().split() == ['mono3d_plugins']

    # installed, the hook sits at the top of the site folder and runs at start-up
    site_dir = tmp_path / 'site'
    out = subprocess.run([sys.executable, '-m', 'pip', 'install', '--no-deps', '-q',
                          '--target', str(site_dir), str(wheel)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert (site_dir / PTH).read_bytes() == (ROOT / PTH).read_bytes()
    code = ('import site, sys; site.addsitedir(sys.argv[1]); '
            'print(any(getattr(f, "mono3d_plugins_scope", False) for f in sys.meta_path))')
    out = subprocess.run([sys.executable, '-S', '-c', code, str(site_dir)],
                         capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.split() == ['True'], out.stderr


def test_editable_wheel_ships_the_startup_hook(tmp_path):
    """The PEP 660 hook as pip calls it (in the source folder, backend-path on sys.path)."""
    code = ('import sys; sys.path.insert(0, "tools"); import pth_backend; '
            'print(pth_backend.build_editable(sys.argv[1]))')
    out = subprocess.run([sys.executable, '-c', code, str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    wheel = tmp_path / out.stdout.split()[-1]
    assert wheel.name.endswith('.whl') and '.editable' in wheel.name
    assert_ships_startup_hook(wheel)


def _resized(pipeline, img_scale):
    return [dict(step, img_scale=img_scale) if step['type'] == 'AffineResize' else step
            for step in pipeline]


def _without_depth_map(pipeline):
    """GAC3D's steps as SMOKE's: no depth map, each depth-aware step as its plain one."""
    plain = dict(RandomFlip3DWithDepth='RandomFlip3D', AffineResizeWithDepth='AffineResize',
                 PackGAC3DInputs='Pack3DDetInputs')
    return [dict(step, type=plain.get(step['type'], step['type'])) for step in pipeline
            if step['type'] not in ('LoadDepthMap', 'RandomShiftScale')]


def test_configs_that_cannot_inherit_the_pipelines_base_keep_its_pipelines(tmp_path,
                                                                           monkeypatch):
    """`_base_/pipelines/smoke-mono3d.py` is SMOKE's mono pipelines; configs with an upstream
    base that defines `train_pipeline` (mmengine refuses a second base defining it) retype
    them: the quickstart (upstream SMOKE), the IPD3D nuScenes config (nus-mono3d) and the
    GAC3D KITTI config (kitti-mono3d, plus the depth map and RandomShiftScale). They must not
    drift from the base."""
    base = Config.fromfile(str(package_config('_base_/pipelines/smoke-mono3d.py')))
    quickstart = Config.fromfile(QUICKSTART)
    assert quickstart.train_pipeline == _resized(base.train_pipeline, (640, 192))
    assert quickstart.test_pipeline == _resized(base.test_pipeline, (640, 192))

    nus_classes = ['car', 'truck', 'trailer', 'bus', 'construction_vehicle', 'bicycle',
                   'motorcycle', 'pedestrian', 'traffic_cone', 'barrier']
    priors = tmp_path / 'priors.json'
    priors.write_text(json.dumps(dict(classes=nus_classes, base_depth=[30.0, 15.0],
                                      base_dims=[[1.0, 1.0, 1.0]] * len(nus_classes))))
    monkeypatch.setenv('IPD3D_NUS_PRIORS', str(priors))
    ipd3d = Config.fromfile(str(package_config('IPD3D/ipd3d_hourglass104_8xb4-24e_nus-mono3d.py')))
    assert ipd3d.train_pipeline == _resized(base.train_pipeline, (896, 512))
    assert ipd3d.test_pipeline == _resized(base.test_pipeline, (896, 512))

    gac3d = Config.fromfile(
        str(package_config('GAC3D/gac3d_res18-ctneck_1xb8-70e_kitti-mono3d.py')))
    assert _without_depth_map(gac3d.train_pipeline) == base.train_pipeline
    assert _without_depth_map(gac3d.test_pipeline) == base.test_pipeline
    assert {'LoadDepthMap', 'RandomShiftScale'} <= {step.type for step in gac3d.train_pipeline}
