"""PRTFusion: the ray identity of the box update, tracklets of detections, and the refiner run
over synthetic sequences with a stub depth predictor written here."""
import pickle

import numpy as np
import pytest
import torch
from mmdet3d.registry import DATASETS, MODELS
from mmdet3d.structures import CameraInstance3DBoxes
from mmengine.dataset import pseudo_collate
from mmengine.structures import InstanceData

from mono3d_plugins.geometry import points_to_pixels
from mono3d_plugins.prt.prt_fusion import (
    boxes_to_image_boxes,
    move_to_depth,
    sequence_frames_of,
    tracklets_of_detections,
)
from mono3d_plugins.prt.sort_tracker import iou_2d
from mono3d_plugins.synthetic.ego_sequences import generate_sequences

KITTI_P2 = np.array([[721.5377, 0., 609.5593, 44.85728], [0., 721.5377, 172.854, 0.2163791],
                     [0., 0., 1., 0.002745884]])


def gravity(boxes):
    centre = boxes[:, :3].clone()
    centre[:, 1] -= boxes[:, 4] / 2
    return centre


@pytest.mark.parametrize('cam2img', [KITTI_P2, KITTI_P2[:, :3]])
def test_move_to_depth_keeps_the_projected_centre(cam2img):
    gen = torch.Generator().manual_seed(0)
    boxes = torch.cat([torch.rand(6, 1, generator=gen) * 20 - 10,
                       torch.rand(6, 1, generator=gen) * 2,
                       torch.rand(6, 1, generator=gen) * 50 + 5,
                       torch.rand(6, 4, generator=gen) * 3 + 1], 1).double()
    depths = torch.rand(6, generator=gen).double() * 60 + 2
    moved = move_to_depth(boxes, depths, cam2img)
    mat = torch.as_tensor(np.vstack([np.pad(cam2img, ((0, 0), (0, 4 - cam2img.shape[1]))),
                                     [0, 0, 0, 1]]))
    before, _ = points_to_pixels(gravity(boxes), mat)
    after, _ = points_to_pixels(gravity(moved), mat)
    torch.testing.assert_close(after, before, atol=1e-8, rtol=0)
    torch.testing.assert_close(gravity(moved)[:, 2], depths, atol=1e-9, rtol=0)
    torch.testing.assert_close(moved[:, 3:], boxes[:, 3:])
    if cam2img.shape[1] == 3:   # a pure K: the centre scales along the ray
        torch.testing.assert_close(gravity(moved), gravity(boxes) * (depths / boxes[:, 2])[:, None])


def test_image_boxes_of_projected_corners():
    box = CameraInstance3DBoxes(torch.tensor([[1., 1.5, 20., 4., 1.5, 1.6, 0.3]]))
    out = boxes_to_image_boxes(box, KITTI_P2, (375, 1242))
    mat = torch.as_tensor(np.vstack([KITTI_P2, [0, 0, 0, 1]]))
    pix, _ = points_to_pixels(box.corners[0].double(), mat)
    np.testing.assert_allclose(out[0], [*pix.min(0).values.numpy(), *pix.max(0).values.numpy()])


def test_tracklets_of_detections_follow_two_boxes():
    frames = []
    for f in range(5):
        frames.append((f, np.array([[10. + 2 * f, 10., 50. + 2 * f, 60.],
                                    [200. - 2 * f, 10., 240. - 2 * f, 60.]])))
    del frames[3]                       # no detections in frame 3 at all
    out = tracklets_of_detections(frames[::-1], num_prev_frames=2)
    ids0 = out[0][0]
    assert len(set(ids0.tolist())) == 2
    np.testing.assert_array_equal(out[2][0], ids0)
    ids, hist, valid = out[2]
    assert valid.tolist() == [[True, True, True]] * 2
    np.testing.assert_allclose(hist[0, 2], frames[0][1][0])
    # frame 4: SORT's max_age 1 bridges the missing frame 3: same ids, lag 1 invalid
    ids4, hist4, valid4 = out[4]
    np.testing.assert_array_equal(ids4, ids0)
    assert valid4.tolist() == [[True, False, True]] * 2


@MODELS.register_module(name='PRTTestOracleDepth', force=True)
class OracleDepth(torch.nn.Module):
    """Stub depth predictor with the documented call: each detection gets the depth of the
    ground-truth object its 2D box overlaps most (the data sample still holds the GT)."""

    def __init__(self):
        super().__init__()
        self.seen = []

    def predict(self, batch_inputs_dict, batch_data_samples):
        for sample in batch_data_samples:
            det, gt = sample.gt_instances, sample.gt_instances_3d
            self.seen.append((det.track_bboxes.shape, det.track_valid.clone(),
                              sample.metainfo['frame_idx']))
            iou = iou_2d(det.bboxes.numpy(), sample.eval_ann_info['gt_bboxes'])
            depths = gt.depths[torch.as_tensor(iou.argmax(1))] if iou.size else torch.zeros(0)
            sample.pred_instances_3d = InstanceData(depths=depths)
        return batch_data_samples


@pytest.fixture(scope='module')
def refiner_world(tmp_path_factory):
    out = tmp_path_factory.mktemp('refiner_world')
    generate_sequences(str(out), sequences=1, val_sequences=1, num_frames=6, seed=4)
    return out


def test_refiner_restores_depth_along_the_ray(refiner_world, tmp_path):
    pipeline = [dict(type='LoadImageFromFileMono3D'),
                dict(type='LoadAnnotations3D', with_bbox=True, with_label=True,
                     with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
                dict(type='LoadTrackletDepth'), dict(type='PackTrackletInputs')]
    ds = DATASETS.build(dict(type='TrackletDataset', data_root=str(refiner_world),
                             ann_file='tracklet_infos_val.pkl', data_prefix=dict(img='training'),
                             num_prev_frames=1, test_mode=True, pipeline=pipeline))
    # a "detector" whose boxes are the GT moved 20 % too far along their rays; no 2D boxes
    preds, gt_boxes = [], []
    for i in range(len(ds)):
        info = ds.get_data_info(i)
        boxes = info['ann_info']['gt_bboxes_3d']
        far = move_to_depth(boxes.tensor, boxes.gravity_center[:, 2] * 1.2, info['cam2img'])
        preds.append(dict(img_path=info['img_path'], pred_instances_3d=dict(
            bboxes_3d=CameraInstance3DBoxes(far), scores_3d=torch.ones(len(far)),
            labels_3d=torch.as_tensor(info['ann_info']['gt_labels_3d']))))
        gt_boxes.append(boxes.tensor)
    path = tmp_path / 'preds.pkl'
    with open(path, 'wb') as f:
        pickle.dump(preds, f)
    preprocessor = dict(type='Det3DDataPreprocessor', mean=[0., 0., 0.], std=[1., 1., 1.])
    for estimator in (None, dict(type='PRTTestOracleDepth')):
        model = MODELS.build(dict(type='PRTFusion', predictions=str(path),
                                  depth_estimator=estimator, num_prev_frames=1,
                                  data_preprocessor=preprocessor))
        model.set_sequences(sequence_frames_of(ds))
        outputs = []
        for i in range(0, len(ds), 2):
            outputs += model.test_step(pseudo_collate([ds[i], ds[i + 1]]))
        for out, pred, gt in zip(outputs, preds, gt_boxes):
            refined = out.pred_instances_3d.bboxes_3d.tensor
            expected = gt if estimator else pred['pred_instances_3d']['bboxes_3d'].tensor
            torch.testing.assert_close(refined, expected.float(), atol=2e-4, rtol=1e-5)
            assert len(out.pred_instances_3d.track_ids) == len(refined)
    seen = model.depth_estimator.seen
    assert all(shape[1:] == (2, 4) for shape, _, _ in seen)
    assert not seen[0][1][:, 1].any() and seen[3][1][:, 1].any()   # history after frame 0
    with pytest.raises(RuntimeError, match='set_sequences'):
        MODELS.build(dict(type='PRTFusion', predictions=str(path),
                          data_preprocessor=preprocessor)).test_step(pseudo_collate([ds[0]]))
