"""The whole MonoVPR detector (a Mask R-CNN with MonoVPRRoIHead) on a tiny synthetic batch:
loss() has mmdet's and the 3D terms with gradients everywhere, predict() fills the interface's
fields, images without cars give zero 3D losses (never NaN), and the 3D branches learn."""
import math

import pytest
import torch
from mmdet3d.registry import MODELS

from mono3d_plugins.monovpr import MonoVPR, MonoVPRRoIHead
from mono3d_plugins.monovpr.losses import score_3d
from tests.support.monovpr_model import CAR_IDS, tiny_batch, tiny_model_cfg

LOSSES_3D = ('loss_translation', 'loss_rotation', 'loss_shape', 'loss_spatial')


def build(**roi_head):
    model = MODELS.build(tiny_model_cfg(**roi_head))
    model.init_weights()
    return model


def test_loss_terms_and_gradients():
    model = build()
    assert isinstance(model, MonoVPR) and isinstance(model.roi_head, MonoVPRRoIHead)
    inputs, samples = tiny_batch()
    losses = model.loss(inputs, samples)
    for key in ('loss_rpn_cls', 'loss_rpn_bbox', 'loss_cls', 'loss_bbox', 'loss_mask',
                *LOSSES_3D):
        assert key in losses, key
    total, _ = model.parse_losses(losses)
    assert torch.isfinite(total)
    total.backward()
    head = model.roi_head
    for name, module in [('object encoder', head.object_encoder), ('HDCA', head.hdca_head),
                         ('rotation', head.rotation_head), ('BIMR', head.bimr_head),
                         ('backbone', model.backbone)]:
        grads = [p.grad for p in module.parameters() if p.requires_grad]
        assert any(g is not None and g.abs().sum() > 0 for g in grads), name


@pytest.mark.parametrize('mode', ['euler', 'quaternion'])
def test_spatial_loss_alone_trains_the_rotation_head(mode):
    """L_3D builds R from the predicted rotation differentiably (BAAM's did not)."""
    model = build(rotation_mode=mode)
    inputs, samples = tiny_batch()
    model.roi_head.loss_3d(model.extract_feat(inputs), samples)['loss_spatial'].backward()
    last = model.roi_head.rotation_head[-1].weight.grad
    assert last is not None and last.abs().sum() > 0


def test_loss_weights_are_applied():
    inputs, samples = tiny_batch()
    torch.manual_seed(1)
    plain = build(loss_weights=dict(translation=1.0, rotation=1.0, shape=1.0, spatial=1.0))
    torch.manual_seed(1)
    paper = build()
    paper.load_state_dict(plain.state_dict())
    a = plain.roi_head.loss_3d(plain.extract_feat(inputs), samples)
    b = paper.roi_head.loss_3d(paper.extract_feat(inputs), samples)
    for key, weight in zip(LOSSES_3D, (0.5, 1.0, 3.0, 0.01)):
        torch.testing.assert_close(b[key], weight * a[key])


def test_predict_fields():
    model = build(nms_3d=None).eval()
    inputs, samples = tiny_batch()
    with torch.no_grad():
        results = model.predict(inputs, samples)
    pred = results[0].pred_instances
    n = len(pred)
    assert n > 0
    assert pred.bboxes.shape == (n, 4) and pred.translations.shape == (n, 3)
    assert pred.rotations.shape == (n, 3) and pred.vertices.shape == (n, 12, 3)
    assert pred.masks.shape[0] == n and set(pred.car_ids.tolist()) <= set(CAR_IDS)
    torch.testing.assert_close(pred.scores, score_3d(pred.scores_2d, pred.log_vars))
    # the nearest basis model is the car id
    models = model.roi_head.model_vertices
    nearest = ((pred.vertices[:, None] - models[None]) ** 2).sum((2, 3)).argmin(1)
    assert pred.car_ids.tolist() == [CAR_IDS[i] for i in nearest]


def test_predict_applies_the_3d_nms():
    model = build(nms_3d=dict(max_dx=1e6, max_dz=1e6)).eval()  # everything is a duplicate
    inputs, samples = tiny_batch()
    with torch.no_grad():
        pred = model.predict(inputs, samples)[0].pred_instances
    assert len(pred) == 1


@pytest.mark.parametrize('counts', [(0, 2), (0, 0)])
def test_images_without_cars(counts):
    model = build()
    inputs, samples = tiny_batch(counts)
    losses = model.loss(inputs, samples)
    total, _ = model.parse_losses(losses)
    assert torch.isfinite(total)
    total.backward()
    if sum(counts) == 0:
        for key in LOSSES_3D:
            assert losses[key].item() == 0.0 and losses[key].requires_grad
    for p in model.parameters():
        assert p.grad is None or torch.isfinite(p.grad).all()


def test_no_detections_give_empty_3d_fields():
    model = build().eval()
    model.roi_head.test_cfg.score_thr = 1.1  # nothing survives
    inputs, samples = tiny_batch()
    with torch.no_grad():
        pred = model.predict(inputs, samples)[0].pred_instances
    assert len(pred) == 0 and pred.vertices.shape == (0, 12, 3)
    assert pred.translations.shape == (0, 3) and pred.car_ids.shape == (0, )


def test_unknown_car_id_names_the_sample():
    model = build()
    inputs, samples = tiny_batch()
    samples[1].gt_instances.car_ids[0] = 5
    with pytest.raises(KeyError, match=r'tiny_1\.jpg.*car_ids has 5'):
        model.loss(inputs, samples)


def test_two_stage_schedule_and_quaternions():
    inputs, samples = tiny_batch()
    assert not set(LOSSES_3D) & set(build(with_3d_loss=False).loss(inputs, samples))
    model = build(rotation_mode='quaternion')
    losses = model.loss(inputs, samples)
    assert torch.isfinite(losses['loss_rotation'])
    with torch.no_grad():
        pred = model.eval().predict(inputs, samples)[0].pred_instances
    assert pred.rotations.shape[1] == 3
    with pytest.raises(ValueError, match='rotation_mode'):
        build(rotation_mode='axis-angle')


def memorise_3d(lr, iterations=40):
    """Train the 3D branches on the fixed (detached) pyramid of one tiny batch; the history
    of the 3D losses' sum."""
    torch.manual_seed(0)
    model = build()
    inputs, samples = tiny_batch()
    with torch.no_grad():
        feats = model.extract_feat(inputs)
    optim = torch.optim.AdamW(model.roi_head.parameters(), lr=lr)
    history = []
    for _ in range(iterations):
        losses = model.roi_head.loss_3d(feats, samples)
        total = sum(losses.values())
        history.append(total.item())
        optim.zero_grad()
        total.backward()
        optim.step()
    return history


def test_3d_branches_overfit_and_not_at_lr_0():
    learned = memorise_3d(3e-3)
    frozen = memorise_3d(0.0)
    assert all(math.isfinite(v) for v in learned)
    assert min(learned[-5:]) < 0.25 * learned[0]
    assert frozen[-1] == pytest.approx(frozen[0], rel=1e-6)
