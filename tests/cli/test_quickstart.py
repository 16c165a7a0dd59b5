"""The quickstart end to end at a tiny size: data, training with the progress bar,
KittiMetric + CameraGroupMetric on both cameras, pictures through Mono3DInferencer, report."""
import json
import re

import cv2
import pytest

from mono3d_plugins.cli import quickstart


def test_help_documents_the_knobs(capsys):
    with pytest.raises(SystemExit):
        quickstart.main(['--help'])
    text = capsys.readouterr().out
    for knob in ('--frames', '--epochs', '--seed', '--work-dir', '--model', '--val-frames'):
        assert knob in text


@pytest.mark.slow
def test_tiny_quickstart_writes_report_pictures_and_reuses_its_data(tmp_path, capsys):
    work = tmp_path / 'qs'
    args = ['--work-dir', str(work), '--frames', '8', '--val-frames', '3', '--epochs', '1',
            '--seed', '1', '--input-width', '256', '--pictures', '1', '--threads', '2']
    report = quickstart.main(args)
    out = capsys.readouterr()
    assert 'train:' in out.err and 'it' in out.err  # the progress bar
    assert re.search(r'\] train: [0-9.]+ s', out.out) and 'evaluate:' in out.out
    saved = json.loads((work / 'report.json').read_text())
    assert saved['cameras'].keys() == {'kitti', 'unseen'}
    for camera in saved['cameras'].values():
        for cls in ('Car', 'Pedestrian', 'Cyclist'):
            assert all(0.0 <= v <= 100.0 for v in camera['ap40_moderate'][cls].values())
        assert camera['car_depth']['matched'] == len(camera['car_depth_pairs'])
    assert saved['setup']['iterations'] == 1 and saved['setup']['input_size'] == [256, 64]
    text = (work / 'report.md').read_text()
    pictures = re.findall(r'!\[[^]]*\]\(([^)]+)\)', text)
    assert len(pictures) == 2 * 2 + 2  # boxes + BEV per camera, depth and loss plots
    for picture in pictures:
        assert cv2.imread(str(work / picture)) is not None, picture
    numbers = re.findall(r'^\| kitti \(training\) \| ([0-9.]+) \| ([0-9.-]+) \|', text, re.M)
    assert numbers and float(numbers[0][0]) == pytest.approx(721.5, abs=0.1)
    assert report['cameras'] == saved['cameras']
    # a second run reuses the data
    quickstart.main(args)
    assert 'data: reused' in capsys.readouterr().out
