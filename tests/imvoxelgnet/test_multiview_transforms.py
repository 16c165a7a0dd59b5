"""View selection, per-view loading / resizing with exact projections, RandomShiftOrigin."""
import pickle

import numpy as np
import pytest
import torch
from mmdet3d.structures import DepthInstance3DBoxes

from mono3d_plugins.geometry import CameraInputError
from mono3d_plugins.imvoxelgnet.multiview_transforms import (
    MultiViewImages,
    RandomShiftOrigin,
    select_views,
)
from mono3d_plugins.synthetic.rooms import render_room, room_intrinsics, sample_room, sample_views

from .conftest import ROOMS


def _project(depth2img, points):
    hom = np.concatenate([points, np.ones((len(points), 1))], 1) @ np.asarray(depth2img).T
    return hom[:, :2] / hom[:, 2:3]


def _results(root, split='train', index=0):
    with open(root / f'multiview_infos_{split}.pkl', 'rb') as f:
        info = pickle.load(f)['data_list'][index]
    for view in info['images'].values():
        view['img_path'] = str(root / view['img_path'])
    return info


@pytest.mark.parametrize('n,k', [(10, 4), (7, 7), (50, 15), (3, 1)])
def test_select_views_when_enough_views_exist(n, k):
    rng = np.random.default_rng(0)
    chosen = select_views(n, k, 'random', rng=rng)
    assert len(chosen) == k and len(set(chosen.tolist())) == k and chosen.max() < n
    np.testing.assert_array_equal(select_views(n, k, 'even'), [i * n // k for i in range(k)])


def test_select_views_when_too_few_views_exist():
    rng = np.random.default_rng(1)
    chosen = select_views(3, 8, 'random', rng=rng)
    assert len(chosen) == 8 and set(chosen.tolist()) == {0, 1, 2}  # every view used
    np.testing.assert_array_equal(select_views(3, 6, 'even'), [0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(select_views(3, 6, 'even', 'all'), [0, 1, 2])
    with pytest.raises(CameraInputError, match=r"scene7: 6 views requested but only 3 exist"):
        select_views(3, 6, 'even', 'error', where='scene7')
    with pytest.raises(CameraInputError, match='scene7: has no view'):
        select_views(0, 6, where='scene7')
    with pytest.raises(ValueError, match='sampling'):
        select_views(3, 2, 'first')


def test_views_keep_exact_projections_after_resize(rooms_root):
    """A pixel centre of object k at depth d in the rendered view lies, after resizing by
    s, at s times its position under the packed depth2img (the axis-align matrix and the
    resize are both in it)."""
    root, _ = rooms_root
    results = _results(root)
    transform = MultiViewImages(n_views=3, sampling='even', transforms=[
        dict(type='LoadImageFromFile'), dict(type='Resize', scale=(32, 24), keep_ratio=True)])
    out = transform(results)
    assert len(out['img']) == 3 and all(img.shape == (24, 32, 3) for img in out['img'])
    assert out['img_shape'] == (24, 32) and out['ori_shape'] == (48, 64)
    assert out['scale_factor'] == (1.0, 1.0) and out['num_views'] == 3
    room = sample_room(ROOMS['seed'], 0)
    aligned_poses = sample_views(room, ROOMS['views'], ROOMS['seed'])
    k = room_intrinsics(ROOMS['width'], ROOMS['height'])
    for view_id, depth2img in zip(out['view_ids'], out['depth2img']):
        pose = aligned_poses[int(view_id)]
        view = render_room(room, pose, k, ROOMS['width'], ROOMS['height'])
        rows, cols = np.nonzero(view.mask > 0)
        uv = np.stack([cols + 0.5, rows + 0.5], 1)
        cam = np.concatenate([uv, np.ones((len(uv), 1))], 1) @ np.linalg.inv(k).T
        cam *= view.depth[rows, cols, None]
        points = cam @ pose[:3, :3].T + pose[:3, 3]
        np.testing.assert_allclose(_project(depth2img, points), uv * 0.5, atol=1e-3)


def test_views_of_different_sizes_and_bad_projections_are_refused(rooms_root, tmp_path):
    import cv2
    root, _ = rooms_root
    results = _results(root)
    first = next(iter(results['images'].values()))
    small = tmp_path / 'small.jpg'
    cv2.imwrite(str(small), np.zeros((10, 12, 3), np.uint8))
    first['img_path'] = str(small)
    with pytest.raises(CameraInputError, match='views have different sizes'):
        MultiViewImages(n_views=5, sampling='even')(results)
    results = _results(root)
    view_id, first = next(iter(results['images'].items()))
    first['depth2img'] = np.full((4, 4), np.inf).tolist()
    with pytest.raises(CameraInputError, match=rf"view '{view_id}': depth2img has non-finite"):
        MultiViewImages(n_views=5, sampling='even')(results)
    first['depth2img'] = np.zeros((4, 4)).tolist()
    with pytest.raises(CameraInputError, match='depth2img is singular'):
        MultiViewImages(n_views=5, sampling='even')(results)
    with pytest.raises(CameraInputError, match="refused|only loading"):
        MultiViewImages(n_views=1, sampling='even', transforms=[
            dict(type='LoadImageFromFile'), dict(type='mmdet.RandomFlip', prob=1.0)])(
                _results(root))


def test_random_shift_origin_moves_boxes_and_projections_together():
    np.random.seed(5)  # noqa: NPY002  (the transform draws from the seeded global state)
    rng = np.random.default_rng(0)
    depth2img = [np.concatenate([rng.normal(size=(3, 4)), [[0, 0, 0, 1]]]) for _ in range(3)]
    boxes = DepthInstance3DBoxes(torch.tensor([[1.0, 2.0, 0.5, 1.0, 1.0, 1.0, 0.0],
                                               [-1.0, 0.3, 1.0, 0.5, 0.4, 0.3, 0.0]]))
    centres = boxes.gravity_center.numpy().astype(np.float64)
    results = dict(depth2img=[m.copy() for m in depth2img], gt_bboxes_3d=boxes.clone())
    out = RandomShiftOrigin(std=(0.7, 0.7, 0.2))(results)
    shift = out['origin_shift']
    assert np.abs(shift).min() > 0
    np.testing.assert_allclose(out['gt_bboxes_3d'].gravity_center.numpy(), centres - shift,
                               atol=1e-5)
    for old, new in zip(depth2img, out['depth2img']):  # every point keeps its pixel
        np.testing.assert_allclose(_project(new, centres - shift), _project(old, centres),
                                   rtol=1e-4, atol=1e-4)
    np.random.seed(5)  # noqa: NPY002  (the transform draws from the seeded global state)
    again = RandomShiftOrigin(std=(0.7, 0.7, 0.2))(dict(depth2img=depth2img[0]))
    np.testing.assert_allclose(again['origin_shift'], shift)  # seeded by np.random
    with pytest.raises(ValueError, match='std'):
        RandomShiftOrigin(std=(0.7, -1.0, 0.0))
