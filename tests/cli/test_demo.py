"""mono3d-demo: a real KITTI frame with its calib file, a synthetic nuScenes-camera frame
with --intrinsics, and every kind of bad input (one line, exit status 2, nothing written)."""
import json
from pathlib import Path
from types import SimpleNamespace

import cv2
import pytest

from mono3d_plugins.cli import demo as demo_cli
from mono3d_plugins.cli.mm_tools import package_config
from mono3d_plugins.synthetic import PRESETS, render, sample_scene

CONFIG = str(package_config('quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py'))


@pytest.fixture
def demo(capsys):
    """Runs ``mono3d-demo ARGS`` in this process: (returncode, stdout, stderr)."""
    def run(*args):
        try:
            code = demo_cli.main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)
    return run


def _check_outputs(out: Path, image: Path, run):
    assert run.returncode == 0, run.stderr[-2000:]
    stem = image.stem
    drawn = cv2.imread(str(out / f'{stem}_boxes.png'))
    assert drawn.shape == cv2.imread(str(image)).shape
    assert cv2.imread(str(out / f'{stem}_bev.png')) is not None
    saved = json.loads((out / f'{stem}.json').read_text())
    assert saved['image'].endswith(image.name)
    for box in saved['boxes']:
        assert set(box) >= {'x', 'y', 'z', 'l', 'h', 'w', 'yaw', 'score', 'label'}
    return saved


def test_demo_on_the_real_kitti_frame_with_its_calib_file(demo, upstream_testdata, tmp_path):
    image = Path(upstream_testdata) / 'kitti' / 'training' / 'image_2' / '000000.png'
    calib = Path(upstream_testdata) / 'kitti' / 'training' / 'calib' / '000000.pkl'
    run = demo(image, '--config', CONFIG, '--calib', calib, '--out', tmp_path / 'out',
               '--score-thr', '0')
    saved = _check_outputs(tmp_path / 'out', image, run)
    assert saved['cam2img'][0][0] == pytest.approx(707.0493)  # P2 of the calib file
    assert 'boxes ->' in run.stdout


@pytest.fixture(scope='module')
def nus_frame(tmp_path_factory):
    spec = PRESETS['nus_front']
    path = tmp_path_factory.mktemp('nus') / 'nus_front.png'
    cv2.imwrite(str(path), render(sample_scene(3, 0, 'kitti'), spec).image)
    return path, f'{spec.fx},{spec.fy},{spec.cx},{spec.cy}'


def test_demo_on_a_synthetic_nuscenes_camera_frame_with_intrinsics(demo, nus_frame, tmp_path):
    image, intrinsics = nus_frame
    run = demo(image, '--config', CONFIG, '--intrinsics', intrinsics, '--out', tmp_path / 'o')
    saved = _check_outputs(tmp_path / 'o', image, run)
    assert saved['cam2img'][0][0] == pytest.approx(PRESETS['nus_front'].fx)


BAD = {
    'missing image': (['MISSING'], ['--intrinsics', '700,700,600,180'], 'no such file'),
    'not an image': (['TEXT'], ['--intrinsics', '700,700,600,180'], 'not an image'),
    'three intrinsics': (['IMG'], ['--intrinsics', '700,700,600'],
                         'four positive finite numbers'),
    'negative intrinsics': (['IMG'], ['--intrinsics', '700,-700,600,180'],
                            'four positive finite numbers'),
    'non-finite intrinsics': (['IMG'], ['--intrinsics', '700,nan,600,180'],
                              'four positive finite numbers'),
    'calib without P2': (['IMG'], ['--calib', 'TEXT'], 'not a KITTI calib file'),
    'nuScenes calib not JSON': (['IMG'], ['--nus-calib', 'TEXT'], 'not JSON'),
    'config without a model': (['IMG'], ['--intrinsics', '700,700,600,180', '--config',
                                         'NOMODEL'], 'has no model'),
    'checkpoint of another model': (['IMG'], ['--intrinsics', '700,700,600,180',
                                              '--checkpoint', 'OTHER'], 'does not fit'),
}


@pytest.fixture(scope='module')
def bad_inputs(tmp_path_factory, nus_frame):
    import torch
    root = tmp_path_factory.mktemp('bad')
    (root / 'notes.png').write_text('P2 is not here\n')
    (root / 'nomodel.py').write_text('a = 1\n')
    torch.save(dict(state_dict={'backbone.conv1.weight': torch.zeros(3)}), root / 'other.pth')
    return dict(MISSING=root / 'missing.png', TEXT=root / 'notes.png', IMG=nus_frame[0],
                NOMODEL=root / 'nomodel.py', OTHER=root / 'other.pth')


@pytest.mark.parametrize('case', list(BAD))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(demo, case, bad_inputs, tmp_path):
    images, options, message = BAD[case]
    images = [bad_inputs[i] for i in images]
    options = [str(bad_inputs.get(o, o)) for o in options]
    if '--config' not in options:
        options += ['--config', CONFIG]
    out = tmp_path / 'out'
    run = demo(*images, *options, '--out', out)
    assert run.returncode == 2
    errors = [line for line in run.stderr.splitlines() if line.startswith('mono3d-demo: error')]
    assert len(errors) == 1 and message in errors[0], run.stderr[-2000:]
    assert not out.exists()


def test_help_lists_the_camera_options(demo):
    run = demo('--help')
    assert run.returncode == 0
    for option in ('--intrinsics', '--calib', '--nus-calib', '--depth', '--checkpoint'):
        assert option in run.stdout


@pytest.fixture(scope='module')
def kitti_frame_with_depth(tmp_path_factory):
    from mono3d_plugins import synthetic
    root = tmp_path_factory.mktemp('gac3d')
    synthetic.generate(root, frames=1, val_frames=0, cameras=('kitti',), seed=4, progress=False)
    spec = PRESETS['kitti']
    return (root / 'images' / 'kitti' / '000000.png', root / 'depth' / 'kitti' / '000000.png',
            f'{spec.fx},{spec.fy},{spec.cx},{spec.cy}')


GAC3D = 'GAC3D/gac3d_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py'


def test_demo_runs_gac3d_with_its_external_depth_map(demo, kitti_frame_with_depth, tmp_path):
    image, depth, intrinsics = kitti_frame_with_depth
    config = package_config(GAC3D)
    run = demo(image, '--config', config, '--intrinsics', intrinsics, '--depth', depth,
               '--out', tmp_path / 'o', '--score-thr', '0')
    _check_outputs(tmp_path / 'o', image, run)
    # without the depth map it wants: one line, nothing written
    run = demo(image, '--config', config, '--intrinsics', intrinsics, '--out', tmp_path / 'x')
    assert run.returncode == 2 and 'pass --depth' in run.stderr
    assert not (tmp_path / 'x').exists()
    # a depth map of another size
    small = tmp_path / 'small.png'
    cv2.imwrite(str(small), cv2.imread(str(depth), cv2.IMREAD_UNCHANGED)[:100, :200])
    run = demo(image, '--config', config, '--intrinsics', intrinsics, '--depth', small,
               '--out', tmp_path / 'x')
    assert run.returncode == 2 and 'is 200x100 but image' in run.stderr
    assert not (tmp_path / 'x').exists()
