"""Bad camera input in infos raises errors that name the file, the sample and the key."""
import copy
import pickle

import numpy as np
import pytest
from mmdet3d.registry import DATASETS

from mono3d_plugins.geometry import CameraInputError
from tests.support.upstream_samples import write_kitti_mono3d_infos, write_nuscenes_mono3d_infos

MODALITY = dict(use_lidar=False, use_camera=True)


def _rewrite(ann_file, edit):
    with open(ann_file, 'rb') as f:
        infos = pickle.load(f)
    edit(infos['data_list'])
    out = ann_file.replace('.pkl', '_edited.pkl')
    with open(out, 'wb') as f:
        pickle.dump(infos, f)
    return out


def _build_kitti(spec, ann_file, test_mode=False):
    return DATASETS.build(dict(
        type='KittiMono3DDataset', data_root=spec['data_root'], ann_file=ann_file,
        data_prefix=spec['data_prefix'], pipeline=[], modality=MODALITY, box_type_3d='Camera',
        metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car']), test_mode=test_mode))


@pytest.fixture
def kitti_spec(upstream_testdata, tmp_path):
    return write_kitti_mono3d_infos(tmp_path, upstream_testdata)


def test_valid_kitti_infos_equal_upstream(kitti_spec):
    ours = _build_kitti(kitti_spec, kitti_spec['ann_file'])
    upstream = DATASETS.build(dict(
        type='KittiDataset', data_root=kitti_spec['data_root'], ann_file=kitti_spec['ann_file'],
        data_prefix=kitti_spec['data_prefix'], pipeline=[], modality=MODALITY,
        load_type='fov_image_based', box_type_3d='Camera',
        metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car'])))
    assert len(ours) == len(upstream) == 2
    for i in range(len(ours)):
        a, b = ours.get_data_info(i), upstream.get_data_info(i)
        assert a['img_path'] == b['img_path']
        np.testing.assert_array_equal(a['ann_info']['gt_bboxes_3d'].tensor,
                                      b['ann_info']['gt_bboxes_3d'].tensor)


def test_kitti_image_without_objects_loads_and_trains(kitti_spec):
    """Upstream KittiDataset raises IndexError on an image without objects (its empty
    ``gt_bboxes_labels`` is 0-d); ours loads it: skipped in training as upstream does with
    ``filter_empty_gt`` (the default), empty targets through the SMOKE pipeline without."""
    def empty_frame(data_list):
        data_list[1]['instances'] = []
        data_list[1]['cam_instances']['CAM2'] = []
    ann_file = _rewrite(kitti_spec['ann_file'], empty_frame)
    upstream = dict(type='KittiDataset', data_root=kitti_spec['data_root'], ann_file=ann_file,
                    data_prefix=kitti_spec['data_prefix'], pipeline=[], modality=MODALITY,
                    load_type='fov_image_based', box_type_3d='Camera',
                    metainfo=dict(classes=['Pedestrian', 'Cyclist', 'Car']))
    with pytest.raises(IndexError):
        DATASETS.build(upstream)
    pipeline = [
        dict(type='LoadImageFromFileMono3D'),
        dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
             with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
        dict(type='AffineResize', img_scale=(320, 96), down_ratio=4),
        dict(type='Pack3DDetInputs', keys=['img', 'gt_bboxes', 'gt_bboxes_labels',
                                           'gt_bboxes_3d', 'gt_labels_3d', 'centers_2d',
                                           'depths'])]
    ours = dict(upstream, type='KittiMono3DDataset', pipeline=pipeline)
    dataset = DATASETS.build(ours)
    ann = dataset.get_data_info(1)['ann_info']
    for key in ('gt_labels_3d', 'gt_bboxes_labels', 'gt_bboxes', 'centers_2d', 'depths'):
        assert len(ann[key]) == 0, key
    assert dataset.prepare_data(1) is None
    dataset = DATASETS.build(dict(ours, filter_empty_gt=False))
    sample = dataset[1]['data_samples']
    assert len(sample.gt_instances_3d) == 0 and len(sample.gt_instances) == 0
    assert len(dataset[0]['data_samples'].gt_instances_3d) > 0  # the other frame unchanged


@pytest.mark.parametrize('edit, message', [
    (lambda dl: dl[1]['images']['CAM2'].pop('cam2img'),
     r"sample 1: key images\['CAM2'\]\[cam2img\] is missing"),
    (lambda dl: dl[1]['images']['CAM2'].__setitem__('cam2img', np.full((4, 4), np.inf).tolist()),
     r'sample 1: .*non-finite'),
    (lambda dl: dl[1]['images']['CAM2']['cam2img'][0].__setitem__(0, 0.0),
     r'sample 1: .*non-positive focal length'),
    (lambda dl: dl[1]['images']['CAM2'].__setitem__('img_path', 'nope.png'),
     r"sample 1: image images\['CAM2'\]\[img_path\] = '.*nope.png' does not exist"),
    (lambda dl: dl[0].pop('cam_instances'), r"sample 0: key cam_instances\['CAM2'\] is missing"),
])
def test_bad_kitti_camera_input(kitti_spec, edit, message):
    ann_file = _rewrite(kitti_spec['ann_file'], edit)
    with pytest.raises(CameraInputError, match=message) as err:
        _build_kitti(kitti_spec, ann_file)
    assert 'kitti_mono3d_infos_edited.pkl' in str(err.value)


def test_nuscenes_frame_without_cam_instances_is_rejected(upstream_testdata, tmp_path):
    """Upstream NuScenesDataset would silently yield a sample with no targets."""
    spec = write_nuscenes_mono3d_infos(tmp_path, upstream_testdata)
    ann_file = _rewrite(spec['ann_file'], lambda dl: dl[0].pop('cam_instances'))
    cfg = dict(data_root=spec['data_root'], ann_file=ann_file, data_prefix=spec['data_prefix'],
               pipeline=[], metainfo=dict(classes=['car', 'pedestrian', 'traffic_cone']))
    upstream = DATASETS.build(dict(copy.deepcopy(cfg), type='NuScenesDataset',
                                   load_type='mv_image_based', box_type_3d='Camera',
                                   modality=MODALITY, use_valid_flag=True))
    assert len(upstream.get_data_info(0)['ann_info']['gt_labels_3d']) == 0  # silent failure
    with pytest.raises(CameraInputError,
                       match=r"sample 0: key cam_instances\['CAM_BACK_LEFT'\] is missing"):
        DATASETS.build(dict(cfg, type='NuScenesMono3DDataset'))
