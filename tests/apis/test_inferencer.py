"""Mono3DInferencer: images with their own cameras through a config's test pipeline; bad
configs / checkpoints / images fail with one line before anything is written."""
import json

import cv2
import numpy as np
import pytest
import torch

from mono3d_plugins.apis import CameraCalib, Mono3DInferencer, Mono3DInputError, input_size
from mono3d_plugins.cli.mm_tools import package_config
from mono3d_plugins.synthetic import PRESETS, render, sample_scene

QUICKSTART = package_config('quickstart/ipd3d_res18-dlaneck_1xb8-cpu_synthetic-kitti-mono3d.py')
SMOKE = package_config('quickstart/smoke_res18-ctneck_1xb4-cpu_synthetic-kitti-mono3d.py')


@pytest.fixture(scope='module')
def inferencer():
    torch.manual_seed(0)
    inf = Mono3DInferencer(str(QUICKSTART), score_thr=0.0)
    # random weights score every peak ~0.1: keep the 20 best so that there are boxes
    inf.model.bbox_head.test_cfg.update(score_thr=0.0, topk=20)
    return inf


@pytest.fixture(scope='module')
def kitti_frame(tmp_path_factory):
    root = tmp_path_factory.mktemp('frame')
    spec = PRESETS['kitti']
    result = render(sample_scene(5, 0, 'kitti'), spec)
    path = root / 'frame.png'
    cv2.imwrite(str(path), result.image)
    return path, spec.cam2img


def test_input_size_keeps_the_config_width_and_the_aspect():
    assert input_size(512, 1242, 375) == (512, 160)
    assert input_size(1280, 1242, 375) == (1280, 384)
    assert input_size(512, 1600, 900) == (512, 288)
    assert input_size(512, 100, 4000) == (512, 20480)
    assert input_size(512, 4000, 10) == (512, 32)


def test_predictions_are_the_models_in_the_original_camera(inferencer, kitti_frame, tmp_path):
    path, cam2img = kitti_frame
    result = inferencer(str(path), cam2img, out_dir=str(tmp_path / 'out'))
    (pred, ), (paths, ) = result['predictions'], result['visualization']
    sample = inferencer.predict(str(path), CameraCalib(np.asarray(cam2img)))
    inst = sample.pred_instances_3d
    assert len(pred['boxes']) == len(inst.scores_3d) == 20
    for box, ref, score, label in zip(pred['boxes'], inst.bboxes_3d.tensor.numpy(),
                                      inst.scores_3d.numpy(), inst.labels_3d.numpy()):
        np.testing.assert_allclose([box[k] for k in ('x', 'y', 'z', 'l', 'h', 'w', 'yaw')],
                                   ref[:7], atol=1e-4)
        assert box['score'] == pytest.approx(float(score), abs=1e-4)
        assert box['label'] == ['Pedestrian', 'Cyclist', 'Car'][int(label)]
    # the predicted sample carries the real camera again (IPD's virtual one undone)
    np.testing.assert_allclose(np.asarray(sample.metainfo['cam2img'])[:3, :3],
                               np.asarray(cam2img)[:3, :3])
    assert json.loads(open(paths['json']).read())['boxes'] == pred['boxes']
    drawn = cv2.imread(paths['image'])
    assert drawn.shape == cv2.imread(str(path)).shape
    assert cv2.imread(paths['bev']) is not None


def test_saved_weights_load_back_and_predict_the_same(inferencer, kitti_frame, tmp_path):
    path, cam2img = kitti_frame
    ckpt = tmp_path / 'model.pth'
    torch.save(dict(state_dict=inferencer.model.state_dict(),
                    meta=dict(dataset_meta=dict(classes=['Pedestrian', 'Cyclist', 'Car']))),
               ckpt)
    again = Mono3DInferencer(str(QUICKSTART), str(ckpt), score_thr=0.0)
    again.model.bbox_head.test_cfg.update(score_thr=0.0, topk=20)
    a = inferencer(str(path), cam2img)['predictions'][0]['boxes']
    b = again(str(path), cam2img)['predictions'][0]['boxes']
    assert a == b and len(a) == 20


def test_checkpoint_of_another_model_fails(tmp_path):
    from mmdet3d.registry import MODELS
    from mmengine.config import Config
    other = MODELS.build(Config.fromfile(str(SMOKE)).model)  # full-width ResNet-18 SMOKE
    ckpt = tmp_path / 'smoke.pth'
    torch.save(dict(state_dict=other.state_dict()), ckpt)
    with pytest.raises(Mono3DInputError, match='does not fit the model') as err:
        Mono3DInferencer(str(QUICKSTART), str(ckpt))
    assert '\n' not in str(err.value)
    (tmp_path / 'text.pth').write_text('not a checkpoint')
    with pytest.raises(Mono3DInputError, match='cannot be read'):
        Mono3DInferencer(str(QUICKSTART), str(tmp_path / 'text.pth'))
    with pytest.raises(Mono3DInputError, match='no such file'):
        Mono3DInferencer(str(QUICKSTART), str(tmp_path / 'missing.pth'))


def test_configs_without_a_monocular_model_fail(tmp_path):
    no_model = tmp_path / 'no_model.py'
    no_model.write_text('a = 1\n')
    with pytest.raises(Mono3DInputError, match='has no model'):
        Mono3DInferencer(str(no_model))
    lidar = tmp_path / 'votenet.py'
    lidar.write_text("model = dict(type='VoteNet')\n")
    with pytest.raises(Mono3DInputError, match='not a monocular 3D detector'):
        Mono3DInferencer(str(lidar))
    with pytest.raises(Mono3DInputError, match='no such file'):
        Mono3DInferencer(str(tmp_path / 'missing.py'))


def test_bad_images_fail_before_anything_is_written(inferencer, kitti_frame, tmp_path):
    path, cam2img = kitti_frame
    out = tmp_path / 'out'
    not_image = tmp_path / 'notes.png'
    not_image.write_text('hello')
    for image, message in ((tmp_path / 'missing.png', 'no such file'),
                           (not_image, 'not an image')):
        with pytest.raises(Mono3DInputError, match=message):
            inferencer([str(path), str(image)], cam2img, out_dir=str(out))
        assert not out.exists()
    with pytest.raises(Mono3DInputError, match='non-positive focal'):
        inferencer(str(path), np.diag([0.0, 700.0, 1.0]), out_dir=str(out))
    with pytest.raises(Mono3DInputError, match='2 images but 3 cameras'):
        inferencer([str(path)] * 2, [cam2img] * 3, out_dir=str(out))
    assert not out.exists()
