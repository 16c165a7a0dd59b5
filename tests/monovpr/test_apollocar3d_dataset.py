"""ApolloCar3DDataset + the real mmdet pipeline on the converted synthetic world, end to end."""
import os.path as osp
import pickle

import numpy as np
import pytest
import torch
from mmdet.structures.mask import BitmapMasks
from mmengine.registry import init_default_scope

from mono3d_plugins.datasets.apollocar3d_raw import camera_matrix
from mono3d_plugins.geometry import CameraInputError, mesh_silhouette, points_to_pixels
from mono3d_plugins.monovpr import ApolloCar3DDataset
from tests.support.apollocar3d_world import converted_world, pipeline


@pytest.fixture(scope='module')
def converted(tmp_path_factory):
    init_default_scope('mmdet3d')
    return converted_world(str(tmp_path_factory.mktemp('apollo_dataset')), train=4, val=2,
                           seed=1)


def dataset(converted, split='train', **kwargs):
    from mmdet3d.registry import DATASETS
    cfg = dict(type='ApolloCar3DDataset', data_root=converted['raw'],
               ann_file=converted['infos'][split], pipeline=pipeline(), **kwargs)
    return DATASETS.build(cfg)


def faces_of(converted):
    with np.load(converted['world']['world_file']) as data:
        return data['faces']


def test_packed_ground_truth_is_what_the_generator_placed(converted):
    ds = dataset(converted)
    assert isinstance(ds, ApolloCar3DDataset) and len(ds) == 4
    faces = faces_of(converted)
    seen = 0
    for i in range(len(ds)):
        out = ds[i]
        sample = out['data_samples']
        name = osp.basename(sample.img_path)[:-4]
        cars = [c for c, inst in zip(converted['world']['cars'][name],
                                     ds.get_data_info(i)['instances'])
                if not inst['ignore_flag']]
        gt = sample.gt_instances
        h, w = sample.ori_shape
        assert out['inputs'].shape == (3, h, w)
        assert len(gt) == len(cars)
        cam2img = torch.as_tensor(sample.cam2img)
        np.testing.assert_allclose(sample.cam2img, camera_matrix(converted['world']['camera']))
        assert gt.translations.dtype == torch.float32 and gt.car_ids.dtype == torch.int64
        assert isinstance(gt.masks, BitmapMasks)
        for k, car in enumerate(cars):
            torch.testing.assert_close(gt.translations[k], torch.tensor(car['translation'],
                                                                         dtype=torch.float32))
            torch.testing.assert_close(gt.rotations[k], torch.tensor(car['euler'],
                                                                      dtype=torch.float32))
            assert gt.car_ids[k].item() == car['car_id'] and gt.labels[k].item() == 0
            mask = gt.masks.masks[k].astype(bool)
            full = mesh_silhouette(car['vertices'], faces, sample.cam2img, (h, w))
            assert not (mask & ~full).any()        # visible part of the silhouette
            rows, cols = np.nonzero(mask)
            box = gt.bboxes.tensor[k].tolist()
            assert box == [cols.min(), rows.min(), cols.max() + 1.0, rows.max() + 1.0]
            if mask.sum() == full.sum() and mask.sum() > 30:
                # unoccluded: the projected centre is near the silhouette's centroid
                uv = points_to_pixels(gt.translations[k].double(), cam2img.double())[0]
                centroid = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
                size = np.array([box[2] - box[0], box[3] - box[1]])
                assert np.all(np.abs(uv.numpy() - centroid) < 0.2 * size + 1.0)
                seen += 1
    assert seen >= 3


def test_resize_rescales_cam2img_boxes_and_masks(converted):
    plain = dataset(converted)[0]['data_samples']
    ds = dataset(converted)
    ds.pipeline = ds.pipeline.__class__(pipeline(scale=(128, 100)))
    small = ds[0]['data_samples']
    sx, sy = 128 / plain.ori_shape[1], 100 / plain.ori_shape[0]
    np.testing.assert_allclose(small.cam2img, np.diag([sx, sy, 1.0]) @ plain.cam2img, rtol=1e-6)
    assert small.img_shape == (100, 128) and small.gt_instances.masks.masks.shape[1:] == (100,
                                                                                        128)
    torch.testing.assert_close(small.gt_instances.bboxes.tensor,
                               plain.gt_instances.bboxes.tensor * torch.tensor([sx, sy, sx, sy]))
    # the projection of the 3D translation moves with the image
    t = plain.gt_instances.translations.double()
    uv_plain = points_to_pixels(t, torch.as_tensor(plain.cam2img))[0]
    uv_small = points_to_pixels(t, torch.as_tensor(small.cam2img))[0]
    torch.testing.assert_close(uv_small, uv_plain * torch.tensor([sx, sy], dtype=torch.float64))
    torch.testing.assert_close(small.gt_instances.translations, plain.gt_instances.translations)


def test_empty_images_kept_or_filtered(converted, tmp_path):
    with open(converted['infos']['train'], 'rb') as f:
        infos = pickle.load(f)
    infos['data_list'][0]['instances'] = []
    path = str(tmp_path / 'infos.pkl')
    with open(path, 'wb') as f:
        pickle.dump(infos, f)
    kept = dataset(dict(converted, infos={'train': path}))
    assert len(kept) == 4
    gt = kept[0]['data_samples'].gt_instances
    assert len(gt) == 0 and gt.translations.shape == (0, 3) and gt.car_ids.shape == (0, )
    filtered = dataset(dict(converted, infos={'train': path}),
                       filter_cfg=dict(filter_empty_gt=True))
    assert len(filtered) == 3


def test_bad_infos_are_named(converted, tmp_path):
    with open(converted['infos']['train'], 'rb') as f:
        infos = pickle.load(f)
    infos['data_list'][1]['cam2img'] = [[0.0, 0, 1], [0, 1, 1], [0, 0, 1]]
    path = str(tmp_path / 'bad.pkl')
    with open(path, 'wb') as f:
        pickle.dump(infos, f)
    with pytest.raises(CameraInputError, match=r'bad.pkl sample_idx=1.*non-positive focal'):
        dataset(dict(converted, infos={'train': path}))
    infos['data_list'][1]['cam2img'] = infos['data_list'][0]['cam2img']
    del infos['data_list'][1]['instances'][0]['car_id']
    with open(path, 'wb') as f:
        pickle.dump(infos, f)
    with pytest.raises(KeyError, match=r"sample_idx=1.*instance 0 misses the keys \['car_id'\]"):
        dataset(dict(converted, infos={'train': path}))
