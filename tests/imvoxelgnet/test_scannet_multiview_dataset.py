"""ScanNetMultiViewDataset + the multi-view pipeline -> the detector's input contract, and
upstream IndoorMetric on it."""
import pickle

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, METRICS, MODELS
from mmengine.dataset import pseudo_collate

from mono3d_plugins.geometry import CameraInputError

PIPELINE = [
    dict(type='LoadAnnotations3D'),
    dict(type='MultiViewImages', n_views=4, sampling='even',
         transforms=[dict(type='LoadImageFromFile'),
                     dict(type='Resize', scale=(32, 24), keep_ratio=True)]),
    dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes_3d', 'gt_labels_3d']),
]


def _dataset(root, split='train', pipeline=PIPELINE, **kwargs):
    return DATASETS.build(dict(type='ScanNetMultiViewDataset', data_root=str(root),
                               ann_file=f'multiview_infos_{split}.pkl', pipeline=pipeline,
                               **kwargs))


def test_samples_follow_the_multiview_contract(rooms_root):
    root, _ = rooms_root
    dataset = _dataset(root)
    assert len(dataset) == 2 and dataset.metainfo['classes'][-1] == 'garbagebin'
    with open(root / 'multiview_infos_train.pkl', 'rb') as f:
        info = pickle.load(f)['data_list'][0]
    sample = dataset[0]
    assert sample['inputs']['img'].shape == (4, 3, 24, 32)
    meta = sample['data_samples'].metainfo
    assert len(meta['depth2img']) == 4 and meta['depth2img'][0].shape == (4, 4)
    assert meta['img_shape'] == (24, 32) and meta['scale_factor'] == (1.0, 1.0)
    assert meta['sample_idx'] == 0 and len(meta['img_path']) == 4  # mmengine: the index
    np.testing.assert_allclose(meta['axis_align_matrix'], info['axis_align_matrix'])
    boxes = sample['data_samples'].gt_instances_3d.bboxes_3d
    expected = np.array([i['bbox_3d'] for i in info['instances']])
    np.testing.assert_allclose(boxes.gravity_center.numpy(), expected[:, :3], atol=1e-5)
    np.testing.assert_allclose(boxes.dims.numpy(), expected[:, 3:], atol=1e-5)
    np.testing.assert_array_equal(sample['data_samples'].gt_instances_3d.labels_3d.numpy(),
                                  [i['bbox_label_3d'] for i in info['instances']])
    view = next(iter(info['images'].values()))  # 'even' starts with the first view
    np.testing.assert_allclose(meta['depth2img'][0],
                               np.diag([0.5, 0.5, 1, 1]) @ np.asarray(view['depth2img']),
                               rtol=1e-5, atol=1e-4)
    preprocessor = MODELS.build(dict(type='Det3DDataPreprocessor', mean=[123.675, 116.28, 103.53],
                                     std=[58.395, 57.12, 57.375], bgr_to_rgb=True,
                                     pad_size_divisor=32))
    batch = preprocessor(pseudo_collate([dataset[0], dataset[1]]), training=True)
    assert batch['inputs']['imgs'].shape == (2, 4, 3, 32, 32)


def test_bad_infos_raise_naming_the_sample(rooms_root, tmp_path):
    root, _ = rooms_root
    with open(root / 'multiview_infos_train.pkl', 'rb') as f:
        data = pickle.load(f)
    data['data_list'][1]['images'] = {}
    bad = tmp_path / 'no_views.pkl'
    with open(bad, 'wb') as f:
        pickle.dump(data, f)
    with pytest.raises(CameraInputError, match='sample_idx=scene0001_00.*images is missing'):
        DATASETS.build(dict(type='ScanNetMultiViewDataset', data_root=str(root),
                            ann_file=str(bad), pipeline=PIPELINE))
    with open(root / 'multiview_infos_train.pkl', 'rb') as f:
        data = pickle.load(f)
    view_id = next(iter(data['data_list'][0]['images']))
    data['data_list'][0]['images'][view_id]['depth2img'][2][2] = float('nan')
    with open(bad, 'wb') as f:
        pickle.dump(data, f)
    with pytest.raises(CameraInputError, match=rf"scene0000_00.*view '{view_id}'.*non-finite"):
        DATASETS.build(dict(type='ScanNetMultiViewDataset', data_root=str(root),
                            ann_file=str(bad), pipeline=PIPELINE))


def test_indoor_metric_scores_the_ground_truth_as_perfect(rooms_root):
    """Upstream IndoorMetric on the packed samples: the GT boxes as predictions give
    mAP 1 at 0.25 and 0.5; the boxes shifted by 1 m give 0."""
    root, _ = rooms_root
    dataset = _dataset(root, split='val', pipeline=PIPELINE[1:], test_mode=True)
    metric = METRICS.build(dict(type='IndoorMetric'))
    metric.dataset_meta = dataset.metainfo
    shifted = METRICS.build(dict(type='IndoorMetric'))
    shifted.dataset_meta = dataset.metainfo
    for index in range(len(dataset)):
        sample = dataset[index]['data_samples']
        gt = sample.eval_ann_info
        boxes, labels = gt['gt_bboxes_3d'], torch.as_tensor(gt['gt_labels_3d'])
        for target, offset in ((metric, 0.0), (shifted, 1.0)):
            moved = boxes.clone()
            moved.translate(torch.tensor([offset, 0.0, 0.0]))
            pred = dict(bboxes_3d=moved, scores_3d=torch.ones(len(labels)), labels_3d=labels)
            target.process({}, [dict(pred_instances_3d=pred, eval_ann_info=gt)])
    perfect = metric.evaluate(len(dataset))
    assert perfect['mAP_0.25'] == pytest.approx(1.0) and perfect['mAP_0.50'] == pytest.approx(1.0)
    assert shifted.evaluate(len(dataset))['mAP_0.50'] == pytest.approx(0.0)


def test_boxes_carry_a_zero_yaw_unless_asked_not_to(rooms_root):
    root, _ = rooms_root
    yaw = _dataset(root)[0]['data_samples'].gt_instances_3d.bboxes_3d
    plain = _dataset(root, box_with_yaw=False)[0]['data_samples'].gt_instances_3d.bboxes_3d
    assert yaw.with_yaw and not plain.with_yaw
    np.testing.assert_array_equal(yaw.tensor.numpy(), plain.tensor.numpy())
    assert (yaw.tensor[:, 6] == 0).all()
